// One training run, as the `train` command performs it: the scene and its hold-out
// views, the training targets (smoky, clean or given frames, plus the donors' priors),
// the initial model (SfM points with nearest-neighbour scales, or a random box), resume
// from OUT/checkpoint.bin, the step loop with train_log.jsonl, test-view evaluation and
// checkpoints, and the outputs: point_cloud.ply (INRIA layout), cameras.json and
// options.json. Library code: progress goes to callbacks, errors are thrown.
#pragma once

#include <cmath>
#include <cstddef>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "smokegs/splat/train_trainer.h"

namespace smokegs::splat {

struct TrainRunOptions {
  // Inputs: a RealX3D scene, or an image folder with a COLMAP model / transforms JSON.
  std::string scene_path, image_path, input_path;
  std::string output_path;                  // the model folder (created)
  bool resume = false;                      // continue from OUT/checkpoint.bin when present
  std::vector<std::string> exclude_images;  // training views kept out (become test views)
  int test_every = 0;                       // > 0: every N-th training view is a test view
  int log_every = 10;                       // steps between train_log.jsonl lines
  int eval_every = 1000;                    // steps between test-view evaluations (0: at the end)
  int checkpoint_every = 1000;              // 0: none
  int stop_at = 0;                          // > 0: stop after this step, checkpoint only
  bool clean_targets = false;               // RealX3D: train on the clean val/ frames
  std::string target_path;                  // folder of replacement targets (same names)
  int random_points = 100000;               // initial Gaussians when the scene has no points
  int sh_degree = 3;
  // Donor priors: pseudo-clean folders (geometric mean when several) and depth priors.
  std::vector<std::string> pseudo_clean_dirs;
  std::string depth_prior_path, sparse_depth_path;
  // Source branch: DIR/transmission/<stem>.tiff per training view (the layout `render` of a
  // medium model writes) weights each pixel's loss by T^transmission_power, the weights scaled
  // to a mean of 1 over all the training pixels. Empty: every pixel weighs 1.
  std::string transmission_path;
  float transmission_power = 1.f;
  TrainOptions train;  // the trainer's options (schedule already derived)
  // The command line's option values, recorded in options.json under "options".
  std::map<std::string, std::string> recorded_options;

  void Check() const;  // throws Error naming the option
};

// What one step did, for a progress display (the caller decides what to print).
struct TrainStepReport {
  int step = 0, iterations = 0;
  double loss = 0, psnr = 0;  // means over the steps since the last log line
  size_t num_gaussians = 0;
  double it_per_s = 0, eta_s = 0;
  bool evaluated = false;           // test views were evaluated at this step
  double test_psnr = std::nan("");  // the latest evaluation (NaN: none yet / no test views)
  bool last = false;
};

struct TrainProgress {
  std::function<void(const std::string&)> note;      // one-line messages ("train: ...")
  std::function<void(const TrainStepReport&)> step;  // after every step
};

struct TrainRunResult {
  bool stopped = false;  // stop_at reached: only the checkpoint was written
  int step = 0;
  size_t num_gaussians = 0;
  size_t eval_views = 0;  // test views with an image (the evaluated ones)
  double test_psnr = std::nan("");
  std::string ply_path;
};

// Throws Error on bad input (naming the file) and when training diverges (then no
// point_cloud.ply is written and the last checkpoint is kept).
TrainRunResult RunTraining(const TrainRunOptions& options, const TrainProgress& progress = {});

// The composite options a model folder's medium was fitted with (ray_samples,
// lattice_stride, linearize from OUT/options.json's "medium" block; the defaults for a
// model written before they were recorded), so that `render` re-smokes it the same way.
// Throws Error naming the file when options.json is unreadable.
MediumOptions MediumCompositeOptions(const std::filesystem::path& model_dir);

// Whether a run settled, from its train_log.jsonl: the mean logged loss, the Gaussian count
// and the training resolution ("downscale") over the last tenth of the steps against the
// tenth before; null when the log has no step in one of them. With the coarse-to-fine
// schedule the last tenth trains at full size and the tenth before at 1/2, and a finer
// target has the higher loss, so the note says when the two are not comparable.
nlohmann::json SettlingSummary(const std::filesystem::path& log_path, int iterations);
std::string SettlingNote(const nlohmann::json& settling);  // one "train: settling: ..." line

}  // namespace smokegs::splat
