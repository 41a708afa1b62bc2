// Thin adapter over Embree 3: a static scene of triangle meshes and analytic
// ellipsoids (user geometry), closest-hit and any-hit (occlusion) queries, single rays
// or whole batches in TBB parallel loops, and whole pinhole images traced as coherent
// ray packets (IntersectPinhole). The only file of the project that includes Embree
// headers; everything above it speaks Eigen.
//
//   glue::EmbreeScene scene;
//   uint32_t floor = scene.AddTriangleMesh(vertices, triangles);
//   uint32_t blobs = scene.AddEllipsoids(centres, rotations, scales);
//   scene.Commit();
//   glue::Hit hit = scene.Intersect({origin, direction});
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

namespace smokegs::glue {

constexpr uint32_t kInvalidId = std::numeric_limits<uint32_t>::max();

struct Ray {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  Eigen::Vector3f direction = Eigen::Vector3f::UnitZ();  // need not be unit length
  float tnear = 0.f;
  float tfar = std::numeric_limits<float>::infinity();
};

struct Hit {
  float t = std::numeric_limits<float>::infinity();  // in units of |direction|
  uint32_t geom_id = kInvalidId;                     // as returned by Add*()
  uint32_t prim_id = kInvalidId;                     // triangle index or ellipsoid index within the geometry
  // Unit geometric normal in world space. Triangles: right-handed (v1-v0)x(v2-v0);
  // ellipsoids: outward. Not flipped towards the ray.
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  float u = 0.f, v = 0.f;  // barycentrics for triangles; unused (0) for ellipsoids

  bool valid() const { return geom_id != kInvalidId; }
};

// Primary rays of a pinhole camera, one through each pixel centre:
//   origin + t * camera_to_world * ((x + 0.5 - cx) / fx, (y + 0.5 - cy) / fy, 1),
// so the t of a hit is the camera-space z of the hit point.
struct PinholeRays {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  Eigen::Matrix3f camera_to_world = Eigen::Matrix3f::Identity();  // R^T of world->camera
  double fx = 1.0, fy = 1.0, cx = 0.0, cy = 0.0;
  int width = 0, height = 0;
};

// How IntersectPinhole() traces its rays:
//   kSingle    rtcIntersect1 per ray (incoherent context), the reference path;
//   kPacket4/8/16  rtcIntersect4/8/16 on 2x2 / 4x2 / 4x4 pixel tiles with a valid mask
//              for tiles cut by the image border (coherent context);
//   kStream    rtcIntersect1M on 8x8 pixel tiles (coherent context).
// All trace the same rays and give the same hits (bit-identical on the reference host;
// the tests allow float round-off inside Embree's kernels).
enum class RayPacking { kSingle, kPacket4, kPacket8, kPacket16, kStream };
// The fastest for both ellipsoids and meshes in tests/bench/priors_bench.cc
// (BM_Pinhole_*, AVX-512 host): ~7x single rays on 500k ellipsoids, ~4x on a mesh.
constexpr RayPacking kDefaultPacking = RayPacking::kPacket16;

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
  uint32_t AddTriangleMesh(const std::vector<Eigen::Vector3f>& vertices, const std::vector<Eigen::Vector3i>& triangles);

  // Ellipsoids {x : |S^-1 R^T (x - c)| = 1}: centre c, rotation R (local -> world, given
  // as a unit quaternion) and semi-axis lengths S = diag(scales). All three vectors must
  // have the same size; scales must be positive. Returns geom id; prim_id of a hit is
  // the ellipsoid's index. A ray starting inside an ellipsoid hits its far side.
  uint32_t AddEllipsoids(const std::vector<Eigen::Vector3f>& centres, const std::vector<Eigen::Quaternionf>& rotations,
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

  // Closest-hit t of the rays through the pixels of rows [row_begin, row_end), written
  // row-major into t, which must have (row_end - row_begin) * width entries; +inf where
  // a ray hits nothing. Rays are generated inside the parallel (TBB) tasks, tile by tile,
  // so no ray buffer is needed; results do not depend on the thread count.
  void IntersectPinhole(const PinholeRays& rays, int row_begin, int row_end, std::span<float> t,
                        RayPacking packing = kDefaultPacking) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace smokegs::glue
