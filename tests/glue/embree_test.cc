#include "third_party_glue/embree/embree_scene.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "smokegs/io/error.h"

namespace smokegs::glue {
namespace {

// Unit quad in the plane z = `z`, x,y in [-1,1], facing +z.
uint32_t AddQuad(EmbreeScene& scene, float z) {
  return scene.AddTriangleMesh({{-1, -1, z}, {1, -1, z}, {1, 1, z}, {-1, 1, z}}, {{0, 1, 2}, {0, 2, 3}});
}

TEST(EmbreeScene, TriangleHitDistanceNormalAndIds) {
  EmbreeScene scene;
  const uint32_t a = AddQuad(scene, 0.f);
  const uint32_t b = AddQuad(scene, -2.f);
  scene.Commit();
  EXPECT_EQ(a, 0u);
  EXPECT_EQ(b, 1u);
  const Hit hit = scene.Intersect({{0.25f, 0.5f, 3.f}, {0.f, 0.f, -1.f}});
  ASSERT_TRUE(hit.valid());
  EXPECT_EQ(hit.geom_id, a);
  EXPECT_NEAR(hit.t, 3.f, 1e-6f);
  EXPECT_NEAR(hit.normal.z(), 1.f, 1e-6f);
  // tnear past the first quad reaches the second one.
  const Hit second = scene.Intersect({{0.25f, 0.5f, 3.f}, {0.f, 0.f, -1.f}, 3.5f});
  ASSERT_TRUE(second.valid());
  EXPECT_EQ(second.geom_id, b);
  EXPECT_NEAR(second.t, 5.f, 1e-5f);
  // Outside the quads: a miss.
  EXPECT_FALSE(scene.Intersect({{5.f, 0.f, 3.f}, {0.f, 0.f, -1.f}}).valid());
  // Unnormalised directions: t is in units of |direction|.
  EXPECT_NEAR(scene.Intersect({{0.f, 0.f, 3.f}, {0.f, 0.f, -2.f}}).t, 1.5f, 1e-6f);
}

TEST(EmbreeScene, SphereMatchesAnalyticHit) {
  EmbreeScene scene;
  scene.AddSpheres({{1.f, 2.f, 3.f}}, {0.5f});
  scene.Commit();
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-0.45f, 0.45f);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3f o(1.f + u(rng), 2.f + u(rng), -4.f);
    const Hit hit = scene.Intersect({o, {0.f, 0.f, 1.f}});
    const float dx = o.x() - 1.f, dy = o.y() - 2.f;
    const float r2 = dx * dx + dy * dy;
    if (r2 >= 0.25f) {
      EXPECT_FALSE(hit.valid());
      continue;
    }
    ASSERT_TRUE(hit.valid());
    const float expected = 7.f - std::sqrt(0.25f - r2);
    EXPECT_NEAR(hit.t, expected, 2e-5f);
    const Eigen::Vector3f p = o + hit.t * Eigen::Vector3f::UnitZ();
    const Eigen::Vector3f n = (p - Eigen::Vector3f(1, 2, 3)).normalized();
    EXPECT_GT(hit.normal.dot(n), 0.9999f);
    EXPECT_EQ(hit.prim_id, 0u);
  }
  // From inside: the far side.
  const Hit inside = scene.Intersect({{1.f, 2.f, 3.f}, {1.f, 0.f, 0.f}});
  ASSERT_TRUE(inside.valid());
  EXPECT_NEAR(inside.t, 0.5f, 1e-6f);
  EXPECT_GT(inside.normal.x(), 0.999f);
}

TEST(EmbreeScene, RotatedEllipsoidSurfaceAndNormal) {
  EmbreeScene scene;
  const Eigen::Quaternionf q(Eigen::AngleAxisf(0.7f, Eigen::Vector3f(1, 2, 3).normalized()));
  const Eigen::Vector3f c(0.3f, -0.2f, 0.1f), s(0.8f, 0.3f, 0.5f);
  scene.AddEllipsoids({Eigen::Vector3f(10, 10, 10), c}, {Eigen::Quaternionf::Identity(), q},
                      {Eigen::Vector3f(0.1f, 0.1f, 0.1f), s});
  scene.Commit();
  const Eigen::Matrix3f R = q.toRotationMatrix();
  std::mt19937 rng(3);
  std::normal_distribution<float> g;
  int hits = 0;
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3f o = c + 3.f * Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3f target = c + 0.4f * Eigen::Vector3f(g(rng), g(rng), g(rng));
    const Hit hit = scene.Intersect({o, target - o});
    if (!hit.valid()) continue;
    ++hits;
    EXPECT_EQ(hit.prim_id, 1u);
    const Eigen::Vector3f p = o + hit.t * (target - o);
    const Eigen::Vector3f local = s.cwiseInverse().asDiagonal() * R.transpose() * (p - c);
    EXPECT_NEAR(local.norm(), 1.f, 1e-4f);
    // Gradient of the implicit function = normal direction.
    const Eigen::Vector3f grad =
        (R * s.cwiseInverse().asDiagonal() * s.cwiseInverse().asDiagonal() * R.transpose() * (p - c)).normalized();
    EXPECT_GT(hit.normal.dot(grad), 0.9999f);
    EXPECT_LT(hit.normal.dot(target - o), 0.f);  // outward, facing the ray
  }
  EXPECT_GT(hits, 100);
}

// Gaussians are small and far away in their own unit-sphere frame, where the textbook
// discriminant cancels badly in float. Against a long-double solution of the same
// quadratic: clear hits and clear misses agree, and t is good to float precision.
TEST(EmbreeScene, SmallDistantEllipsoidsAreHitToFloatPrecision) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::normal_distribution<float> g;
  std::vector<double> errors;
  int clear_hits = 0, clear_misses = 0;
  for (int e = 0; e < 10; ++e) {
    const Eigen::Vector3f c(u(rng), u(rng), u(rng));
    const Eigen::Quaternionf q = Eigen::Quaternionf(g(rng), g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3f s(0.01f + 0.09f * u(rng), 0.01f + 0.09f * u(rng), 0.005f + 0.02f * u(rng));
    EmbreeScene scene;
    scene.AddEllipsoids({c}, {q}, {s});
    scene.Commit();
    const Eigen::Matrix3f R = q.toRotationMatrix();
    const Eigen::Matrix3d M = (s.cwiseInverse().asDiagonal() * R.transpose()).cast<double>();
    for (int i = 0; i < 300; ++i) {
      // From 2-12 m away, aimed at a point in or near the ellipsoid.
      const Eigen::Vector3f o = c + (2.f + 10.f * u(rng)) * Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
      const Eigen::Vector3f target = c + R * s.cwiseProduct(0.8f * Eigen::Vector3f(g(rng), g(rng), g(rng)));
      const Eigen::Vector3f d = target - o;
      const Hit hit = scene.Intersect({o, d});
      // |p + t q| = 1 via the perpendicular foot, in long double from the float inputs.
      const Eigen::Vector3d p = M * (o.cast<double>() - c.cast<double>()), qd = M * d.cast<double>();
      const long double a = qd.squaredNorm(), tc = -(long double)p.dot(qd) / a;
      long double f2 = 0;
      for (int k = 0; k < 3; ++k) f2 += std::pow((long double)p[k] + tc * qd[k], 2);
      const long double disc = 1 - f2;
      if (disc > 1e-3L) {
        ++clear_hits;
        ASSERT_TRUE(hit.valid());
        const double ref = double(tc - std::sqrt(disc / a));
        errors.push_back(std::abs(hit.t - ref) / ref);
      } else if (disc < -1e-3L) {
        ++clear_misses;
        EXPECT_FALSE(hit.valid());
      }
    }
  }
  ASSERT_GT(clear_hits, 1000);
  EXPECT_GT(clear_misses, 100);
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() / 2], 3e-7);  // median: a few ulp
  EXPECT_LT(errors.back(), 1e-5);              // worst, near-grazing: still fine
}

TEST(EmbreeScene, OcclusionRespectsInterval) {
  EmbreeScene scene;
  AddQuad(scene, 0.f);
  scene.AddSpheres({{0.f, 0.f, 2.f}}, {0.25f});
  scene.Commit();
  EXPECT_TRUE(scene.Occluded({{0.f, 0.f, 5.f}, {0.f, 0.f, -1.f}}));
  EXPECT_FALSE(scene.Occluded({{0.f, 0.f, 5.f}, {0.f, 0.f, -1.f}, 0.f, 2.5f}));  // stops short
  EXPECT_TRUE(scene.Occluded({{0.f, 0.f, 5.f}, {0.f, 0.f, -1.f}, 0.f, 3.0f}));   // sphere
  EXPECT_TRUE(scene.Occluded({{0.5f, 0.5f, 5.f}, {0.f, 0.f, -1.f}}));            // quad only
  EXPECT_FALSE(scene.Occluded({{0.5f, 0.5f, 5.f}, {0.f, 0.f, 1.f}}));
}

TEST(EmbreeScene, BatchesEqualSingleRaysForAnyThreadCount) {
  EmbreeScene scene;
  AddQuad(scene, 0.f);
  scene.AddSpheres({{0.f, 0.f, 0.5f}, {0.6f, 0.2f, 0.3f}}, {0.3f, 0.2f});
  scene.Commit();
  std::vector<Ray> rays;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      rays.push_back({{0.f, -2.f, 2.f}, {(x - 32) / 32.f, 2.f, (y - 48) / 32.f}});
    }
  }
  std::vector<Hit> batch(rays.size()), one_thread(rays.size());
  std::vector<uint8_t> occluded(rays.size());
  scene.Intersect(rays, batch);
  scene.Occluded(rays, occluded);
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    scene.Intersect(rays, one_thread);
  }
  for (size_t i = 0; i < rays.size(); ++i) {
    const Hit single = scene.Intersect(rays[i]);
    ASSERT_EQ(batch[i].geom_id, single.geom_id);
    ASSERT_EQ(batch[i].t, single.t);
    ASSERT_EQ(one_thread[i].t, single.t);
    ASSERT_EQ(one_thread[i].prim_id, single.prim_id);
    ASSERT_EQ(occluded[i] != 0, single.valid());
  }
}

// ---------------------------------------------------------------------------
// IntersectPinhole: every packing against the single-ray reference.

// A camera at `origin` looking along +z of the world rotated by `R` (camera -> world).
PinholeRays TestCamera(int width, int height, const Eigen::Vector3f& origin, const Eigen::Matrix3f& camera_to_world) {
  PinholeRays cam;
  cam.origin = origin;
  cam.camera_to_world = camera_to_world;
  cam.width = width;
  cam.height = height;
  cam.fx = 0.9 * width;
  cam.fy = 0.9 * width;
  cam.cx = 0.47 * width;
  cam.cy = 0.52 * height;
  return cam;
}

// The ray of pixel (x, y) as documented in embree_scene.h, built independently.
Ray PixelRay(const PinholeRays& cam, int x, int y) {
  const Eigen::Vector3f d(float((x + 0.5 - cam.cx) / cam.fx), float((y + 0.5 - cam.cy) / cam.fy), 1.f);
  return {cam.origin, cam.camera_to_world * d};
}

constexpr RayPacking kAllPackings[] = {RayPacking::kSingle, RayPacking::kPacket4, RayPacking::kPacket8,
                                       RayPacking::kPacket16, RayPacking::kStream};

// Traces `cam` with every packing and checks them against kSingle (same rays, so the
// same hits, with t equal up to round-off inside Embree's SIMD kernels) and kSingle
// against one Intersect() per pixel. Returns the number of hit pixels.
size_t ExpectPackingsAgree(const EmbreeScene& scene, const PinholeRays& cam) {
  const size_t n = size_t(cam.width) * cam.height;
  std::vector<float> single(n, -1.f);
  scene.IntersectPinhole(cam, 0, cam.height, single, RayPacking::kSingle);
  size_t hits = 0;
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      const float t = single[size_t(y) * cam.width + x];
      const Hit ref = scene.Intersect(PixelRay(cam, x, y));
      EXPECT_EQ(ref.valid(), std::isfinite(t)) << "pixel " << x << "," << y;
      if (ref.valid() && std::isfinite(t)) {
        EXPECT_NEAR(t, ref.t, 1e-5f * ref.t) << "pixel " << x << "," << y;
        ++hits;
      }
      if (!std::isfinite(t)) {
        EXPECT_EQ(t, std::numeric_limits<float>::infinity());
      }
    }
  }
  for (RayPacking packing : kAllPackings) {
    std::vector<float> t(n, -1.f);  // -1: a pixel left unwritten shows up
    scene.IntersectPinhole(cam, 0, cam.height, t, packing);
    size_t mismatches = 0;
    for (size_t i = 0; i < n; ++i) {
      const bool same = std::isfinite(single[i]) ? std::abs(t[i] - single[i]) <= 1e-6f * single[i]
                                                 : t[i] == std::numeric_limits<float>::infinity();
      if (!same && ++mismatches <= 5) {
        ADD_FAILURE() << "packing " << int(packing) << " pixel " << i % cam.width << "," << i / cam.width << ": "
                      << t[i] << " vs single " << single[i];
      }
    }
    EXPECT_EQ(mismatches, 0u) << "packing " << int(packing);
  }
  return hits;
}

TEST(EmbreeScene, PinholePacketsMatchSingleRaysOnMeshes) {
  // A wavy height field over part of the view and a tilted quad: hits at many depths
  // and angles, shared edges, and rays that miss around them.
  EmbreeScene scene;
  const int n = 12;
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> triangles;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const float x = -1.f + 2.f * i / n, y = -0.8f + 1.6f * j / n;
      vertices.emplace_back(x, y, 4.f + 0.4f * std::sin(4.f * x) * std::cos(3.f * y) + 0.5f * x);
    }
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i;
      triangles.emplace_back(a, a + 1, a + n + 2);
      triangles.emplace_back(a, a + n + 2, a + n + 1);
    }
  }
  scene.AddTriangleMesh(vertices, triangles);
  scene.AddTriangleMesh({{0.5f, 0.2f, 2.f}, {1.5f, 0.3f, 2.5f}, {1.4f, 1.2f, 3.f}, {0.4f, 1.f, 2.5f}},
                        {{0, 1, 2}, {0, 2, 3}});
  scene.Commit();
  // Sizes not divisible by any tile (2x2, 4x2, 4x4, 8x8), and a rotated camera.
  const Eigen::Matrix3f R = Eigen::AngleAxisf(0.15f, Eigen::Vector3f(0.3f, 1.f, 0.2f).normalized()).toRotationMatrix();
  for (const auto& [w, h] : {std::pair{37, 23}, std::pair{64, 48}, std::pair{1, 7}, std::pair{9, 1}}) {
    SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
    const size_t hits = ExpectPackingsAgree(scene, TestCamera(w, h, {0.1f, 0.05f, -0.5f}, R));
    if (w * h > 100) {
      EXPECT_GT(hits, size_t(w * h) / 4);  // both hits and misses are exercised
      EXPECT_LT(hits, size_t(w * h) * 9 / 10);
    }
  }
}

TEST(EmbreeScene, PinholePacketsMatchSingleRaysOnEllipsoids) {
  // Overlapping random ellipsoids (several candidates per ray, so the closest hit must
  // survive the user callback across lanes), one big enough to hold the second camera.
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::normal_distribution<float> g;
  std::vector<Eigen::Vector3f> centres, scales;
  std::vector<Eigen::Quaternionf> rotations;
  for (int i = 0; i < 1000; ++i) {
    centres.emplace_back(1.6f * u(rng), 1.2f * u(rng), 4.f + u(rng));
    rotations.push_back(Eigen::Quaternionf(g(rng), g(rng), g(rng), g(rng)).normalized());
    scales.emplace_back(0.08f + 0.12f * std::abs(u(rng)), 0.08f + 0.12f * std::abs(u(rng)),
                        0.01f + 0.05f * std::abs(u(rng)));
  }
  centres.emplace_back(3.f, 0.f, 0.f);
  rotations.push_back(Eigen::Quaternionf(Eigen::AngleAxisf(0.4f, Eigen::Vector3f::UnitY())));
  scales.emplace_back(1.5f, 0.8f, 0.6f);
  EmbreeScene scene;
  scene.AddEllipsoids(centres, rotations, scales);
  scene.Commit();
  const Eigen::Matrix3f I = Eigen::Matrix3f::Identity();
  for (const auto& [w, h] : {std::pair{37, 23}, std::pair{64, 48}, std::pair{5, 3}}) {
    SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
    const size_t hits = ExpectPackingsAgree(scene, TestCamera(w, h, {0.f, 0.f, 0.f}, I));
    if (w * h > 100) {
      EXPECT_GT(hits, size_t(w * h) / 4);
      EXPECT_LT(hits, size_t(w * h) * 9 / 10);
    }
    // From inside the big ellipsoid every ray hits its far side.
    EXPECT_EQ(ExpectPackingsAgree(scene, TestCamera(w, h, {3.f, 0.1f, 0.f}, I)), size_t(w * h));
  }
}

TEST(EmbreeScene, PinholeRowRangesAndThreadCountsGiveTheSameImage) {
  EmbreeScene scene;
  AddQuad(scene, 3.f);
  scene.AddSpheres({{0.f, 0.f, 2.f}, {0.3f, -0.2f, 1.5f}}, {0.4f, 0.2f});
  scene.Commit();
  const PinholeRays cam = TestCamera(45, 31, {0.f, 0.f, 0.f}, Eigen::Matrix3f::Identity());
  for (RayPacking packing : kAllPackings) {
    std::vector<float> full(size_t(cam.width) * cam.height), one_thread(full.size());
    scene.IntersectPinhole(cam, 0, cam.height, full, packing);
    {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
      scene.IntersectPinhole(cam, 0, cam.height, one_thread, packing);
    }
    EXPECT_EQ(full, one_thread) << "packing " << int(packing);
    // Rows 5..17 (not tile-aligned) equal the same rows of the whole image.
    std::vector<float> band(size_t(12) * cam.width);
    scene.IntersectPinhole(cam, 5, 17, band, packing);
    EXPECT_TRUE(std::equal(band.begin(), band.end(), full.begin() + 5 * cam.width)) << "packing " << int(packing);
  }
  std::vector<float> t(10);
  EXPECT_THROW(scene.IntersectPinhole(cam, 0, cam.height, t), Error);      // wrong size
  EXPECT_THROW(scene.IntersectPinhole(cam, 20, 10, t), Error);             // empty/inverted
  EXPECT_THROW(scene.IntersectPinhole(cam, 0, cam.height + 1, t), Error);  // past the end
  PinholeRays bad = cam;
  bad.fx = 0.0;
  EXPECT_THROW(scene.IntersectPinhole(bad, 0, 0, std::span<float>()), Error);
  EmbreeScene uncommitted;
  EXPECT_THROW(uncommitted.IntersectPinhole(cam, 0, 0, std::span<float>()), Error);
}

TEST(EmbreeScene, RejectsBadInput) {
  EmbreeScene scene;
  EXPECT_THROW(scene.AddTriangleMesh({{0, 0, 0}}, {{0, 1, 2}}), Error);
  EXPECT_THROW(scene.AddEllipsoids({{0, 0, 0}}, {}, {}), Error);
  EXPECT_THROW(scene.AddSpheres({{0, 0, 0}}, {-1.f}), Error);
  scene.Commit();
  EXPECT_THROW(AddQuad(scene, 0.f), Error);
}

}  // namespace
}  // namespace smokegs::glue
