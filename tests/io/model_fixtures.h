// Random COLMAP models for the I/O tests: every camera model, 2D points, tracks.
#pragma once

#include <random>

#include "smokegs/io/colmap_model.h"

namespace smokegs::test {

inline Reconstruction RandomModel(uint32_t seed, int num_images = 6, int num_points = 40) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Reconstruction model;
  // One camera per model id (all 11), with full-precision random parameters.
  for (const CameraModelInfo& info : CameraModels()) {
    Camera cam;
    cam.camera_id = static_cast<uint32_t>(info.id + 1);
    cam.model_id = info.id;
    cam.width = 640 + info.id;
    cam.height = 480 + 2 * info.id;
    for (int p = 0; p < info.num_params; ++p) {
      cam.params.push_back(p < 3 ? 300.0 + 100.0 * std::abs(u(rng)) : 0.01 * u(rng));
    }
    model.cameras[cam.camera_id] = cam;
  }
  for (int i = 0; i < num_images; ++i) {
    Image img;
    img.image_id = static_cast<uint32_t>(i * 3 + 1);  // non-contiguous ids
    img.qvec = ColmapCanonicalQuaternion({u(rng), u(rng), u(rng), u(rng)});
    img.tvec = {u(rng) * 10, u(rng) * 10, u(rng) * 10};
    img.camera_id = static_cast<uint32_t>(i % 11 + 1);
    img.name = "img_" + std::to_string(1000 + i) + (i % 2 ? ".JPG" : ".png");
    model.images[img.image_id] = img;
  }
  // Points with tracks; each observation gets its own 2D point.
  std::vector<uint32_t> ids;
  for (const auto& [id, img] : model.images) ids.push_back(id);
  for (int k = 0; k < num_points; ++k) {
    Point3D pt;
    pt.point3D_id = static_cast<uint64_t>(k * 7 + 2);
    pt.xyz = {u(rng), u(rng), u(rng) + 3};
    pt.rgb = {uint8_t(rng() % 256), uint8_t(rng() % 256), uint8_t(rng() % 256)};
    pt.error = std::abs(u(rng));
    const int len = 2 + int(rng() % 3);
    for (int t = 0; t < len; ++t) {
      Image& img = model.images[ids[(k + t) % ids.size()]];
      Point2D p2;
      p2.x = 640 * std::abs(u(rng));
      p2.y = 480 * std::abs(u(rng));
      p2.point3D_id = pt.point3D_id;
      pt.track.push_back({img.image_id, static_cast<uint32_t>(img.points2D.size())});
      img.points2D.push_back(p2);
    }
    model.points3D[pt.point3D_id] = pt;
  }
  // Unmatched 2D points (POINT3D_ID -1) too.
  for (auto& [id, img] : model.images) {
    img.points2D.push_back({12.5, 33.25, kInvalidPoint3DId});
  }
  // One image with no 2D points at all (an empty POINTS2D line in text).
  Image empty;
  empty.image_id = 999;
  empty.qvec = ColmapCanonicalQuaternion({1, 0.1, 0.2, 0.3});
  empty.tvec = {0.5, -0.25, 2};
  empty.camera_id = 2;
  empty.name = "no_points.jpg";
  model.images[empty.image_id] = empty;
  return model;
}

inline bool SameModel(const Reconstruction& a, const Reconstruction& b, std::string* why) {
  auto fail = [&](const std::string& w) {
    *why = w;
    return false;
  };
  if (a.cameras.size() != b.cameras.size()) return fail("camera count");
  for (const auto& [id, ca] : a.cameras) {
    auto it = b.cameras.find(id);
    if (it == b.cameras.end()) return fail("camera missing " + std::to_string(id));
    const Camera& cb = it->second;
    if (ca.model_id != cb.model_id || ca.width != cb.width || ca.height != cb.height || ca.params != cb.params) {
      return fail("camera differs " + std::to_string(id));
    }
  }
  if (a.images.size() != b.images.size()) return fail("image count");
  for (const auto& [id, ia] : a.images) {
    auto it = b.images.find(id);
    if (it == b.images.end()) return fail("image missing " + std::to_string(id));
    const Image& ib = it->second;
    if (ia.qvec != ib.qvec || ia.tvec != ib.tvec || ia.camera_id != ib.camera_id || ia.name != ib.name ||
        ia.points2D.size() != ib.points2D.size()) {
      return fail("image differs " + std::to_string(id));
    }
    for (size_t k = 0; k < ia.points2D.size(); ++k) {
      if (ia.points2D[k].x != ib.points2D[k].x || ia.points2D[k].y != ib.points2D[k].y ||
          ia.points2D[k].point3D_id != ib.points2D[k].point3D_id) {
        return fail("point2D differs in image " + std::to_string(id));
      }
    }
  }
  if (a.points3D.size() != b.points3D.size()) return fail("point count");
  for (const auto& [id, pa] : a.points3D) {
    auto it = b.points3D.find(id);
    if (it == b.points3D.end()) return fail("point missing");
    const Point3D& pb = it->second;
    if (pa.xyz != pb.xyz || pa.rgb != pb.rgb || pa.error != pb.error || pa.track.size() != pb.track.size()) {
      return fail("point differs " + std::to_string(id));
    }
    for (size_t k = 0; k < pa.track.size(); ++k) {
      if (pa.track[k].image_id != pb.track[k].image_id || pa.track[k].point2D_idx != pb.track[k].point2D_idx) {
        return fail("track differs");
      }
    }
  }
  return true;
}

}  // namespace smokegs::test
