// Smoke-aware donor branches of the trainer (issue 7): the composite's analytic gradients,
// recovery of known smoke on a tiny synthetic scene, and exact resume.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "known_gaussians.h"
#include "smokegs/io/error.h"
#include "smokegs/splat/train_smoke.h"
#include "smokegs/splat/train_trainer.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

// ---- composite gradients vs central differences ----
struct CompositeProblem {
  int w = 13, h = 9;
  std::vector<float> clean, depth, r, s;  // r, s: random loss weights on composite / T
  SmokeViewParams p;
  float min_t = 0.05f;
  CompositeProblem() {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    const size_t n = size_t(w) * h;
    for (size_t i = 0; i < n * 3; ++i) {
      clean.push_back(0.1f + 0.8f * u(rng));
      r.push_back(u(rng) - 0.5f);
    }
    for (size_t i = 0; i < n; ++i) {
      depth.push_back(1.f + 3.f * u(rng));
      s.push_back(u(rng) - 0.5f);
    }
    p.beta = 0.3f;
    p.offset = 0.1f;
    p.airlight[0] = 0.8f;
    p.airlight[1] = 0.85f;
    p.airlight[2] = 0.9f;
    p.grid_size = 4;
    for (int i = 0; i < 16; ++i) p.grid.push_back(0.8f + 0.4f * u(rng));
  }
  double Loss() const {
    const size_t n = size_t(w) * h;
    std::vector<float> comp(n * 3), t(n);
    SmokeCompositeForward(clean.data(), depth.data(), w, h, p, min_t, comp.data(), t.data());
    double l = 0;
    for (size_t i = 0; i < n * 3; ++i) l += double(r[i]) * comp[i];
    for (size_t i = 0; i < n; ++i) l += double(s[i]) * t[i];
    return l;
  }
};

void ExpectGradNear(double analytic, double numeric, const char* what) {
  EXPECT_NEAR(analytic, numeric, 2e-3 + 2e-3 * std::abs(numeric)) << what;
}

TEST(SmokeComposite, AnalyticGradientsMatchFiniteDifferences) {
  CompositeProblem prob;
  const size_t n = size_t(prob.w) * prob.h;
  // Stay away from the clamp of T, where the derivative does not exist.
  {
    std::vector<float> comp(n * 3), t(n);
    SmokeCompositeForward(prob.clean.data(), prob.depth.data(), prob.w, prob.h, prob.p, prob.min_t, comp.data(),
                          t.data());
    for (float x : t) ASSERT_TRUE(x > 0.06f && x < 0.99f) << x;
  }
  std::vector<float> d_clean(n * 3, 0.f), d_depth(n, 0.f);
  SmokeViewGrads g;
  SmokeCompositeBackward(prob.clean.data(), prob.depth.data(), prob.w, prob.h, prob.p, prob.min_t, prob.r.data(),
                         prob.s.data(), d_clean.data(), d_depth.data(), g);
  const float eps = 1e-3f;
  auto central = [&](float& x) {
    const float saved = x;
    x = saved + eps;
    const double lp = prob.Loss();
    x = saved - eps;
    const double lm = prob.Loss();
    x = saved;
    return (lp - lm) / (2.0 * eps);
  };
  double worst = 0;
  auto check = [&](double analytic, float& x, const char* what) {
    const double numeric = central(x);
    worst = std::max(worst, std::abs(analytic - numeric) / std::max(1.0, std::abs(numeric)));
    ExpectGradNear(analytic, numeric, what);
  };
  check(g.beta, prob.p.beta, "beta");
  check(g.offset, prob.p.offset, "b");
  for (int c = 0; c < 3; ++c) check(g.airlight[c], prob.p.airlight[c], "A");
  ASSERT_EQ(g.grid.size(), 16u);
  for (int k = 0; k < 16; ++k) check(g.grid[k], prob.p.grid[k], "grid");
  for (size_t i = 0; i < n; i += 7) {
    check(d_depth[i], prob.depth[i], "depth");
    for (int c = 0; c < 3; ++c) check(d_clean[i * 3 + c], prob.clean[i * 3 + c], "clean rgb");
  }
  std::printf("composite gradients: beta %.5f b %.5f A0 %.5f grid0 %.5f; worst rel. error %.2e\n", g.beta, g.offset,
              g.airlight[0], g.grid[0], worst);
  // Without a grid the composite is the plain T = exp(-beta (d + b)) one.
  prob.p.grid.clear();
  prob.p.grid_size = 0;
  SmokeCompositeBackward(prob.clean.data(), prob.depth.data(), prob.w, prob.h, prob.p, prob.min_t, prob.r.data(),
                         prob.s.data(), nullptr, nullptr, g);
  check(g.beta, prob.p.beta, "beta (no grid)");
  EXPECT_TRUE(g.grid.empty());
}

TEST(SmokeComposite, BranchNames) {
  for (const char* name :
       {"source", "ensemble_spatial", "depth_prior", "dual_depth", "depth_ensemble", "medium", "medium_depth"}) {
    EXPECT_EQ(TrainBranchName(ParseTrainBranch(name)), name);
  }
  EXPECT_THROW(ParseTrainBranch("vggt"), Error);
  EXPECT_EQ(DefaultIterations(TrainBranch::kEnsembleSpatial), 1000);
  EXPECT_NE(DefaultSeed(TrainBranch::kDualDepth), DefaultSeed(TrainBranch::kEnsembleSpatial));
}

TEST(SmokeComposite, OneBranchTableDrivesTheTraits) {
  const std::vector<std::string> donors = DonorBranchNames();
  EXPECT_EQ(donors, (std::vector<std::string>{"ensemble_spatial", "depth_prior", "dual_depth", "depth_ensemble",
                                              "medium", "medium_depth"}));
  EXPECT_EQ(DefaultDonorBranchNames(), (std::vector<std::string>{"medium"}));
  std::set<std::string> names;
  for (const TrainBranchTraits& t : TrainBranches()) {
    EXPECT_TRUE(names.insert(t.name).second) << t.name;  // unique
    EXPECT_EQ(IsSmokeAware(t.branch), t.smoke_aware);
    EXPECT_EQ(UsesDepthPrior(t.branch), t.depth_prior);
    EXPECT_EQ(UsesSparseDepth(t.branch), t.sparse_depth);
    EXPECT_EQ(UsesEnsemblePrior(t.branch), t.ensemble_prior);
    EXPECT_EQ(UsesMedium(t.branch), t.medium);
    EXPECT_TRUE(!t.medium || t.smoke_aware) << t.name;
    EXPECT_FALSE(std::string(t.summary).empty());
    EXPECT_TRUE(!t.sparse_depth || t.depth_prior) << t.name;  // dual_depth adds to the ray-cast prior
  }
  EXPECT_EQ(TrainBranches().front().branch, TrainBranch::kSource);
  EXPECT_FALSE(IsSmokeAware(TrainBranch::kSource));
  EXPECT_TRUE(UsesEnsemblePrior(TrainBranch::kDepthEnsemble));
  // The error lists every branch of the table.
  const std::string error = test::ErrorMessage([] { ParseTrainBranch("vggt"); });
  for (const TrainBranchTraits& t : TrainBranches()) EXPECT_NE(error.find(t.name), std::string::npos) << error;
}

// ---- a tiny scene behind known smoke ----
GaussianModel Initial() {
  const float lo[3] = {-2.6f, -2.f, -0.3f}, hi[3] = {2.6f, 2.f, 1.f};
  return RandomModel(200, lo, hi, 1, 5);
}

constexpr float kTrueBeta = 0.3f, kTrueOffset = 0.05f;
constexpr float kTrueAirlight[3] = {0.75f, 0.8f, 0.85f};

struct SmokyScene {
  std::vector<TrainView> views;  // smoky targets + pseudo-clean + depth prior
  std::vector<RgbImage> clean;   // the truth
  std::vector<FloatImage> transmission;
};

// spatial: the true transmission is also multiplied by a left-to-right ramp 0.6 -> 1.4
// (smoke thicker on the left), which only the spatial grid can represent.
SmokyScene MakeSmokyScene(const float background[3], bool spatial = false) {
  const GaussianModel truth = KnownGaussiansWithBackdrop();
  SmokyScene scene;
  RasterContext ctx;
  RenderOptions ro;
  std::copy(background, background + 3, ro.background);
  SmokeViewParams smoke;
  smoke.beta = kTrueBeta;
  smoke.offset = kTrueOffset;
  std::copy(kTrueAirlight, kTrueAirlight + 3, smoke.airlight);
  if (spatial) {
    smoke.grid_size = 8;
    for (int gy = 0; gy < 8; ++gy)
      for (int gx = 0; gx < 8; ++gx) smoke.grid.push_back(0.6f + 0.8f * gx / 7.f);
  }
  std::mt19937_64 rng(3);
  std::normal_distribution<float> noise;
  for (int k = 0; k < 6; ++k) {
    TrainView v;
    v.name = std::string(1, char('a' + k));
    Camera& c = v.camera;
    c.width = 32;
    c.height = 24;
    c.fx = c.fy = 30.f;
    c.cx = 16.f;
    c.cy = 12.f;
    c.t[0] = 0.12f * (k % 3) - 0.12f;
    c.t[1] = 0.1f * (k / 3) - 0.05f;
    c.t[2] = 3.f + 0.4f * (k % 2);
    RenderModel(truth, c, ro, ctx);
    RgbImage clean(32, 24);
    clean.data = ctx.rgb;
    v.image = RgbImage(32, 24);
    FloatImage t(32, 24);
    SmokeCompositeForward(ctx.rgb.data(), ctx.depth.data(), 32, 24, smoke, 0.05f, v.image.data.data(), t.data.data());
    // An imperfect pseudo-clean frame: the clean truth with Gaussian noise (sigma 0.05)
    // and a 10 % contrast loss towards grey (a dehazer leaves some haze).
    v.pseudo_clean = RgbImage(32, 24);
    for (size_t i = 0; i < clean.data.size(); ++i) {
      const float x = 0.9f * clean.data[i] + 0.1f * 0.5f + 0.05f * noise(rng);
      v.pseudo_clean.data[i] = std::clamp(x, 0.f, 1.f);
    }
    v.depth_prior = FloatImage(32, 24);
    v.depth_prior.data = ctx.depth;  // "ray cast" depth of the truth, 0 where nothing was hit
    scene.clean.push_back(std::move(clean));
    scene.transmission.push_back(std::move(t));
    scene.views.push_back(std::move(v));
  }
  return scene;
}

TrainOptions TinyOptions(TrainBranch branch, int iterations) {
  TrainOptions o;
  o.branch = branch;
  o.iterations = iterations;
  o.densify = false;
  o.lr_means = 1.6e-3f;
  o.lr_means_final = 1.6e-5f;
  o.sh_increase_every = 100;
  o.smoke.lr_beta = o.smoke.lr_offset = o.smoke.lr_airlight = 0.02f;
  return o;
}

double CleanPsnr(const Trainer& t, const SmokyScene& scene) {
  RasterContext ctx;
  double sum = 0;
  for (size_t k = 0; k < scene.views.size(); ++k) {
    RenderModel(t.model(), scene.views[k].camera, t.options().render, ctx);
    sum += Psnr(ctx.rgb.data(), scene.clean[k]);
  }
  return sum / scene.views.size();
}

TEST(DonorTrainer, RecoversKnownSmokeAndBeatsTheSourceOnSmokyFrames) {
  const int iterations = 600;
  TrainOptions donor_o = TinyOptions(TrainBranch::kDepthPrior, iterations);
  const SmokyScene scene = MakeSmokyScene(donor_o.background);
  Trainer donor(Initial(), scene.views, donor_o, 1.f);
  StepStats last;
  for (int i = 0; i < iterations; ++i) last = donor.Step();
  TrainOptions source_o = TinyOptions(TrainBranch::kSource, iterations);
  Trainer source(Initial(), scene.views, source_o, 1.f);
  for (int i = 0; i < iterations; ++i) source.Step();

  double beta = 0, offset = 0, air[3] = {0, 0, 0}, t_err = 0;
  for (size_t k = 0; k < scene.views.size(); ++k) {
    const SmokeViewParams& p = donor.smoke_params()[k];
    beta += p.beta / scene.views.size();
    offset += p.offset / scene.views.size();
    for (int c = 0; c < 3; ++c) air[c] += p.airlight[c] / scene.views.size();
    // Transmission of the learned smoke at the true depth vs the true transmission.
    const FloatImage& depth = scene.views[k].depth_prior;
    double e = 0;
    for (size_t i = 0; i < depth.data.size(); ++i) {
      const float t = std::clamp(std::exp(-p.beta * (depth.data[i] + p.offset)), 0.05f, 1.f);
      e += std::abs(t - scene.transmission[k].data[i]);
    }
    t_err += e / depth.data.size() / scene.views.size();
  }
  double pseudo_psnr = 0;
  for (size_t k = 0; k < scene.views.size(); ++k) {
    pseudo_psnr += Psnr(scene.views[k].pseudo_clean.data.data(), scene.clean[k]) / scene.views.size();
  }
  const double donor_psnr = CleanPsnr(donor, scene), source_psnr = CleanPsnr(source, scene);
  std::printf(
      "donor: beta %.3f (true %.2f) b %.3f (true %.2f) A %.3f %.3f %.3f (true %.2f %.2f %.2f), "
      "mean |T - T_true| %.4f, last composite PSNR %.2f, depth L1 %.4f\n",
      beta, kTrueBeta, offset, kTrueOffset, air[0], air[1], air[2], kTrueAirlight[0], kTrueAirlight[1],
      kTrueAirlight[2], t_err, last.psnr, last.depth_prior_l1);
  std::printf(
      "clean-render PSNR vs clean truth: donor %.2f dB, source on smoky frames %.2f dB, "
      "pseudo-clean frames %.2f dB\n",
      donor_psnr, source_psnr, pseudo_psnr);
  // Approximate recovery from the initial beta 0.18 / A 0.85: once the clean model absorbs
  // the composite residual, the L1 composite term no longer tells beta which way to go, so
  // beta stops short of the truth (measured ~0.20); A and T get much closer.
  EXPECT_GT(beta, 0.15);
  EXPECT_LT(beta, 0.45);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(air[c], kTrueAirlight[c], 0.12);
  EXPECT_LT(t_err, 0.2);
  EXPECT_GT(donor_psnr, source_psnr + 10.0);
  EXPECT_GT(donor_psnr, pseudo_psnr);
  EXPECT_GT(last.psnr, 30.0);
}

// Mean |rendered depth - true depth| over the pixels where the truth has a depth.
// Mean |rendered depth - true depth| over the pixels where the truth has a depth.
double DepthError(const Trainer& t, const SmokyScene& scene) {
  RasterContext ctx;
  double sum = 0;
  size_t count = 0;
  for (const TrainView& v : scene.views) {
    RenderModel(t.model(), v.camera, t.options().render, ctx);
    for (size_t i = 0; i < ctx.depth.size(); ++i) {
      if (v.depth_prior.data[i] <= 0) continue;
      sum += std::abs(ctx.depth[i] - v.depth_prior.data[i]);
      ++count;
    }
  }
  return sum / std::max<size_t>(count, 1);
}

TEST(DonorTrainer, SpatialGridHelpsUnderSpatiallyVaryingSmoke) {
  const int iterations = 600;
  TrainOptions spatial_o = TinyOptions(TrainBranch::kEnsembleSpatial, iterations);
  spatial_o.smoke.grid_size = 8;
  spatial_o.smoke.lr_grid = 0.02f;
  TrainOptions plain_o = TinyOptions(TrainBranch::kDepthPrior, iterations);
  plain_o.smoke.depth_prior_weight = 0;  // the same smoke-aware recipe without the grid
  const SmokyScene scene = MakeSmokyScene(spatial_o.background, true);
  Trainer spatial(Initial(), scene.views, spatial_o, 1.f), plain(Initial(), scene.views, plain_o, 1.f);
  double fit_spatial = 0, fit_plain = 0;
  for (int i = 0; i < iterations; ++i) {
    const StepStats a = spatial.Step(), b = plain.Step();
    if (i >= iterations - 60) {
      fit_spatial += a.psnr / 60;
      fit_plain += b.psnr / 60;
    }
  }
  const double ps = CleanPsnr(spatial, scene), pp = CleanPsnr(plain, scene);
  // Learned grid, left vs right column (mean over views and rows).
  double left = 0, right = 0;
  for (const SmokeViewParams& p : spatial.smoke_params())
    for (int y = 0; y < 8; ++y) {
      left += p.grid[y * 8] / 48;
      right += p.grid[y * 8 + 7] / 48;
    }
  std::printf(
      "spatially varying smoke: clean PSNR spatial donor %.2f dB, no grid %.2f dB; composite PSNR "
      "%.2f vs %.2f; learned grid left %.3f right %.3f (true 0.6, 1.4)\n",
      ps, pp, fit_spatial, fit_plain, left, right);
  EXPECT_GT(ps, pp + 2.0);
  EXPECT_LT(left + 0.15, right);
}

TEST(DonorTrainer, DepthPriorLowersTheDepthError) {
  TrainOptions with = TinyOptions(TrainBranch::kDepthPrior, 300);  // default weight 0.05
  TrainOptions without = with;
  without.smoke.depth_prior_weight = 0;
  const SmokyScene scene = MakeSmokyScene(with.background);
  Trainer a(Initial(), scene.views, with, 1.f), b(Initial(), scene.views, without, 1.f);
  for (int i = 0; i < with.iterations; ++i) {
    a.Step();
    b.Step();
  }
  const double ea = DepthError(a, scene), eb = DepthError(b, scene);
  std::printf("depth L1 vs truth after 300 steps: with the depth prior %.4f, without %.4f (depth ~3-4.4)\n", ea, eb);
  EXPECT_LT(ea, 0.8 * eb);
}

// The donors train coarse to fine like the source: the smoke composite, the clean prior
// and the depth prior all work on the downscaled view (block-mean pseudo-clean frame and
// depth), and the clean model ends where a full-size run does.
TEST(DonorTrainer, CoarseToFineDonorMatchesTheFullSizeRun) {
  TrainOptions coarse = TinyOptions(TrainBranch::kDepthPrior, 300);
  TrainOptions full = coarse;
  coarse.resolution.stages = ParseResolutionStages("2:0.5");
  coarse.resolution.min_side = 8;
  const SmokyScene scene = MakeSmokyScene(coarse.background);
  Trainer a(Initial(), scene.views, coarse, 1.f), b(Initial(), scene.views, full, 1.f);
  int coarse_steps = 0;
  for (int i = 0; i < coarse.iterations; ++i) {
    coarse_steps += a.Step().downscale == 2;
    b.Step();
  }
  const double pa = CleanPsnr(a, scene), pb = CleanPsnr(b, scene);
  std::printf("donor clean PSNR after 300 steps: coarse to fine %.2f dB, full size %.2f dB\n", pa, pb);
  EXPECT_EQ(coarse_steps, 150);
  EXPECT_GT(pa, pb - 1.0);
  EXPECT_LT(DepthError(a, scene), 1.25 * DepthError(b, scene));
}

TEST(DonorTrainer, SpatialDonorResumesBitIdentically) {
  TrainOptions o = TinyOptions(TrainBranch::kEnsembleSpatial, 60);
  o.densify = true;
  o.densify_from = 10;
  o.densify_every = 10;
  o.densify_until = 50;
  o.densify_grad_threshold = 2e-5f;
  o.smoke.grid_size = 4;
  o.smoke.warmup = 20;  // the smoke (and grid) learn before and after the checkpoint
  const SmokyScene scene = MakeSmokyScene(o.background);
  Trainer straight(Initial(), scene.views, o, 1.f);
  for (int i = 0; i < o.iterations; ++i) straight.Step();
  test::TempDir dir;
  {
    Trainer first(Initial(), scene.views, o, 1.f);
    for (int i = 0; i < 35; ++i) first.Step();
    first.SaveCheckpoint(dir / "ckpt.bin");
    for (int i = 0; i < 5; ++i) first.Step();
  }
  Trainer resumed(Initial(), scene.views, o, 1.f);
  resumed.LoadCheckpoint(dir / "ckpt.bin");
  while (resumed.step() < o.iterations) resumed.Step();
  EXPECT_EQ(straight.model().means, resumed.model().means);
  EXPECT_EQ(straight.model().sh, resumed.model().sh);
  EXPECT_EQ(straight.model().opacity_logits, resumed.model().opacity_logits);
  ASSERT_EQ(straight.smoke_params().size(), resumed.smoke_params().size());
  bool grid_moved = false;
  for (size_t k = 0; k < straight.smoke_params().size(); ++k) {
    const SmokeViewParams &a = straight.smoke_params()[k], &b = resumed.smoke_params()[k];
    EXPECT_EQ(a.beta, b.beta);
    EXPECT_EQ(a.offset, b.offset);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(a.airlight[c], b.airlight[c]);
    EXPECT_EQ(a.grid, b.grid);
    ASSERT_EQ(a.grid.size(), 16u);
    for (float g : a.grid) grid_moved |= g != 1.f;
  }
  EXPECT_TRUE(grid_moved) << "the spatial grid was not trained";

  // A checkpoint of another branch is refused with a clear error.
  TrainOptions other = o;
  other.branch = TrainBranch::kSource;
  Trainer source(Initial(), scene.views, other, 1.f);
  EXPECT_THROW(source.LoadCheckpoint(dir / "ckpt.bin"), Error);
  source.Step();
  source.SaveCheckpoint(dir / "source.bin");
  EXPECT_TRUE(source.smoke_params().empty());
  EXPECT_THROW(resumed.LoadCheckpoint(dir / "source.bin"), Error);
}

TEST(DonorTrainer, MissingPriorsAreClearErrors) {
  TrainOptions o = TinyOptions(TrainBranch::kDepthPrior, 10);
  SmokyScene scene = MakeSmokyScene(o.background);
  auto views = scene.views;
  views[2].depth_prior = FloatImage();
  EXPECT_THROW(Trainer(Initial(), views, o, 1.f), Error);
  views = scene.views;
  views[1].pseudo_clean = RgbImage();
  EXPECT_THROW(Trainer(Initial(), views, o, 1.f), Error);
  o.smoke.clean_prior_weight = 0;
  EXPECT_NO_THROW(Trainer(Initial(), views, o, 1.f));
  o.branch = TrainBranch::kDualDepth;  // needs sparse depth too
  EXPECT_THROW(Trainer(Initial(), scene.views, o, 1.f), Error);
}

}  // namespace
}  // namespace smokegs::splat
