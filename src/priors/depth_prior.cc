#include "smokegs/priors/depth_prior.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "smokegs/io/error.h"
#include "third_party_glue/embree/embree_scene.h"

namespace smokegs::priors {

void EllipsoidOptions::Check() const {
  if (!(min_opacity >= 0.f && min_opacity <= 1.f)) {
    throw Error("--DepthPrior.min_opacity must be in [0, 1], got " + std::to_string(min_opacity));
  }
  if (!(sigma_scale > 0.f) || !std::isfinite(sigma_scale)) {
    throw Error("--DepthPrior.sigma_scale must be > 0, got " + std::to_string(sigma_scale));
  }
  if (!(min_semi_axis > 0.f)) throw Error("EllipsoidOptions.min_semi_axis must be > 0");
}

Ellipsoids GaussiansToEllipsoids(const splat::GaussianModel& model, const EllipsoidOptions& options) {
  options.Check();
  model.Check();
  Ellipsoids out;
  const size_t n = model.size();
  for (size_t i = 0; i < n; ++i) {
    if (splat::Sigmoid(model.opacity_logits[i]) < options.min_opacity) continue;
    const float* q = &model.quats[4 * i];
    Eigen::Quaternionf rotation(q[0], q[1], q[2], q[3]);  // (w, x, y, z)
    const float norm = rotation.norm();
    if (!(norm > 0.f)) continue;  // no rotation defined: the rasterizer skips it too
    rotation.coeffs() /= norm;
    const float* ls = &model.log_scales[3 * i];
    Eigen::Vector3f scale;
    for (int k = 0; k < 3; ++k) {
      scale[k] = std::max(options.sigma_scale * std::exp(ls[k]), options.min_semi_axis);
    }
    if (!scale.allFinite()) continue;
    out.centres.emplace_back(model.means[3 * i], model.means[3 * i + 1], model.means[3 * i + 2]);
    out.rotations.push_back(rotation);
    out.scales.push_back(scale);
    out.source.push_back(i);
  }
  return out;
}

DepthCaster::DepthCaster() : scene_(std::make_unique<glue::EmbreeScene>()) {}
DepthCaster::DepthCaster(DepthCaster&&) noexcept = default;
DepthCaster& DepthCaster::operator=(DepthCaster&&) noexcept = default;
DepthCaster::~DepthCaster() = default;

DepthCaster DepthCaster::FromMesh(const TriangleMesh& mesh) {
  if (mesh.triangles.empty()) throw Error("depth prior: the mesh has no triangles");
  DepthCaster caster;
  caster.scene_->AddTriangleMesh(mesh.vertices, mesh.triangles);
  caster.scene_->Commit();
  caster.num_primitives_ = mesh.triangles.size();
  return caster;
}

DepthCaster DepthCaster::FromEllipsoids(const Ellipsoids& ellipsoids) {
  if (ellipsoids.size() == 0) {
    throw Error("depth prior: no Gaussian passes the opacity threshold (lower --DepthPrior.min_opacity)");
  }
  DepthCaster caster;
  caster.scene_->AddEllipsoids(ellipsoids.centres, ellipsoids.rotations, ellipsoids.scales);
  caster.scene_->Commit();
  caster.num_primitives_ = ellipsoids.size();
  return caster;
}

DepthCaster DepthCaster::FromModel(const splat::GaussianModel& model, const EllipsoidOptions& options) {
  return FromEllipsoids(GaussiansToEllipsoids(model, options));
}

FloatImage DepthCaster::CastDepth(const View& view, const CastOptions& options) const {
  const PinholeCamera& cam = view.camera;
  if (cam.width <= 0 || cam.height <= 0 || !(cam.fx > 0) || !(cam.fy > 0)) {
    throw Error("depth prior: view '" + view.name + "' has an invalid camera");
  }
  // Whole multiples of 8 rows so that bands never cut the tracer's pixel tiles (at most
  // 8 rows high) and leave packets part empty.
  const int band = (std::max(1, options.rows_per_batch) + 7) / 8 * 8;
  FloatImage depth(cam.width, cam.height, 0.f);
  glue::PinholeRays rays;
  rays.origin = view.Center().cast<float>();
  // Camera-space directions with z = 1: the hit distance t is then the camera z.
  rays.camera_to_world = view.R.transpose().cast<float>();
  rays.fx = cam.fx;
  rays.fy = cam.fy;
  rays.cx = cam.cx;
  rays.cy = cam.cy;
  rays.width = cam.width;
  rays.height = cam.height;
  // Rays are generated inside the tracer's tasks (4x4-pixel packets), straight into the
  // image: the bands only bound the work between two synchronisation points.
  for (int y0 = 0; y0 < cam.height; y0 += band) {
    const int y1 = std::min(cam.height, y0 + band);
    float* out = depth.data.data() + size_t(y0) * cam.width;
    const size_t count = size_t(y1 - y0) * cam.width;
    scene_->IntersectPinhole(rays, y0, y1, std::span<float>(out, count));
    for (size_t i = 0; i < count; ++i) out[i] = std::isfinite(out[i]) ? out[i] : 0.f;
  }
  return depth;
}

FloatImage ValidityMask(const FloatImage& depth) {
  FloatImage mask(depth.width, depth.height, 0.f);
  for (size_t i = 0; i < depth.data.size(); ++i) mask.data[i] = depth.data[i] > 0.f ? 1.f : 0.f;
  return mask;
}

}  // namespace smokegs::priors
