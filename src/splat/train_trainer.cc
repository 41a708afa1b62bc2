#include "smokegs/splat/train_trainer.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numeric>
#include <sstream>

#include <tbb/parallel_for.h>

#include "smokegs/io/binary_io.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/view.h"
#include "src/splat/internal.h"

namespace smokegs::splat {
namespace {

struct PhotometricLossTerms {
  double l1 = 0, ssim = 1, loss = 0, se = 0;  // se: squared error of the clamped prediction
};

// One row's L1 and squared-error sums (eight double lanes) and L1 gradient; kWeighted: each
// element's term times its pixel's weight (a template, so the unweighted loop stays as it was).
template <bool kWeighted>
void PhotometricRow(const float* pred, const float* target, const float* weights, size_t begin, size_t end,
                    float l1_scale, std::vector<float>& d_pred, double (&l1)[8], double (&se)[8]) {
  for (size_t i = begin; i < end; i += 8) {
    for (size_t l = 0; l < 8 && i + l < end; ++l) {
      const size_t k = i + l;
      const float d = pred[k] - target[k];
      float g = l1_scale, ad = std::abs(d);
      if constexpr (kWeighted) {
        const float w = weights[k / 3];
        g *= w;
        ad *= w;
      }
      l1[l] += ad;
      const float rc = std::clamp(pred[k], 0.f, 1.f) - target[k];
      se[l] += double(rc) * rc;
      d_pred[k] = d > 0 ? g : (d < 0 ? -g : 0.f);
    }
  }
}

// (1 - lambda) L1 + lambda (1 - SSIM) of `pred` against `target` (n = width * height * 3),
// both terms per pixel times `weights` ([H][W]; null: 1); d_pred is overwritten with the
// loss gradient. se stays unweighted (it is the training PSNR's).
PhotometricLossTerms PhotometricLoss(const float* pred, const float* target, int width, int height, float lambda,
                                     SsimWorkspace& ssim_ws, std::vector<float>& d_pred,
                                     const float* weights = nullptr) {
  const size_t nv = size_t(width) * height * 3, row = size_t(width) * 3;
  d_pred.resize(nv);  // every element is written below
  const float l1_scale = (1.f - lambda) / float(nv);
  // Per-row sums in eight double lanes, rows added in order: the same for any thread count.
  std::vector<double> row_l1(height), row_se(height);
  tbb::parallel_for(0, height, [&](int y) {
    double l1[8] = {0, 0, 0, 0, 0, 0, 0, 0}, se[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    const size_t begin = y * row, end = begin + row;
    if (weights) {
      PhotometricRow<true>(pred, target, weights, begin, end, l1_scale, d_pred, l1, se);
    } else {
      PhotometricRow<false>(pred, target, nullptr, begin, end, l1_scale, d_pred, l1, se);
    }
    row_l1[y] = internal::SumLanes(l1);
    row_se[y] = internal::SumLanes(se);
  });
  PhotometricLossTerms t;
  for (int y = 0; y < height; ++y) t.l1 += row_l1[y], t.se += row_se[y];
  t.l1 /= double(nv);
  if (lambda > 0) t.ssim = Ssim(pred, target, width, height, ssim_ws, d_pred.data(), -lambda, weights);
  t.loss = (1 - lambda) * t.l1 + lambda * (1 - t.ssim);
  return t;
}

}  // namespace

float DensifyGradientScale(int width, int height, float reference_side) {
  if (!(reference_side > 0)) return 1.f;
  return std::min(1.f, std::sqrt(float(width) * float(height)) / reference_side);
}

float TrainOptions::CleanPriorWeight() const {
  return UsesMedium(branch) ? medium.clean_prior_weight : smoke.clean_prior_weight;
}

const char* TrainOptions::CleanPriorWeightOption() const {
  return UsesMedium(branch) ? "--Medium.clean_prior_weight" : "--Smoke.clean_prior_weight";
}

void TrainOptions::Check() const {
  if (iterations < 0) throw Error("--Train.iterations must be >= 0");
  if (lambda_dssim < 0 || lambda_dssim > 1) throw Error("--Train.lambda_dssim must be in [0, 1]");
  if (!(target_gamma > 0)) throw Error("--Train.target_gamma must be > 0");
  if (densify_every <= 0 || sh_increase_every <= 0) {
    throw Error("--Train densify_every and sh_increase_every must be > 0");
  }
  if (opacity_reset_every < 0) throw Error("--Train.opacity_reset_every must be >= 0 (0: no reset)");
  if (max_gaussians <= 0) throw Error("--Train.max_gaussians must be > 0");
  if (!(densify_reference_side >= 0)) throw Error("--Train.densify_reference_side must be >= 0 (0: off)");
  // (The means' rate decays log-linearly: both ends must be positive.)
  if (!(lr_means > 0 && lr_means_final > 0 && std::isfinite(lr_means) && std::isfinite(lr_means_final))) {
    throw Error("--Train.lr_means and --Train.lr_means_final must be positive numbers");
  }
  for (float lr : {lr_sh_dc, lr_opacity, lr_scales, lr_quats}) {
    if (!(lr >= 0 && std::isfinite(lr))) throw Error("--Train learning rates must be finite and >= 0");
  }
  if (!(lr_sh_rest_divisor > 0 && std::isfinite(lr_sh_rest_divisor))) {
    throw Error("--Train.lr_sh_rest_divisor must be > 0");
  }
  for (float b : background) {
    if (!(b >= 0 && b <= 1)) throw Error("--Train.background components must be in [0, 1]");
  }
  render.Check();
  smoke.Check();
  if (UsesMedium(branch)) medium.Check();
  resolution.Check();
}

float SceneExtent(const std::vector<Camera>& cameras) {
  if (cameras.empty()) return 1.f;
  std::vector<Eigen::Vector3d> centres;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Camera& c : cameras) {
    Eigen::Matrix3d R;
    for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = c.R[i];
    const Eigen::Vector3d t(c.t[0], c.t[1], c.t[2]);
    centres.push_back(-R.transpose() * t);
    mean += centres.back();
  }
  mean /= double(centres.size());
  double radius = 0;
  for (const auto& c : centres) radius = std::max(radius, (c - mean).norm());
  const float extent = static_cast<float>(radius * 1.1);
  return extent > 0 ? extent : 1.f;
}

void RenderModel(const GaussianModel& model, const Camera& camera, const RenderOptions& options, RasterContext& ctx) {
  RenderOptions o = options;
  o.sh_degree = model.active_sh_degree;
  Render(model.Params(), camera, o, ctx);
}

double Psnr(const float* rendered, const RgbImage& target) {
  const size_t n = target.data.size();
  double se = 0;
  for (size_t i = 0; i < n; ++i) {
    const double r = std::clamp(rendered[i], 0.f, 1.f);
    const double d = r - target.data[i];
    se += d * d;
  }
  return PsnrFromMse(se / double(std::max<size_t>(n, 1)));
}

Trainer::Trainer(GaussianModel model, std::vector<TrainView> views, const TrainOptions& options, float scene_extent)
    : model_(std::move(model)), views_(std::move(views)), options_(options), extent_(scene_extent), rng_(options.seed) {
  options_.Check();
  model_.Check();
  if (views_.empty()) throw Error("Trainer: no training views");
  if (!(extent_ > 0)) throw Error("Trainer: scene extent must be > 0");
  for (TrainView& v : views_) {
    v.camera.Check();
    const std::string mismatch =
        CameraSizeMismatch("image of view " + v.name, v.image.width, v.image.height, v.camera.width, v.camera.height);
    if (!mismatch.empty()) throw Error("Trainer: " + mismatch);
    if (options_.target_gamma != 1.f) {
      for (float& x : v.image.data) x = std::pow(std::max(x, 0.f), options_.target_gamma);
    }
    if (!IsSmokeAware(options_.branch)) continue;
    const std::string branch = TrainBranchName(options_.branch);
    auto check_size = [&](int w, int h, const char* what) {
      const std::string mismatch =
          CameraSizeMismatch(std::string(what) + " of view " + v.name, w, h, v.camera.width, v.camera.height);
      if (!mismatch.empty()) throw Error("Trainer: " + mismatch);
    };
    if (options_.CleanPriorWeight() > 0) {
      if (v.pseudo_clean.empty()) {
        throw Error("Trainer: branch " + branch + " needs a pseudo-clean frame for view " + v.name +
                    " (--Train.pseudo_clean_path, or " + options_.CleanPriorWeightOption() + " 0)");
      }
      check_size(v.pseudo_clean.width, v.pseudo_clean.height, "pseudo-clean frame");
      if (options_.target_gamma != 1.f) {
        for (float& x : v.pseudo_clean.data) x = std::pow(std::max(x, 0.f), options_.target_gamma);
      }
    }
    if (UsesDepthPrior(options_.branch) && options_.smoke.depth_prior_weight > 0) {
      if (v.depth_prior.empty()) {
        throw Error("Trainer: branch " + branch + " needs a depth prior for view " + v.name +
                    " (--Train.depth_prior_path)");
      }
      check_size(v.depth_prior.width, v.depth_prior.height, "depth prior");
    }
    if (UsesSparseDepth(options_.branch) && options_.smoke.sparse_depth_weight > 0) {
      if (v.sparse_depth.empty()) {
        throw Error("Trainer: branch " + branch + " needs a sparse depth map for view " + v.name +
                    " (--Train.sparse_depth_path)");
      }
      check_size(v.sparse_depth.width, v.sparse_depth.height, "sparse depth map");
    }
  }
  if (IsSmokeAware(options_.branch)) {
    const size_t nviews = views_.size();
    smoke_.assign(nviews, SmokeViewParams::Initial(options_.smoke, UsesSpatialGrid(options_.branch)));
    adam_beta_.assign(nviews, AdamState{});
    adam_offset_.assign(nviews, AdamState{});
    adam_airlight_.assign(nviews, AdamState{});
    adam_grid_.assign(nviews, AdamState{});
  }
  if (UsesMedium(options_.branch)) {
    std::vector<Camera> cameras;
    for (const TrainView& v : views_) cameras.push_back(v.camera);
    medium_ = InitialMedium(cameras, model_.means, options_.medium);
    medium_views_.assign(views_.size(), InitialMediumView(options_.medium));
    adam_exposure_.assign(views_.size(), AdamState{});
    adam_drift_.assign(views_.size(), AdamState{});
  }
  std::copy(std::begin(options_.background), std::end(options_.background), std::begin(options_.render.background));
  coarse_views_.resize(views_.size());
  for (size_t vi = 0; vi < views_.size(); ++vi) {
    const Camera& c = views_[vi].camera;
    for (int factor : UsedDownscaleFactors(options_.resolution, c.width, c.height)) {
      coarse_views_[vi].push_back({factor, DownscaleTrainView(views_[vi], factor)});
    }
  }
  const size_t n = model_.size();
  grad_accum_.assign(n, 0.f);
  max_radii_.assign(n, 0.f);
  grad_count_.assign(n, 0);
}

const TrainView& Trainer::ViewAtScale(int vi, int factor) const {
  for (const CoarseView& c : coarse_views_[vi]) {
    if (c.factor == factor) return c.view;
  }
  return views_[vi];
}

float Trainer::MeansLearningRate() const {
  const double t = options_.iterations > 0 ? std::clamp(double(step_) / options_.iterations, 0.0, 1.0) : 0.0;
  const double lr =
      std::exp(std::log(double(options_.lr_means)) * (1 - t) + std::log(double(options_.lr_means_final)) * t);
  return static_cast<float>(lr * extent_);
}

StepStats Trainer::Step() {
  const int iteration = step_ + 1;  // 1-based, as in the INRIA schedule
  if (iteration % options_.sh_increase_every == 0 && model_.active_sh_degree < model_.max_sh_degree) {
    ++model_.active_sh_degree;
  }
  const int vi = static_cast<int>(rng_() % views_.size());
  const Camera& full = views_[vi].camera;
  const int downscale = DownscaleFactorAt(options_.resolution, iteration, options_.iterations, full.width, full.height);
  const TrainView& view = ViewAtScale(vi, downscale);
  RenderOptions ro = options_.render;
  ro.sh_degree = model_.active_sh_degree;
  ro.depth = IsSmokeAware(options_.branch);  // only the smoke composite reads the depth map
  const GaussianParams params = model_.Params();
  Render(params, view.camera, ro, ctx_);

  StepStats stats;
  stats.step = iteration;
  stats.view = vi;
  stats.downscale = downscale;
  OutputGrads og;
  if (IsSmokeAware(options_.branch)) {
    SmokeLoss(vi, view, stats);
    og.rgb = d_rgb_.data();
    og.depth = d_depth_.data();
  } else {  // source: (1 - l) L1 + l (1 - SSIM) on the render
    const size_t nv = view.image.data.size();
    const float lambda = options_.lambda_dssim;
    const float* weights = view.loss_weight.empty() ? nullptr : view.loss_weight.data.data();
    const PhotometricLossTerms t = PhotometricLoss(ctx_.rgb.data(), view.image.data.data(), view.camera.width,
                                                   view.camera.height, lambda, ssim_ws_, d_rgb_, weights);
    stats.l1 = t.l1;
    stats.ssim = t.ssim;
    stats.loss = t.loss;
    stats.psnr = PsnrFromMse(t.se / double(nv));
    og.rgb = d_rgb_.data();
  }
  if (!std::isfinite(stats.loss)) {
    // Checked before the update: a NaN gradient would poison every parameter it touches.
    throw Error("training diverged at step " + std::to_string(iteration) + ": the loss is " +
                (std::isnan(stats.loss) ? "NaN" : "infinite") + " (view " + view.name + "; learning rates too high?)");
  }
  BackwardOptions bo;
  bo.camera_grad = false;
  if (PerGaussianMedium()) bo.extra_screen_grads = &medium_screen_grads_;
  Backward(params, view.camera, ro, ctx_, og, grads_, bo);
  if (UsesMedium(options_.branch) && options_.medium.opacity_entropy_weight > 0) {
    stats.loss += OpacityEntropy(model_.opacity_logits, options_.medium.opacity_entropy_weight, grads_.opacity_logits);
  }

  // Densification statistics (view-space gradient in NDC units, as INRIA's threshold).
  const size_t n = model_.size();
  const bool densifying = options_.densify && iteration < options_.densify_until;
  if (densifying) {
    const float scale = DensifyGradientScale(full.width, full.height, options_.densify_reference_side);
    const float sx = 0.5f * view.camera.width * scale, sy = 0.5f * view.camera.height * scale;
    for (size_t i = 0; i < n; ++i) {
      if (ctx_.radii[i] <= 0) continue;
      const float gx = grads_.means2d[2 * i] * sx, gy = grads_.means2d[2 * i + 1] * sy;
      grad_accum_[i] += std::sqrt(gx * gx + gy * gy);
      grad_count_[i] += 1;
      max_radii_[i] = std::max(max_radii_[i], float(ctx_.radii[i]));
    }
  }

  AdamConfig cfg;
  cfg.eps = options_.adam_eps;
  AdamStep(model_.means.data(), grads_.means.data(), n * 3, MeansLearningRate(), adam_means_, cfg);
  AdamStep(model_.log_scales.data(), grads_.log_scales.data(), n * 3, options_.lr_scales, adam_scales_, cfg);
  AdamStep(model_.quats.data(), grads_.quats.data(), n * 4, options_.lr_quats, adam_quats_, cfg);
  AdamStep(model_.opacity_logits.data(), grads_.opacity_logits.data(), n, options_.lr_opacity, adam_opacity_, cfg);
  const size_t row = size_t(model_.sh_stride()) * 3;
  AdamStepTwoRates(model_.sh.data(), grads_.sh.data(), n, row, 3, options_.lr_sh_dc,
                   options_.lr_sh_dc / options_.lr_sh_rest_divisor, adam_sh_, cfg);
  // The rasterizer culls non-finite Gaussians, so a parameter that overflowed would never
  // show in the loss; it would end up in the PLY (which no reader accepts).
  if (!model_.AllFinite()) {
    throw Error("training diverged at step " + std::to_string(iteration) +
                ": a Gaussian parameter is no longer finite (learning rates too high?)");
  }
  step_ = iteration;

  if (densifying) {
    if (iteration > options_.densify_from && iteration % options_.densify_every == 0) Densify();
    if (options_.opacity_reset_every > 0 && iteration % options_.opacity_reset_every == 0) ResetOpacity();
  }
  stats.num_gaussians = model_.size();
  return stats;
}

void Trainer::CompositeForward(int vi, const TrainView& view) {
  const int width = view.camera.width, height = view.camera.height;
  composite_.resize(size_t(width) * height * 3);
  transmission_.resize(size_t(width) * height);
  if (PerGaussianMedium()) {
    MediumGaussianForward(view.camera, medium_, medium_views_[vi], options_.medium, medium_ws_, ctx_, composite_.data(),
                          transmission_.data());
  } else if (UsesMedium(options_.branch)) {
    MediumCompositeForward(ctx_.rgb.data(), ctx_.depth.data(), view.camera, medium_, medium_views_[vi], options_.medium,
                           medium_ws_, composite_.data(), transmission_.data());
  } else {
    SmokeCompositeForward(ctx_.rgb.data(), ctx_.depth.data(), width, height, smoke_[vi],
                          options_.smoke.min_transmission, composite_.data(), transmission_.data());
  }
}

void Trainer::CompositeBackward(int vi, const TrainView& view) {
  const float* clean = ctx_.rgb.data();
  const float* depth = ctx_.depth.data();
  if (PerGaussianMedium()) {
    // The smoky image reaches the Gaussians through the clean projection's screen gradients
    // (added in Step's Backward); d_rgb_ keeps the clean render's own terms only.
    MediumGaussianBackward(view.camera, medium_, medium_views_[vi], options_.medium, medium_ws_, ctx_,
                           transmission_.data(), d_composite_.data(), d_transmission_.data(), d_depth_.data(),
                           medium_screen_grads_, medium_grads_);
    return;
  }
  if (UsesMedium(options_.branch)) {
    MediumCompositeBackward(clean, depth, view.camera, medium_, medium_views_[vi], options_.medium, medium_ws_,
                            transmission_.data(), d_composite_.data(), d_transmission_.data(), d_rgb_.data(),
                            d_depth_.data(), medium_grads_);
    return;
  }
  const SmokeViewParams& sp = smoke_[vi];
  SmokeCompositeBackward(clean, depth, view.camera.width, view.camera.height, sp, options_.smoke.min_transmission,
                         d_composite_.data(), d_transmission_.data(), d_rgb_.data(), d_depth_.data(), smoke_grads_);
  for (int c = 0; c < 3; ++c) smoke_grads_.airlight[c] += 2.0 * options_.smoke.airlight_reg * (sp.airlight[c] - 1);
}

void Trainer::SmokeLoss(int vi, const TrainView& view, StepStats& stats) {
  const SmokeOptions& so = options_.smoke;
  const int width = view.camera.width, height = view.camera.height;
  const size_t npix = size_t(width) * height, nv = npix * 3;
  const float* clean = ctx_.rgb.data();
  const float* depth = ctx_.depth.data();
  const float* target = view.image.data.data();
  CompositeForward(vi, view);

  // Photometric loss on the composite vs the smoky frame.
  const PhotometricLossTerms photometric =
      PhotometricLoss(composite_.data(), target, width, height, options_.lambda_dssim, ssim_ws_, d_composite_);
  const double l1 = photometric.l1, se = photometric.se, ssim = photometric.ssim;
  double loss = photometric.loss;

  // Clean prior: confidence-weighted L1 between the clean render and the pseudo-clean frame
  // (pixels the dehazer changed a lot are trusted less).
  d_rgb_.assign(nv, 0.f);
  const float prior_weight = options_.CleanPriorWeight();
  if (prior_weight > 0 && !view.pseudo_clean.empty()) {
    const float* pc = view.pseudo_clean.data.data();
    const float scale = prior_weight / float(nv);
    double cp = 0;
    const float smoke_power = UsesMedium(options_.branch) ? options_.medium.prior_smoke_power : 0.f;
    for (size_t p = 0; p < npix; ++p) {
      // (1 - T)^power once per pixel; the default power 1 needs no pow().
      const float veil = std::max(1.f - transmission_[p], 0.f);
      const float by_smoke = smoke_power == 0.f ? 1.f : smoke_power == 1.f ? veil : std::pow(veil, smoke_power);
      for (size_t i = 3 * p; i < 3 * p + 3; ++i) {
        const float one_minus = 1.f - std::abs(pc[i] - target[i]);
        const float conf = std::max(one_minus * one_minus, so.confidence_floor) * by_smoke;
        const float d = clean[i] - pc[i];
        cp += conf * std::abs(d);
        d_rgb_[i] = d > 0 ? scale * conf : (d < 0 ? -scale * conf : 0.f);
      }
    }
    stats.clean_prior = cp / double(nv);
    loss += prior_weight * stats.clean_prior;
  }

  // Regularisers: transmission_reg * mean(1 - T), airlight_reg * sum_c (A_c - 1)^2.
  d_transmission_.assign(npix, -so.transmission_reg / float(npix));
  double mean_t = 0;
  for (size_t i = 0; i < npix; ++i) mean_t += transmission_[i];
  mean_t /= double(npix);
  stats.mean_transmission = mean_t;
  loss += so.transmission_reg * (1 - mean_t);
  if (!UsesMedium(options_.branch)) {  // the medium's airlight has no pull toward white
    const float* airlight = smoke_[vi].airlight;
    for (int c = 0; c < 3; ++c) loss += so.airlight_reg * double(airlight[c] - 1) * (airlight[c] - 1);
  }

  // Depth terms: L1 to metric depth maps on their valid pixels.
  d_depth_.assign(npix, 0.f);
  // (Metric priors only: the ray-cast and sparse depths are camera z; a relative prior
  // would need a per-image scale/shift fit first, see the priors module's depth loss.)
  auto depth_term = [&](const FloatImage& prior, float weight) -> double {
    if (weight <= 0 || prior.empty()) return 0.0;
    size_t valid = 0;
    for (float p : prior.data) valid += (p > 0 && std::isfinite(p));
    if (valid == 0) return 0.0;
    const float scale = weight / float(valid);
    double sum = 0;
    for (size_t i = 0; i < npix; ++i) {
      const float p = prior.data[i];
      if (!(p > 0 && std::isfinite(p))) continue;
      const float d = depth[i] - p;
      sum += std::abs(d);
      d_depth_[i] += d > 0 ? scale : (d < 0 ? -scale : 0.f);
    }
    return sum / double(valid);
  };
  if (UsesDepthPrior(options_.branch)) {
    stats.depth_prior_l1 = depth_term(view.depth_prior, so.depth_prior_weight);
    loss += so.depth_prior_weight * stats.depth_prior_l1;
  }
  if (UsesSparseDepth(options_.branch)) {
    stats.sparse_depth_l1 = depth_term(view.sparse_depth, so.sparse_depth_weight);
    loss += so.sparse_depth_weight * stats.sparse_depth_l1;
  }

  // Through the composite to the clean render, the depth and the smoke parameters.
  CompositeBackward(vi, view);
  if (UsesMedium(options_.branch)) {
    const MediumOptions& mo = options_.medium;
    loss += MediumSmoothness(medium_, mo.smoothness_weight, medium_grads_.raw);
    loss += MediumDriftPenalty(medium_views_[vi], mo.drift_weight, medium_grads_.drift);
    loss += MediumAirlightFieldPenalty(medium_, mo.airlight_field_weight, medium_grads_.airlight_field);
    loss += DarkChannelLoss(clean, width, height, mo.dark_channel_tile, mo.dark_channel_weight, d_rgb_.data());
    const float log_exposure = medium_views_[vi].log_exposure;
    loss += mo.exposure_weight * double(log_exposure) * log_exposure;
    medium_grads_.log_exposure += 2.0 * mo.exposure_weight * log_exposure;
    double mean_od = 0;
    for (float od : medium_ws_.optical_depth) mean_od += od;
    medium_views_[vi].mean_optical_depth = float(mean_od / double(std::max<size_t>(npix, 1)));
  }

  stats.l1 = l1;
  stats.ssim = ssim;
  stats.loss = loss;
  stats.psnr = PsnrFromMse(se / double(nv));
  if (step_ < so.warmup) return;  // step_ is the 0-based index of this step
  if (UsesMedium(options_.branch)) {
    StepMediumParameters(vi);
  } else {
    StepSmokeParameters(vi);
  }
}

void Trainer::StepSmokeParameters(int vi) {
  const SmokeOptions& so = options_.smoke;
  SmokeViewParams& sp = smoke_[vi];
  AdamConfig cfg;
  cfg.eps = 1e-8f;  // these are O(1) scalars with O(1e-3) gradients: a torch-default eps
  float g_beta = float(smoke_grads_.beta), g_offset = float(smoke_grads_.offset);
  float g_air[3];
  for (int c = 0; c < 3; ++c) g_air[c] = float(smoke_grads_.airlight[c]);
  AdamStep(&sp.beta, &g_beta, 1, so.lr_beta, adam_beta_[vi], cfg);
  AdamStep(&sp.offset, &g_offset, 1, so.lr_offset, adam_offset_[vi], cfg);
  AdamStep(sp.airlight, g_air, 3, so.lr_airlight, adam_airlight_[vi], cfg);
  sp.beta = std::max(sp.beta, so.min_beta);
  for (float& a : sp.airlight) a = std::clamp(a, 0.f, 1.f);
  if (!sp.grid.empty()) {
    grid_grad_.assign(smoke_grads_.grid.begin(), smoke_grads_.grid.end());
    AdamStep(sp.grid.data(), grid_grad_.data(), grid_grad_.size(), so.lr_grid, adam_grid_[vi], cfg);
    for (float& m : sp.grid) m = std::clamp(m, 0.f, 2.f);
  }
}

void Trainer::StepMediumParameters(int vi) {
  const MediumOptions& mo = options_.medium;
  MediumView& mv = medium_views_[vi];
  AdamConfig cfg;
  cfg.eps = 1e-8f;
  // The shared grid sees one view per step: Adam's moments average its gradient over views.
  medium_grad_.assign(medium_grads_.raw.begin(), medium_grads_.raw.end());
  AdamStep(medium_.raw.data(), medium_grad_.data(), medium_grad_.size(), mo.lr_density, adam_density_, cfg);
  float g_air[3];
  for (int c = 0; c < 3; ++c) g_air[c] = float(medium_grads_.airlight[c]);
  AdamStep(medium_.airlight, g_air, 3, mo.lr_airlight, adam_medium_airlight_, cfg);
  for (float& a : medium_.airlight) a = std::clamp(a, 0.f, 1.f);
  if (!medium_.airlight_field.empty()) {
    medium_grad_.assign(medium_grads_.airlight_field.begin(), medium_grads_.airlight_field.end());
    AdamStep(medium_.airlight_field.data(), medium_grad_.data(), medium_grad_.size(), mo.lr_airlight_field,
             adam_airlight_field_, cfg);
    for (float& f : medium_.airlight_field) f = std::clamp(f, -1.f, 1.f);  // multipliers in [1/e, e]
  }
  float g_exposure = float(medium_grads_.log_exposure);
  AdamStep(&mv.log_exposure, &g_exposure, 1, mo.lr_exposure, adam_exposure_[vi], cfg);
  mv.log_exposure = std::clamp(mv.log_exposure, -1.f, 1.f);
  if (!mv.drift.empty()) {
    medium_grad_.assign(medium_grads_.drift.begin(), medium_grads_.drift.end());
    AdamStep(mv.drift.data(), medium_grad_.data(), medium_grad_.size(), mo.lr_drift, adam_drift_[vi], cfg);
  }
}

namespace {
// Deterministic standard normal from the trainer's engine (std::normal_distribution
// caches state outside the engine, which would break exact resume).
float Normal(std::mt19937_64& rng) {
  const double u1 = ((rng() >> 11) + 1) * (1.0 / 9007199254740993.0);
  const double u2 = (rng() >> 11) * (1.0 / 9007199254740992.0);
  return static_cast<float>(std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2));
}

void QuatToMatrix(const float* q, float R[9]) {
  const float norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  const float w = q[0] / norm, x = q[1] / norm, y = q[2] / norm, z = q[3] / norm;
  R[0] = 1 - 2 * (y * y + z * z);
  R[1] = 2 * (x * y - w * z);
  R[2] = 2 * (x * z + w * y);
  R[3] = 2 * (x * y + w * z);
  R[4] = 1 - 2 * (x * x + z * z);
  R[5] = 2 * (y * z - w * x);
  R[6] = 2 * (x * z - w * y);
  R[7] = 2 * (y * z + w * x);
  R[8] = 1 - 2 * (x * x + y * y);
}

template <typename T>
void AppendZeros(std::vector<T>& v, size_t count) {
  v.resize(v.size() + count, T(0));
}
}  // namespace

void Trainer::CompactState(const std::vector<uint8_t>& keep) {
  auto compact = [&keep](std::vector<float>& v, size_t width) { CompactRows(v, keep, width); };
  const size_t row = size_t(model_.sh_stride()) * 3;
  for (AdamState* s : {&adam_means_, &adam_scales_}) {
    compact(s->m, 3);
    compact(s->v, 3);
  }
  compact(adam_quats_.m, 4);
  compact(adam_quats_.v, 4);
  compact(adam_opacity_.m, 1);
  compact(adam_opacity_.v, 1);
  compact(adam_sh_.m, row);
  compact(adam_sh_.v, row);
  model_.Compact(keep);
}

void Trainer::Densify() {
  const size_t n = model_.size();
  const float threshold = options_.densify_grad_threshold;
  const float dense_size = options_.percent_dense * extent_;
  const size_t row = size_t(model_.sh_stride()) * 3;
  auto max_scale = [this](size_t i) {
    const float* s = &model_.log_scales[i * 3];
    return std::exp(std::max({s[0], s[1], s[2]}));
  };
  // Candidates by mean gradient; the cap keeps the strongest.
  std::vector<std::pair<float, uint32_t>> candidates;
  for (size_t i = 0; i < n; ++i) {
    if (grad_count_[i] == 0) continue;
    const float g = grad_accum_[i] / grad_count_[i];
    if (g >= threshold) candidates.push_back({g, uint32_t(i)});
  }
  const size_t budget = size_t(std::max<int64_t>(0, options_.max_gaussians - int64_t(n)));
  if (candidates.size() > budget) {
    std::stable_sort(candidates.begin(), candidates.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    candidates.resize(budget);
    std::sort(candidates.begin(), candidates.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
  }
  std::vector<uint8_t> keep(n, 1);
  GaussianModel added;
  added.max_sh_degree = model_.max_sh_degree;
  for (const auto& [g, i] : candidates) {
    if (max_scale(i) <= dense_size) {  // clone: a copy at the same place
      added.AppendFrom(model_, i);
      continue;
    }
    // split: two samples from the Gaussian, scales / 1.6, the original removed
    float R[9];
    QuatToMatrix(&model_.quats[i * 4], R);
    const float* ls = &model_.log_scales[i * 3];
    for (int k = 0; k < 2; ++k) {
      float s[3];
      for (int c = 0; c < 3; ++c) s[c] = Normal(rng_) * std::exp(ls[c]);
      added.AppendFrom(model_, i);
      const size_t j = added.size() - 1;
      for (int c = 0; c < 3; ++c) {
        added.means[j * 3 + c] += R[c * 3 + 0] * s[0] + R[c * 3 + 1] * s[1] + R[c * 3 + 2] * s[2];
        added.log_scales[j * 3 + c] = ls[c] - std::log(1.6f);
      }
    }
    keep[i] = 0;
  }
  // Append new Gaussians with zero Adam moments.
  const size_t m = added.size();
  for (size_t j = 0; j < m; ++j) model_.AppendFrom(added, j);
  for (AdamState* s : {&adam_means_, &adam_scales_}) {
    AppendZeros(s->m, 3 * m);
    AppendZeros(s->v, 3 * m);
  }
  AppendZeros(adam_quats_.m, 4 * m);
  AppendZeros(adam_quats_.v, 4 * m);
  AppendZeros(adam_opacity_.m, m);
  AppendZeros(adam_opacity_.v, m);
  AppendZeros(adam_sh_.m, row * m);
  AppendZeros(adam_sh_.v, row * m);
  keep.resize(n + m, 1);
  std::vector<float> radii = max_radii_;
  radii.resize(n + m, 0.f);
  // Prune: transparent, and (after the first opacity reset) oversized.
  const bool prune_size = options_.opacity_reset_every > 0 && step_ > options_.opacity_reset_every;
  const float min_logit = InverseSigmoid(options_.prune_opacity);
  for (size_t i = 0; i < n + m; ++i) {
    if (model_.opacity_logits[i] < min_logit) keep[i] = 0;
    if (prune_size && (radii[i] > options_.prune_screen_size || max_scale(i) > options_.prune_world_size * extent_)) {
      keep[i] = 0;
    }
  }
  CompactState(keep);
  const size_t count = model_.size();
  grad_accum_.assign(count, 0.f);
  grad_count_.assign(count, 0);
  max_radii_.assign(count, 0.f);
}

void Trainer::ResetOpacity() {
  const float cap = InverseSigmoid(0.01f);
  for (float& o : model_.opacity_logits) o = std::min(o, cap);
  std::fill(adam_opacity_.m.begin(), adam_opacity_.m.end(), 0.f);
  std::fill(adam_opacity_.v.begin(), adam_opacity_.v.end(), 0.f);
}

// ---- checkpoints ----
namespace {
// "SGSCKPT" + the format version. Version 1: the layout below (a donor branch appends
// its smoke parameters).
constexpr char kMagic[8] = {'S', 'G', 'S', 'C', 'K', 'P', 'T', '1'};
// Far beyond any run, far below the counters' overflow: a resumed run (and its Adam and
// densification counters) can step on without signed overflow.
constexpr int64_t kMaxCheckpointStep = 1'000'000'000;

// The Gaussian arrays in checkpoint order (save and parse share it).
template <typename Model>
auto ModelArrays(Model& m) {
  return std::array{&m.means, &m.log_scales, &m.quats, &m.opacity_logits, &m.sh};
}

void PutAdam(BinaryWriter& out, const AdamState& s) {
  out.WriteVector(s.m);
  out.WriteVector(s.v);
  out.Write<int64_t>(s.step);
}

// Empty (not stepped yet) or one moment per parameter (AdamStep indexes both), finite,
// and a step count that cannot overflow.
void GetAdam(BinaryReader& in, AdamState& s, size_t params, const std::string& what) {
  s.m = in.ReadVector<float>("an Adam first moment");
  s.v = in.ReadVector<float>("an Adam second moment");
  s.step = in.Read<int64_t>("an Adam step");
  const std::filesystem::path& path = in.path();
  if (s.m.size() != s.v.size() || (!s.m.empty() && s.m.size() != params) || s.step < 0 || s.step > kMaxCheckpointStep) {
    throw FileError(path, "checkpoint Adam state of " + what + " disagrees with the model size");
  }
  const bool finite = std::all_of(s.m.begin(), s.m.end(), [](float x) { return std::isfinite(x); }) &&
                      std::all_of(s.v.begin(), s.v.end(), [](float x) { return std::isfinite(x) && x >= 0; });
  if (!finite) throw FileError(path, "checkpoint Adam state of " + what + " is not finite");
}

bool AllFinite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

// A donor branch's per-view smoke parameters and their Adam states (after the model).
struct SmokeCheckpoint {
  std::vector<SmokeViewParams> params;
  std::vector<AdamState> beta, offset, airlight, grid;
};

SmokeCheckpoint ParseSmokeCheckpoint(BinaryReader& in, TrainBranch run_branch, size_t num_views) {
  const std::filesystem::path& path = in.path();
  if (in.remaining() == 0) {
    throw FileError(path,
                    "checkpoint has no smoke parameters (written by a source-branch run), "
                    "this run is --Train.branch " +
                        TrainBranchName(run_branch));
  }
  const auto branch = static_cast<TrainBranch>(in.Read<int32_t>("the branch"));
  if (branch != run_branch) {
    throw FileError(path, "checkpoint was written by --Train.branch " + TrainBranchName(branch) + ", this run is " +
                              TrainBranchName(run_branch));
  }
  if (in.Read<uint64_t>("the smoke view count") != num_views)
    throw FileError(path, "checkpoint smoke parameters: wrong view count");
  SmokeCheckpoint s;
  s.params.resize(num_views);
  s.beta.resize(num_views);
  s.offset.resize(num_views);
  s.airlight.resize(num_views);
  s.grid.resize(num_views);
  for (size_t v = 0; v < num_views; ++v) {
    SmokeViewParams& p = s.params[v];
    p.beta = in.Read<float>("a smoke beta");
    p.offset = in.Read<float>("a smoke depth offset");
    for (float& a : p.airlight) a = in.Read<float>("a smoke airlight");
    p.grid_size = in.Read<int32_t>("a smoke grid size");
    p.grid = in.ReadVector<float>("a smoke grid");
    const std::string view = "checkpoint smoke parameters of view " + std::to_string(v);
    if (p.grid.size() != size_t(std::max(p.grid_size, 0)) * std::max(p.grid_size, 0) ||
        (p.grid.empty() == UsesSpatialGrid(run_branch))) {
      throw FileError(path, "checkpoint smoke grid of view " + std::to_string(v) + " is malformed");
    }
    if (!std::isfinite(p.beta) || !std::isfinite(p.offset) || !std::isfinite(p.airlight[0]) ||
        !std::isfinite(p.airlight[1]) || !std::isfinite(p.airlight[2]) || !AllFinite(p.grid)) {
      throw FileError(path, view + " are not finite");
    }
    GetAdam(in, s.beta[v], 1, "beta of view " + std::to_string(v));
    GetAdam(in, s.offset[v], 1, "the depth offset of view " + std::to_string(v));
    GetAdam(in, s.airlight[v], 3, "the airlight of view " + std::to_string(v));
    GetAdam(in, s.grid[v], p.grid.size(), "the smoke grid of view " + std::to_string(v));
  }
  return s;
}
// Branch medium: the grid, the per-view parts and their Adam states (after the smoke).
struct MediumCheckpoint {
  MediumGrid grid;
  std::vector<MediumView> views;
  AdamState density, airlight, airlight_field;
  std::vector<AdamState> exposure, drift;
};

void PutMedium(BinaryWriter& out, const MediumGrid& g, const std::vector<MediumView>& views, const AdamState& density,
               const AdamState& airlight, const AdamState& airlight_field, const std::vector<AdamState>& exposure,
               const std::vector<AdamState>& drift) {
  out.Write<int32_t>(g.size);
  for (float x : g.origin) out.Write<float>(x);
  for (float x : g.extent) out.Write<float>(x);
  out.Write<float>(g.scale);
  for (float x : g.airlight) out.Write<float>(x);
  out.WriteVector(g.raw);
  PutAdam(out, density);
  PutAdam(out, airlight);
  for (size_t v = 0; v < views.size(); ++v) {
    out.Write<float>(views[v].log_exposure);
    out.Write<float>(views[v].mean_optical_depth);
    out.Write<int32_t>(views[v].drift_size);
    out.WriteVector(views[v].drift);
    PutAdam(out, exposure[v]);
    PutAdam(out, drift[v]);
  }
  if (!g.airlight_field.empty()) {  // without one the layout is the old one
    out.Write<int32_t>(g.airlight_field_size);
    out.WriteVector(g.airlight_field);
    PutAdam(out, airlight_field);
  }
}

MediumCheckpoint ParseMediumCheckpoint(BinaryReader& in, const MediumOptions& options, size_t num_views) {
  const std::filesystem::path& path = in.path();
  MediumCheckpoint m;
  MediumGrid& g = m.grid;
  g.size = in.Read<int32_t>("the medium grid size");
  for (float& x : g.origin) x = in.Read<float>("the medium box");
  for (float& x : g.extent) x = in.Read<float>("the medium box");
  g.scale = in.Read<float>("the medium density scale");
  for (float& x : g.airlight) x = in.Read<float>("the medium airlight");
  g.raw = in.ReadVector<float>("the medium grid");
  try {
    g.Check();
  } catch (const Error& e) {
    throw FileError(path, std::string("checkpoint ") + e.what());
  }
  if (g.size != options.grid_size) {
    throw FileError(path, "checkpoint medium grid is " + std::to_string(g.size) + "^3, this run --Medium.grid_size " +
                              std::to_string(options.grid_size));
  }
  GetAdam(in, m.density, g.raw.size(), "the medium grid");
  GetAdam(in, m.airlight, 3, "the medium airlight");
  m.views.resize(num_views);
  m.exposure.resize(num_views);
  m.drift.resize(num_views);
  for (size_t v = 0; v < num_views; ++v) {
    MediumView& mv = m.views[v];
    mv.log_exposure = in.Read<float>("a medium exposure");
    mv.mean_optical_depth = in.Read<float>("a medium optical depth");
    mv.drift_size = in.Read<int32_t>("a medium drift size");
    mv.drift = in.ReadVector<float>("a medium drift grid");
    const size_t d = size_t(std::max(options.drift_size, 0));
    if (mv.drift_size != options.drift_size || mv.drift.size() != d * d * d) {
      throw FileError(path, "checkpoint medium drift of view " + std::to_string(v) +
                                " disagrees with --Medium.drift_size " + std::to_string(options.drift_size));
    }
    if (!std::isfinite(mv.log_exposure) || !std::isfinite(mv.mean_optical_depth) || !AllFinite(mv.drift)) {
      throw FileError(path, "checkpoint medium of view " + std::to_string(v) + " is not finite");
    }
    GetAdam(in, m.exposure[v], 1, "the exposure of view " + std::to_string(v));
    GetAdam(in, m.drift[v], mv.drift.size(), "the medium drift of view " + std::to_string(v));
  }
  if (options.airlight_field_size > 0) {
    g.airlight_field_size = in.Read<int32_t>("the airlight field size");
    g.airlight_field = in.ReadVector<float>("the airlight field");
    if (g.airlight_field_size != options.airlight_field_size) {
      throw FileError(path, "checkpoint airlight field disagrees with --Medium.airlight_field_size " +
                                std::to_string(options.airlight_field_size));
    }
    try {
      g.Check();  // the field's value count and finiteness, as the medium file's reader checks them
    } catch (const Error& e) {
      throw FileError(path, std::string("checkpoint ") + e.what());
    }
    GetAdam(in, m.airlight_field, g.airlight_field.size(), "the airlight field");
  }
  return m;
}
}  // namespace

void Trainer::SaveCheckpoint(const std::filesystem::path& path) const {
  try {
    model_.Check();
  } catch (const Error& e) {
    throw Error("training diverged by step " + std::to_string(step_) + " (" + e.what() + "); not writing " +
                path.string() + " over the last good checkpoint");
  }
  BinaryWriter out;
  for (char c : kMagic) out.Write<char>(c);
  out.Write<int32_t>(step_);
  out.Write<uint64_t>(views_.size());
  out.Write<float>(extent_);
  out.Write<int32_t>(model_.max_sh_degree);
  out.Write<int32_t>(model_.active_sh_degree);
  std::ostringstream rng;
  rng << rng_;
  const std::string r = rng.str();
  out.WriteVector(std::vector<char>(r.begin(), r.end()));
  for (const auto* v : ModelArrays(model_)) out.WriteVector(*v);
  for (const AdamState* s : GaussianAdamStates(*this)) PutAdam(out, *s);
  out.WriteVector(grad_accum_);
  out.WriteVector(max_radii_);
  out.WriteVector(grad_count_);
  if (IsSmokeAware(options_.branch)) {  // source checkpoints keep their old layout
    out.Write<int32_t>(static_cast<int32_t>(options_.branch));
    out.Write<uint64_t>(smoke_.size());
    for (size_t v = 0; v < smoke_.size(); ++v) {
      const SmokeViewParams& p = smoke_[v];
      out.Write<float>(p.beta);
      out.Write<float>(p.offset);
      for (float a : p.airlight) out.Write<float>(a);
      out.Write<int32_t>(p.grid_size);
      out.WriteVector(p.grid);
      for (const AdamState* s : {&adam_beta_[v], &adam_offset_[v], &adam_airlight_[v], &adam_grid_[v]})
        PutAdam(out, *s);
    }
  }
  if (UsesMedium(options_.branch)) {
    PutMedium(out, medium_, medium_views_, adam_density_, adam_medium_airlight_, adam_airlight_field_, adam_exposure_,
              adam_drift_);
  }
  WriteFileAtomic(path, out.bytes());
}

void Trainer::LoadCheckpoint(const std::filesystem::path& path) { ParseCheckpoint(ReadFileToString(path), path); }

void Trainer::ParseCheckpoint(std::string_view bytes, const std::filesystem::path& path) {
  if (bytes.size() >= 8 && std::memcmp(bytes.data(), kMagic, 7) == 0 && bytes[7] != kMagic[7]) {
    const unsigned char v = static_cast<unsigned char>(bytes[7]);
    char hex[8];
    std::snprintf(hex, sizeof hex, "0x%02x", unsigned(v));
    const std::string version = std::isprint(v) ? std::string(1, char(v)) : std::string(hex);
    throw FileError(path, "checkpoint format version " + version + ", this smokegs reads version " +
                              std::string(1, kMagic[7]) +
                              " (written by another SmokeGS version; train afresh without --resume)");
  }
  if (bytes.size() < 8 || std::memcmp(bytes.data(), kMagic, 8) != 0) {
    throw FileError(path, "not a SmokeGS training checkpoint");
  }
  // Everything is parsed into locals and checked first: a bad file leaves the trainer as it was.
  BinaryReader in(bytes, path);
  in.ReadBytes(8, "the magic");
  const int step = in.Read<int32_t>("the step");
  if (step < 0 || step > kMaxCheckpointStep) {
    throw FileError(path, "checkpoint step " + std::to_string(step) + " is out of range");
  }
  const uint64_t num_views = in.Read<uint64_t>("the view count");
  if (num_views != views_.size()) {
    throw FileError(path, "checkpoint was written for " + std::to_string(num_views) + " training views, this run has " +
                              std::to_string(views_.size()));
  }
  const float extent = in.Read<float>("the scene extent");
  if (!(std::isfinite(extent) && extent > 0)) throw FileError(path, "checkpoint scene extent is not a positive number");
  GaussianModel m;
  m.max_sh_degree = in.Read<int32_t>("the SH degree");
  m.active_sh_degree = in.Read<int32_t>("the active SH degree");
  if (m.max_sh_degree != model_.max_sh_degree) {
    throw FileError(path, "checkpoint has SH degree " + std::to_string(m.max_sh_degree) +
                              ", this run --Train.sh_degree " + std::to_string(model_.max_sh_degree));
  }
  const std::vector<char> r = in.ReadVector<char>("the RNG state");
  std::mt19937_64 engine;
  std::istringstream rng(std::string(r.begin(), r.end()));
  rng >> engine;
  if (!rng) throw FileError(path, "checkpoint RNG state is corrupt");
  for (auto* v : ModelArrays(m)) *v = in.ReadVector<float>("a Gaussian parameter array");
  try {
    m.Check();
  } catch (const Error& e) {
    throw FileError(path, std::string("checkpoint ") + e.what());
  }
  const size_t n = m.size();
  // One Adam state per Gaussian array, of its length.
  constexpr const char* kAdamOf[] = {"the means", "the scales", "the rotations", "the opacities",
                                     "the SH coefficients"};
  std::array<AdamState, 5> adam;
  for (size_t k = 0; k < adam.size(); ++k) GetAdam(in, adam[k], ModelArrays(m)[k]->size(), kAdamOf[k]);
  std::vector<float> grad_accum = in.ReadVector<float>("the densification gradients");
  std::vector<float> max_radii = in.ReadVector<float>("the densification radii");
  std::vector<int32_t> grad_count = in.ReadVector<int32_t>("the densification counts");
  if (grad_accum.size() != n || max_radii.size() != n || grad_count.size() != n) {
    throw FileError(path, "checkpoint densification statistics disagree with the model size");
  }
  // A Gaussian is counted at most once per step since the last densification.
  const auto finite_non_negative = [](float x) { return std::isfinite(x) && x >= 0; };
  if (!std::all_of(grad_accum.begin(), grad_accum.end(), finite_non_negative) ||
      !std::all_of(max_radii.begin(), max_radii.end(), finite_non_negative) ||
      !std::all_of(grad_count.begin(), grad_count.end(), [&](int32_t c) { return c >= 0 && c <= step; })) {
    throw FileError(path, "checkpoint densification statistics are out of range");
  }
  SmokeCheckpoint smoke;
  if (IsSmokeAware(options_.branch)) smoke = ParseSmokeCheckpoint(in, options_.branch, smoke_.size());
  MediumCheckpoint medium;
  if (UsesMedium(options_.branch)) medium = ParseMediumCheckpoint(in, options_.medium, views_.size());
  if (in.remaining() != 0) {
    throw FileError(path,
                    "checkpoint has trailing data (smoke parameters of a donor branch?); "
                    "this run is --Train.branch " +
                        TrainBranchName(options_.branch));
  }
  step_ = step;
  extent_ = extent;
  rng_ = engine;
  model_ = std::move(m);
  for (size_t k = 0; k < adam.size(); ++k) *GaussianAdamStates(*this)[k] = std::move(adam[k]);
  grad_accum_ = std::move(grad_accum);
  max_radii_ = std::move(max_radii);
  grad_count_ = std::move(grad_count);
  if (IsSmokeAware(options_.branch)) {
    smoke_ = std::move(smoke.params);
    adam_beta_ = std::move(smoke.beta);
    adam_offset_ = std::move(smoke.offset);
    adam_airlight_ = std::move(smoke.airlight);
    adam_grid_ = std::move(smoke.grid);
  }
  if (UsesMedium(options_.branch)) {
    medium_ = std::move(medium.grid);
    medium_views_ = std::move(medium.views);
    adam_density_ = std::move(medium.density);
    adam_medium_airlight_ = std::move(medium.airlight);
    adam_airlight_field_ = std::move(medium.airlight_field);
    adam_exposure_ = std::move(medium.exposure);
    adam_drift_ = std::move(medium.drift);
  }
}

}  // namespace smokegs::splat
