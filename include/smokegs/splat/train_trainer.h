// The 3DGS trainer (INRIA recipe on the CPU rasterizer): Adam per parameter group, one
// random view per step, (1-l) L1 + l (1 - SSIM) loss, adaptive density control, SH degree
// schedule, exact checkpoints.
//
//   Trainer trainer(model, views, options, SceneExtent(views));
//   while (trainer.step() < options.iterations) trainer.Step();
//   WritePly(out / "point_cloud.ply", trainer.model());
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "smokegs/io/image.h"
#include "smokegs/splat/adam.h"
#include "smokegs/splat/medium.h"
#include "smokegs/splat/rasterizer.h"
#include "smokegs/splat/ssim.h"
#include "smokegs/splat/train_model.h"
#include "smokegs/splat/train_resolution.h"
#include "smokegs/splat/train_smoke.h"

namespace smokegs::splat {

struct TrainOptions {
  int iterations = 30000;
  uint64_t seed = 0;
  float lambda_dssim = 0.2f;
  float background[3] = {1.f, 1.f, 1.f};  // white: the method's choice
  float target_gamma = 1.f;               // targets are raised to this power (1 = off)
  // Learning rates (INRIA defaults); means are scaled by the scene extent and decay
  // exponentially from lr_means to lr_means_final over `iterations`.
  float lr_means = 1.6e-4f;
  float lr_means_final = 1.6e-6f;
  float lr_sh_dc = 2.5e-3f;
  float lr_sh_rest_divisor = 20.f;
  float lr_opacity = 0.05f;
  float lr_scales = 5e-3f;
  float lr_quats = 1e-3f;
  float adam_eps = 1e-15f;
  int sh_increase_every = 1000;  // active SH degree +1 every this many steps
  // Adaptive density control.
  bool densify = true;
  int densify_from = 500;
  int densify_until = 15000;
  int densify_every = 100;
  float densify_grad_threshold = 2e-4f;  // in NDC units (INRIA), at densify_reference_side
  // INRIA's threshold was set on frames of about a megapixel. The NDC gradient of a
  // pixel-sized Gaussian grows as 1/size, so smaller frames densify far more (320x240,
  // 5,000 steps: 231k Gaussians, 3.3x the time, no better). Frames with sqrt(W H) below
  // this many pixels have their gradient statistic scaled by sqrt(W H) / it (the full-size
  // frame's, so coarse stages of large frames keep INRIA's); 0: off (INRIA's threshold as is).
  float densify_reference_side = 1000.f;
  float percent_dense = 0.01f;     // clone below, split above this * extent
  int opacity_reset_every = 3000;  // 0: never (DeriveSchedule: runs under 15,000 steps)
  float prune_opacity = 0.005f;
  // The defaults above are INRIA's 30,000-step schedule; `smokegs train` replaces them by
  // DeriveSchedule(iterations) (train_schedule.h) unless given explicitly.
  float prune_screen_size = 20.f;   // px, applied after the first opacity reset
  float prune_world_size = 0.1f;    // * extent, applied after the first opacity reset
  int64_t max_gaussians = 2000000;  // memory cap (see kBytesPerGaussian)
  // Coarse-to-fine targets (train_resolution.h); no stages: full size throughout.
  ResolutionSchedule resolution;
  RenderOptions render;  // background overwritten from `background`
  // Donor recipe (train_smoke.h). source = the plain trainer above, unchanged; every other
  // branch trains on the smoky targets through the per-view smoke composite of the clean
  // render and needs TrainView::pseudo_clean (unless CleanPriorWeight() is 0) and,
  // for the depth branches, TrainView::depth_prior / sparse_depth.
  TrainBranch branch = TrainBranch::kSource;
  SmokeOptions smoke;    // the per-view smoke (for medium: its confidence floor, warmup and transmission_reg)
  MediumOptions medium;  // branch medium: the shared 3D medium (medium.h)
  // The pseudo-clean prior's weight: the medium's own for the medium branches, else the smoke's.
  float CleanPriorWeight() const;
  const char* CleanPriorWeightOption() const;  // "--Medium.clean_prior_weight" or "--Smoke...."
  void Check() const;
};

// Approximate bytes per Gaussian during training at SH degree 3 (parameters 59 floats,
// gradients 59, two Adam moments 118, densification stats 3, raster state ~100 bytes).
inline constexpr size_t kBytesPerGaussian = 4 * (59 * 4 + 3) + 100;

struct TrainView {
  std::string name;
  Camera camera;
  RgbImage image;  // the training target (gamma already applied by the caller or not)
  // Donor branches only (empty otherwise). Same size as the image; gamma is applied to
  // pseudo_clean as to image. Depth maps: camera-space z, 0 (or non-finite) = invalid.
  RgbImage pseudo_clean;    // the clean prior (e.g. dark channel prior output)
  FloatImage depth_prior;   // ray-cast depth (depth_prior, dual_depth, depth_ensemble)
  FloatImage sparse_depth;  // projected SfM points (dual_depth)
  // Source branch: per-pixel weights of the photometric loss (empty: 1), e.g. the smoke's
  // transmission T^p, so that a surface is learnt from the views that see it through the
  // least smoke (the de-veiled frame's noise grows as 1 / T).
  FloatImage loss_weight;
};

// The factor on a width x height frame's densification gradient (TrainOptions::
// densify_reference_side): min(1, sqrt(width height) / reference_side), 1 when it is 0.
float DensifyGradientScale(int width, int height, float reference_side);

// INRIA's "cameras_extent": 1.1 * the largest distance of a camera centre from their mean.
float SceneExtent(const std::vector<Camera>& cameras);

struct StepStats {
  int step = 0;
  double loss = 0, l1 = 0, ssim = 0, psnr = 0;
  size_t num_gaussians = 0;
  int view = -1;
  int downscale = 1;  // the target's size divisor at this step (train_resolution.h)
  // Donor branches: l1/ssim/psnr above are of the smoke composite vs the smoky target.
  double clean_prior = 0;      // mean confidence-weighted |clean - pseudo_clean| (unweighted by the option)
  double depth_prior_l1 = 0;   // mean |depth - prior| over valid pixels
  double sparse_depth_l1 = 0;  // mean |depth - sparse| over valid pixels
  double mean_transmission = 0;
};

class Trainer {
 public:
  Trainer(GaussianModel model, std::vector<TrainView> views, const TrainOptions& options, float scene_extent);

  // One optimisation step (render, loss, backward, Adam, schedules, densification).
  // Throws smokegs::Error naming the step when the loss is not finite (the run diverged,
  // e.g. from too high learning rates); the trainer's state is then unspecified and the
  // last checkpoint is the last good state.
  StepStats Step();
  int step() const { return step_; }
  const GaussianModel& model() const { return model_; }
  const TrainOptions& options() const { return options_; }
  float scene_extent() const { return extent_; }
  // Learned per-view smoke parameters (donor branches; empty for source).
  const std::vector<SmokeViewParams>& smoke_params() const { return smoke_; }
  // Branch medium: the scene's medium and each training view's part (empty otherwise).
  const MediumGrid& medium() const { return medium_; }
  const std::vector<MediumView>& medium_views() const { return medium_views_; }
  // Everything needed for an exact resume; written atomically. Throws smokegs::Error
  // (writing nothing) when a parameter is no longer finite: a diverged run must not
  // replace the last good checkpoint.
  void SaveCheckpoint(const std::filesystem::path& path) const;
  // Restores a checkpoint of this run (same views, branch and SH degree). Throws
  // smokegs::Error naming the file, and leaves the trainer unchanged, on anything else:
  // another format version, truncation, sizes that disagree, non-finite values.
  void LoadCheckpoint(const std::filesystem::path& path);
  // The same from the file's bytes (`source` names the file in errors; the fuzz target's
  // entry point).
  void ParseCheckpoint(std::string_view bytes, const std::filesystem::path& source);

 private:
  void Densify();
  void ResetOpacity();
  void CompactState(const std::vector<uint8_t>& keep);
  float MeansLearningRate() const;
  // Donor loss: fills d_rgb_ / d_depth_ from the composite of ctx_ and steps the view's
  // smoke parameters.
  void SmokeLoss(int vi, const TrainView& view, StepStats& stats);
  // The smoke composite of the per-view model or of the medium: fills composite_ and
  // transmission_ (Forward), then d_rgb_ / d_depth_ and the smoke gradients (Backward).
  void CompositeForward(int vi, const TrainView& view);
  void CompositeBackward(int vi, const TrainView& view);
  void StepSmokeParameters(int vi);
  void StepMediumParameters(int vi);
  // The medium branch in its per-Gaussian form (a second blend; --Medium.per_gaussian).
  bool PerGaussianMedium() const { return UsesMedium(options_.branch) && options_.medium.per_gaussian; }
  // View vi at 1/factor of its size (factor 1: views_[vi]).
  const TrainView& ViewAtScale(int vi, int factor) const;

  GaussianModel model_;
  std::vector<TrainView> views_;
  struct CoarseView {
    int factor = 1;
    TrainView view;
  };
  std::vector<std::vector<CoarseView>> coarse_views_;  // [view][stage that fits its size]
  TrainOptions options_;
  float extent_ = 1.f;
  int step_ = 0;
  std::mt19937_64 rng_;
  AdamState adam_means_, adam_scales_, adam_quats_, adam_opacity_, adam_sh_;  // sh: DC + rest rates
  // The Gaussians' Adam states in the order of ModelArrays (train_trainer.cc): the
  // checkpoint's one field list for them.
  template <typename Self>  // Trainer or const Trainer
  static auto GaussianAdamStates(Self& t) {
    return std::array{&t.adam_means_, &t.adam_scales_, &t.adam_quats_, &t.adam_opacity_, &t.adam_sh_};
  }
  std::vector<float> grad_accum_, max_radii_;
  std::vector<int32_t> grad_count_;
  // scratch
  RasterContext ctx_;
  GaussianGrads grads_;
  SsimWorkspace ssim_ws_;
  std::vector<float> d_rgb_;
  // donor state: per view smoke parameters and their Adam moments (beta, b, A, grid)
  std::vector<SmokeViewParams> smoke_;
  std::vector<AdamState> adam_beta_, adam_offset_, adam_airlight_, adam_grid_;
  std::vector<float> composite_, transmission_, d_composite_, d_transmission_, d_depth_, grid_grad_;
  SmokeViewGrads smoke_grads_;
  // medium state: the grid, per-view parts and their Adam moments
  MediumGrid medium_;
  std::vector<MediumView> medium_views_;
  AdamState adam_density_, adam_medium_airlight_, adam_airlight_field_;
  std::vector<AdamState> adam_exposure_, adam_drift_;
  MediumWorkspace medium_ws_;
  MediumGrads medium_grads_;
  std::vector<float> medium_screen_grads_;  // the per-Gaussian form's smoky blend, for Backward
  std::vector<float> medium_grad_;          // float copy for Adam
};

// Renders `model` (at its active SH degree) for one camera.
void RenderModel(const GaussianModel& model, const Camera& camera, const RenderOptions& options, RasterContext& ctx);
// PSNR (dB) of an [H][W][3] rendering against a target of the same size.
double Psnr(const float* rendered, const RgbImage& target);

}  // namespace smokegs::splat
