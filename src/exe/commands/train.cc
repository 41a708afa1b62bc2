// smokegs train: a 3D Gaussian Splatting model (INRIA recipe, CPU rasterizer) from an
// image folder + COLMAP model / transforms JSON, or a RealX3D scene. Writes
// OUT/point_cloud.ply (INRIA layout), cameras.json, options.json, train_log.jsonl and
// (every --Train.checkpoint_every steps) checkpoint.bin for --resume. The command wires
// its options into splat::RunTraining (include/smokegs/splat/train_run.h) and prints.
// --Train.branch selects the donor recipe (include/smokegs/splat/train_smoke.h): the
// smoke-aware donors train on the raw smoky frames through a learned per-view smoke
// composite, with a clean prior from --Train.pseudo_clean_path and depth priors from
// --Train.depth_prior_path / --Train.sparse_depth_path (the `depth_prior` command's output).
// --Train.branch medium fits one 3D smoke medium for all views instead (--Medium.*,
// include/smokegs/splat/medium.h) and writes it beside the model as OUT/medium.bin.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include <unistd.h>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/format.h"
#include "smokegs/io/options.h"
#include "smokegs/splat/train_run.h"
#include "smokegs/splat/train_schedule.h"

namespace smokegs {
namespace {

using splat::TrainOptions;

// The value following `--name` in argv, or "" (read before the options are registered:
// the schedule's defaults, shown by -h, depend on the run length and branch).
std::string PrescanOption(int argc, char** argv, const std::string& name) {
  for (int i = 1; i + 1 < argc; ++i) {
    if (argv[i] == "--" + name) return argv[i + 1];
  }
  return "";
}

// The derived schedule of `o.iterations` steps of `o.branch`, except what the user gave.
void ApplyDerivedSchedule(const OptionManager* options, TrainOptions& o) {
  splat::ApplySchedule(
      splat::DeriveSchedule(o.iterations, o.branch),
      [options](const std::string& name) { return options && options->WasSet(name); }, o);
}

// The progress display of a run: a live line on a terminal (4 updates a second), else a
// plain line every 10 s, at each evaluation and at the end.
class ProgressLine {
 public:
  explicit ProgressLine(bool live) : live_(live), last_print_(Clock::now()) {}

  void Update(const splat::TrainStepReport& s) {
    const auto now = Clock::now();
    const double interval_s = live_ ? 0.25 : 10.0;
    if (!(std::chrono::duration<double>(now - last_print_).count() > interval_s || s.last || (s.evaluated && !live_))) {
      return;
    }
    std::fprintf(stderr, "%sstep %d/%d  loss %.4f  PSNR %.2f  #G %zu  %.1f it/s  ETA %s", live_ ? "\r" : "", s.step,
                 s.iterations, s.loss, s.psnr, s.num_gaussians, s.it_per_s, FormatClock(s.eta_s).c_str());
    if (!std::isnan(s.test_psnr)) std::fprintf(stderr, "  test PSNR %.2f", s.test_psnr);
    std::fprintf(stderr, live_ ? "   " : "\n");
    std::fflush(stderr);
    last_print_ = now;
  }

 private:
  using Clock = std::chrono::steady_clock;
  bool live_;
  Clock::time_point last_print_;
};

// The command line's values that are not TrainRunOptions fields as they stand.
struct TrainArgs {
  splat::TrainRunOptions run;
  std::string background = "white", exclude_images, branch_name = "source", pseudo_clean_path;
  std::string resolution_schedule;  // parsed into run.train.resolution.stages
  int seed = 0, max_gaussians = 2000000;
};

// Defaults of the schedule options as derived for this command line (-h shows them);
// set again from the parsed values. Malformed values are reported by Parse.
void PrescanSchedule(int argc, char** argv, TrainOptions& o) {
  try {
    const std::string branch_arg = PrescanOption(argc, argv, "Train.branch");
    if (!branch_arg.empty()) o.branch = splat::ParseTrainBranch(branch_arg);
    const std::string iterations_arg = PrescanOption(argc, argv, "Train.iterations");
    o.iterations = iterations_arg.empty() ? splat::DefaultIterations(o.branch) : std::stoi(iterations_arg);
  } catch (const std::exception&) {
    o.branch = splat::TrainBranch::kSource;
  }
  ApplyDerivedSchedule(nullptr, o);
}

void AddResolutionOptions(OptionManager& options, TrainArgs& a) {
  a.resolution_schedule = splat::FormatResolutionStages(a.run.train.resolution.stages);
  options.AddDefault("Train.resolution_schedule", &a.resolution_schedule,
                     "coarse-to-fine targets, factor:until (fraction of the run), coarsest first: '4:0.3,2:0.6' trains "
                     "the first 30 % of the steps at 1/4 size, up to 60 % at 1/2, then full; 'full' = off (the paper's "
                     "recipe); derived: 4:0.5,2:0.9");
  options.AddDefault("Train.coarse_min_side", &a.run.train.resolution.min_side,
                     "a coarse stage is used only where its image's short side keeps at least this many pixels");
}

void AddTrainOptions(OptionManager& options, TrainArgs& a) {
  options.AddDefault("scene_path", &a.run.scene_path, "a RealX3D scene (instead of image_path + input_path)");
  options.AddDefault("image_path", &a.run.image_path, "folder of training images");
  options.AddDefault("input_path", &a.run.input_path, "COLMAP model folder or transforms .json");
  options.AddRequired("output_path", &a.run.output_path, "model folder (created)");
  options.AddDefault("resume", &a.run.resume, "continue from OUT/checkpoint.bin when present");
  options.AddDefault("Train.iterations", &a.run.train.iterations, "optimisation steps");
  options.AddDefault("Train.seed", &a.seed, "seed of view order, random init and splits");
  options.AddDefault("Train.sh_degree", &a.run.sh_degree, "maximum SH degree (0..3)");
  options.AddDefault("Train.background", &a.background, "white, black or r,g,b");
  options.AddDefault("Train.target_gamma", &a.run.train.target_gamma,
                     "targets raised to this power (1 = off; the authors' augmentation: 0.5)");
  options.AddDefault("Train.lambda_dssim", &a.run.train.lambda_dssim, "SSIM weight of the loss");
  options.AddDefault("Train.lr_means", &a.run.train.lr_means, "initial position rate (* scene extent)");
  options.AddDefault("Train.lr_means_final", &a.run.train.lr_means_final, "final position rate (* scene extent)");
  options.AddDefault("Train.lr_sh_dc", &a.run.train.lr_sh_dc, "SH DC rate (higher SH: / lr_sh_rest_divisor)");
  options.AddDefault("Train.lr_sh_rest_divisor", &a.run.train.lr_sh_rest_divisor, "");
  options.AddDefault("Train.lr_opacity", &a.run.train.lr_opacity, "");
  options.AddDefault("Train.lr_scales", &a.run.train.lr_scales, "");
  options.AddDefault("Train.lr_quats", &a.run.train.lr_quats, "");
  options.AddDefault("Train.sh_increase_every", &a.run.train.sh_increase_every,
                     "active SH degree +1 every N steps (derived: iterations / 10, at most 1000)");
  options.AddDefault("Train.densify", &a.run.train.densify, "adaptive density control");
  options.AddDefault("Train.densify_from", &a.run.train.densify_from,
                     "first densification step (derived: min(500, iterations / 5))");
  options.AddDefault("Train.densify_until", &a.run.train.densify_until,
                     "densification stops here (derived: min(15000, iterations / 2); the rest settles)");
  options.AddDefault("Train.densify_every", &a.run.train.densify_every,
                     "steps between densifications (derived: iterations / 20 in [10, 100])");
  options.AddDefault("Train.densify_grad_threshold", &a.run.train.densify_grad_threshold,
                     "view-space (NDC) gradient threshold");
  options.AddDefault("Train.densify_reference_side", &a.run.train.densify_reference_side,
                     "px: frames with sqrt(W H) below this scale their gradient statistic by sqrt(W H) / it (the NDC "
                     "gradient of a pixel-sized Gaussian grows as 1/size: INRIA's threshold would over-densify small "
                     "frames); 0 = off, INRIA's threshold at any size");
  options.AddDefault("Train.percent_dense", &a.run.train.percent_dense, "clone below / split above this * extent");
  options.AddDefault("Train.opacity_reset_every", &a.run.train.opacity_reset_every,
                     "0 = never (derived: iterations / 10 from 15,000 steps, else 0)");
  options.AddDefault("Train.prune_opacity", &a.run.train.prune_opacity, "");
  options.AddDefault(
      "Train.max_gaussians", &a.max_gaussians,
      "cap on the count (about " + std::to_string(splat::kBytesPerGaussian) + " bytes each while training)");
  options.AddDefault("Train.random_points", &a.run.random_points,
                     "random initial Gaussians when the scene has no points");
  options.AddDefault("Train.exclude_images", &a.exclude_images,
                     "a.jpg,b.jpg: kept out of training (become test views)");
  options.AddDefault("Train.test_every", &a.run.test_every,
                     "N > 0: every N-th training view (0, N, 2N..) becomes a test view");
  options.AddDefault("Train.log_every", &a.run.log_every, "steps between train_log.jsonl lines");
  options.AddDefault("Train.eval_every", &a.run.eval_every,
                     "steps between test-view PSNR evaluations (0: only at the end)");
  options.AddDefault("Train.checkpoint_every", &a.run.checkpoint_every, "steps between checkpoints (0: none)");
  options.AddDefault("Train.target_path", &a.run.target_path,
                     "folder whose images (same file names) replace the training targets, e.g. pseudo-clean frames "
                     "for a RealX3D --scene_path (cameras and points stay the scene's)");
  options.AddDefault(
      "Train.transmission_path", &a.run.transmission_path,
      "source: DIR with DIR/transmission/<stem>.tiff per training view (what render of a medium writes); "
      "each pixel's loss is weighted by T^power (mean 1), so surfaces are learnt from the views that "
      "see them through the least smoke");
  options.AddDefault("Train.transmission_power", &a.run.transmission_power,
                     "the exponent p of the --Train.transmission_path weights T^p");
  options.AddDefault("Train.clean_targets", &a.run.clean_targets,
                     "RealX3D scene: train on the clean val/ frames instead of the smoky train/ ones");
  options.AddDefault("Train.stop_at", &a.run.stop_at,
                     "> 0: stop after this step, writing only the checkpoint (an interruption, for --resume tests)");
  options.AddDefault("Train.branch", &a.branch_name,
                     "source (plain 3DGS) or a smoke-aware donor: " + JoinNames(splat::DonorBranchNames()) +
                         " (donors default to 1000 iterations; dual_depth to seed 1)");
  options.AddDefault(
      "Train.pseudo_clean_path", &a.pseudo_clean_path,
      "donors: folder(s) of pseudo-clean frames (same file names), comma separated -> per-pixel geometric mean");
  options.AddDefault("Train.depth_prior_path", &a.run.depth_prior_path,
                     "depth_prior/dual_depth/depth_ensemble: DIR with DIR/depth/<stem>.tiff (camera z, 0 = invalid)");
  options.AddDefault("Train.sparse_depth_path", &a.run.sparse_depth_path,
                     "dual_depth: DIR with DIR/sparse_depth/<stem>.tiff (default: --Train.depth_prior_path)");
}

void AddSmokeOptions(OptionManager& options, TrainArgs& a) {
  options.AddDefault("Smoke.init_beta", &a.run.train.smoke.init_beta, "initial extinction beta (per view, learned)");
  options.AddDefault("Smoke.init_offset", &a.run.train.smoke.init_offset, "initial depth offset b (per view, learned)");
  options.AddDefault("Smoke.init_airlight", &a.run.train.smoke.init_airlight,
                     "initial airlight A, all channels (per view, learned)");
  options.AddDefault("Smoke.min_transmission", &a.run.train.smoke.min_transmission, "T clamped to [this, 1]");
  options.AddDefault("Smoke.grid_size", &a.run.train.smoke.grid_size,
                     "ensemble_spatial: cells per side of the transmission grid");
  options.AddDefault("Smoke.lr_beta", &a.run.train.smoke.lr_beta, "");
  options.AddDefault("Smoke.lr_offset", &a.run.train.smoke.lr_offset, "");
  options.AddDefault("Smoke.lr_airlight", &a.run.train.smoke.lr_airlight, "");
  options.AddDefault("Smoke.lr_grid", &a.run.train.smoke.lr_grid, "");
  options.AddDefault("Smoke.warmup", &a.run.train.smoke.warmup,
                     "steps before the smoke parameters start to learn (derived: min(200, iterations / 5))");
  options.AddDefault("Smoke.min_beta", &a.run.train.smoke.min_beta, "floor of beta");
  options.AddDefault("Smoke.clean_prior_weight", &a.run.train.smoke.clean_prior_weight,
                     "weight of the confidence-weighted L1 to the pseudo-clean frame");
  options.AddDefault("Smoke.confidence_floor", &a.run.train.smoke.confidence_floor,
                     "floor of the confidence (1 - |pseudo_clean - smoky|)^2");
  options.AddDefault("Smoke.transmission_reg", &a.run.train.smoke.transmission_reg, "weight of mean(1 - T)");
  options.AddDefault("Smoke.airlight_reg", &a.run.train.smoke.airlight_reg, "weight of sum_c (A_c - 1)^2");
  options.AddDefault("Smoke.depth_prior_weight", &a.run.train.smoke.depth_prior_weight,
                     "weight of L1(depth, depth prior)");
  options.AddDefault("Smoke.sparse_depth_weight", &a.run.train.smoke.sparse_depth_weight,
                     "dual_depth: weight of L1(depth, sparse depth)");
}

void AddMediumOptions(OptionManager& options, TrainArgs& a) {
  splat::MediumOptions& m = a.run.train.medium;
  options.AddDefault("Medium.grid_size", &m.grid_size, "branch medium: nodes per side of the 3D density grid");
  options.AddDefault("Medium.drift_size", &m.drift_size,
                     "nodes per side of each view's drift correction of the density (0: no drift)");
  options.AddDefault("Medium.ray_samples", &m.ray_samples, "depth samples of each marched ray");
  options.AddDefault("Medium.lattice_stride", &m.lattice_stride,
                     "pixels between marched rays (each pixel interpolates the four around it)");
  options.AddDefault("Medium.init_optical_depth", &m.init_optical_depth,
                     "initial optical depth at the median camera-to-point distance (homogeneous start)");
  options.AddDefault("Medium.init_airlight", &m.init_airlight, "initial airlight A of the scene, all channels");
  options.AddDefault("Medium.box_padding", &m.box_padding,
                     "the medium's box: cameras + points (1st-99th percentile), padded by this fraction");
  options.AddDefault("Medium.lr_density", &m.lr_density, "");
  options.AddDefault("Medium.lr_drift", &m.lr_drift, "");
  options.AddDefault("Medium.lr_airlight", &m.lr_airlight, "");
  options.AddDefault("Medium.lr_exposure", &m.lr_exposure, "per-view airlight exposure (log)");
  options.AddDefault("Medium.smoothness_weight", &m.smoothness_weight,
                     "weight of the mean squared difference of neighbouring density nodes");
  options.AddDefault("Medium.drift_weight", &m.drift_weight, "weight of the mean squared drift");
  options.AddDefault("Medium.exposure_weight", &m.exposure_weight,
                     "weight of log(exposure)^2 (fixes the airlight / exposure gauge)");
  options.AddDefault("Medium.dark_channel_weight", &m.dark_channel_weight,
                     "weight of the mean darkest channel of the clean render over tile x tile blocks (0: off)");
  options.AddDefault("Medium.dark_channel_tile", &m.dark_channel_tile, "block size of the dark channel term (px)");
  options.AddDefault("Medium.opacity_entropy_weight", &m.opacity_entropy_weight,
                     "weight of the Gaussians' mean opacity entropy (surfaces opaque; 0: off)");
  options.AddDefault("Medium.linearize", &m.linearize,
                     "the frames' encoding exponent g: the smoke is added in radiance, (clean^g T + A (1 - T))^(1/g); "
                     "1 = in the encoded values");
  options.AddDefault("Medium.per_gaussian", &m.per_gaussian,
                     "the per-Gaussian form: each Gaussian attenuated to its own depth and the airlight in-scattered "
                     "in front of it (a second blend per step; needs --Medium.linearize 1); 0: the surface form at the "
                     "pixel's expected depth");
  options.AddDefault("Medium.clean_prior_weight", &m.clean_prior_weight,
                     "weight of the confidence-weighted L1 to the pseudo-clean frame (the medium's own "
                     "--Smoke.clean_prior_weight)");
  options.AddDefault("Medium.prior_smoke_power", &m.prior_smoke_power,
                     "that confidence is also scaled by (1 - T)^p, T the medium's transmission at the pixel: thin "
                     "smoke leans on the smoky frames, dense smoke on the pseudo-clean ones (0: off)");
  options.AddDefault("Medium.airlight_field_size", &m.airlight_field_size,
                     "the airlight's spatial variation: nodes per side of a per-channel log-multiplier field over the "
                     "box, read at the midpoint of each pixel's ray (smoke lit by the room's lights; 0: one airlight)");
  options.AddDefault("Medium.airlight_field_weight", &m.airlight_field_weight,
                     "weight of the field's mean squared log multiplier (pulls it toward the one airlight)");
  options.AddDefault("Medium.lr_airlight_field", &m.lr_airlight_field, "");
}

// The parsed values -> the run's options (branch defaults, derived schedule, lists).
void FinishOptions(const OptionManager& options, TrainArgs& a) {
  TrainOptions& o = a.run.train;
  o.branch = splat::ParseTrainBranch(a.branch_name);
  if (!options.WasSet("Train.iterations")) o.iterations = splat::DefaultIterations(o.branch);
  // The schedule scales with the run length (train_schedule.h); explicit options win.
  ApplyDerivedSchedule(&options, o);
  if (!options.WasSet("Train.seed")) a.seed = static_cast<int>(splat::DefaultSeed(o.branch));
  o.seed = static_cast<uint64_t>(a.seed);
  o.max_gaussians = a.max_gaussians;
  if (options.WasSet("Train.resolution_schedule")) {
    o.resolution.stages = splat::ParseResolutionStages(a.resolution_schedule);
  }
  ParseColorOption("Train.background", a.background, o.background);
  a.run.pseudo_clean_dirs = SplitList(a.pseudo_clean_path);
  if (a.run.sparse_depth_path.empty()) a.run.sparse_depth_path = a.run.depth_prior_path;
  a.run.exclude_images = SplitList(a.exclude_images);
  a.run.recorded_options = options.Values();
  a.run.Check();
}

int RunTrain(int argc, char** argv) {
  TrainArgs a;
  PrescanSchedule(argc, argv, a.run.train);
  OptionManager options("train",
                        "Train a 3D Gaussian Splatting model (INRIA recipe on the CPU rasterizer). "
                        "Writes OUT/point_cloud.ply, cameras.json, options.json, train_log.jsonl.");
  AddTrainOptions(options, a);
  AddResolutionOptions(options, a);
  AddSmokeOptions(options, a);
  AddMediumOptions(options, a);
  if (HandleHelp(options, argc, argv)) return 0;
  FinishOptions(options, a);

  // A terminal gets one live line (\r, 4 updates a second); a pipe or file (the
  // pipeline's log.txt, a batch job's log) gets a plain line every 10 s and at each
  // evaluation, so that logs stay readable line by line.
  const bool live = isatty(STDERR_FILENO) == 1;
  ProgressLine line(live);
  splat::TrainProgress progress;
  progress.note = [](const std::string& note) { std::fprintf(stderr, "%s\n", note.c_str()); };
  progress.step = [&line](const splat::TrainStepReport& report) { line.Update(report); };
  splat::TrainRunResult result;
  try {
    result = splat::RunTraining(a.run, progress);
  } catch (const Error&) {
    if (live) std::fprintf(stderr, "\n");  // end the live line before the error
    throw;
  }
  if (result.stopped) {
    std::fprintf(stderr, "%strain: stopped at step %d (--Train.stop_at); continue with --resume 1\n", live ? "\n" : "",
                 result.step);
    return 0;
  }
  if (live) std::fprintf(stderr, "\n");
  std::fprintf(stderr, "train: %zu Gaussians -> %s", result.num_gaussians, result.ply_path.c_str());
  if (!std::isnan(result.test_psnr)) {
    std::fprintf(stderr, " (test PSNR %.2f dB over %zu views)", result.test_psnr, result.eval_views);
  }
  std::fprintf(stderr, "\n");
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("train", "train a 3D Gaussian Splatting model (CPU)", RunTrain);

}  // namespace smokegs
