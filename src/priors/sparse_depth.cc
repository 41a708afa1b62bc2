#include "smokegs/priors/sparse_depth.h"

#include <cmath>
#include <unordered_set>

#include "smokegs/io/error.h"

namespace smokegs::priors {

std::vector<DepthSample> ProjectTrackPoints(const Reconstruction& model, uint32_t image_id, const View& view,
                                            float min_depth) {
  const auto it = model.images.find(image_id);
  if (it == model.images.end()) throw Error("sparse depth: no image with id " + std::to_string(image_id));
  const PinholeCamera& cam = view.camera;
  std::vector<DepthSample> samples;
  std::unordered_set<uint64_t> seen;
  for (const Point2D& p2 : it->second.points2D) {
    if (!p2.HasPoint3D() || !seen.insert(p2.point3D_id).second) continue;
    const auto pt = model.points3D.find(p2.point3D_id);
    if (pt == model.points3D.end()) continue;  // Validate() rejects this; be lenient here
    const Eigen::Vector3d X(pt->second.xyz[0], pt->second.xyz[1], pt->second.xyz[2]);
    const Eigen::Vector3d Xc = view.R * X + view.t;
    if (!(Xc.z() > min_depth)) continue;
    const double u = cam.fx * Xc.x() / Xc.z() + cam.cx;
    const double v = cam.fy * Xc.y() / Xc.z() + cam.cy;
    if (!(u >= 0 && v >= 0 && u < cam.width && v < cam.height)) continue;
    samples.push_back({float(u), float(v), float(Xc.z()), p2.point3D_id});
  }
  return samples;
}

FloatImage SparseDepthMap(const std::vector<DepthSample>& samples, int width, int height) {
  FloatImage map(width, height, 0.f);
  for (const DepthSample& s : samples) {
    const int x = static_cast<int>(std::floor(s.u));
    const int y = static_cast<int>(std::floor(s.v));
    if (x < 0 || y < 0 || x >= width || y >= height || !(s.z > 0.f)) continue;
    float& d = map.at(x, y);
    if (d == 0.f || s.z < d) d = s.z;  // the nearest point wins (occlusion)
  }
  return map;
}

}  // namespace smokegs::priors
