// Tests of the tiled rasterizer: forward against a naive double-precision reference,
// backward against central finite differences of that reference, determinism across
// thread counts, and edge cases (no NaN/Inf, culling).
#include "smokegs/splat/rasterizer.h"

#include <cmath>
#include <functional>
#include <random>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include "smokegs/io/error.h"
#include "splat/reference_renderer.h"

namespace smokegs::splat {
namespace {

using test::FloatScene;
using test::RefCamera;
using test::RefImage;
using test::RefRender;
using test::RefScene;
using test::SceneSpec;

struct MaxErr {
  double rgb = 0, alpha = 0, depth = 0;
};

MaxErr Compare(const RasterContext& ctx, const RefImage& ref) {
  MaxErr e;
  for (size_t i = 0; i < ref.rgb.size(); ++i) e.rgb = std::max(e.rgb, std::abs(ctx.rgb[i] - ref.rgb[i]));
  for (size_t i = 0; i < ref.alpha.size(); ++i) {
    e.alpha = std::max(e.alpha, std::abs(ctx.alpha[i] - ref.alpha[i]));
    // Depth is compared relatively (values are metres, ~2-6 here).
    e.depth = std::max(e.depth, std::abs(ctx.depth[i] - ref.depth[i]) / std::max(1.0, ref.depth[i]));
  }
  return e;
}

// Renders `scene` into ctx and returns its largest errors against the reference renderer.
MaxErr RenderAgainstReference(const RefScene& scene, const RefCamera& cam, const RenderOptions& opt,
                              RasterContext& ctx) {
  const FloatScene fs(scene);
  Render(fs.Params(), cam.ToFloat(), opt, ctx);
  return Compare(ctx, RefRender(scene, cam, opt));
}

void ExpectAllFinite(const std::vector<float>& v, const char* what) {
  for (size_t i = 0; i < v.size(); ++i) {
    ASSERT_TRUE(std::isfinite(v[i])) << what << "[" << i << "] = " << v[i];
  }
}

TEST(SplatFastExp, RelativeErrorBound) {
  double max_rel = 0;
  for (int i = 0; i <= 2000000; ++i) {
    const float x = -87.0f * i / 2000000.0f;
    const double ref = std::exp(double(x));
    max_rel = std::max(max_rel, std::abs(FastExp(x) - ref) / ref);
  }
  EXPECT_LT(max_rel, 3e-7);
  EXPECT_EQ(FastExp(-1000.0f), FastExp(-87.0f));  // clamped, never 0 / denormal / NaN
  EXPECT_FLOAT_EQ(FastExp(0.0f), 1.0f);
}

struct ForwardCase {
  int width, height;
  size_t n;
  int sh_degree;
  bool mip;
  double logit_min, logit_max;
};

class SplatForward : public ::testing::TestWithParam<ForwardCase> {};

TEST_P(SplatForward, MatchesNaiveReference) {
  const ForwardCase fc = GetParam();
  const RefCamera cam = test::MakeCamera(fc.width, fc.height, 0.9 * fc.width);
  SceneSpec spec;
  spec.n = fc.n;
  spec.spread = 1.3;  // some Gaussians off-screen / partly visible
  spec.log_scale_min = -4.5;
  spec.log_scale_max = -1.0;
  spec.logit_min = fc.logit_min;
  spec.logit_max = fc.logit_max;
  RenderOptions opt;
  opt.sh_degree = fc.sh_degree;
  opt.mip_filter = fc.mip;
  opt.background[0] = 0.2f, opt.background[1] = 0.5f, opt.background[2] = 0.9f;
  RasterContext ctx;
  for (unsigned seed = 1; seed <= 3; ++seed) {
    // ctx reused across calls on purpose
    const MaxErr e = RenderAgainstReference(test::RandomScene(cam, spec, seed + 100 * fc.width), cam, opt, ctx);
    EXPECT_LT(e.rgb, 1e-5) << "seed " << seed;
    EXPECT_LT(e.alpha, 1e-5) << "seed " << seed;
    EXPECT_LT(e.depth, 1e-5) << "seed " << seed;
    EXPECT_GT(ctx.num_pairs, 0u);
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, SplatForward,
                         ::testing::Values(ForwardCase{64, 48, 300, 3, false, -2, 3},
                                           ForwardCase{37, 29, 200, 2, true, -2, 3},     // not a multiple of 16
                                           ForwardCase{50, 33, 1500, 1, false, 1, 5},    // opaque: terminations
                                           ForwardCase{16, 16, 100, 0, false, -6, 0}));  // faint: alpha cut-off

// The forward builds each tile row's list in batches of 64 entries and stops at the
// tile's termination: long, opaque lists that end inside a later batch must still match
// the reference, for every pixel of every row.
TEST(SplatForwardLongLists, TerminationInsideALaterBatchMatchesTheReference) {
  const RefCamera cam = test::MakeCamera(40, 36, 40);
  SceneSpec spec;
  spec.n = 3000;
  spec.spread = 0.6;
  spec.log_scale_min = -3.0;
  spec.log_scale_max = -1.5;
  spec.logit_min = -1, spec.logit_max = 2;
  RenderOptions opt;
  opt.sh_degree = 1;
  opt.background[0] = 0.3f, opt.background[1] = 0.6f, opt.background[2] = 0.1f;
  RasterContext ctx;
  const MaxErr e = RenderAgainstReference(test::RandomScene(cam, spec, 7), cam, opt, ctx);
  EXPECT_LT(e.rgb, 1e-5);
  EXPECT_LT(e.alpha, 1e-5);
  EXPECT_LT(e.depth, 1e-5);
  int late_terminations = 0;
  uint32_t longest = 0;
  for (int t = 0; t + 1 < int(ctx.tile_start.size()); ++t) {
    const uint32_t count = ctx.tile_start[t + 1] - ctx.tile_start[t];
    longest = std::max(longest, count);
    late_terminations += ctx.tile_processed[t] > 2 * 64 && ctx.tile_processed[t] < count;
  }
  EXPECT_GT(longest, 4u * 64);
  EXPECT_GT(late_terminations, 0);
}

// Gaussians centred outside the image whose footprints reach into it (the projection
// culls off-screen Gaussians early, from a bound on the footprint): the image still
// matches the reference, and some off-screen means do contribute.
TEST(SplatForwardOffScreen, LargeFootprintsReachingInAreKept) {
  const RefCamera cam = test::MakeCamera(48, 40, 45);
  SceneSpec spec;
  spec.n = 600;
  spec.spread = 3.0;
  spec.depth_min = 1.0, spec.depth_max = 4.0;
  spec.log_scale_min = -2.0;
  spec.log_scale_max = 0.3;
  spec.logit_min = 0, spec.logit_max = 4;
  RenderOptions opt;
  opt.sh_degree = 1;
  const RefScene scene = test::RandomScene(cam, spec, 31);
  RasterContext ctx;
  const MaxErr e = RenderAgainstReference(scene, cam, opt, ctx);
  EXPECT_LT(e.rgb, 1e-5);
  EXPECT_LT(e.alpha, 1e-5);
  int off_screen_contributing = 0, off_screen_culled = 0;
  for (size_t i = 0; i < scene.n; ++i) {
    const float mx = ctx.means2d[2 * i], my = ctx.means2d[2 * i + 1];
    const bool contributes = ctx.tile_count[i] > 0;
    const bool outside = mx < 0 || my < 0 || mx > cam.width || my > cam.height;
    off_screen_contributing += contributes && outside;
    off_screen_culled += !contributes;
  }
  EXPECT_GT(off_screen_contributing, 10);
  EXPECT_GT(off_screen_culled, 100);
}

// ----------------------------------------------------------------------------------
// Gradients. The compositing rule has discontinuities (3-sigma cut, alpha >= 1/255, early
// termination, the 0.99 clamp); the FD checks relax those thresholds so that the loss
// is smooth, keep opacities below the clamp and colours above 0.
// Loss = sum(wr * rgb) + sum(wa * alpha) + sum(wd * depth) with random weights.
// FD: central differences (h = 1e-5) of the double-precision reference.
// Tolerance: |analytic - fd| <= 2e-3 * max|fd| (over the block) + 1e-2 * |fd|.
// ----------------------------------------------------------------------------------

struct LossWeights {
  std::vector<float> rgb, alpha, depth;
};

LossWeights MakeWeights(const RefCamera& cam, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> U(-1, 1);
  LossWeights w;
  const size_t np = size_t(cam.width) * cam.height;
  for (size_t i = 0; i < 3 * np; ++i) w.rgb.push_back(U(rng));
  for (size_t i = 0; i < np; ++i) w.alpha.push_back(U(rng));
  for (size_t i = 0; i < np; ++i) w.depth.push_back(0.3f * U(rng));
  return w;
}

double RefLoss(const RefImage& img, const LossWeights& w) {
  double L = 0;
  for (size_t i = 0; i < img.rgb.size(); ++i) L += w.rgb[i] * img.rgb[i];
  for (size_t i = 0; i < img.alpha.size(); ++i) L += w.alpha[i] * img.alpha[i] + w.depth[i] * img.depth[i];
  return L;
}

RenderOptions SmoothOptions(int sh_degree, bool mip) {
  RenderOptions o;
  o.sh_degree = sh_degree;
  o.mip_filter = mip;
  o.background[0] = 0.3f, o.background[1] = 0.1f, o.background[2] = 0.7f;
  o.sigma_cutoff = 1000.0f;
  o.min_alpha = 0.0f;
  o.min_transmittance = 0.0f;
  return o;
}

void CheckBlock(const char* name, const std::vector<float>& analytic, const std::vector<double>& fd) {
  ASSERT_EQ(analytic.size(), fd.size());
  double scale = 0;
  for (double v : fd) scale = std::max(scale, std::abs(v));
  ASSERT_GT(scale, 1e-6) << name << ": gradient block is zero, the test is vacuous";
  int bad = 0;
  for (size_t i = 0; i < fd.size(); ++i) {
    const double tol = 2e-3 * scale + 1e-2 * std::abs(fd[i]);
    if (std::abs(analytic[i] - fd[i]) > tol) {
      if (++bad <= 5) {
        ADD_FAILURE() << name << "[" << i << "]: analytic " << analytic[i] << " fd " << fd[i] << " (scale " << scale
                      << ")";
      }
    }
  }
  EXPECT_EQ(bad, 0) << name;
}

struct GradFixture {
  RefCamera cam;
  RefScene scene;
  RenderOptions opt;
  LossWeights w;
  GaussianGrads grads;
  RasterContext ctx;

  void RunAnalytic() {
    const FloatScene fs(scene);
    Render(fs.Params(), cam.ToFloat(), opt, ctx);
    Backward(fs.Params(), cam.ToFloat(), opt, ctx, {w.rgb.data(), w.alpha.data(), w.depth.data()}, grads);
  }
  std::vector<double> Fd(std::vector<double> RefScene::*field, size_t count, double h = 1e-5) {
    std::vector<double> out(count);
    for (size_t i = 0; i < count; ++i) {
      RefScene s = scene;
      (s.*field)[i] += h;
      const double lp = RefLoss(RefRender(s, cam, opt), w);
      (s.*field)[i] -= 2 * h;
      const double lm = RefLoss(RefRender(s, cam, opt), w);
      out[i] = (lp - lm) / (2 * h);
    }
    return out;
  }
};

GradFixture MakeGradFixture(int sh_degree, bool mip, unsigned seed, size_t n = 7) {
  GradFixture f;
  f.cam = test::MakeCamera(23, 19, 22.0);
  SceneSpec spec;
  spec.n = n;
  spec.depth_min = 2.0, spec.depth_max = 4.0;
  spec.spread = 0.6;
  spec.log_scale_min = -2.6, spec.log_scale_max = -1.6;  // 2-8 px footprints
  spec.logit_min = -1.5, spec.logit_max = 1.0;           // opacity < 0.75 < 0.99 clamp
  spec.sh_dc = 1.0, spec.sh_rest = 0.15;                 // raw colours stay > 0
  f.scene = test::RandomScene(f.cam, spec, seed);
  for (size_t i = 0; i < f.scene.n; ++i) f.scene.sh[i * 48] += 0.6;  // keep colours > 0
  f.opt = SmoothOptions(sh_degree, mip);
  f.w = MakeWeights(f.cam, seed + 7);
  f.RunAnalytic();
  // The forward also matches in this smooth mode. Depth to 1e-4 only: with no cut-off,
  // pixels far from every Gaussian have a weight sum ~1e-30 made of exp(-87)-clamped
  // tails (FastExp), so their expected depth is a differently weighted average there.
  const MaxErr e = Compare(f.ctx, RefRender(f.scene, f.cam, f.opt));
  EXPECT_LT(e.rgb, 1e-5);
  EXPECT_LT(e.alpha, 1e-5);
  EXPECT_LT(e.depth, 1e-4);
  return f;
}

class SplatGrad : public ::testing::TestWithParam<std::tuple<int, bool>> {};

TEST_P(SplatGrad, ParametersMatchFiniteDifferences) {
  const auto [deg, mip] = GetParam();
  GradFixture f = MakeGradFixture(deg, mip, 11 + deg);
  const size_t n = f.scene.n;
  CheckBlock("means", f.grads.means, f.Fd(&RefScene::means, 3 * n));
  CheckBlock("log_scales", f.grads.log_scales, f.Fd(&RefScene::log_scales, 3 * n));
  CheckBlock("quats", f.grads.quats, f.Fd(&RefScene::quats, 4 * n));
  CheckBlock("opacity_logits", f.grads.opacity_logits, f.Fd(&RefScene::logits, n));
  // SH: only the coefficients of the degree in use are checked for agreement; the rest
  // must have exactly zero gradient.
  const int K = (deg + 1) * (deg + 1);
  std::vector<double> fd_sh = f.Fd(&RefScene::sh, 48 * n);
  std::vector<float> an_used;
  std::vector<double> fd_used;
  for (size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 16; ++k) {
      for (int c = 0; c < 3; ++c) {
        const size_t idx = (i * 16 + k) * 3 + c;
        if (k < K) {
          an_used.push_back(f.grads.sh[idx]);
          fd_used.push_back(fd_sh[idx]);
        } else {
          EXPECT_EQ(f.grads.sh[idx], 0.0f);
        }
      }
    }
  }
  CheckBlock("sh", an_used, fd_used);
}

// The projection backward runs 16 Gaussians side by side (kProjectLanes): 37 Gaussians fill
// two batches and part of a third, whose lanes must not leak into each other.
TEST(SplatGradLanes, GaussiansOfSeveralLaneBatchesMatchFiniteDifferences) {
  GradFixture f = MakeGradFixture(3, true, 29, 37);
  const size_t n = f.scene.n;
  ASSERT_GT(f.ctx.num_visible, size_t(2 * 16));
  CheckBlock("means", f.grads.means, f.Fd(&RefScene::means, 3 * n));
  CheckBlock("log_scales", f.grads.log_scales, f.Fd(&RefScene::log_scales, 3 * n));
  CheckBlock("quats", f.grads.quats, f.Fd(&RefScene::quats, 4 * n));
  CheckBlock("opacity_logits", f.grads.opacity_logits, f.Fd(&RefScene::logits, n));
  CheckBlock("sh", f.grads.sh, f.Fd(&RefScene::sh, 48 * n));
  std::vector<double> fd(6);
  const double h = 1e-6;
  for (int k = 0; k < 6; ++k) {
    Eigen::Vector3d w = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
    (k < 3 ? w : v)(k % 3) = h;
    fd[k] = (RefLoss(RefRender(f.scene, f.cam.Perturbed(w, v), f.opt), f.w) -
             RefLoss(RefRender(f.scene, f.cam.Perturbed(-w, -v), f.opt), f.w)) /
            (2 * h);
  }
  CheckBlock("pose_twist", std::vector<float>(f.grads.pose_twist, f.grads.pose_twist + 6), fd);
}

INSTANTIATE_TEST_SUITE_P(Degrees, SplatGrad,
                         ::testing::Values(std::make_tuple(0, false), std::make_tuple(1, false),
                                           std::make_tuple(2, false), std::make_tuple(3, false),
                                           std::make_tuple(3, true)));

TEST(SplatGradPose, CameraTwistMatchesFiniteDifferences) {
  for (bool mip : {false, true}) {
    GradFixture f = MakeGradFixture(3, mip, 5);
    std::vector<double> fd(6);
    const double h = 1e-6;
    for (int k = 0; k < 6; ++k) {
      Eigen::Vector3d w = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
      (k < 3 ? w : v)(k % 3) = h;
      const double lp = RefLoss(RefRender(f.scene, f.cam.Perturbed(w, v), f.opt), f.w);
      const double lm = RefLoss(RefRender(f.scene, f.cam.Perturbed(-w, -v), f.opt), f.w);
      fd[k] = (lp - lm) / (2 * h);
    }
    std::vector<float> an(f.grads.pose_twist, f.grads.pose_twist + 6);
    CheckBlock("pose_twist", an, fd);
    // dL/dt is the translational part of the twist by construction; dL/dR via a direct
    // FD on R's entries (R' = R + h E_ij, not a rotation: the renderer only uses R linearly
    // and through C = -R^T t).
    std::vector<double> fdR(9);
    for (int k = 0; k < 9; ++k) {
      RefCamera cp = f.cam, cm = f.cam;
      cp.R(k / 3, k % 3) += h;
      cm.R(k / 3, k % 3) -= h;
      fdR[k] = (RefLoss(RefRender(f.scene, cp, f.opt), f.w) - RefLoss(RefRender(f.scene, cm, f.opt), f.w)) / (2 * h);
    }
    CheckBlock("camera_R", std::vector<float>(f.grads.camera_R, f.grads.camera_R + 9), fdR);
  }
}

TEST(SplatGradMean2d, ScreenSpaceGradientMatchesFiniteDifferences) {
  GradFixture f = MakeGradFixture(2, false, 3);
  const size_t n = f.scene.n;
  std::vector<double> fd(2 * n);
  const double h = 1e-5;
  for (size_t i = 0; i < 2 * n; ++i) {
    std::vector<double> off(2 * n, 0.0);
    off[i] = h;
    const double lp = RefLoss(RefRender(f.scene, f.cam, f.opt, &off), f.w);
    off[i] = -h;
    const double lm = RefLoss(RefRender(f.scene, f.cam, f.opt, &off), f.w);
    fd[i] = (lp - lm) / (2 * h);
  }
  CheckBlock("means2d", f.grads.means2d, fd);
  for (size_t i = 0; i < 2 * n; ++i) {
    EXPECT_GE(f.grads.means2d_abs[i], std::abs(f.grads.means2d[i]) * (1 - 1e-5));
  }
  for (size_t i = 0; i < n; ++i) {
    EXPECT_FLOAT_EQ(f.grads.Mean2dGradNorm(i), std::hypot(f.grads.means2d[2 * i], f.grads.means2d[2 * i + 1]));
  }
}

TEST(SplatGradMean2d, AbsVariantEqualsAbsOnOnePixel) {
  // On a 1x1 image the sum over pixels has one term: |sum| == sum |.|.
  GradFixture f = MakeGradFixture(0, false, 4);
  f.cam = test::MakeCamera(1, 1, 1.0);
  SceneSpec spec;
  spec.n = 4;
  spec.spread = 0.2;
  spec.log_scale_min = 0.5, spec.log_scale_max = 1.0;
  f.scene = test::RandomScene(f.cam, spec, 9);
  f.w = MakeWeights(f.cam, 3);
  f.RunAnalytic();
  for (size_t i = 0; i < 2 * f.scene.n; ++i) {
    EXPECT_NEAR(f.grads.means2d_abs[i], std::abs(f.grads.means2d[i]), 1e-7);
  }
}

// Depth-only loss: the expected-depth backward on its own.
TEST(SplatGradDepth, ExpectedDepthGradient) {
  GradFixture f = MakeGradFixture(1, false, 21);
  std::fill(f.w.rgb.begin(), f.w.rgb.end(), 0.0f);
  std::fill(f.w.alpha.begin(), f.w.alpha.end(), 0.0f);
  const FloatScene fs(f.scene);
  Render(fs.Params(), f.cam.ToFloat(), f.opt, f.ctx);
  Backward(fs.Params(), f.cam.ToFloat(), f.opt, f.ctx, {nullptr, nullptr, f.w.depth.data()}, f.grads);
  const size_t n = f.scene.n;
  CheckBlock("depth/means", f.grads.means, f.Fd(&RefScene::means, 3 * n));
  CheckBlock("depth/logits", f.grads.opacity_logits, f.Fd(&RefScene::logits, n));
  CheckBlock("depth/log_scales", f.grads.log_scales, f.Fd(&RefScene::log_scales, 3 * n));
}

// With the default (discontinuous) thresholds the gradient is still the derivative of the
// rendered function where it is smooth: checked with a step small enough that no
// threshold is crossed on this scene (verified by the forward matching both sides).
TEST(SplatGradDefaults, DefaultThresholdsAgreeWithFiniteDifferences) {
  GradFixture f;
  f.cam = test::MakeCamera(40, 32, 36.0);
  SceneSpec spec;
  spec.n = 12;
  spec.depth_min = 2, spec.depth_max = 4, spec.spread = 0.7;
  spec.log_scale_min = -2.5, spec.log_scale_max = -1.8;
  spec.logit_min = -1.0, spec.logit_max = 2.0;
  spec.sh_rest = 0.1;
  f.scene = test::RandomScene(f.cam, spec, 77);
  for (size_t i = 0; i < f.scene.n; ++i) f.scene.sh[i * 48] += 0.6;
  f.opt.sh_degree = 3;
  f.w = MakeWeights(f.cam, 78);
  f.RunAnalytic();
  const size_t n = f.scene.n;
  CheckBlock("default/means", f.grads.means, f.Fd(&RefScene::means, 3 * n, 1e-7));
  CheckBlock("default/logits", f.grads.opacity_logits, f.Fd(&RefScene::logits, n, 1e-7));
}

// ----------------------------------------------------------------------------------
// Determinism across thread counts.
// ----------------------------------------------------------------------------------
TEST(SplatDeterminism, IdenticalForAnyThreadCount) {
  const RefCamera cam = test::MakeCamera(160, 120, 150);
  SceneSpec spec;
  spec.n = 4000;
  spec.spread = 1.1;
  const RefScene scene = test::RandomScene(cam, spec, 5);
  const FloatScene fs(scene);
  RenderOptions opt;
  const LossWeights w = MakeWeights(cam, 6);
  auto run = [&](int threads, RasterContext& ctx, GaussianGrads& g) {
    tbb::task_arena arena(threads);
    arena.execute([&] {
      Render(fs.Params(), cam.ToFloat(), opt, ctx);
      Backward(fs.Params(), cam.ToFloat(), opt, ctx, {w.rgb.data(), w.alpha.data(), w.depth.data()}, g);
    });
  };
  RasterContext c1, c4;
  GaussianGrads g1, g4;
  run(1, c1, g1);
  run(4, c4, g4);
  EXPECT_EQ(c1.rgb, c4.rgb);
  EXPECT_EQ(c1.alpha, c4.alpha);
  EXPECT_EQ(c1.depth, c4.depth);
  EXPECT_EQ(g1.means, g4.means);
  EXPECT_EQ(g1.log_scales, g4.log_scales);
  EXPECT_EQ(g1.quats, g4.quats);
  EXPECT_EQ(g1.opacity_logits, g4.opacity_logits);
  EXPECT_EQ(g1.sh, g4.sh);
  EXPECT_EQ(g1.means2d, g4.means2d);
  EXPECT_EQ(g1.means2d_abs, g4.means2d_abs);
  for (int k = 0; k < 6; ++k) EXPECT_EQ(g1.pose_twist[k], g4.pose_twist[k]);
  // And a second call on a reused context gives the same again.
  run(2, c1, g1);
  EXPECT_EQ(c1.rgb, c4.rgb);
  EXPECT_EQ(g1.means, g4.means);
}

// Without the depth map (the source trainer's renders) the image, alpha and every
// gradient of an RGB + alpha loss are bit-identical to a render that made one.
TEST(SplatNoDepth, SameImageAndGradientsAsWithDepth) {
  const RefCamera cam = test::MakeCamera(96, 64, 90);
  SceneSpec spec;
  spec.n = 1500;
  spec.spread = 1.1;
  const FloatScene fs(test::RandomScene(cam, spec, 11));
  const LossWeights w = MakeWeights(cam, 12);
  auto run = [&](bool depth, RasterContext& ctx, GaussianGrads& g) {
    RenderOptions opt;
    opt.depth = depth;
    Render(fs.Params(), cam.ToFloat(), opt, ctx);
    Backward(fs.Params(), cam.ToFloat(), opt, ctx, {w.rgb.data(), w.alpha.data(), nullptr}, g);
  };
  RasterContext with, without;
  GaussianGrads gw, go;
  run(true, with, gw);
  run(false, without, go);
  EXPECT_EQ(with.rgb, without.rgb);
  EXPECT_EQ(with.alpha, without.alpha);
  EXPECT_EQ(gw.means, go.means);
  EXPECT_EQ(gw.log_scales, go.log_scales);
  EXPECT_EQ(gw.quats, go.quats);
  EXPECT_EQ(gw.opacity_logits, go.opacity_logits);
  EXPECT_EQ(gw.sh, go.sh);
  EXPECT_EQ(gw.means2d, go.means2d);
  for (float d : without.depth) ASSERT_EQ(d, 0.0f);
  // A depth gradient needs the depth map.
  RenderOptions opt;
  opt.depth = false;
  EXPECT_THROW(Backward(fs.Params(), cam.ToFloat(), opt, without, {w.rgb.data(), nullptr, w.depth.data()}, go), Error);
}

// ----------------------------------------------------------------------------------
// Edge cases.
// ----------------------------------------------------------------------------------
TEST(SplatEdge, EmptySceneIsBackground) {
  RenderOptions opt;
  opt.background[0] = 0.25f, opt.background[1] = 0.5f, opt.background[2] = 0.75f;
  const RefCamera cam = test::MakeCamera(33, 17, 30);
  GaussianParams p;  // count 0, null pointers
  RasterContext ctx;
  Render(p, cam.ToFloat(), opt, ctx);
  ASSERT_EQ(ctx.rgb.size(), 33u * 17 * 3);
  for (size_t i = 0; i < ctx.alpha.size(); ++i) {
    EXPECT_EQ(ctx.alpha[i], 0.0f);
    EXPECT_EQ(ctx.depth[i], 0.0f);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(ctx.rgb[3 * i + c], opt.background[c]);
  }
  std::vector<float> g(33 * 17 * 3, 1.0f);
  GaussianGrads grads;
  Backward(p, cam.ToFloat(), opt, ctx, {g.data(), nullptr, nullptr}, grads);
  EXPECT_TRUE(grads.means.empty());
}

TEST(SplatEdge, DegenerateAndExtremeGaussiansStayFinite) {
  const RefCamera cam = test::MakeCamera(45, 35, 40);
  SceneSpec spec;
  spec.n = 60;
  RefScene s = test::RandomScene(cam, spec, 31);
  auto set_cam_pos = [&](size_t i, double x, double y, double z) {
    const Eigen::Vector3d pw = cam.R.transpose() * (Eigen::Vector3d(x, y, z) - cam.t);
    for (int k = 0; k < 3; ++k) s.means[3 * i + k] = pw(k);
  };
  set_cam_pos(0, 0.1, 0.1, -2.0);   // behind the camera
  set_cam_pos(1, 0.0, 0.0, 0.005);  // in front of the camera but before the near plane
  set_cam_pos(2, 0.0, 0.0, 0.011);  // just past the near plane: straddles it
  s.log_scales[6] = s.log_scales[7] = s.log_scales[8] = -1.0;
  set_cam_pos(3, 50.0, 0.0, 2.0);  // far off-screen
  set_cam_pos(4, 0.2, 0.1, 3.0);   // very thin (needle)
  s.log_scales[12] = -25, s.log_scales[13] = -25, s.log_scales[14] = 0.0;
  set_cam_pos(5, 0.1, 0.0, 3.0);  // huge
  s.log_scales[15] = s.log_scales[16] = s.log_scales[17] = 9.0;
  s.logits[6] = -60;              // zero opacity
  set_cam_pos(7, 0.0, 0.1, 2.5);  // completely flat (all scales tiny)
  s.log_scales[21] = s.log_scales[22] = s.log_scales[23] = -40;
  s.quats[32] = s.quats[33] = s.quats[34] = s.quats[35] = 0;  // zero quaternion (#8)
  set_cam_pos(9, 1e20, 1e20, 1e20);                           // absurdly far
  for (bool mip : {false, true}) {
    RenderOptions opt;
    opt.mip_filter = mip;
    opt.sh_degree = 3;
    const FloatScene fs(s);
    RasterContext ctx;
    Render(fs.Params(), cam.ToFloat(), opt, ctx);
    ExpectAllFinite(ctx.rgb, "rgb");
    ExpectAllFinite(ctx.alpha, "alpha");
    ExpectAllFinite(ctx.depth, "depth");
    EXPECT_EQ(ctx.radii[0], 0) << "behind the camera";
    EXPECT_EQ(ctx.radii[1], 0) << "before the near plane";
    EXPECT_GT(ctx.radii[2], 0) << "straddling the near plane is drawn";
    EXPECT_EQ(ctx.radii[3], 0) << "off-screen";
    EXPECT_EQ(ctx.radii[6], 0) << "zero opacity";
    EXPECT_EQ(ctx.radii[8], 0) << "zero quaternion";
    const RefImage ref = RefRender(s, cam, opt);
    const MaxErr e = Compare(ctx, ref);
    EXPECT_LT(e.rgb, 1e-5);
    EXPECT_LT(e.alpha, 1e-5);
    EXPECT_LT(e.depth, 1e-5);
    const LossWeights w = MakeWeights(cam, 2);
    GaussianGrads g;
    Backward(fs.Params(), cam.ToFloat(), opt, ctx, {w.rgb.data(), w.alpha.data(), w.depth.data()}, g);
    ExpectAllFinite(g.means, "d means");
    ExpectAllFinite(g.log_scales, "d log_scales");
    ExpectAllFinite(g.quats, "d quats");
    ExpectAllFinite(g.opacity_logits, "d logits");
    ExpectAllFinite(g.sh, "d sh");
    ExpectAllFinite(g.means2d, "d means2d");
    for (double v : g.pose_twist) EXPECT_TRUE(std::isfinite(v));
    for (size_t i : {0, 1, 3, 6, 8}) {
      EXPECT_EQ(g.means[3 * i], 0.0f);
      EXPECT_EQ(g.opacity_logits[i], 0.0f);
    }
  }
}

TEST(SplatEdge, RejectsBadInput) {
  RasterContext ctx;
  GaussianParams p;
  Camera cam;  // width 0
  EXPECT_THROW(Render(p, cam, RenderOptions{}, ctx), Error);
  cam = test::MakeCamera(8, 8, 8).ToFloat();
  RenderOptions opt;
  opt.sh_degree = 4;
  EXPECT_THROW(Render(p, cam, opt, ctx), Error);
  opt.sh_degree = 3;
  std::vector<float> buf(64, 0.0f);
  p.count = 1;
  p.means = p.log_scales = p.quats = p.opacity_logits = p.sh = buf.data();
  p.sh_stride = 4;  // too small for degree 3
  EXPECT_THROW(Render(p, cam, opt, ctx), Error);
}

TEST(SplatCamera, FromViewCopiesPose) {
  View v;
  v.camera.width = 10, v.camera.height = 20, v.camera.fx = 5, v.camera.fy = 6;
  v.camera.cx = 4, v.camera.cy = 9;
  v.R = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();
  v.t = Eigen::Vector3d(1, 2, 3);
  const Camera c = Camera::FromView(v);
  EXPECT_EQ(c.width, 10);
  EXPECT_FLOAT_EQ(c.fy, 6.0f);
  EXPECT_FLOAT_EQ(c.R[2], float(v.R(0, 2)));
  EXPECT_FLOAT_EQ(c.t[1], 2.0f);
}

}  // namespace
}  // namespace smokegs::splat
