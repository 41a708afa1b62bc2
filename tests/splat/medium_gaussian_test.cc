// The medium's per-Gaussian form (issue 17): the whole chain (projection, the clean and the
// smoky blend, the medium) against central differences, thread-count independence, its
// agreement with the surface form on an opaque wall, and the no-smoke limit.
#include <tbb/global_control.h>

#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "smokegs/splat/medium.h"
#include "splat/central_difference.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

Camera WideCamera(int w, int h) {
  Camera c;
  c.width = w;
  c.height = h;
  c.fx = c.fy = 0.9f * w;
  c.cx = 0.5f * w;
  c.cy = 0.5f * h;
  c.t[2] = 1.f;  // the camera centre at z = -1, looking down +z
  return c;
}

// A few Gaussians in front of the camera (SH degree 0), a random medium over them.
struct Problem {
  Camera camera = WideCamera(24, 18);
  RenderOptions render;
  MediumGrid grid;
  MediumView view;
  MediumOptions options;
  std::vector<float> means, log_scales, quats, logits, sh;
  std::vector<float> w_smoky, w_clean, w_depth, w_t;  // random loss weights

  explicit Problem(int count = 7) {
    render.sh_degree = 0;
    render.background[0] = 0.2f, render.background[1] = 0.4f, render.background[2] = 0.1f;
    // Smooth compositing (no cut-offs) so that finite differences see a smooth function.
    render.sigma_cutoff = 1000.f;
    render.min_alpha = 0.f;
    render.min_transmittance = 0.f;
    options.grid_size = 5;
    options.drift_size = 3;
    options.ray_samples = 16;
    options.lattice_stride = 4;
    options.per_gaussian = true;
    grid.size = 5;
    for (int i = 0; i < 3; ++i) grid.origin[i] = -1.5f, grid.extent[i] = 3.f;
    grid.scale = 0.5f;
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    grid.raw.resize(grid.num_nodes());
    for (float& x : grid.raw) x = 2.f * u(rng) - 1.f;
    grid.airlight[0] = 0.8f, grid.airlight[1] = 0.7f, grid.airlight[2] = 0.6f;
    view = InitialMediumView(options);
    for (float& x : view.drift) x = u(rng) - 0.5f;
    view.log_exposure = 0.1f;
    for (int i = 0; i < count; ++i) {
      const float z = 0.2f + 1.f * u(rng);  // world z: camera depth 1.2 ... 2.2
      means.insert(means.end(), {(u(rng) - 0.5f) * 0.8f * (z + 1), (u(rng) - 0.5f) * 0.6f * (z + 1), z});
      for (int a = 0; a < 3; ++a) log_scales.push_back(-2.f + 0.5f * u(rng));
      quats.insert(quats.end(), {1.f, 0.2f * u(rng), 0.2f * u(rng), 0.2f * u(rng)});
      logits.push_back(-1.f + 2.f * u(rng));
      for (int c = 0; c < 3; ++c) sh.push_back(1.2f * (u(rng) - 0.5f));
    }
    const size_t n = pixels();
    for (size_t i = 0; i < 3 * n; ++i) w_smoky.push_back(u(rng) - 0.5f), w_clean.push_back(u(rng) - 0.5f);
    for (size_t i = 0; i < n; ++i) w_depth.push_back(0.1f * (u(rng) - 0.5f)), w_t.push_back(u(rng) - 0.5f);
  }
  size_t pixels() const { return size_t(camera.width) * camera.height; }
  GaussianParams Params() const {
    GaussianParams p;
    p.count = logits.size();
    p.means = means.data();
    p.log_scales = log_scales.data();
    p.quats = quats.data();
    p.opacity_logits = logits.data();
    p.sh = sh.data();
    p.sh_stride = 1;
    return p;
  }
  // Forward: the clean render in ctx, the smoky image and transmission.
  void Forward(RasterContext& ctx, MediumWorkspace& ws, std::vector<float>& smoky, std::vector<float>& t) const {
    Render(Params(), camera, render, ctx);
    smoky.assign(pixels() * 3, 0.f);
    t.assign(pixels(), 0.f);
    MediumGaussianForward(camera, grid, view, options, ws, ctx, smoky.data(), t.data());
  }
  double Loss() const {
    RasterContext ctx;
    MediumWorkspace ws;
    std::vector<float> smoky, t;
    Forward(ctx, ws, smoky, t);
    double l = 0;
    for (size_t i = 0; i < smoky.size(); ++i) l += double(w_smoky[i]) * smoky[i] + double(w_clean[i]) * ctx.rgb[i];
    for (size_t i = 0; i < t.size(); ++i) l += double(w_t[i]) * t[i] + double(w_depth[i]) * ctx.depth[i];
    return l;
  }
  void Gradients(GaussianGrads& gg, MediumGrads& mg) const {
    RasterContext ctx;
    MediumWorkspace ws;
    std::vector<float> smoky, t, extra;
    Forward(ctx, ws, smoky, t);
    std::vector<float> d_depth(w_depth);
    MediumGaussianBackward(camera, grid, view, options, ws, ctx, t.data(), w_smoky.data(), w_t.data(), d_depth.data(),
                           extra, mg);
    BackwardOptions bo;
    bo.camera_grad = false;
    bo.extra_screen_grads = &extra;
    Backward(Params(), camera, render, ctx, {w_clean.data(), nullptr, d_depth.data()}, gg, bo);
  }
};

// The lattice and the depth tables are piecewise linear: a difference quotient that
// straddles a kink is skipped (it disagrees with one of twice the step).
int CheckSmooth(double analytic, const std::function<double()>& loss, float& x, float eps, const std::string& what) {
  const double fine = Central(loss, x, eps), coarse = Central(loss, x, 2 * eps);
  if (std::abs(fine - coarse) > 1e-2 * std::abs(fine) + 2e-3) return 0;
  // Tighter than ExpectGradNear: the medium's share of a position gradient (its
  // transmission moving with the Gaussian) is ~1 % of it here.
  EXPECT_NEAR(analytic, fine, 1e-3 + 2e-3 * std::abs(fine)) << what;
  return 1;
}

// Two media: a random one, and a steep one (dense, rising fast along x and y) where a
// Gaussian's transmission changes visibly as it moves across the image.
class MediumGaussianGradients : public ::testing::TestWithParam<bool> {};

TEST_P(MediumGaussianGradients, MatchCentralDifferences) {
  Problem p;
  if (GetParam()) {
    p.grid.scale = 2.f;
    for (int z = 0; z < 5; ++z)
      for (int y = 0; y < 5; ++y)
        for (int x = 0; x < 5; ++x) p.grid.raw[(z * 5 + y) * 5 + x] = -2.5f + 1.2f * x + 0.6f * y;
  }
  GaussianGrads gg;
  MediumGrads mg;
  p.Gradients(gg, mg);
  const auto loss = [&] { return p.Loss(); };
  ASSERT_EQ(mg.raw.size(), p.grid.raw.size());
  int nonzero = 0;
  for (size_t i = 0; i < p.grid.raw.size(); ++i) {
    ExpectGradNear(mg.raw[i], Central(loss, p.grid.raw[i], 1e-2f), "raw node " + std::to_string(i));
    nonzero += std::abs(mg.raw[i]) > 1e-3;
  }
  EXPECT_GT(nonzero, 20);
  for (size_t i = 0; i < p.view.drift.size(); ++i) {
    ExpectGradNear(mg.drift[i], Central(loss, p.view.drift[i], 1e-2f), "drift node " + std::to_string(i));
  }
  for (int c = 0; c < 3; ++c) {
    ExpectGradNear(mg.airlight[c], Central(loss, p.grid.airlight[c], 1e-2f), "airlight " + std::to_string(c));
  }
  ExpectGradNear(mg.log_exposure, Central(loss, p.view.log_exposure, 1e-2f), "log exposure");
  for (size_t i = 0; i < p.sh.size(); ++i) {
    ExpectGradNear(gg.sh[i], Central(loss, p.sh[i], 1e-2f), "sh " + std::to_string(i));
  }
  for (size_t i = 0; i < p.logits.size(); ++i) {
    ExpectGradNear(gg.opacity_logits[i], Central(loss, p.logits[i], 1e-2f), "logit " + std::to_string(i));
  }
  // Positions and scales move the centres across the lattice and the tables' segments.
  int checked = 0;
  for (size_t i = 0; i < p.means.size(); ++i) {
    checked += CheckSmooth(gg.means[i], loss, p.means[i], 2e-3f, "mean " + std::to_string(i));
  }
  for (size_t i = 0; i < p.log_scales.size(); ++i) {
    checked += CheckSmooth(gg.log_scales[i], loss, p.log_scales[i], 2e-3f, "log scale " + std::to_string(i));
  }
  EXPECT_GT(checked, 30);
}

INSTANTIATE_TEST_SUITE_P(Media, MediumGaussianGradients, ::testing::Values(false, true));

TEST(MediumGaussianChain, TheMediumMovesTheGaussiansGradients) {
  // The smoky image's share reaches the Gaussians through the extra screen gradients: the
  // same loss without it differs (the test above would not notice a dropped term whose
  // finite difference was also dropped).
  Problem p;
  GaussianGrads with;
  MediumGrads mg;
  p.Gradients(with, mg);
  RasterContext ctx;
  Render(p.Params(), p.camera, p.render, ctx);
  GaussianGrads without;
  BackwardOptions bo;
  bo.camera_grad = false;
  std::vector<float> d_depth(p.w_depth);
  Backward(p.Params(), p.camera, p.render, ctx, {p.w_clean.data(), nullptr, d_depth.data()}, without, bo);
  double diff = 0;
  for (size_t i = 0; i < with.sh.size(); ++i) diff += std::abs(with.sh[i] - without.sh[i]);
  EXPECT_GT(diff, 1e-2);
}

TEST(MediumGaussianChain, IdenticalForAnyThreadCount) {
  Problem p(40);
  GaussianGrads g1, g2;
  MediumGrads m1, m2;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    p.Gradients(g1, m1);
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    p.Gradients(g2, m2);
  }
  EXPECT_EQ(g1.means, g2.means);
  EXPECT_EQ(g1.sh, g2.sh);
  EXPECT_EQ(m1.raw, m2.raw);
  EXPECT_EQ(m1.drift, m2.drift);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(m1.airlight[c], m2.airlight[c]);
}

TEST(MediumGaussianForm, NoSmokeLeavesTheCleanRender) {
  Problem p;
  for (float& x : p.grid.raw) x = -40.f;  // softplus ~ 4e-18: no smoke
  p.view.drift.clear();
  p.view.drift_size = 0;
  p.options.drift_size = 0;
  RasterContext ctx;
  MediumWorkspace ws;
  std::vector<float> smoky, t;
  p.Forward(ctx, ws, smoky, t);
  for (size_t i = 0; i < smoky.size(); ++i) ASSERT_NEAR(smoky[i], ctx.rgb[i], 1e-6f) << i;
}

TEST(MediumGaussianForm, AgreesWithTheSurfaceFormOnAnOpaqueWall) {
  // A wall of overlapping opaque Gaussians at one depth behind a homogeneous medium: each
  // Gaussian and each pixel see the same optical depth to within the ray's obliquity, so
  // the two forms agree closely; in front of the wall nothing else is drawn.
  Problem p(0);
  for (float& x : p.grid.raw) x = 0.3f;
  p.view.drift.clear();
  p.view.drift_size = 0;
  p.options.drift_size = 0;
  p.options.lattice_stride = 1;
  p.options.ray_samples = 64;
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int gy = -9; gy <= 9; ++gy) {
    for (int gx = -11; gx <= 11; ++gx) {
      p.means.insert(p.means.end(), {0.12f * gx, 0.12f * gy, 1.f});
      p.log_scales.insert(p.log_scales.end(), {std::log(0.08f), std::log(0.08f), std::log(0.01f)});
      p.quats.insert(p.quats.end(), {1.f, 0.f, 0.f, 0.f});
      p.logits.push_back(6.f);
      for (int c = 0; c < 3; ++c) p.sh.push_back(u(rng) - 0.5f);
    }
  }
  p.render = RenderOptions{};
  p.render.sh_degree = 0;
  RasterContext ctx;
  MediumWorkspace ws;
  std::vector<float> smoky, t;
  p.Forward(ctx, ws, smoky, t);
  MediumOptions surface = p.options;
  surface.per_gaussian = false;
  MediumWorkspace ws2;
  std::vector<float> composite(p.pixels() * 3), t2(p.pixels());
  MediumCompositeForward(ctx.rgb.data(), ctx.depth.data(), p.camera, p.grid, p.view, surface, ws2, composite.data(),
                         t2.data());
  for (float a : ctx.alpha) ASSERT_GT(a, 0.99f);  // the wall covers the view
  double max_diff = 0, mean_veil = 0;
  for (size_t i = 0; i < smoky.size(); ++i) {
    max_diff = std::max(max_diff, double(std::abs(smoky[i] - composite[i])));
    mean_veil += std::abs(smoky[i] - ctx.rgb[i]) / double(smoky.size());
  }
  EXPECT_GT(mean_veil, 0.05);  // the medium is there
  EXPECT_LT(max_diff, 0.01);
  EXPECT_EQ(t, t2);  // the same transmission map
}

TEST(MediumGaussianForm, RefusesTheRadianceComposite) {
  MediumOptions o;
  o.per_gaussian = true;
  o.linearize = 2.2f;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.per_gaussian");
}

}  // namespace
}  // namespace smokegs::splat
