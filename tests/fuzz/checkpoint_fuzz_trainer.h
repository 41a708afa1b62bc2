// The fixed tiny training runs the checkpoint fuzz target restores checkpoints into: two
// 12x10 views, 6 Gaussians at SH degree 1 (24 after 8 steps of densification), one run
// per checkpoint layout (source; ensemble_spatial with its smoke grid; depth_ensemble
// with a depth prior). Shared by tests/fuzz/checkpoint_fuzz.cc (which also writes the
// seeds, tests/fuzz/corpus/checkpoint_fuzz/) and the splat tests that check the seeds and
// replay tests/fuzz/regressions/checkpoint_fuzz/.
#pragma once

#include <cmath>
#include <vector>

#include "smokegs/splat/train_trainer.h"

namespace smokegs::fuzz {

inline std::vector<splat::TrainBranch> CheckpointFuzzBranches() {
  return {splat::TrainBranch::kSource, splat::TrainBranch::kEnsembleSpatial, splat::TrainBranch::kDepthEnsemble};
}

inline splat::TrainOptions CheckpointFuzzOptions(splat::TrainBranch branch) {
  splat::TrainOptions o;
  o.iterations = 40;
  o.seed = 7;
  o.densify_from = 2;
  o.densify_every = 3;
  o.densify_until = 1000000;
  o.opacity_reset_every = 5;
  o.densify_grad_threshold = 1e-6f;
  o.prune_world_size = 100.f;  // the random initial Gaussians are large: keep them
  o.prune_screen_size = 1000.f;
  o.branch = branch;
  o.smoke.warmup = 0;
  o.smoke.grid_size = 2;
  return o;
}

inline splat::GaussianModel CheckpointFuzzModel() {
  const float lo[3] = {-0.5f, -0.4f, -0.2f}, hi[3] = {0.5f, 0.4f, 0.2f};
  return splat::RandomModel(6, lo, hi, 1, 3);
}

inline std::vector<splat::TrainView> CheckpointFuzzViews() {
  std::vector<splat::TrainView> views;
  for (int k = 0; k < 2; ++k) {
    splat::TrainView v;
    v.name = k ? "b.png" : "a.png";
    v.camera.width = 12;
    v.camera.height = 10;
    v.camera.fx = v.camera.fy = 12.f;
    v.camera.cx = 6.f;
    v.camera.cy = 5.f;
    v.camera.t[0] = 0.2f * k;
    v.camera.t[2] = 2.f;
    v.image = RgbImage(12, 10);
    for (size_t i = 0; i < v.image.data.size(); ++i) v.image.data[i] = 0.5f + 0.4f * std::sin(0.37f * i + k);
    v.pseudo_clean = v.image;
    v.depth_prior = FloatImage(12, 10, 2.f);
    views.push_back(std::move(v));
  }
  return views;
}

inline splat::Trainer CheckpointFuzzTrainer(splat::TrainBranch branch) {
  return splat::Trainer(CheckpointFuzzModel(), CheckpointFuzzViews(), CheckpointFuzzOptions(branch), 1.f);
}

}  // namespace smokegs::fuzz
