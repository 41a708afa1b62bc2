#include "third_party_glue/embree/embree_scene.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "smokegs/io/error.h"

namespace smokegs::embree {
namespace {

// Unit quad in the plane z = `z`, x,y in [-1,1], facing +z.
uint32_t AddQuad(EmbreeScene& scene, float z) {
  return scene.AddTriangleMesh({{-1, -1, z}, {1, -1, z}, {1, 1, z}, {-1, 1, z}},
                               {{0, 1, 2}, {0, 2, 3}});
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
        (R * s.cwiseInverse().asDiagonal() * s.cwiseInverse().asDiagonal() * R.transpose() * (p - c))
            .normalized();
    EXPECT_GT(hit.normal.dot(grad), 0.9999f);
    EXPECT_LT(hit.normal.dot(target - o), 0.f);  // outward, facing the ray
  }
  EXPECT_GT(hits, 100);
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

TEST(EmbreeScene, RejectsBadInput) {
  EmbreeScene scene;
  EXPECT_THROW(scene.AddTriangleMesh({{0, 0, 0}}, {{0, 1, 2}}), Error);
  EXPECT_THROW(scene.AddEllipsoids({{0, 0, 0}}, {}, {}), Error);
  EXPECT_THROW(scene.AddSpheres({{0, 0, 0}}, {-1.f}), Error);
  scene.Commit();
  EXPECT_THROW(AddQuad(scene, 0.f), Error);
}

}  // namespace
}  // namespace smokegs::embree
