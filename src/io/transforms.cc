#include "smokegs/io/transforms.h"

#include <cmath>
#include <map>
#include <tuple>

#include <nlohmann/json.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"

namespace smokegs::inline io {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Intrinsic keys that may be shared at the top level and overridden per frame.
struct IntrinsicFields {
  std::optional<double> fl_x, fl_y, cx, cy, w, h, angle_x, angle_y;
  std::optional<double> k1, k2, k3, k4, p1, p2;
};

std::optional<double> GetNumber(const json& j, const char* key, const fs::path& path, const std::string& where) {
  if (!j.contains(key)) return std::nullopt;
  const json& v = j.at(key);
  if (!v.is_number()) throw FileError(path, where + "'" + key + "' must be a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) throw FileError(path, where + "'" + key + "' is not finite");
  return d;
}

IntrinsicFields ReadIntrinsics(const json& j, const fs::path& path, const std::string& where,
                               const IntrinsicFields& base) {
  IntrinsicFields f = base;
  auto set = [&](std::optional<double>& field, const char* key) {
    if (auto v = GetNumber(j, key, path, where)) field = v;
  };
  set(f.fl_x, "fl_x");
  set(f.fl_y, "fl_y");
  set(f.cx, "cx");
  set(f.cy, "cy");
  set(f.w, "w");
  set(f.h, "h");
  set(f.angle_x, "camera_angle_x");
  set(f.angle_y, "camera_angle_y");
  set(f.k1, "k1");
  set(f.k2, "k2");
  set(f.k3, "k3");
  set(f.k4, "k4");
  set(f.p1, "p1");
  set(f.p2, "p2");
  return f;
}

// Resolves a frame's file_path next to the JSON, trying common extensions when the
// path has none (Blender/NeRF-synthetic writes "./train/r_0").
fs::path ResolveFramePath(const fs::path& json_dir, const std::string& file_path) {
  const fs::path p = json_dir / file_path;
  std::error_code ec;
  if (fs::is_regular_file(p, ec)) return p.lexically_normal();
  if (p.extension().empty() || !fs::exists(p, ec)) {
    for (const char* ext : {".JPG", ".jpg", ".png", ".PNG", ".jpeg", ".JPEG"}) {
      fs::path candidate = p;
      candidate += ext;
      if (fs::is_regular_file(candidate, ec)) return candidate.lexically_normal();
    }
  }
  return {};
}

}  // namespace

Transforms ReadTransforms(const fs::path& path) { return ParseTransforms(ReadFileToString(path), path); }

Transforms ParseTransforms(std::string_view text, const fs::path& path) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for 1e999
    throw FileError(path, std::string("malformed JSON: ") + e.what());
  }
  if (!root.is_object()) throw FileError(path, "expected a JSON object at the top level");
  if (!root.contains("frames") || !root["frames"].is_array()) {
    throw FileError(path, "missing the 'frames' array");
  }
  const IntrinsicFields shared = ReadIntrinsics(root, path, "", {});
  Transforms out;
  size_t index = 0;
  for (const json& frame : root["frames"]) {
    const std::string where = "frame " + std::to_string(index) + ": ";
    if (!frame.is_object()) throw FileError(path, where + "expected an object");
    if (!frame.contains("file_path") || !frame["file_path"].is_string()) {
      throw FileError(path, where + "missing 'file_path'");
    }
    TransformsFrame f;
    f.file_path = frame["file_path"].get<std::string>();
    if (!frame.contains("transform_matrix") || !frame["transform_matrix"].is_array()) {
      throw FileError(path, where + "missing 'transform_matrix'");
    }
    const json& m = frame["transform_matrix"];
    if (m.size() != 4 && m.size() != 3) throw FileError(path, where + "transform_matrix must be 4x4 or 3x4");
    for (size_t r = 0; r < m.size(); ++r) {
      if (!m[r].is_array() || m[r].size() != 4)
        throw FileError(path, where + "transform_matrix rows must have 4 numbers");
      for (int c = 0; c < 4; ++c) {
        if (!m[r][c].is_number()) throw FileError(path, where + "transform_matrix has a non-number");
        const double v = m[r][c].get<double>();
        if (!std::isfinite(v)) throw FileError(path, where + "transform_matrix is not finite");
        f.c2w_opengl(r, c) = v;
      }
    }
    const IntrinsicFields in = ReadIntrinsics(frame, path, where, shared);
    for (const auto& k : {in.k1, in.k2, in.k3, in.k4, in.p1, in.p2}) {
      if (k && *k != 0.0) {
        throw FileError(path, where +
                                  "has lens distortion (k1/k2/k3/k4/p1/p2); undistort the images "
                                  "first (e.g. colmap image_undistorter) and use a pinhole model");
      }
    }
    if (!in.w || !in.h) {
      // Blender-style files have no size: take it from the image.
      const fs::path image = ResolveFramePath(path.parent_path(), f.file_path);
      if (image.empty()) {
        throw FileError(path, where + "no 'w'/'h' and its image '" + f.file_path + "' is missing");
      }
      int w = 0, h = 0;
      ReadImageSize(image, &w, &h);
      f.camera.width = w;
      f.camera.height = h;
    } else {
      // Range-check before the cast: a double outside int's range is undefined behaviour.
      constexpr double kMaxSide = 1 << 20;
      if (!(*in.w >= 1 && *in.w <= kMaxSide && *in.h >= 1 && *in.h <= kMaxSide)) {
        throw FileError(path, where + "image size 'w'/'h' must be in [1, " + std::to_string(int(kMaxSide)) + "]");
      }
      f.camera.width = static_cast<int>(*in.w);
      f.camera.height = static_cast<int>(*in.h);
    }
    if (f.camera.width <= 0 || f.camera.height <= 0) throw FileError(path, where + "image size must be positive");
    const double W = f.camera.width, H = f.camera.height;
    if (in.fl_x)
      f.camera.fx = *in.fl_x;
    else if (in.angle_x)
      f.camera.fx = 0.5 * W / std::tan(0.5 * *in.angle_x);
    else
      throw FileError(path, where + "needs 'fl_x' or 'camera_angle_x'");
    if (in.fl_y)
      f.camera.fy = *in.fl_y;
    else if (in.angle_y)
      f.camera.fy = 0.5 * H / std::tan(0.5 * *in.angle_y);
    else
      f.camera.fy = f.camera.fx;
    f.camera.cx = in.cx.value_or(0.5 * W);
    f.camera.cy = in.cy.value_or(0.5 * H);
    if (!(f.camera.fx > 0) || !(f.camera.fy > 0) || !std::isfinite(f.camera.fx) || !std::isfinite(f.camera.fy)) {
      throw FileError(path, where + "focal length must be positive and finite");
    }
    out.frames.push_back(std::move(f));
    ++index;
  }
  return out;
}

void WriteTransforms(const Transforms& transforms, const fs::path& path) {
  json root = json::object();
  bool shared = !transforms.frames.empty();
  for (const auto& f : transforms.frames) {
    const auto& a = f.camera;
    const auto& b = transforms.frames.front().camera;
    if (a.width != b.width || a.height != b.height || a.fx != b.fx || a.fy != b.fy || a.cx != b.cx || a.cy != b.cy) {
      shared = false;
    }
  }
  auto put_intrinsics = [](json& j, const PinholeCamera& c) {
    j["fl_x"] = c.fx;
    j["fl_y"] = c.fy;
    j["cx"] = c.cx;
    j["cy"] = c.cy;
    j["w"] = c.width;
    j["h"] = c.height;
    j["camera_angle_x"] = 2.0 * std::atan(0.5 * c.width / c.fx);
    j["camera_angle_y"] = 2.0 * std::atan(0.5 * c.height / c.fy);
  };
  if (shared) put_intrinsics(root, transforms.frames.front().camera);
  json frames = json::array();
  for (const auto& f : transforms.frames) {
    json jf;
    jf["file_path"] = f.file_path;
    if (!shared) put_intrinsics(jf, f.camera);
    json m = json::array();
    for (int r = 0; r < 4; ++r) {
      json row = json::array();
      for (int c = 0; c < 4; ++c) row.push_back(f.c2w_opengl(r, c));
      m.push_back(row);
    }
    jf["transform_matrix"] = m;
    frames.push_back(jf);
  }
  root["frames"] = frames;
  WriteFileAtomic(path, root.dump(2) + "\n");
}

Eigen::Matrix4d OpenCvPoseToOpenGlC2W(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Matrix4d c2w = Eigen::Matrix4d::Identity();
  c2w.topLeftCorner<3, 3>() = R.transpose();
  c2w.topRightCorner<3, 1>() = -R.transpose() * t;
  // OpenCV camera axes (x right, y down, z forward) -> OpenGL (x right, y up, z back).
  c2w.col(1) *= -1.0;
  c2w.col(2) *= -1.0;
  return c2w;
}

void OpenGlC2WToOpenCvPose(const Eigen::Matrix4d& c2w_gl, Eigen::Matrix3d* R, Eigen::Vector3d* t) {
  Eigen::Matrix4d c2w = c2w_gl;
  c2w.col(1) *= -1.0;
  c2w.col(2) *= -1.0;
  const Eigen::Matrix3d Rc2w = c2w.topLeftCorner<3, 3>();
  const Eigen::Vector3d C = c2w.topRightCorner<3, 1>();
  *R = Rc2w.transpose();
  *t = -(*R) * C;
}

std::vector<View> ViewsFromTransforms(const Transforms& transforms, const fs::path& json_path,
                                      const TransformsReadOptions& options, std::vector<std::string>* warnings) {
  std::vector<View> views;
  for (const TransformsFrame& f : transforms.frames) {
    View v;
    v.camera = f.camera;
    OpenGlC2WToOpenCvPose(f.c2w_opengl, &v.R, &v.t);
    fs::path image;
    if (options.resolve_images) image = ResolveFramePath(json_path.parent_path(), f.file_path);
    if (options.resolve_images && image.empty()) {
      const std::string msg = json_path.string() + ": frame '" + f.file_path + "' has no image file";
      if (options.require_images) throw Error(msg);
      if (warnings) warnings->push_back(msg + "; skipped");
      continue;
    }
    v.image_path = image;
    v.name = image.empty() ? fs::path(f.file_path).filename().string() : image.filename().string();
    views.push_back(std::move(v));
  }
  return views;
}

Transforms TransformsFromViews(const std::vector<View>& views, const std::string& path_prefix) {
  Transforms t;
  for (const View& v : views) {
    TransformsFrame f;
    f.file_path = path_prefix + v.name;
    f.camera = v.camera;
    f.c2w_opengl = OpenCvPoseToOpenGlC2W(v.R, v.t);
    t.frames.push_back(f);
  }
  return t;
}

Reconstruction ReconstructionFromViews(const std::vector<View>& views) {
  Reconstruction model;
  std::map<std::tuple<int, int, double, double, double, double>, uint32_t> camera_ids;
  uint32_t next_image = 1;
  for (const View& v : views) {
    const auto key =
        std::make_tuple(v.camera.width, v.camera.height, v.camera.fx, v.camera.fy, v.camera.cx, v.camera.cy);
    auto it = camera_ids.find(key);
    if (it == camera_ids.end()) {
      Camera cam;
      cam.camera_id = static_cast<uint32_t>(camera_ids.size() + 1);
      cam.model_id = 1;
      cam.width = v.camera.width;
      cam.height = v.camera.height;
      cam.params = {v.camera.fx, v.camera.fy, v.camera.cx, v.camera.cy};
      model.cameras[cam.camera_id] = cam;
      it = camera_ids.emplace(key, cam.camera_id).first;
    }
    Image img;
    img.image_id = next_image++;
    img.camera_id = it->second;
    img.name = v.name;
    img.qvec = RotationToQuaternion(v.R);
    img.tvec = {v.t.x(), v.t.y(), v.t.z()};
    model.images[img.image_id] = img;
  }
  return model;
}

std::vector<View> ViewsFromReconstruction(const Reconstruction& model, const fs::path& image_dir) {
  std::vector<View> views;
  for (const auto& [id, img] : model.images) {
    View v = model.ViewOf(id);
    if (!image_dir.empty()) v.image_path = image_dir / img.name;
    views.push_back(std::move(v));
  }
  return views;
}

}  // namespace smokegs::inline io
