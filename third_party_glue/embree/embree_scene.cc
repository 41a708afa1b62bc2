#include "third_party_glue/embree/embree_scene.h"

#include <cmath>
#include <string>

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "smokegs/io/error.h"

namespace smokegs::embree {
namespace {

// One AddEllipsoids() call. Per ellipsoid: centre and M = S^-1 R^T (world -> unit
// sphere), so that a ray o + t d maps to p + t q with p = M (o - c), q = M d and the
// hit solves |p + t q| = 1 with the same t. The world normal is M^T (p + t q).
struct EllipsoidSet {
  std::vector<Eigen::Vector3f> centres;
  std::vector<Eigen::Matrix3f> to_unit;      // M
  std::vector<Eigen::Vector3f> half_extent;  // of the world-space bounding box
};

// Smallest root of |p + t q|^2 = 1 in (tnear, tfar), or NaN. Uses the stable form of
// the quadratic so grazing and distant rays keep their precision.
inline float SolveUnitSphere(const Eigen::Vector3f& p, const Eigen::Vector3f& q, float tnear,
                             float tfar) {
  const float a = q.squaredNorm();
  const float b = p.dot(q);
  const float c = p.squaredNorm() - 1.f;
  const float disc = b * b - a * c;
  if (!(disc >= 0.f) || a <= 0.f) return std::nanf("");
  const float sq = std::sqrt(disc);
  const float k = b >= 0.f ? -(b + sq) : (-b + sq);  // -b -/+ sq, no cancellation
  float t0, t1;
  if (b >= 0.f) {
    t0 = k / a;
    t1 = k != 0.f ? c / k : t0;
  } else {
    t0 = k != 0.f ? c / k : 0.f;
    t1 = k / a;
  }
  if (t0 > t1) std::swap(t0, t1);
  if (t0 > tnear && t0 < tfar) return t0;
  if (t1 > tnear && t1 < tfar) return t1;
  return std::nanf("");
}

void EllipsoidBounds(const RTCBoundsFunctionArguments* args) {
  const auto* set = static_cast<const EllipsoidSet*>(args->geometryUserPtr);
  const Eigen::Vector3f& c = set->centres[args->primID];
  const Eigen::Vector3f& h = set->half_extent[args->primID];
  RTCBounds* b = args->bounds_o;
  b->lower_x = c.x() - h.x();
  b->lower_y = c.y() - h.y();
  b->lower_z = c.z() - h.z();
  b->upper_x = c.x() + h.x();
  b->upper_y = c.y() + h.y();
  b->upper_z = c.z() + h.z();
}

void EllipsoidIntersect(const RTCIntersectFunctionNArguments* args) {
  const auto* set = static_cast<const EllipsoidSet*>(args->geometryUserPtr);
  const unsigned prim = args->primID;
  const unsigned N = args->N;
  RTCRayN* ray = RTCRayHitN_RayN(args->rayhit, N);
  RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, N);
  const Eigen::Vector3f& c = set->centres[prim];
  const Eigen::Matrix3f& M = set->to_unit[prim];
  for (unsigned i = 0; i < N; ++i) {
    if (args->valid[i] != -1) continue;
    const Eigen::Vector3f o(RTCRayN_org_x(ray, N, i), RTCRayN_org_y(ray, N, i),
                            RTCRayN_org_z(ray, N, i));
    const Eigen::Vector3f d(RTCRayN_dir_x(ray, N, i), RTCRayN_dir_y(ray, N, i),
                            RTCRayN_dir_z(ray, N, i));
    const Eigen::Vector3f p = M * (o - c);
    const Eigen::Vector3f q = M * d;
    const float t = SolveUnitSphere(p, q, RTCRayN_tnear(ray, N, i), RTCRayN_tfar(ray, N, i));
    if (std::isnan(t)) continue;
    const Eigen::Vector3f n = M.transpose() * (p + t * q);
    RTCRayN_tfar(ray, N, i) = t;
    RTCHitN_Ng_x(hit, N, i) = n.x();
    RTCHitN_Ng_y(hit, N, i) = n.y();
    RTCHitN_Ng_z(hit, N, i) = n.z();
    RTCHitN_u(hit, N, i) = 0.f;
    RTCHitN_v(hit, N, i) = 0.f;
    RTCHitN_primID(hit, N, i) = prim;
    RTCHitN_geomID(hit, N, i) = args->geomID;
    RTCHitN_instID(hit, N, i, 0) = args->context->instID[0];
  }
}

void EllipsoidOccluded(const RTCOccludedFunctionNArguments* args) {
  const auto* set = static_cast<const EllipsoidSet*>(args->geometryUserPtr);
  const unsigned prim = args->primID;
  const unsigned N = args->N;
  RTCRayN* ray = args->ray;
  const Eigen::Vector3f& c = set->centres[prim];
  const Eigen::Matrix3f& M = set->to_unit[prim];
  for (unsigned i = 0; i < N; ++i) {
    if (args->valid[i] != -1) continue;
    const Eigen::Vector3f o(RTCRayN_org_x(ray, N, i), RTCRayN_org_y(ray, N, i),
                            RTCRayN_org_z(ray, N, i));
    const Eigen::Vector3f d(RTCRayN_dir_x(ray, N, i), RTCRayN_dir_y(ray, N, i),
                            RTCRayN_dir_z(ray, N, i));
    const float t = SolveUnitSphere(M * (o - c), M * d, RTCRayN_tnear(ray, N, i),
                                    RTCRayN_tfar(ray, N, i));
    if (!std::isnan(t)) RTCRayN_tfar(ray, N, i) = -std::numeric_limits<float>::infinity();
  }
}

void ErrorCallback(void* user, RTCError code, const char* message) {
  auto* last = static_cast<std::string*>(user);
  *last = "Embree error " + std::to_string(int(code)) + ": " + (message ? message : "");
}

inline RTCRay ToRtcRay(const Ray& r) {
  RTCRay ray;
  ray.org_x = r.origin.x();
  ray.org_y = r.origin.y();
  ray.org_z = r.origin.z();
  ray.dir_x = r.direction.x();
  ray.dir_y = r.direction.y();
  ray.dir_z = r.direction.z();
  ray.tnear = r.tnear;
  ray.tfar = r.tfar;
  ray.time = 0.f;
  ray.mask = 0xFFFFFFFFu;
  ray.id = 0;
  ray.flags = 0;
  return ray;
}

}  // namespace

struct EmbreeScene::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  bool committed = false;
  uint32_t num_geometries = 0;
  std::string last_error;
  std::vector<std::unique_ptr<EllipsoidSet>> ellipsoid_sets;  // stable addresses

  void Check(const char* what) {
    const RTCError code = rtcGetDeviceError(device);
    if (code != RTC_ERROR_NONE) {
      throw Error(std::string("Embree: ") + what + " failed" +
                  (last_error.empty() ? "" : " (" + last_error + ")"));
    }
  }
  void CheckNotCommitted(const char* what) const {
    if (committed) throw Error(std::string("EmbreeScene::") + what + " after Commit()");
  }
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
    if (device) rtcReleaseDevice(device);
  }
};

EmbreeScene::EmbreeScene() : impl_(std::make_unique<Impl>()) {
  impl_->device = rtcNewDevice(nullptr);
  if (!impl_->device) throw Error("Embree: cannot create a device");
  rtcSetDeviceErrorFunction(impl_->device, ErrorCallback, &impl_->last_error);
  impl_->scene = rtcNewScene(impl_->device);
  // Robust: watertight-ish traversal so rays through shared mesh edges do not leak.
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_HIGH);
  impl_->Check("creating the scene");
}

EmbreeScene::~EmbreeScene() = default;
EmbreeScene::EmbreeScene(EmbreeScene&&) noexcept = default;
EmbreeScene& EmbreeScene::operator=(EmbreeScene&&) noexcept = default;

uint32_t EmbreeScene::AddTriangleMesh(const std::vector<Eigen::Vector3f>& vertices,
                                      const std::vector<Eigen::Vector3i>& triangles) {
  impl_->CheckNotCommitted("AddTriangleMesh");
  for (const Eigen::Vector3i& tri : triangles) {
    for (int k = 0; k < 3; ++k) {
      if (tri[k] < 0 || size_t(tri[k]) >= vertices.size()) {
        throw Error("EmbreeScene::AddTriangleMesh: triangle index " + std::to_string(tri[k]) +
                    " out of range (" + std::to_string(vertices.size()) + " vertices)");
      }
    }
  }
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  // rtcSetNewGeometryBuffer pads the allocation as Embree's SIMD loads require.
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), vertices.size()));
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), triangles.size()));
  impl_->Check("allocating mesh buffers");
  for (size_t i = 0; i < vertices.size(); ++i) {
    v[3 * i + 0] = vertices[i].x();
    v[3 * i + 1] = vertices[i].y();
    v[3 * i + 2] = vertices[i].z();
  }
  for (size_t i = 0; i < triangles.size(); ++i) {
    for (int k = 0; k < 3; ++k) idx[3 * i + k] = unsigned(triangles[i][k]);
  }
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  impl_->Check("adding a triangle mesh");
  ++impl_->num_geometries;
  return id;
}

uint32_t EmbreeScene::AddEllipsoids(const std::vector<Eigen::Vector3f>& centres,
                                    const std::vector<Eigen::Quaternionf>& rotations,
                                    const std::vector<Eigen::Vector3f>& scales) {
  impl_->CheckNotCommitted("AddEllipsoids");
  if (rotations.size() != centres.size() || scales.size() != centres.size()) {
    throw Error("EmbreeScene::AddEllipsoids: " + std::to_string(centres.size()) + " centres, " +
                std::to_string(rotations.size()) + " rotations and " +
                std::to_string(scales.size()) + " scales (sizes must agree)");
  }
  auto set = std::make_unique<EllipsoidSet>();
  set->centres = centres;
  set->to_unit.resize(centres.size());
  set->half_extent.resize(centres.size());
  for (size_t i = 0; i < centres.size(); ++i) {
    const Eigen::Vector3f& s = scales[i];
    if (!(s.minCoeff() > 0.f) || !s.allFinite() || !centres[i].allFinite()) {
      throw Error("EmbreeScene::AddEllipsoids: ellipsoid " + std::to_string(i) +
                  " has a non-positive or non-finite scale or centre");
    }
    const Eigen::Matrix3f R = rotations[i].normalized().toRotationMatrix();
    set->to_unit[i] = s.cwiseInverse().asDiagonal() * R.transpose();
    // Half extent along world axis k: |row k of R S|.
    const Eigen::Matrix3f RS = R * s.asDiagonal();
    // Slightly inflated so float rounding never clips a tangent hit.
    set->half_extent[i] = RS.rowwise().norm() * 1.0001f;
  }
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_USER);
  rtcSetGeometryUserPrimitiveCount(geom, unsigned(centres.size()));
  rtcSetGeometryUserData(geom, set.get());
  rtcSetGeometryBoundsFunction(geom, EllipsoidBounds, nullptr);
  rtcSetGeometryIntersectFunction(geom, EllipsoidIntersect);
  rtcSetGeometryOccludedFunction(geom, EllipsoidOccluded);
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  impl_->Check("adding ellipsoids");
  impl_->ellipsoid_sets.push_back(std::move(set));
  ++impl_->num_geometries;
  return id;
}

uint32_t EmbreeScene::AddSpheres(const std::vector<Eigen::Vector3f>& centres,
                                 const std::vector<float>& radii) {
  if (radii.size() != centres.size()) {
    throw Error("EmbreeScene::AddSpheres: " + std::to_string(centres.size()) + " centres but " +
                std::to_string(radii.size()) + " radii");
  }
  std::vector<Eigen::Quaternionf> rotations(centres.size(), Eigen::Quaternionf::Identity());
  std::vector<Eigen::Vector3f> scales(centres.size());
  for (size_t i = 0; i < radii.size(); ++i) scales[i] = Eigen::Vector3f::Constant(radii[i]);
  return AddEllipsoids(centres, rotations, scales);
}

void EmbreeScene::Commit() {
  impl_->CheckNotCommitted("Commit");
  rtcCommitScene(impl_->scene);
  impl_->Check("building the BVH");
  impl_->committed = true;
}

bool EmbreeScene::committed() const { return impl_->committed; }
uint32_t EmbreeScene::num_geometries() const { return impl_->num_geometries; }

Hit EmbreeScene::Intersect(const Ray& r) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rayhit;
  rayhit.ray = ToRtcRay(r);
  rayhit.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rayhit.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rayhit.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &context, &rayhit);
  Hit hit;
  if (rayhit.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  hit.t = rayhit.ray.tfar;
  hit.geom_id = rayhit.hit.geomID;
  hit.prim_id = rayhit.hit.primID;
  hit.u = rayhit.hit.u;
  hit.v = rayhit.hit.v;
  const Eigen::Vector3f n(rayhit.hit.Ng_x, rayhit.hit.Ng_y, rayhit.hit.Ng_z);
  const float len = n.norm();
  hit.normal = len > 0.f ? Eigen::Vector3f(n / len) : Eigen::Vector3f::Zero();
  return hit;
}

bool EmbreeScene::Occluded(const Ray& r) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray = ToRtcRay(r);
  rtcOccluded1(impl_->scene, &context, &ray);
  return ray.tfar == -std::numeric_limits<float>::infinity();
}

void EmbreeScene::Intersect(std::span<const Ray> rays, std::span<Hit> hits) const {
  if (hits.size() != rays.size()) throw Error("EmbreeScene::Intersect: hits.size() != rays.size()");
  tbb::parallel_for(tbb::blocked_range<size_t>(0, rays.size(), 1024),
                    [&](const tbb::blocked_range<size_t>& range) {
                      for (size_t i = range.begin(); i != range.end(); ++i) hits[i] = Intersect(rays[i]);
                    });
}

void EmbreeScene::Occluded(std::span<const Ray> rays, std::span<uint8_t> occluded) const {
  if (occluded.size() != rays.size()) {
    throw Error("EmbreeScene::Occluded: occluded.size() != rays.size()");
  }
  tbb::parallel_for(tbb::blocked_range<size_t>(0, rays.size(), 1024),
                    [&](const tbb::blocked_range<size_t>& range) {
                      for (size_t i = range.begin(); i != range.end(); ++i) {
                        occluded[i] = Occluded(rays[i]) ? 1 : 0;
                      }
                    });
}

}  // namespace smokegs::embree
