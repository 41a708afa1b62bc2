// Thin adapter over Embree 3: a static scene of triangle meshes and analytic
// ellipsoids (user geometry), closest-hit and any-hit (occlusion) queries, single rays
// or whole batches in TBB parallel loops. The only file of the project that includes
// Embree headers; everything above it speaks Eigen.
//
//   embree::EmbreeScene scene;
//   uint32_t floor = scene.AddTriangleMesh(vertices, triangles);
//   uint32_t blobs = scene.AddEllipsoids(centres, rotations, scales);
//   scene.Commit();
//   embree::Hit hit = scene.Intersect({origin, direction});
//   if (hit.valid()) { ... hit.t, hit.geom_id, hit.prim_id, hit.normal ... }
//
// Queries are const and thread-safe after Commit(). Results do not depend on the
// number of threads (each ray is traced independently).
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace smokegs::embree {

constexpr uint32_t kInvalidId = std::numeric_limits<uint32_t>::max();

struct Ray {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  Eigen::Vector3f direction = Eigen::Vector3f::UnitZ();  // need not be unit length
  float tnear = 0.f;
  float tfar = std::numeric_limits<float>::infinity();
};

struct Hit {
  float t = std::numeric_limits<float>::infinity();  // in units of |direction|
  uint32_t geom_id = kInvalidId;  // as returned by Add*()
  uint32_t prim_id = kInvalidId;  // triangle index or ellipsoid index within the geometry
  // Unit geometric normal in world space. Triangles: right-handed (v1-v0)x(v2-v0);
  // ellipsoids: outward. Not flipped towards the ray.
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  float u = 0.f, v = 0.f;  // barycentrics for triangles; unused (0) for ellipsoids

  bool valid() const { return geom_id != kInvalidId; }
};

// Device + scene. Geometry ids are assigned 0, 1, 2, ... in the order of the Add*()
// calls. Move-only.
class EmbreeScene {
 public:
  EmbreeScene();
  ~EmbreeScene();
  EmbreeScene(EmbreeScene&&) noexcept;
  EmbreeScene& operator=(EmbreeScene&&) noexcept;
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  // Triangles index `vertices` (counter-clockwise seen from the front). Returns geom id.
  uint32_t AddTriangleMesh(const std::vector<Eigen::Vector3f>& vertices,
                           const std::vector<Eigen::Vector3i>& triangles);

  // Ellipsoids {x : |S^-1 R^T (x - c)| = 1}: centre c, rotation R (local -> world, given
  // as a unit quaternion) and semi-axis lengths S = diag(scales). All three vectors must
  // have the same size; scales must be positive. Returns geom id; prim_id of a hit is
  // the ellipsoid's index. A ray starting inside an ellipsoid hits its far side.
  uint32_t AddEllipsoids(const std::vector<Eigen::Vector3f>& centres,
                         const std::vector<Eigen::Quaternionf>& rotations,
                         const std::vector<Eigen::Vector3f>& scales);
  // Spheres: ellipsoids with identity rotation and equal scales.
  uint32_t AddSpheres(const std::vector<Eigen::Vector3f>& centres, const std::vector<float>& radii);

  // Builds the BVH. Must be called after the last Add*() and before any query.
  void Commit();
  bool committed() const;
  uint32_t num_geometries() const;

  // Closest hit in (tnear, tfar).
  Hit Intersect(const Ray& ray) const;
  // True when anything lies in (tnear, tfar).
  bool Occluded(const Ray& ray) const;

  // Batches, traced in parallel (TBB); hits/occluded must have rays.size() entries.
  void Intersect(std::span<const Ray> rays, std::span<Hit> hits) const;
  void Occluded(std::span<const Ray> rays, std::span<uint8_t> occluded) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace smokegs::embree
