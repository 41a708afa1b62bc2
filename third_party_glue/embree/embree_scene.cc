#include "third_party_glue/embree/embree_scene.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <experimental/simd>

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/blocked_range2d.h>
#include <tbb/parallel_for.h>

#include "smokegs/io/error.h"

namespace smokegs::glue {
namespace {

namespace stdx = std::experimental;

// One AddEllipsoids() call. Per ellipsoid: centre and M = S^-1 R^T (world -> unit
// sphere), so that a ray o + t d maps to p + t q with p = M (o - c), q = M d and the
// hit solves |p + t q| = 1 with the same t. The world normal is M^T (p + t q).
struct EllipsoidSet {
  std::vector<Eigen::Vector3f> centres;
  std::vector<Eigen::Matrix3f> to_unit;      // M
  std::vector<Eigen::Vector3f> half_extent;  // of the world-space bounding box
};

// N packet lanes in the host's SIMD registers (AVX-512: one zmm for 16 lanes; N = 1 is
// one plain float).
template <int N>
using FloatLanes = stdx::simd<float, stdx::simd_abi::deduce_t<float, N>>;

template <typename T, typename Abi>
[[gnu::always_inline]] inline stdx::simd<T, Abi> Select(const stdx::simd_mask<T, Abi>& m, stdx::simd<T, Abi> a,
                                                        stdx::simd<T, Abi> b) {
  stdx::where(m, b) = a;
  return b;
}

// Closest hit of rays o + t d with one ellipsoid (centre c, M = S^-1 R^T): the smallest
// root in (tnear, tfar) of |p + t q|^2 = 1, p = M (o - c), q = M d; `n` gets the
// unnormalised world normal M^T (p + t q). Returns the lanes that hit.
//
// Precision: a Gaussian is small and far away in its own unit-sphere frame (|p| ~ 100
// to 1000), where the textbook discriminant b^2 - a c cancels ~|p|^2-fold and leaves
// float t errors of 1e-5 to 4e-4 and flipped silhouettes. Instead the discriminant comes
// from the foot of the perpendicular f = p + tc q, tc = -b / a (|f| <= 1 on a hit):
// a (t - tc)^2 = 1 - |f|^2, with the larger-magnitude root tc +/- h first and the other
// one from the product of the roots, c / a (no cancellation either when the ray starts
// near the surface). Median error vs a long-double reference ~6e-8 relative.
//
// Every query runs this one template on FloatLanes<N> (single rays with N = 1), so a
// ray meets the same operations in the same order alone or in a packet and gets the same
// t (the tests compare packets with single rays; a plain-float copy of the code did
// differ, by the compiler's FMA contraction). Branch-free (every lane computes every
// step; divisions never by zero) so that a packet is one straight run of SIMD code.
template <typename V>
[[gnu::always_inline]] inline auto EllipsoidKernel(const Eigen::Vector3f& c, const Eigen::Matrix3f& M, const V& ox,
                                                   const V& oy, const V& oz, const V& dx, const V& dy, const V& dz,
                                                   const V& tnear, const V& tfar, V& t, V& nx, V& ny, V& nz) {
  const V rx = ox - c.x(), ry = oy - c.y(), rz = oz - c.z();
  const V px = M(0, 0) * rx + M(0, 1) * ry + M(0, 2) * rz;
  const V py = M(1, 0) * rx + M(1, 1) * ry + M(1, 2) * rz;
  const V pz = M(2, 0) * rx + M(2, 1) * ry + M(2, 2) * rz;
  const V qx = M(0, 0) * dx + M(0, 1) * dy + M(0, 2) * dz;
  const V qy = M(1, 0) * dx + M(1, 1) * dy + M(1, 2) * dz;
  const V qz = M(2, 0) * dx + M(2, 1) * dy + M(2, 2) * dz;
  const V a = qx * qx + qy * qy + qz * qz;
  const auto moving = a > 0.f;  // false for NaN too
  const V a_safe = Select(moving, a, V(1.f));
  const V tc = -(px * qx + py * qy + pz * qz) / a_safe;
  const V fx = px + tc * qx, fy = py + tc * qy, fz = pz + tc * qz;
  const V disc = 1.f - (fx * fx + fy * fy + fz * fz);
  const auto real = disc >= 0.f && moving;
  const V h = stdx::sqrt(Select(real, disc, V(0.f)) / a_safe);
  const V big = Select(tc >= 0.f, tc + h, tc - h);
  const auto big_nonzero = big != 0.f;
  const V cc = px * px + py * py + pz * pz - 1.f;
  const V small = Select(big_nonzero, cc / a_safe / Select(big_nonzero, big, V(1.f)), big);
  const V lo = Select(small < big, small, big), hi = Select(small < big, big, small);
  t = Select(lo > tnear && lo < tfar, lo, hi);
  const V sx = px + t * qx, sy = py + t * qy, sz = pz + t * qz;
  nx = M(0, 0) * sx + M(1, 0) * sy + M(2, 0) * sz;
  ny = M(0, 1) * sx + M(1, 1) * sy + M(2, 1) * sz;
  nz = M(0, 2) * sx + M(1, 2) * sy + M(2, 2) * sz;
  return real && t > tnear && t < tfar;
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

inline void WriteLaneHit(const RTCIntersectFunctionNArguments* args, RTCRayN* ray, RTCHitN* hit, unsigned n, unsigned i,
                         float t, float nx, float ny, float nz) {
  RTCRayN_tfar(ray, n, i) = t;
  RTCHitN_Ng_x(hit, n, i) = nx;
  RTCHitN_Ng_y(hit, n, i) = ny;
  RTCHitN_Ng_z(hit, n, i) = nz;
  RTCHitN_u(hit, n, i) = 0.f;
  RTCHitN_v(hit, n, i) = 0.f;
  RTCHitN_primID(hit, n, i) = args->primID;
  RTCHitN_geomID(hit, n, i) = args->geomID;
  RTCHitN_instID(hit, n, i, 0) = args->context->instID[0];
}

// One ellipsoid against the rays of an N-ray packet (rtcIntersect4/8/16 and the
// packets Embree forms from streams): all lanes in one SIMD pass over the SOA packet,
// then the valid lanes (args->valid[i] == -1) that hit inside their current
// (tnear, tfar) are written back; the others are left untouched, as Embree requires.
// (GCC 12 reports the _mm512_undefined_ps() inside its own stdx::sqrt as used
// uninitialised, a false positive; silenced for this function only.)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
template <int N>
void IntersectEllipsoidPacket(const RTCIntersectFunctionNArguments* args) {
  using V = FloatLanes<N>;
  const auto* set = static_cast<const EllipsoidSet*>(args->geometryUserPtr);
  RTCRayN* ray = RTCRayHitN_RayN(args->rayhit, N);
  RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, N);
  const float* soa = reinterpret_cast<const float*>(ray);  // org_x[N], org_y[N], ... (rtcore_ray.h)
  const auto load = [&](int field) { return V(soa + field * N, stdx::element_aligned); };
  V t, nx, ny, nz;
  const auto hits = EllipsoidKernel(set->centres[args->primID], set->to_unit[args->primID], load(0), load(1), load(2),
                                    load(4), load(5), load(6), load(3), load(8), t, nx, ny, nz);
  const V valid([&](int i) { return float(args->valid[i]); });  // -1 valid, 0 not
  const auto take = hits && valid == -1.f;
  if (stdx::none_of(take)) return;
  for (int i = 0; i < N; ++i) {
    if (take[i]) WriteLaneHit(args, ray, hit, N, i, t[i], nx[i], ny[i], nz[i]);
  }
}
#pragma GCC diagnostic pop

// Single rays (N = 1) and any other packet size: lane by lane, the same kernel.
void IntersectEllipsoidLanes(const RTCIntersectFunctionNArguments* args) {
  using V = FloatLanes<1>;
  const auto* set = static_cast<const EllipsoidSet*>(args->geometryUserPtr);
  const Eigen::Vector3f& c = set->centres[args->primID];
  const Eigen::Matrix3f& M = set->to_unit[args->primID];
  const unsigned N = args->N;
  RTCRayN* ray = RTCRayHitN_RayN(args->rayhit, N);
  RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, N);
  for (unsigned i = 0; i < N; ++i) {
    if (args->valid[i] != -1) continue;
    V t, nx, ny, nz;
    const auto hits =
        EllipsoidKernel<V>(c, M, RTCRayN_org_x(ray, N, i), RTCRayN_org_y(ray, N, i), RTCRayN_org_z(ray, N, i),
                           RTCRayN_dir_x(ray, N, i), RTCRayN_dir_y(ray, N, i), RTCRayN_dir_z(ray, N, i),
                           RTCRayN_tnear(ray, N, i), RTCRayN_tfar(ray, N, i), t, nx, ny, nz);
    if (hits[0]) WriteLaneHit(args, ray, hit, N, i, t[0], nx[0], ny[0], nz[0]);
  }
}

void EllipsoidIntersect(const RTCIntersectFunctionNArguments* args) {
  // Embree uses packet sizes 1, 4, 8 and 16 only (RTCRayHitN docs).
  switch (args->N) {
    case 4: return IntersectEllipsoidPacket<4>(args);
    case 8: return IntersectEllipsoidPacket<8>(args);
    case 16: return IntersectEllipsoidPacket<16>(args);
    default: return IntersectEllipsoidLanes(args);
  }
}

void EllipsoidOccluded(const RTCOccludedFunctionNArguments* args) {
  using V = FloatLanes<1>;
  const auto* set = static_cast<const EllipsoidSet*>(args->geometryUserPtr);
  const Eigen::Vector3f& c = set->centres[args->primID];
  const Eigen::Matrix3f& M = set->to_unit[args->primID];
  const unsigned N = args->N;
  RTCRayN* ray = args->ray;
  for (unsigned i = 0; i < N; ++i) {
    if (args->valid[i] != -1) continue;
    V t, nx, ny, nz;
    const auto hits =
        EllipsoidKernel<V>(c, M, RTCRayN_org_x(ray, N, i), RTCRayN_org_y(ray, N, i), RTCRayN_org_z(ray, N, i),
                           RTCRayN_dir_x(ray, N, i), RTCRayN_dir_y(ray, N, i), RTCRayN_dir_z(ray, N, i),
                           RTCRayN_tnear(ray, N, i), RTCRayN_tfar(ray, N, i), t, nx, ny, nz);
    if (hits[0]) RTCRayN_tfar(ray, N, i) = -std::numeric_limits<float>::infinity();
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

// Pixel tile traced together: one packet (kPacket*), one stream (kStream), or 16
// consecutive single rays (kSingle, for the same memory locality).
struct TileShape {
  int w, h;
};
TileShape TileOf(RayPacking packing) {
  switch (packing) {
    case RayPacking::kPacket4: return {2, 2};
    case RayPacking::kPacket8: return {4, 2};
    case RayPacking::kStream: return {8, 8};
    case RayPacking::kSingle:
    case RayPacking::kPacket16: break;
  }
  return {4, 4};
}

// One IntersectPinhole() call: the camera, its rows [row_begin, row_end), the output
// (t of pixel (x, y) at out[(y - row_begin) * width + x]) and the camera-space slopes
// u[x] = (x + 0.5 - cx) / fx, v[y - row_begin] = (y + 0.5 - cy) / fy, computed once per
// column and row rather than per ray.
struct PinholeJob {
  const PinholeRays& cam;
  int row_begin, row_end;
  float* out;
  std::vector<float> u, v;

  PinholeJob(const PinholeRays& cam, int row_begin, int row_end, float* out)
      : cam(cam), row_begin(row_begin), row_end(row_end), out(out) {
    u.resize(cam.width);
    v.resize(row_end - row_begin);
    for (int x = 0; x < cam.width; ++x) u[x] = float((x + 0.5 - cam.cx) / cam.fx);
    for (int y = row_begin; y < row_end; ++y) v[y - row_begin] = float((y + 0.5 - cam.cy) / cam.fy);
  }
  float& at(int x, int y) const { return out[size_t(y - row_begin) * cam.width + x]; }

  // Direction of the ray through the centre of pixel (x, y): one definition for every
  // packing, so that they all trace bit-identical rays.
  void Direction(int x, int y, float& dx, float& dy, float& dz) const {
    const float ux = u[x], vy = v[y - row_begin];
    const Eigen::Matrix3f& R = cam.camera_to_world;
    dx = R(0, 0) * ux + R(0, 1) * vy + R(0, 2);
    dy = R(1, 0) * ux + R(1, 1) * vy + R(1, 2);
    dz = R(2, 0) * ux + R(2, 1) * vy + R(2, 2);
  }
};

inline void PacketIntersect(const int* valid, RTCScene scene, RTCIntersectContext* context, RTCRayHit4* rayhit) {
  rtcIntersect4(valid, scene, context, rayhit);
}
inline void PacketIntersect(const int* valid, RTCScene scene, RTCIntersectContext* context, RTCRayHit8* rayhit) {
  rtcIntersect8(valid, scene, context, rayhit);
}
inline void PacketIntersect(const int* valid, RTCScene scene, RTCIntersectContext* context, RTCRayHit16* rayhit) {
  rtcIntersect16(valid, scene, context, rayhit);
}

// One K-ray packet over the tile_w x (K / tile_w) pixels at (x0, y0). Lanes outside the
// image (tiles cut by the right or bottom border) are masked off; they still get a finite
// ray (the border pixel's) so that no NaN enters Embree's SIMD code.
template <int K, int tile_w, typename RayHitK>
void TracePacketTile(RTCScene scene, RTCIntersectContext* context, const PinholeJob& job, int x0, int y0) {
  const PinholeRays& cam = job.cam;
  RayHitK rayhit;  // RTC_ALIGN(16/32/64) members: aligned as rtcIntersect4/8/16 require
  alignas(64) int valid[K];
  for (int k = 0; k < K; ++k) {
    const int x = x0 + k % tile_w, y = y0 + k / tile_w;
    valid[k] = x < cam.width && y < job.row_end ? -1 : 0;
    job.Direction(std::min(x, cam.width - 1), std::min(y, job.row_end - 1), rayhit.ray.dir_x[k], rayhit.ray.dir_y[k],
                  rayhit.ray.dir_z[k]);
    rayhit.ray.org_x[k] = cam.origin.x();
    rayhit.ray.org_y[k] = cam.origin.y();
    rayhit.ray.org_z[k] = cam.origin.z();
    rayhit.ray.tnear[k] = 0.f;
    rayhit.ray.tfar[k] = std::numeric_limits<float>::infinity();
    rayhit.ray.time[k] = 0.f;
    rayhit.ray.mask[k] = 0xFFFFFFFFu;
    rayhit.ray.id[k] = unsigned(k);
    rayhit.ray.flags[k] = 0;
    rayhit.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
    rayhit.hit.primID[k] = RTC_INVALID_GEOMETRY_ID;
    rayhit.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
  }
  PacketIntersect(valid, scene, context, &rayhit);
  for (int k = 0; k < K; ++k) {
    if (valid[k] != -1) {
      // Embree leaves masked-off lanes alone, so this lane (carrying the border pixel's
      // ray, which may well hit) must still read "no hit": a cheap guard that the
      // user-geometry callbacks honour the valid mask.
      if (rayhit.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID) {
        throw Error("EmbreeScene::IntersectPinhole: a masked-off packet lane was written");
      }
      continue;
    }
    job.at(x0 + k % tile_w, y0 + k / tile_w) =
        rayhit.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID ? rayhit.ray.tfar[k] : std::numeric_limits<float>::infinity();
  }
}

inline void FillPixelRay(const PinholeJob& job, int x, int y, RTCRayHit& rh) {
  const PinholeRays& cam = job.cam;
  rh.ray.org_x = cam.origin.x();
  rh.ray.org_y = cam.origin.y();
  rh.ray.org_z = cam.origin.z();
  job.Direction(x, y, rh.ray.dir_x, rh.ray.dir_y, rh.ray.dir_z);
  rh.ray.tnear = 0.f;
  rh.ray.tfar = std::numeric_limits<float>::infinity();
  rh.ray.time = 0.f;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

inline float HitT(const RTCRayHit& rh) {
  return rh.hit.geomID != RTC_INVALID_GEOMETRY_ID ? rh.ray.tfar : std::numeric_limits<float>::infinity();
}

// The in-image pixels of a tile, one rtcIntersect1 each (packing == kSingle) or as one
// rtcIntersect1M stream (kStream, at most 64 rays).
void TraceRayTile(RTCScene scene, RTCIntersectContext* context, const PinholeJob& job, int x0, int y0, TileShape tile,
                  bool stream) {
  const PinholeRays& cam = job.cam;
  const int x1 = std::min(x0 + tile.w, cam.width), y1 = std::min(y0 + tile.h, job.row_end);
  if (!stream) {
    for (int y = y0; y < y1; ++y) {
      for (int x = x0; x < x1; ++x) {
        RTCRayHit rh;
        FillPixelRay(job, x, y, rh);
        rtcIntersect1(scene, context, &rh);
        job.at(x, y) = HitT(rh);
      }
    }
    return;
  }
  RTCRayHit rays[64];
  unsigned m = 0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) FillPixelRay(job, x, y, rays[m++]);
  }
  rtcIntersect1M(scene, context, rays, m, sizeof(RTCRayHit));
  m = 0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) job.at(x, y) = HitT(rays[m++]);
  }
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
      throw Error(std::string("Embree: ") + what + " failed" + (last_error.empty() ? "" : " (" + last_error + ")"));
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
        throw Error("EmbreeScene::AddTriangleMesh: triangle index " + std::to_string(tri[k]) + " out of range (" +
                    std::to_string(vertices.size()) + " vertices)");
      }
    }
  }
  RTCGeometry geom = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_TRIANGLE);
  // rtcSetNewGeometryBuffer pads the allocation as Embree's SIMD loads require.
  auto* v = static_cast<float*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), vertices.size()));
  auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                             3 * sizeof(unsigned), triangles.size()));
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
                std::to_string(rotations.size()) + " rotations and " + std::to_string(scales.size()) +
                " scales (sizes must agree)");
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

uint32_t EmbreeScene::AddSpheres(const std::vector<Eigen::Vector3f>& centres, const std::vector<float>& radii) {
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
  tbb::parallel_for(tbb::blocked_range<size_t>(0, rays.size(), 1024), [&](const tbb::blocked_range<size_t>& range) {
    for (size_t i = range.begin(); i != range.end(); ++i) hits[i] = Intersect(rays[i]);
  });
}

void EmbreeScene::Occluded(std::span<const Ray> rays, std::span<uint8_t> occluded) const {
  if (occluded.size() != rays.size()) {
    throw Error("EmbreeScene::Occluded: occluded.size() != rays.size()");
  }
  tbb::parallel_for(tbb::blocked_range<size_t>(0, rays.size(), 1024), [&](const tbb::blocked_range<size_t>& range) {
    for (size_t i = range.begin(); i != range.end(); ++i) {
      occluded[i] = Occluded(rays[i]) ? 1 : 0;
    }
  });
}

void EmbreeScene::IntersectPinhole(const PinholeRays& cam, int row_begin, int row_end, std::span<float> t,
                                   RayPacking packing) const {
  if (cam.width <= 0 || cam.height <= 0 || !(cam.fx > 0.0) || !(cam.fy > 0.0)) {
    throw Error("EmbreeScene::IntersectPinhole: invalid camera (" + std::to_string(cam.width) + "x" +
                std::to_string(cam.height) + ", fx " + std::to_string(cam.fx) + ", fy " + std::to_string(cam.fy) + ")");
  }
  if (row_begin < 0 || row_end > cam.height || row_begin > row_end) {
    throw Error("EmbreeScene::IntersectPinhole: rows [" + std::to_string(row_begin) + ", " + std::to_string(row_end) +
                ") outside the image (" + std::to_string(cam.height) + " rows)");
  }
  if (t.size() != size_t(row_end - row_begin) * size_t(cam.width)) {
    throw Error("EmbreeScene::IntersectPinhole: t has " + std::to_string(t.size()) + " entries, expected " +
                std::to_string(size_t(row_end - row_begin) * cam.width));
  }
  if (!impl_->committed) throw Error("EmbreeScene::IntersectPinhole before Commit()");
  if (row_begin == row_end) return;
  const TileShape tile = TileOf(packing);
  const int tiles_x = (cam.width + tile.w - 1) / tile.w;
  const int tiles_y = (row_end - row_begin + tile.h - 1) / tile.h;
  const PinholeJob job(cam, row_begin, row_end, t.data());
  RTCScene scene = impl_->scene;
  // Tasks of one tile row by up to 32 tiles: ~512 rays each, enough to amortise a task and
  // small enough to balance the (very uneven) cost of rays across the image.
  tbb::parallel_for(tbb::blocked_range2d<int>(0, tiles_y, 1, 0, tiles_x, 32),
                    [&](const tbb::blocked_range2d<int>& range) {
                      RTCIntersectContext context;
                      rtcInitIntersectContext(&context);
                      // Neighbouring pixels' rays share their origin and nearly their direction.
                      if (packing != RayPacking::kSingle) context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
                      for (int ty = range.rows().begin(); ty != range.rows().end(); ++ty) {
                        const int y0 = row_begin + ty * tile.h;
                        for (int tx = range.cols().begin(); tx != range.cols().end(); ++tx) {
                          const int x0 = tx * tile.w;
                          switch (packing) {
                            case RayPacking::kPacket4:
                              TracePacketTile<4, 2, RTCRayHit4>(scene, &context, job, x0, y0);
                              break;
                            case RayPacking::kPacket8:
                              TracePacketTile<8, 4, RTCRayHit8>(scene, &context, job, x0, y0);
                              break;
                            case RayPacking::kPacket16:
                              TracePacketTile<16, 4, RTCRayHit16>(scene, &context, job, x0, y0);
                              break;
                            case RayPacking::kSingle:
                            case RayPacking::kStream:
                              TraceRayTile(scene, &context, job, x0, y0, tile, packing == RayPacking::kStream);
                              break;
                          }
                        }
                      }
                    });
}

}  // namespace smokegs::glue
