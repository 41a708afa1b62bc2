#include "smokegs/refine/photometric.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "smokegs/io/error.h"
#include "smokegs/splat/train_model.h"
#include "test_util.h"

namespace smokegs::refine {
namespace {

// A procedurally generated scene in front of a camera at the origin looking down +z: a
// textured back wall (z = 6) and a cloud of blobs between z = 2.5 and 5 (depth variation
// makes rotation and translation separable). SH degree 0, colours in [0.1, 0.85].
struct TestScene {
  splat::GaussianModel model;
  double extent = 0;  // bounding-box diagonal of the Gaussian means
};

TestScene MakeScene(uint64_t seed, float wall_jitter = 0.2f, int num_blobs = 600) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  TestScene s;
  s.model.max_sh_degree = 0;
  s.model.active_sh_degree = 0;
  auto add = [&](float x, float y, float z, float scale, float opacity) {
    s.model.means.insert(s.model.means.end(), {x, y, z});
    const float ls = std::log(scale);
    s.model.log_scales.insert(s.model.log_scales.end(), {ls, ls, ls});
    s.model.quats.insert(s.model.quats.end(), {1, 0, 0, 0});
    s.model.opacity_logits.push_back(splat::InverseSigmoid(opacity));
    for (int c = 0; c < 3; ++c) s.model.sh.push_back((0.1f + 0.75f * u(rng) - 0.5f) / splat::kShC0);
  };
  const int grid = 40;
  for (int i = 0; i < grid; ++i) {
    for (int j = 0; j < grid; ++j) {
      const float jx = wall_jitter > 0 ? u(rng) : 0.5f, jy = wall_jitter > 0 ? u(rng) : 0.5f;
      add(-4.5f + 9.f * (i + jx) / grid, -3.5f + 7.f * (j + jy) / grid, 6.f + wall_jitter * u(rng), 0.12f, 0.95f);
    }
  }
  for (int k = 0; k < num_blobs; ++k) {
    const float z = 2.5f + 2.5f * u(rng);
    add((u(rng) - 0.5f) * 1.2f * z, (u(rng) - 0.5f) * 0.9f * z, z, 0.04f + 0.06f * u(rng), 0.5f + 0.45f * u(rng));
  }
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e9), hi = -lo;
  for (size_t i = 0; i < s.model.size(); ++i) {
    const Eigen::Vector3d p(s.model.means[3 * i], s.model.means[3 * i + 1], s.model.means[3 * i + 2]);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  s.extent = (hi - lo).norm();
  return s;
}

View MakeView(int w, int h) {
  View v;
  v.name = "view_0.png";
  v.camera = {w, h, 0.9 * w, 0.9 * w, w / 2.0, h / 2.0};
  v.R = ExpSO3(Eigen::Vector3d(0.02, -0.03, 0.01));
  v.t = Eigen::Vector3d(0.1, -0.05, 0.2);
  return v;
}

RgbImage RenderTarget(const TestScene& scene, const View& view, const Exposure& exposure,
                      const splat::RenderOptions& options) {
  splat::RasterContext ctx;
  splat::RenderOptions ro = options;
  ro.sh_degree = 0;
  splat::Render(scene.model.Params(), splat::Camera::FromView(view), ro, ctx);
  RgbImage img(view.camera.width, view.camera.height);
  img.data = ctx.rgb;
  exposure.Apply(img.data.data(), img.num_pixels());
  for (float& v : img.data) v = std::clamp(v, 0.f, 1.f);
  return img;
}

// Rotation by `deg` about a random axis and a translation of `dist` in a random direction.
View Perturb(const View& v, double deg, double dist, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0, 1);
  const Eigen::Vector3d axis = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  const Eigen::Vector3d dir = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
  View p = v;
  p.R = ExpSO3(axis * deg * M_PI / 180.0) * v.R;
  const Eigen::Vector3d centre = v.Center() + dist * dir;
  p.t = -p.R * centre;
  return p;
}

double AngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

void RunRecovery(const std::string& jacobian, uint64_t seed) {
  const TestScene scene = MakeScene(seed);
  const View truth = MakeView(96, 72);
  const Exposure exposure{{0.85, 1.1, 1.2}, {0.04, -0.03, -0.05}};
  PhotometricRefineOptions options;
  options.jacobian = ParseEnum(RefineJacobians(), jacobian, "jacobian");
  const RgbImage target = RenderTarget(scene, truth, exposure, options.render);
  const View start = Perturb(truth, 1.0, 0.02 * scene.extent, seed + 10);
  ASSERT_NEAR(AngleDeg(start.R, truth.R), 1.0, 1e-9);

  const ViewRefinement r = RefineViewPhotometric(scene.model.Params(), start, target, options);
  const double rot_err = AngleDeg(r.R, truth.R);
  const double centre = (-r.R.transpose() * r.t - truth.Center()).norm() / scene.extent;
  double gain_err = 0, bias_err = 0;
  for (int c = 0; c < 3; ++c) {
    gain_err = std::max(gain_err, std::abs(r.exposure.gain[c] / exposure.gain[c] - 1));
    bias_err = std::max(bias_err, std::abs(r.exposure.bias[c] - exposure.bias[c]));
  }
  std::printf(
      "%s seed %llu: rotation error %.4f deg, centre error %.4f %% of extent, gain error "
      "%.2e, bias error %.2e, PSNR %.2f -> %.2f dB, cost %.3e -> %.3e, %d iterations, %d "
      "renders\n",
      jacobian.c_str(), (unsigned long long)seed, rot_err, 100 * centre, gain_err, bias_err, r.initial_psnr,
      r.final_psnr, r.initial_cost, r.final_cost, r.iterations, r.renders);
  EXPECT_LE(rot_err, 0.1);
  EXPECT_LE(centre, 0.002);
  EXPECT_LT(gain_err, 0.01);
  EXPECT_LT(bias_err, 1e-3);  // 1 % of the bias interval [-0.05, 0.05]
  EXPECT_GT(r.final_psnr, r.initial_psnr + 10);
  EXPECT_LT(r.final_cost, 0.1 * r.initial_cost);
}

TEST(Photometric, RecoversPoseAndExposureNumericJacobian) {
  RunRecovery("numeric", 1);
  RunRecovery("numeric", 2);
}

TEST(Photometric, RecoversPoseAndExposureAnalyticGradient) { RunRecovery("analytic", 1); }

// The analytic gradient of the robust cost (rasterizer backward + SO(3) left Jacobian +
// exposure) agrees with central differences of the cost, away from xi = 0 so the
// exponential-coordinate chain rule is exercised. The scene is a flat wall plus a few
// blobs on a regular grid: in the default scene overlapping Gaussians at nearly equal depth swap their
// compositing order under rotations about x/y, a true discontinuity that finite
// differences pick up (~10 % on those two components) and gradients cannot.
TEST(Photometric, AnalyticGradientMatchesFiniteDifferences) {
  const TestScene scene = MakeScene(5, 0.f, 40);
  const View truth = MakeView(48, 36);
  PhotometricRefineOptions options;
  // Smooth compositing so the cost is differentiable for finite differences.
  // (a far cutoff, no alpha threshold, no early termination).
  options.render.sigma_cutoff = 5.f;
  options.render.min_alpha = 0.f;
  options.render.min_transmittance = 0.f;
  const RgbImage target = RenderTarget(scene, truth, Exposure{{1.1, 0.9, 1.0}, {0.02, 0, -0.02}}, options.render);
  const View start = Perturb(truth, 0.5, 0.05, 3);
  const double x[12] = {0.004, -0.003, 0.002, 0.01, -0.02, 0.015, 1.02, 0.97, 1.0, 0.01, 0.0, -0.01};
  double g[12];
  PhotometricCost(scene.model.Params(), start, target, options, x, g);
  for (int k = 0; k < 12; ++k) {
    const double h = k < 6 ? 1e-4 : 1e-4;
    double xp[12], xm[12];
    std::copy_n(x, 12, xp);
    std::copy_n(x, 12, xm);
    xp[k] += h;
    xm[k] -= h;
    const double fd = (PhotometricCost(scene.model.Params(), start, target, options, xp, nullptr) -
                       PhotometricCost(scene.model.Params(), start, target, options, xm, nullptr)) /
                      (2 * h);
    EXPECT_NEAR(g[k], fd, 3e-3 * std::abs(fd) + 1e-3) << "parameter " << k;
  }
}

TEST(Photometric, ExpAndLeftJacobian) {
  const Eigen::Vector3d w(0.3, -0.2, 0.5), dw(1e-6, -2e-6, 1.5e-6);
  const Eigen::Matrix3d lhs = ExpSO3(w + dw);
  const Eigen::Matrix3d rhs = ExpSO3(LeftJacobianSO3(w) * dw) * ExpSO3(w);
  EXPECT_LT((lhs - rhs).norm(), 1e-11);
}

TEST(Photometric, BadInputIsAnError) {
  const TestScene scene = MakeScene(1);
  const View view = MakeView(48, 36);
  PhotometricRefineOptions options;
  EXPECT_ERROR_CONTAINS(RefineViewPhotometric(scene.model.Params(), view, RgbImage(), options), "view_0.png", "empty");
  EXPECT_THROW(RefineViewPhotometric(scene.model.Params(), view, RgbImage(40, 36, 0.5f), options), Error);
  EXPECT_THROW(RefineViewPhotometric(splat::GaussianParams{}, view, RgbImage(48, 36, 0.5f), options), Error);
  // A camera looking away from the scene: nothing to align against.
  View away = view;
  away.R = ExpSO3(Eigen::Vector3d(0, M_PI, 0));
  EXPECT_THROW(RefineViewPhotometric(scene.model.Params(), away, RgbImage(48, 36, 0.5f), options), Error);
  EXPECT_EQ(test::ErrorMessage([] { ParseEnum(RefineJacobians(), "symbolic", "--Refine.jacobian"); }),
            "--Refine.jacobian must be numeric or analytic, not 'symbolic'");
}

}  // namespace
}  // namespace smokegs::refine
