#include "smokegs/splat/train_smoke.h"

#include <algorithm>
#include <cmath>

#include "smokegs/io/error.h"

namespace smokegs::splat {

const std::vector<TrainBranchTraits>& TrainBranches() {
  // branch, name, smoke-aware, grid, depth prior, sparse depth, ensemble prior, seed, summary
  static const std::vector<TrainBranchTraits> kTable = {
      {TrainBranch::kSource, "source", false, false, false, false, false, 0, "plain 3DGS on the given targets"},
      {TrainBranch::kEnsembleSpatial, "ensemble_spatial", true, true, false, false, false, 0,
       "smoke-aware, spatial transmission grid"},
      {TrainBranch::kDepthPrior, "depth_prior", true, false, true, false, false, 0,
       "smoke-aware, ray-cast depth prior"},
      {TrainBranch::kDualDepth, "dual_depth", true, false, true, true, false, 1,
       "smoke-aware, ray-cast and sparse COLMAP depth"},
      {TrainBranch::kDepthEnsemble, "depth_ensemble", true, false, true, false, true, 0,
       "smoke-aware, depth prior, clean prior from a DCP ensemble"},
      // The default donor since the source trains on the medium's de-veiled frames
      // (--Pipeline.pseudo_clean medium): there the per-view donors pull the harmonized colours
      // back toward the smoke (README, "De-veiled frames from the medium").
      {TrainBranch::kMedium, "medium", true, false, false, false, false, 0,
       "smoke-aware, one 3D smoke medium shared by all views", true, true},
      // The medium with the depth donors' priors (the source's ray-cast depth and COLMAP's
      // sparse depth): the transmission is read at the rendered depth, so a right depth is
      // what ties each pixel's optical depth to the 3D field.
      {TrainBranch::kMediumDepth, "medium_depth", true, false, true, true, false, 0,
       "smoke-aware, 3D smoke medium, ray-cast and sparse COLMAP depth", true, false},
  };
  return kTable;
}

const TrainBranchTraits& Traits(TrainBranch branch) {
  for (const TrainBranchTraits& t : TrainBranches()) {
    if (t.branch == branch) return t;
  }
  throw Error("unknown training branch");
}

std::vector<std::string> DonorBranchNames() {
  std::vector<std::string> names;
  for (const TrainBranchTraits& t : TrainBranches()) {
    if (t.smoke_aware) names.push_back(t.name);
  }
  return names;
}

std::vector<std::string> DefaultDonorBranchNames() {
  std::vector<std::string> names;
  for (const TrainBranchTraits& t : TrainBranches()) {
    if (t.smoke_aware && t.default_donor) names.push_back(t.name);
  }
  return names;
}

const EnumTable<TrainBranch>& TrainBranchTable() {
  static const EnumTable<TrainBranch> table = [] {
    EnumTable<TrainBranch> t;
    for (const TrainBranchTraits& b : TrainBranches()) t.push_back({b.branch, b.name});
    return t;
  }();
  return table;
}

TrainBranch ParseTrainBranch(const std::string& name) { return ParseEnum(TrainBranchTable(), name, "--Train.branch"); }

std::string TrainBranchName(TrainBranch branch) { return Traits(branch).name; }
bool IsSmokeAware(TrainBranch b) { return Traits(b).smoke_aware; }
bool UsesSpatialGrid(TrainBranch b) { return Traits(b).spatial_grid; }
bool UsesDepthPrior(TrainBranch b) { return Traits(b).depth_prior; }
bool UsesSparseDepth(TrainBranch b) { return Traits(b).sparse_depth; }
bool UsesEnsemblePrior(TrainBranch b) { return Traits(b).ensemble_prior; }
bool UsesMedium(TrainBranch b) { return Traits(b).medium; }
int DefaultIterations(TrainBranch b) { return IsSmokeAware(b) ? 1000 : 30000; }
uint64_t DefaultSeed(TrainBranch b) { return Traits(b).default_seed; }

void SmokeOptions::Check() const {
  if (!(init_beta >= 0)) throw Error("--Smoke.init_beta must be >= 0");
  if (!(init_airlight >= 0 && init_airlight <= 1)) throw Error("--Smoke.init_airlight must be in [0, 1]");
  if (!std::isfinite(init_offset)) throw Error("--Smoke.init_offset must be finite");
  if (!(min_transmission > 0 && min_transmission < 1)) throw Error("--Smoke.min_transmission must be in (0, 1)");
  if (grid_size < 1 || grid_size > 256) throw Error("--Smoke.grid_size must be in [1, 256]");
  for (float lr : {lr_beta, lr_offset, lr_airlight, lr_grid}) {
    if (!(lr >= 0)) throw Error("--Smoke.lr_* must be >= 0");
  }
  for (float w : {clean_prior_weight, transmission_reg, airlight_reg, depth_prior_weight, sparse_depth_weight}) {
    if (!(w >= 0)) throw Error("--Smoke weights (clean_prior_weight, *_reg, *_depth_weight) must be >= 0");
  }
  if (warmup < 0) throw Error("--Smoke.warmup must be >= 0");
  if (!(min_beta >= 0)) throw Error("--Smoke.min_beta must be >= 0");
  if (!(confidence_floor >= 0 && confidence_floor <= 1)) throw Error("--Smoke.confidence_floor must be in [0, 1]");
}

SmokeViewParams SmokeViewParams::Initial(const SmokeOptions& o, bool spatial) {
  SmokeViewParams p;
  p.beta = o.init_beta;
  p.offset = o.init_offset;
  std::fill(std::begin(p.airlight), std::end(p.airlight), o.init_airlight);
  if (spatial) {
    p.grid_size = o.grid_size;
    p.grid.assign(size_t(o.grid_size) * o.grid_size, 1.f);
  }
  return p;
}

float SampleGrid(const SmokeViewParams& p, int width, int height, int px, int py, int idx[4], float w[4]) {
  const int g = p.grid_size;
  const float gx = std::clamp((px + 0.5f) * g / width - 0.5f, 0.f, float(g - 1));
  const float gy = std::clamp((py + 0.5f) * g / height - 0.5f, 0.f, float(g - 1));
  const int x0 = std::min(int(gx), g - 1), y0 = std::min(int(gy), g - 1);
  const int x1 = std::min(x0 + 1, g - 1), y1 = std::min(y0 + 1, g - 1);
  const float fx = gx - x0, fy = gy - y0;
  const int i[4] = {y0 * g + x0, y0 * g + x1, y1 * g + x0, y1 * g + x1};
  const float ww[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
  float v = 0;
  for (int k = 0; k < 4; ++k) {
    v += ww[k] * p.grid[i[k]];
    if (idx) idx[k] = i[k];
    if (w) w[k] = ww[k];
  }
  return v;
}

void SmokeCompositeForward(const float* clean, const float* depth, int width, int height, const SmokeViewParams& p,
                           float min_t, float* composite, float* transmission) {
  const bool spatial = !p.grid.empty();
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const size_t i = size_t(y) * width + x;
      float t = std::exp(-p.beta * (depth[i] + p.offset));
      if (spatial) t *= SampleGrid(p, width, height, x, y);
      t = std::clamp(t, min_t, 1.f);
      transmission[i] = t;
      for (int c = 0; c < 3; ++c) composite[i * 3 + c] = clean[i * 3 + c] * t + p.airlight[c] * (1 - t);
    }
  }
}

void SmokeCompositeBackward(const float* clean, const float* depth, int width, int height, const SmokeViewParams& p,
                            float min_t, const float* d_composite, const float* d_transmission, float* d_clean,
                            float* d_depth, SmokeViewGrads& g) {
  const bool spatial = !p.grid.empty();
  g = SmokeViewGrads{};
  g.grid.assign(p.grid.size(), 0.0);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const size_t i = size_t(y) * width + x;
      const float e = std::exp(-p.beta * (depth[i] + p.offset));
      int idx[4];
      float w[4];
      const float m = spatial ? SampleGrid(p, width, height, x, y, idx, w) : 1.f;
      const float raw = e * m;
      const float t = std::clamp(raw, min_t, 1.f);
      double d_t = d_transmission ? d_transmission[i] : 0.0;
      for (int c = 0; c < 3; ++c) {
        const float dc = d_composite[i * 3 + c];
        if (d_clean) d_clean[i * 3 + c] += dc * t;
        g.airlight[c] += double(dc) * (1 - t);
        d_t += double(dc) * (clean[i * 3 + c] - p.airlight[c]);
      }
      if (!(raw > min_t && raw < 1.f)) continue;  // clamped: no gradient through T
      // raw = exp(-beta (d + b)) * m
      g.beta += d_t * (-(depth[i] + p.offset)) * raw;
      g.offset += d_t * (-p.beta) * raw;
      if (d_depth) d_depth[i] += float(d_t * (-p.beta) * raw);
      if (spatial) {
        for (int k = 0; k < 4; ++k) g.grid[idx[k]] += d_t * e * w[k];
      }
    }
  }
}

}  // namespace smokegs::splat
