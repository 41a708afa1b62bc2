// The 3D smoke medium (issue 17): optical depth against closed forms, the composite's
// analytic gradients against central differences, thread-count independence, and the
// medium file's round trip and errors.
#include <tbb/global_control.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "fuzz/medium_fuzz_composite.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/splat/medium.h"
#include "splat/central_difference.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

Camera TestCamera(int w, int h) {
  Camera c;
  c.width = w;
  c.height = h;
  c.fx = c.fy = 0.9f * w;
  c.cx = 0.5f * w;
  c.cy = 0.5f * h;
  // A slightly rotated camera at (0.1, -0.2, -1) looking down +z.
  const float a = 0.1f, ca = std::cos(a), sa = std::sin(a);
  const float R[9] = {ca, 0, -sa, 0, 1, 0, sa, 0, ca};
  std::copy(std::begin(R), std::end(R), c.R);
  const float centre[3] = {0.1f, -0.2f, -1.f};
  for (int i = 0; i < 3; ++i) c.t[i] = -(R[3 * i] * centre[0] + R[3 * i + 1] * centre[1] + R[3 * i + 2] * centre[2]);
  return c;
}

MediumGrid BoxGrid(int n, float raw_value) {
  MediumGrid g;
  g.size = n;
  for (int i = 0; i < 3; ++i) {
    g.origin[i] = -1.5f;
    g.extent[i] = 3.f;
  }
  g.scale = 0.4f;
  g.raw.assign(g.num_nodes(), raw_value);
  return g;
}

struct Problem {
  Camera camera = TestCamera(23, 17);
  MediumGrid grid = BoxGrid(5, 0.f);
  MediumView view;
  MediumOptions options;
  std::vector<float> clean, depth, r, s;  // r, s: random loss weights on composite / T
  Problem() {
    options.grid_size = 5;
    options.drift_size = 3;
    options.ray_samples = 12;
    options.lattice_stride = 4;
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    for (float& x : grid.raw) x = 2.f * u(rng) - 1.f;
    grid.airlight[0] = 0.8f;
    grid.airlight[1] = 0.7f;
    grid.airlight[2] = 0.6f;
    view = InitialMediumView(options);
    for (float& x : view.drift) x = u(rng) - 0.5f;
    view.log_exposure = 0.1f;
    const size_t n = size_t(camera.width) * camera.height;
    for (size_t i = 0; i < n * 3; ++i) {
      clean.push_back(0.1f + 0.8f * u(rng));
      r.push_back(u(rng) - 0.5f);
    }
    for (size_t i = 0; i < n; ++i) {
      // Some pixels hit nothing (depth 0); a few lie beyond the box's far side.
      depth.push_back(i % 17 == 3 ? 0.f : (i % 29 == 5 ? 9.f : 0.6f + 2.f * u(rng)));
      s.push_back(u(rng) - 0.5f);
    }
  }
  size_t pixels() const { return size_t(camera.width) * camera.height; }
  double Loss() const {
    MediumWorkspace ws;
    std::vector<float> comp(pixels() * 3), t(pixels());
    MediumCompositeForward(clean.data(), depth.data(), camera, grid, view, options, ws, comp.data(), t.data());
    double l = 0;
    for (size_t i = 0; i < comp.size(); ++i) l += double(r[i]) * comp[i];
    for (size_t i = 0; i < t.size(); ++i) l += double(s[i]) * t[i];
    return l;
  }
  void Gradients(std::vector<float>& d_clean, std::vector<float>& d_depth, MediumGrads& g) const {
    MediumWorkspace ws;
    std::vector<float> comp(pixels() * 3), t(pixels());
    MediumCompositeForward(clean.data(), depth.data(), camera, grid, view, options, ws, comp.data(), t.data());
    d_clean.assign(pixels() * 3, 0.f);
    d_depth.assign(pixels(), 0.f);
    MediumCompositeBackward(clean.data(), depth.data(), camera, grid, view, options, ws, t.data(), r.data(), s.data(),
                            d_clean.data(), d_depth.data(), g);
  }
};

TEST(MediumOpticalDepth, HomogeneousMediumMatchesClosedForm) {
  // Constant sigma inside a box that holds the whole ray: T = exp(-sigma z |d|) at every
  // pixel, whatever the lattice stride (the table is exact for a constant field).
  const Camera camera = TestCamera(20, 14);
  MediumGrid grid = BoxGrid(4, 0.3f);
  for (int i = 0; i < 3; ++i) {
    grid.origin[i] = -10.f;
    grid.extent[i] = 20.f;
  }
  const float sigma = grid.scale * std::log1p(std::exp(0.3f));
  const size_t n = size_t(camera.width) * camera.height;
  std::vector<float> clean(n * 3, 0.2f), depth(n), comp(n * 3), t(n);
  for (size_t i = 0; i < n; ++i) depth[i] = 0.5f + 0.01f * float(i % 97);
  // Stride 1 marches every pixel's own ray; stride 3 interpolates |d| bilinearly between
  // lattice rays: a second-order error, < 1 % of the optical depth for this 20 px wide
  // camera whose pixels span 3 degrees each (negligible at real focal lengths).
  for (const auto& [stride, tolerance] : {std::pair{1, 1e-5f}, std::pair{3, 3e-3f}}) {
    MediumOptions o;
    o.grid_size = 4;
    o.lattice_stride = stride;
    o.ray_samples = 7;
    MediumWorkspace ws;
    MediumCompositeForward(clean.data(), depth.data(), camera, grid, MediumView{}, o, ws, comp.data(), t.data());
    for (int y = 0; y < camera.height; ++y) {
      for (int x = 0; x < camera.width; ++x) {
        const size_t i = size_t(y) * camera.width + x;
        const float dx = (x + 0.5f - camera.cx) / camera.fx, dy = (y + 0.5f - camera.cy) / camera.fy;
        const float length = std::sqrt(dx * dx + dy * dy + 1.f);
        EXPECT_NEAR(t[i], std::exp(-sigma * depth[i] * length), tolerance) << x << "," << y << " stride " << stride;
        EXPECT_NEAR(comp[i * 3], 0.2f * t[i] + grid.airlight[0] * (1 - t[i]), 1e-6);
      }
    }
  }
}

TEST(MediumOpticalDepth, NoSmokeOutsideTheBoxOrWhereNothingWasHit) {
  const Camera camera = TestCamera(8, 8);
  MediumGrid grid = BoxGrid(3, 1.f);  // the box is [-1.5, 1.5]^3; the camera sits at z = -1
  MediumOptions o;
  o.grid_size = 3;
  o.lattice_stride = 1;
  o.ray_samples = 400;
  const size_t n = 64;
  std::vector<float> clean(n * 3, 0.5f), near(n, 2.f), far(n, 40.f), none(n, 0.f), comp(n * 3), t_near(n), t_far(n),
      t_none(n);
  MediumWorkspace ws;
  MediumCompositeForward(clean.data(), near.data(), camera, grid, MediumView{}, o, ws, comp.data(), t_near.data());
  MediumCompositeForward(clean.data(), far.data(), camera, grid, MediumView{}, o, ws, comp.data(), t_far.data());
  MediumCompositeForward(clean.data(), none.data(), camera, grid, MediumView{}, o, ws, comp.data(), t_none.data());
  const float sigma = grid.scale * std::log1p(std::exp(1.f));
  // The central pixels' rays leave the box after about 2.5 units of z: a surface at z = 40
  // is seen through only that much smoke, and a pixel that hit nothing through none.
  const size_t centre = 4 * 8 + 4;
  EXPECT_NEAR(t_far[centre], std::exp(-sigma * 2.5f * 1.005f), 0.02f);
  EXPECT_LT(t_far[centre], t_near[centre]);
  for (float t : t_none) EXPECT_EQ(t, 1.f);
}

// A random airlight field over the box (log multipliers within +-0.4).
void AddAirlightField(MediumGrid& grid, int size) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(-0.4f, 0.4f);
  grid.airlight_field_size = size;
  grid.airlight_field.resize(grid.num_field_values());
  for (float& f : grid.airlight_field) f = u(rng);
}

// (linearize, airlight field): linearize 1 (the composite in encoded values) and 2.2 (in
// radiance), with one airlight or a 3^3 field.
class MediumCompositeGradients : public ::testing::TestWithParam<std::tuple<float, bool>> {
 protected:
  Problem MakeProblem() const {
    Problem p;
    p.options.linearize = std::get<0>(GetParam());
    if (std::get<1>(GetParam())) AddAirlightField(p.grid, 3);
    return p;
  }
};

TEST_P(MediumCompositeGradients, MatchCentralDifferences) {
  Problem p = MakeProblem();
  std::vector<float> d_clean, d_depth;
  MediumGrads g;
  p.Gradients(d_clean, d_depth, g);
  const auto loss = [&] { return p.Loss(); };
  ASSERT_EQ(g.raw.size(), p.grid.raw.size());
  for (size_t i = 0; i < p.grid.raw.size(); ++i) {
    ExpectGradNear(g.raw[i], Central(loss, p.grid.raw[i], 1e-2f), "raw node " + std::to_string(i));
  }
  ASSERT_EQ(g.drift.size(), p.view.drift.size());
  for (size_t i = 0; i < p.view.drift.size(); ++i) {
    ExpectGradNear(g.drift[i], Central(loss, p.view.drift[i], 1e-2f), "drift node " + std::to_string(i));
  }
  for (int c = 0; c < 3; ++c) {
    ExpectGradNear(g.airlight[c], Central(loss, p.grid.airlight[c], 1e-2f), "airlight " + std::to_string(c));
  }
  ExpectGradNear(g.log_exposure, Central(loss, p.view.log_exposure, 1e-2f), "log exposure");
  ASSERT_EQ(g.airlight_field.size(), p.grid.airlight_field.size());
  for (size_t i = 0; i < p.grid.airlight_field.size(); ++i) {
    ExpectGradNear(g.airlight_field[i], Central(loss, p.grid.airlight_field[i], 1e-2f),
                   "airlight field " + std::to_string(i));
  }
  for (size_t i = 0; i < p.pixels(); i += 7) {
    ExpectGradNear(d_clean[i * 3 + 1], Central(loss, p.clean[i * 3 + 1], 1e-2f), "clean " + std::to_string(i));
  }
  // Depth: the table is piecewise linear in z; differences stay inside one segment.
  int checked = 0, nonzero = 0;
  for (size_t i = 0; i < p.pixels(); i += 3) {
    if (p.depth[i] == 0.f) {
      EXPECT_EQ(d_depth[i], 0.f);
      continue;
    }
    const double numeric = Central(loss, p.depth[i], 1e-4f);
    const double coarse = Central(loss, p.depth[i], 3e-4f);
    if (std::abs(numeric - coarse) > 1e-2 * std::abs(numeric) + 1e-4) continue;  // a segment boundary
    ExpectGradNear(d_depth[i], numeric, "depth " + std::to_string(i));
    ++checked;
    nonzero += std::abs(d_depth[i]) > 1e-4f;
  }
  EXPECT_GT(checked, 50);
  EXPECT_GT(nonzero, 30);
}

TEST_P(MediumCompositeGradients, IdenticalForAnyThreadCount) {
  Problem p = MakeProblem();
  std::vector<float> clean1, depth1, clean2, depth2;
  MediumGrads g1, g2;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    p.Gradients(clean1, depth1, g1);
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    p.Gradients(clean2, depth2, g2);
  }
  EXPECT_EQ(clean1, clean2);
  EXPECT_EQ(depth1, depth2);
  EXPECT_EQ(g1.raw, g2.raw);
  EXPECT_EQ(g1.drift, g2.drift);
  EXPECT_EQ(g1.log_exposure, g2.log_exposure);
  EXPECT_EQ(g1.airlight_field, g2.airlight_field);
}

INSTANTIATE_TEST_SUITE_P(EncodingsAndFields, MediumCompositeGradients,
                         ::testing::Combine(::testing::Values(1.f, 2.2f), ::testing::Bool()));

TEST(MediumAirlightField, ZeroFieldIsTheOneAirlightAndAFieldVariesTheVeilInSpace) {
  Problem p;
  MediumWorkspace ws;
  std::vector<float> plain(p.pixels() * 3), zero(p.pixels() * 3), varied(p.pixels() * 3), t(p.pixels());
  MediumCompositeForward(p.clean.data(), p.depth.data(), p.camera, p.grid, p.view, p.options, ws, plain.data(),
                         t.data());
  MediumGrid g = p.grid;
  g.airlight_field_size = 4;
  g.airlight_field.assign(g.num_field_values(), 0.f);
  MediumCompositeForward(p.clean.data(), p.depth.data(), p.camera, g, p.view, p.options, ws, zero.data(), t.data());
  EXPECT_EQ(zero, plain);  // bit-identical: every multiplier is exp(0) = 1
  // log multiplier = 0.3 * (world x of the node): the veil's red grows to the right of the
  // image by the field's factor at each pixel's ray midpoint.
  for (int z = 0; z < 4; ++z)
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 4; ++x) {
        const float wx = g.origin[0] + g.extent[0] * float(x) / 3.f;
        g.airlight_field[((size_t(z) * 4 + y) * 4 + x) * 3 + 0] = 0.3f * wx;
      }
  MediumCompositeForward(p.clean.data(), p.depth.data(), p.camera, g, p.view, p.options, ws, varied.data(), t.data());
  const float e = std::exp(p.view.log_exposure);
  int checked = 0;
  for (int y = 0; y < p.camera.height; ++y) {
    for (int x = 0; x < p.camera.width; ++x) {
      const size_t i = size_t(y) * p.camera.width + x;
      if (p.depth[i] == 0.f || t[i] > 0.95f) continue;
      // The midpoint of the pixel's ray (the camera looks down +z with a small rotation).
      const Camera& c = p.camera;
      const float dc[3] = {(x + 0.5f - c.cx) / c.fx, (y + 0.5f - c.cy) / c.fy, 1.f};
      float centre[3], dir[3];
      for (int a = 0; a < 3; ++a) {
        centre[a] = -(c.R[a] * c.t[0] + c.R[3 + a] * c.t[1] + c.R[6 + a] * c.t[2]);
        dir[a] = c.R[a] * dc[0] + c.R[3 + a] * dc[1] + c.R[6 + a] * dc[2];
      }
      const float mid_x = std::clamp(centre[0] + 0.5f * p.depth[i] * dir[0], g.origin[0], g.origin[0] + g.extent[0]);
      const float expected = p.clean[i * 3] * t[i] + p.grid.airlight[0] * e * std::exp(0.3f * mid_x) * (1 - t[i]);
      ASSERT_NEAR(varied[i * 3], expected, 1e-5f) << x << "," << y;
      EXPECT_EQ(varied[i * 3 + 1], plain[i * 3 + 1]);  // the other channels keep the one airlight
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

TEST(MediumAirlightField, PenaltyGradientAndOptionChecks) {
  MediumGrid g = BoxGrid(4, 0.f);
  AddAirlightField(g, 3);
  std::vector<double> d(g.airlight_field.size(), 0.0);
  MediumAirlightFieldPenalty(g, 0.5f, d);
  const auto penalty = [&] {
    std::vector<double> scratch(g.airlight_field.size(), 0.0);
    return MediumAirlightFieldPenalty(g, 0.5f, scratch);
  };
  for (size_t i = 0; i < d.size(); i += 4) EXPECT_NEAR(d[i], Central(penalty, g.airlight_field[i], 1e-2f), 1e-6) << i;
  MediumOptions o;
  o.airlight_field_size = 1;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.airlight_field_size");
  o.airlight_field_size = 4;
  o.per_gaussian = true;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.airlight_field_size", "per_gaussian");
  o.per_gaussian = false;
  EXPECT_NO_THROW(o.Check());
  const MediumGrid initial = InitialMedium({TestCamera(10, 10)}, {0.f, 0.f, 1.f, 0.5f, 0.2f, 1.5f}, o);
  EXPECT_EQ(initial.airlight_field, std::vector<float>(4 * 4 * 4 * 3, 0.f));
  EXPECT_TRUE(ComputeAirlightFieldStats(BoxGrid(4, 0.f)).layer_mean.empty());  // no field
}

TEST(MediumAirlightField, StatsGiveTheRangeAndTheHeightProfile) {
  MediumGrid g = BoxGrid(4, 0.f);
  g.airlight_field_size = 2;
  // Bottom layer (z = 0): log 0.8 in every channel; top layer: log 1.25, except one blue node.
  for (int z = 0; z < 2; ++z)
    for (int node = 0; node < 4; ++node)
      for (int c = 0; c < 3; ++c) g.airlight_field.push_back(std::log(z ? 1.25f : 0.8f));
  g.airlight_field.back() = std::log(1.5f);
  const AirlightFieldStats s = ComputeAirlightFieldStats(g);
  ASSERT_EQ(s.layer_mean.size(), 2u);
  EXPECT_NEAR(s.layer_mean[0], 0.8, 1e-6);
  EXPECT_NEAR(s.layer_mean[1], 1.25 + 0.25 / 12, 1e-6);
  EXPECT_NEAR(s.min[0], 0.8, 1e-6);
  EXPECT_NEAR(s.max[0], 1.25, 1e-6);
  EXPECT_NEAR(s.max[2], 1.5, 1e-6);
}

TEST(MediumComposite, LinearizeAddsTheSmokeInRadiance) {
  Problem p;
  p.options.linearize = 2.2f;
  MediumWorkspace ws;
  std::vector<float> comp(p.pixels() * 3), t(p.pixels());
  MediumCompositeForward(p.clean.data(), p.depth.data(), p.camera, p.grid, p.view, p.options, ws, comp.data(),
                         t.data());
  const float e = std::exp(p.view.log_exposure);
  int smoky = 0;
  for (size_t i = 0; i < p.pixels(); ++i) {
    smoky += t[i] < 0.9f;
    for (int c = 0; c < 3; ++c) {
      const float radiance = std::pow(p.clean[i * 3 + c], 2.2f) * t[i] + p.grid.airlight[c] * e * (1 - t[i]);
      ASSERT_NEAR(comp[i * 3 + c], std::pow(radiance, 1 / 2.2f), 1e-5f) << i;
    }
  }
  EXPECT_GT(smoky, 100);
  // The initial airlight is given in the frames' encoding.
  MediumOptions o;
  o.linearize = 2.2f;
  o.init_airlight = 0.8f;
  const MediumGrid g = InitialMedium({p.camera}, {0.f, 0.f, 1.f, 0.5f, 0.2f, 1.5f}, o);
  EXPECT_NEAR(g.airlight[1], std::pow(0.8f, 2.2f), 1e-6f);
}

TEST(MediumRegularisers, GradientsMatchCentralDifferences) {
  Problem p;
  std::vector<double> d_raw(p.grid.raw.size(), 0.0), d_drift(p.view.drift.size(), 0.0), unused;
  MediumSmoothness(p.grid, 0.3f, d_raw);
  MediumDriftPenalty(p.view, 0.2f, d_drift);
  const auto smooth = [&] {
    std::vector<double> scratch(p.grid.raw.size(), 0.0);
    return MediumSmoothness(p.grid, 0.3f, scratch);
  };
  const auto drift = [&] {
    std::vector<double> scratch(p.view.drift.size(), 0.0);
    return MediumDriftPenalty(p.view, 0.2f, scratch);
  };
  for (size_t i = 0; i < d_raw.size(); i += 5) {
    EXPECT_NEAR(d_raw[i], Central(smooth, p.grid.raw[i], 1e-2f), 1e-5) << i;
  }
  for (size_t i = 0; i < d_drift.size(); ++i) {
    EXPECT_NEAR(d_drift[i], Central(drift, p.view.drift[i], 1e-2f), 1e-5) << i;
  }
  MediumGrid flat = BoxGrid(4, 0.7f);
  std::vector<double> d_flat(flat.raw.size(), 0.0);
  EXPECT_EQ(MediumSmoothness(flat, 1.f, d_flat), 0.0);
}

TEST(MediumInitial, BoxHoldsCamerasAndPointsAndStartsAtTheRequestedOpticalDepth) {
  const std::vector<Camera> cameras = {TestCamera(10, 10)};
  std::vector<float> points;
  for (int i = 0; i < 200; ++i) {
    points.insert(points.end(), {0.01f * float(i % 20), 0.5f, 3.f + 0.001f * float(i)});
  }
  MediumOptions o;
  o.grid_size = 8;
  o.init_optical_depth = 0.5f;
  const MediumGrid g = InitialMedium(cameras, points, o);
  EXPECT_LE(g.origin[2], -1.f);                // the camera centre's z
  EXPECT_GE(g.origin[2] + g.extent[2], 3.1f);  // the points' far end
  const MediumStats s = ComputeMediumStats(g);
  const float median_distance = std::sqrt(0.1f * 0.1f + 0.7f * 0.7f + 4.1f * 4.1f);
  EXPECT_NEAR(s.mean_sigma * median_distance, 0.5, 0.05);
  EXPECT_EQ(s.min_sigma, s.max_sigma);  // homogeneous start
}

TEST(MediumFileFormat, RoundTripsAndNamesTheFileOnBadInput) {
  test::TempDir dir("smokegs_medium");
  Problem p;
  MediumFile m;
  m.grid = p.grid;
  m.view_names = {"a.png", "b.png"};
  m.views = {p.view, InitialMediumView(p.options)};
  m.views[0].mean_optical_depth = 0.7f;
  WriteMediumFile(dir / "medium.bin", m);
  const MediumFile back = ReadMediumFile(dir / "medium.bin");
  EXPECT_EQ(back.grid.raw, m.grid.raw);
  EXPECT_EQ(back.grid.scale, m.grid.scale);
  EXPECT_EQ(back.view_names, m.view_names);
  EXPECT_EQ(back.views[0].drift, m.views[0].drift);
  EXPECT_EQ(back.views[0].log_exposure, m.views[0].log_exposure);
  EXPECT_EQ(back.views[0].mean_optical_depth, 0.7f);
  EXPECT_EQ(back.ViewFor("b.png").drift, m.views[1].drift);
  EXPECT_TRUE(back.ViewFor("test.png").drift.empty());

  const std::string bytes = ReadFileToString(dir / "medium.bin");
  for (size_t cut : {size_t(4), size_t(30), bytes.size() / 2, bytes.size() - 1}) {
    EXPECT_ERROR_CONTAINS(ParseMediumFile(std::string_view(bytes).substr(0, cut), dir / "medium.bin"), "medium.bin");
  }
  std::string nan_raw = bytes;
  const float nan = std::nanf("");
  std::memcpy(&nan_raw[8 + 4 + 4 * 10 + 8], &nan, 4);  // the first density node
  EXPECT_ERROR_CONTAINS(ParseMediumFile(nan_raw, dir / "medium.bin"), "medium.bin", "not finite");
  EXPECT_ERROR_CONTAINS(ParseMediumFile(bytes + "x", dir / "medium.bin"), "medium.bin", "trailing");

  // With an airlight field (format version 2); without one the file keeps version 1.
  EXPECT_EQ(bytes[7], '1');
  AddAirlightField(m.grid, 3);
  WriteMediumFile(dir / "field.bin", m);
  const MediumFile field = ReadMediumFile(dir / "field.bin");
  EXPECT_EQ(field.grid.airlight_field_size, 3);
  EXPECT_EQ(field.grid.airlight_field, m.grid.airlight_field);
  EXPECT_EQ(field.grid.raw, m.grid.raw);
  EXPECT_EQ(field.views[0].drift, m.views[0].drift);
  const std::string field_bytes = ReadFileToString(dir / "field.bin");
  EXPECT_EQ(field_bytes[7], '2');
  // Cut inside the field's values: magic, size, box, scale, airlight, the density vector
  // (count + values), the field's size and count, then 10 bytes of its values.
  const size_t field_values = 8 + 4 + 6 * 4 + 4 + 3 * 4 + 8 + 4 * m.grid.raw.size() + 4 + 8 + 10;
  EXPECT_ERROR_CONTAINS(ParseMediumFile(std::string_view(field_bytes).substr(0, field_values), dir / "field.bin"),
                        "field.bin", "airlight field");
}

TEST(MediumFuzzRegressions, EveryCommittedInputIsAnErrorOrAFiniteComposite) {
  // The fuzz target's seeds and the inputs it crashed on (tests/fuzz/regressions/medium_fuzz/:
  // a box so thin that the field lookup met 0 * inf; a grid size whose cube wrapped around
  // to the empty density vector's count).
  const std::filesystem::path fuzz = std::filesystem::path(SMOKEGS_SOURCE_DIR) / "tests" / "fuzz";
  size_t cases = 0;
  for (const char* dir : {"corpus/medium_fuzz", "regressions/medium_fuzz"}) {
    for (const auto& f : std::filesystem::directory_iterator(fuzz / dir)) {
      ++cases;
      const std::string bytes = ReadFileToString(f.path());
      fuzz::ParsedMediumComposite c;
      const std::string error =
          test::ErrorMessage([&] { c = fuzz::CompositeParsedMedium(ParseMediumFile(bytes, f.path())); });
      if (!error.empty()) continue;
      for (float x : c.transmission) EXPECT_TRUE(x >= 0.f && x <= 1.f) << f.path() << ": transmission " << x;
      for (float x : c.composite) EXPECT_TRUE(std::isfinite(x)) << f.path() << ": composite " << x;
    }
  }
  EXPECT_GE(cases, 3u);
}

TEST(MediumTransmissionAgreement, CorrelatesMapsByStemAndNamesBadFolders) {
  test::TempDir dir("smokegs_medium_t");
  std::filesystem::create_directories(dir / "fit" / "transmission");
  std::filesystem::create_directories(dir / "ref");
  FloatImage a(4, 3), b(4, 3);
  for (size_t i = 0; i < a.data.size(); ++i) {
    a.data[i] = 0.2f + 0.05f * float(i);
    b.data[i] = 0.1f + 0.1f * float(i);  // a linear function of a: correlation 1
  }
  WriteFloatTiff(dir / "fit" / "transmission" / "v1.tiff", a);
  WriteFloatTiff(dir / "ref" / "v1.tiff", b);
  WriteFloatTiff(dir / "fit" / "transmission" / "extra.tiff", a);  // no reference: skipped
  const TransmissionAgreement t = CompareTransmissionMaps(dir / "fit" / "transmission", dir / "ref");
  EXPECT_EQ(t.views, 1u);
  EXPECT_EQ(t.pixels, 12u);
  EXPECT_NEAR(t.correlation, 1.0, 1e-9);
  double mae = 0;
  for (size_t i = 0; i < a.data.size(); ++i) mae += std::abs(double(a.data[i]) - b.data[i]) / 12.0;
  EXPECT_NEAR(t.mean_abs_error, mae, 1e-7);
  WriteFloatTiff(dir / "ref" / "extra.tiff", FloatImage(5, 3));
  EXPECT_ERROR_CONTAINS(CompareTransmissionMaps(dir / "fit" / "transmission", dir / "ref"), "extra.tiff", "5x3");
  EXPECT_ERROR_CONTAINS(CompareTransmissionMaps(dir / "fit" / "transmission", dir / "none"), "none");
  EXPECT_ERROR_CONTAINS(CompareTransmissionMaps(dir / "ref", dir / "fit"), "no transmission map");
}

// A reference volume over the BoxGrid's box holding f(x) = a + b x + c z^2 (1 / world units).
ExtinctionVolume Reference(float a, float b, float c) {
  ExtinctionVolume v;
  v.spacing = 0.25f;
  v.nx = v.ny = v.nz = 13;  // -1.5 .. 1.5
  for (float& o : v.origin) o = -1.5f;
  for (int k = 0; k < v.nz; ++k) {
    for (int j = 0; j < v.ny; ++j) {
      for (int i = 0; i < v.nx; ++i) {
        const float x = v.origin[0] + v.spacing * i, z = v.origin[2] + v.spacing * k;
        v.values.push_back(a + b * x + c * z * z);
      }
    }
  }
  return v;
}

// The grid's raw values so that sigma at each node is f(node) of Reference(a, b, c).
void SetDensity(MediumGrid& g, float a, float b, float c) {
  const int n = g.size;
  for (int k = 0; k < n; ++k) {
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n; ++i) {
        const float x = g.origin[0] + g.extent[0] * i / float(n - 1), z = g.origin[2] + g.extent[2] * k / float(n - 1);
        const float u = (a + b * x + c * z * z) / g.scale;  // softplus(raw) = u
        g.raw[(size_t(k) * n + j) * n + i] = std::log(std::expm1(u));
      }
    }
  }
}

TEST(MediumDensityAgreement, ScoresTheStaticDensityAgainstAReferenceVolume) {
  const ExtinctionVolume truth = Reference(0.3f, 0.1f, 0.05f);
  float v = 0;
  const float inside[3] = {0.4f, -1.2f, 0.9f}, outside[3] = {0.4f, -1.6f, 0.9f};
  ASSERT_TRUE(truth.Sample(inside, &v));
  EXPECT_NEAR(v, 0.3f + 0.1f * 0.4f + 0.05f * 0.81f, 2e-3f);  // trilinear: exact in x, close in z^2
  EXPECT_FALSE(truth.Sample(outside, &v));

  MediumGrid g = BoxGrid(9, 0.f);
  SetDensity(g, 0.3f, 0.1f, 0.05f);
  DensityAgreement d = CompareMediumDensity(g, truth);
  EXPECT_EQ(d.nodes, g.num_nodes());
  EXPECT_NEAR(d.correlation, 1.0, 1e-4);
  EXPECT_NEAR(d.log_correlation, 1.0, 1e-3);
  EXPECT_NEAR(d.mean_fitted, d.mean_reference, 1e-3);
  EXPECT_EQ(d.profile_layers, 9);
  EXPECT_NEAR(d.profile_correlation, 1.0, 1e-4);

  // Half as dense everywhere: the same shape, half the mean.
  SetDensity(g, 0.15f, 0.05f, 0.025f);
  d = CompareMediumDensity(g, truth);
  EXPECT_NEAR(d.correlation, 1.0, 1e-4);
  EXPECT_NEAR(d.mean_fitted / d.mean_reference, 0.5, 1e-3);

  // Density that falls where the reference rises along x, and a flat height profile.
  SetDensity(g, 0.3f, -0.1f, 0.f);
  d = CompareMediumDensity(g, Reference(0.3f, 0.1f, 0.f));
  EXPECT_NEAR(d.correlation, -1.0, 1e-4);
  EXPECT_EQ(d.profile_correlation, 0.0);  // constant profiles: no correlation to speak of

  // A medium box beside the reference grid is an error, not a score of nothing.
  for (float& o : g.origin) o = 5.f;
  EXPECT_ERROR_CONTAINS(CompareMediumDensity(g, truth), "do not overlap");
}

TEST(MediumDensityAgreement, ReadsASceneVolumeAndNamesBadFiles) {
  test::TempDir dir("smokegs_extinction");
  const ExtinctionVolume truth = Reference(0.3f, 0.1f, 0.05f);
  FloatImage slices(truth.nx, truth.ny * truth.nz);
  slices.data = truth.values;
  std::filesystem::create_directories(dir / "smoke");
  WriteFloatTiff(dir / "smoke" / "extinction.tiff", slices);
  WriteFileAtomic(dir / "scene.json",
                  R"({"extinction": {"path": "smoke/extinction.tiff", "origin": [-1.5, -1.5, -1.5], "spacing": 0.25,
                      "size": [13, 13, 13]}})");
  const ExtinctionVolume back = ReadSceneExtinction(dir.path());
  EXPECT_EQ(back.values, truth.values);
  EXPECT_EQ(back.nx, 13);
  EXPECT_EQ(back.spacing, 0.25f);
  EXPECT_EQ(ReadSceneExtinction(dir / "scene.json").values, truth.values);

  WriteFileAtomic(dir / "scene.json",
                  R"({"extinction": {"path": "smoke/extinction.tiff", "origin": [-1.5, -1.5, -1.5], "spacing": 0.25,
                      "size": [13, 13, 12]}})");
  EXPECT_ERROR_CONTAINS(ReadSceneExtinction(dir.path()), "extinction.tiff", "13x156");
  WriteFileAtomic(dir / "scene.json", R"({"extinction": {"path": "smoke/extinction.tiff", "spacing": 0.25}})");
  EXPECT_ERROR_CONTAINS(ReadSceneExtinction(dir.path()), "scene.json", "malformed");
  WriteFileAtomic(dir / "scene.json", R"({"seed": 1})");
  EXPECT_ERROR_CONTAINS(ReadSceneExtinction(dir.path()), "scene.json", "no \"extinction\"");
  WriteFileAtomic(dir / "scene.json", "{");
  EXPECT_ERROR_CONTAINS(ReadSceneExtinction(dir.path()), "scene.json", "not valid JSON");
}

TEST(MediumDarkChannel, MeanOfBlockMinimaWithItsSubgradient) {
  // 5x3 image, tile 2: blocks of 2x2 (the last column and row clipped): 3 x 2 blocks.
  const int w = 5, h = 3;
  std::vector<float> rgb(size_t(w) * h * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = 0.3f + 0.01f * float((i * 7) % 23);
  rgb[(size_t(1) * w + 1) * 3 + 2] = 0.05f;  // block (0, 0)'s darkest: pixel (1, 1), blue
  std::vector<float> grad(rgb.size(), 0.f);
  const double value = DarkChannelLoss(rgb.data(), w, h, 2, 0.6f, grad.data());
  double expected = 0;
  for (int by = 0; by < 2; ++by) {
    for (int bx = 0; bx < 3; ++bx) {
      float m = INFINITY;
      for (int y = 2 * by; y < std::min(h, 2 * by + 2); ++y)
        for (int x = 2 * bx; x < std::min(w, 2 * bx + 2); ++x)
          for (int c = 0; c < 3; ++c) m = std::min(m, rgb[(size_t(y) * w + x) * 3 + c]);
      expected += m / 6.0;
    }
  }
  EXPECT_NEAR(value, 0.6 * expected, 1e-7);
  EXPECT_FLOAT_EQ(grad[(size_t(1) * w + 1) * 3 + 2], 0.1f);  // weight / blocks at the argmin
  int nonzero = 0;
  for (float g : grad) nonzero += g != 0.f;
  EXPECT_EQ(nonzero, 6);  // one element per block
  std::vector<float> none(rgb.size(), 0.f);
  EXPECT_EQ(DarkChannelLoss(rgb.data(), w, h, 2, 0.f, none.data()), 0.0);
}

TEST(MediumOpacityEntropy, GradientMatchesCentralDifferences) {
  std::vector<float> logits = {-3.f, -0.5f, 0.f, 0.7f, 4.f};
  std::vector<float> grad(logits.size(), 0.f);
  const double value = OpacityEntropy(logits, 0.4f, grad);
  EXPECT_GT(value, 0.0);
  for (size_t i = 0; i < logits.size(); ++i) {
    const auto f = [&] {
      std::vector<float> scratch(logits.size(), 0.f);
      return OpacityEntropy(logits, 0.4f, scratch);
    };
    EXPECT_NEAR(grad[i], Central(f, logits[i], 1e-3f), 1e-4) << i;
  }
  EXPECT_EQ(grad[2], 0.f);  // o = 1/2: the entropy's maximum
  EXPECT_LT(grad[3], 0.f);  // above 1/2: pushed toward opaque
}

TEST(MediumOptionsCheck, NamesTheOption) {
  MediumOptions o;
  o.grid_size = 1;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.grid_size");
  o = MediumOptions{};
  o.lattice_stride = 0;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.lattice_stride");
  o = MediumOptions{};
  o.linearize = 0.5f;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.linearize");
}

}  // namespace
}  // namespace smokegs::splat
