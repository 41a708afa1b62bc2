#include "smokegs/io/colmap_model.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <unordered_map>

#include <Eigen/Geometry>

#include "smokegs/io/binary_io.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::inline io {
namespace fs = std::filesystem;

// ---------------------------------------------------------------------------
// Camera models
// ---------------------------------------------------------------------------
const std::vector<CameraModelInfo>& CameraModels() {
  static const std::vector<CameraModelInfo> models = {
      {0, "SIMPLE_PINHOLE", 3, "f, cx, cy"},
      {1, "PINHOLE", 4, "fx, fy, cx, cy"},
      {2, "SIMPLE_RADIAL", 4, "f, cx, cy, k"},
      {3, "RADIAL", 5, "f, cx, cy, k1, k2"},
      {4, "OPENCV", 8, "fx, fy, cx, cy, k1, k2, p1, p2"},
      {5, "OPENCV_FISHEYE", 8, "fx, fy, cx, cy, k1, k2, k3, k4"},
      {6, "FULL_OPENCV", 12, "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6"},
      {7, "FOV", 5, "fx, fy, cx, cy, omega"},
      {8, "SIMPLE_RADIAL_FISHEYE", 4, "f, cx, cy, k"},
      {9, "RADIAL_FISHEYE", 5, "f, cx, cy, k1, k2"},
      {10, "THIN_PRISM_FISHEYE", 12, "fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sp1, sp2"},
  };
  return models;
}

const CameraModelInfo* FindCameraModel(int id) {
  for (const auto& m : CameraModels()) {
    if (m.id == id) return &m;
  }
  return nullptr;
}

const CameraModelInfo* FindCameraModel(const std::string& name) {
  for (const auto& m : CameraModels()) {
    if (name == m.name) return &m;
  }
  return nullptr;
}

const char* Camera::ModelName() const {
  const CameraModelInfo* m = FindCameraModel(model_id);
  return m ? m->name : "UNKNOWN";
}

namespace {
// Models whose first parameter is a single focal length f (then cx, cy).
bool HasSingleFocal(int model_id) {
  return model_id == 0 || model_id == 2 || model_id == 3 || model_id == 8 || model_id == 9;
}
}  // namespace

PinholeCamera Camera::Pinhole() const {
  PinholeCamera cam;
  cam.width = static_cast<int>(width);
  cam.height = static_cast<int>(height);
  if (HasSingleFocal(model_id)) {
    cam.fx = cam.fy = params.at(0);
    cam.cx = params.at(1);
    cam.cy = params.at(2);
  } else {
    cam.fx = params.at(0);
    cam.fy = params.at(1);
    cam.cx = params.at(2);
    cam.cy = params.at(3);
  }
  return cam;
}

bool Camera::IsPinholeEquivalent() const {
  if (model_id == 0 || model_id == 1) return true;
  // FOV's omega = 0 means no distortion; fisheye models are never pinhole (their
  // projection is equidistant even with zero coefficients).
  if (model_id == 5 || model_id == 8 || model_id == 9 || model_id == 10) return false;
  const size_t first = HasSingleFocal(model_id) ? 3 : 4;
  for (size_t i = first; i < params.size(); ++i) {
    if (params[i] != 0.0) return false;
  }
  return true;
}

// ---------------------------------------------------------------------------
// Quaternions (COLMAP's arithmetic, so normalisation is bit-compatible)
// ---------------------------------------------------------------------------
std::array<double, 4> NormalizeQuaternion(const std::array<double, 4>& q) {
  // Eigen's vectorised squaredNorm (SSE2 or AVX, as Debian's COLMAP is built) sums
  // lanes pairwise: (q0^2 + q2^2) + (q1^2 + q3^2). Compiled without FMA contraction.
  const double norm = std::sqrt((q[0] * q[0] + q[2] * q[2]) + (q[1] * q[1] + q[3] * q[3]));
  if (norm == 0) return {1.0, q[1], q[2], q[3]};
  return {q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm};
}

std::array<double, 4> ColmapCanonicalQuaternion(const std::array<double, 4>& q) {
  // COLMAP normalises on read and on write: one conversion maps q to N(N(q)). That map
  // is not idempotent in floating point (about 2 % of quaternions move by an ulp on a
  // second pass, some cycle). We follow its orbit until it repeats and return the
  // smallest member of the cycle it falls into: this equals COLMAP's output whenever
  // COLMAP's output is itself stable, and makes every round trip bit-identical.
  auto step = [](const std::array<double, 4>& x) { return NormalizeQuaternion(NormalizeQuaternion(x)); };
  std::array<double, 4> first = step(q);
  if (step(first) == first) return first;  // the common case
  // Rare orbits drift for thousands of steps before they repeat.
  std::map<std::array<double, 4>, size_t> seen = {{first, 0}};
  std::vector<std::array<double, 4>> orbit = {first};
  for (size_t i = 1; i < (size_t(1) << 20); ++i) {
    const std::array<double, 4> next = step(orbit.back());
    const auto it = seen.find(next);
    if (it != seen.end()) return *std::min_element(orbit.begin() + it->second, orbit.end());
    seen.emplace(next, i);
    orbit.push_back(next);
  }
  return orbit.back();
}

Eigen::Matrix3d QuaternionToRotation(const std::array<double, 4>& q) {
  const std::array<double, 4> n = NormalizeQuaternion(q);
  return Eigen::Quaterniond(n[0], n[1], n[2], n[3]).toRotationMatrix();
}

std::array<double, 4> RotationToQuaternion(const Eigen::Matrix3d& R) {
  const Eigen::Quaterniond q(R);
  std::array<double, 4> out{q.w(), q.x(), q.y(), q.z()};
  if (out[0] < 0) {
    for (double& v : out) v = -v;  // canonical: non-negative w
  }
  return NormalizeQuaternion(out);
}

Eigen::Matrix3d Image::Rotation() const { return QuaternionToRotation(qvec); }

size_t Image::NumPoints3D() const {
  size_t n = 0;
  for (const Point2D& p : points2D) n += p.HasPoint3D();
  return n;
}

// ---------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------
void Reconstruction::Validate(const std::string& source) const {
  auto fail = [&](const std::string& what) { throw Error(source + ": " + what); };
  for (const auto& [id, cam] : cameras) {
    const CameraModelInfo* m = FindCameraModel(cam.model_id);
    if (!m) fail("camera " + std::to_string(id) + " has unknown model id " + std::to_string(cam.model_id));
    if (int(cam.params.size()) != m->num_params) {
      fail("camera " + std::to_string(id) + " (" + m->name + ") has " + std::to_string(cam.params.size()) +
           " parameters, the model needs " + std::to_string(m->num_params) + " (" + m->params_info + ")");
    }
    if (cam.width == 0 || cam.height == 0 || cam.width > (1u << 20) || cam.height > (1u << 20)) {
      fail("camera " + std::to_string(id) + " has an invalid size " + std::to_string(cam.width) + "x" +
           std::to_string(cam.height));
    }
    for (double p : cam.params) {
      if (!std::isfinite(p)) fail("camera " + std::to_string(id) + " has a non-finite parameter");
    }
  }
  for (const auto& [id, img] : images) {
    if (!cameras.count(img.camera_id)) {
      fail("image " + std::to_string(id) + " (" + img.name + ") refers to missing camera " +
           std::to_string(img.camera_id));
    }
    for (double v : img.qvec) {
      if (!std::isfinite(v)) fail("image " + std::to_string(id) + " (" + img.name + ") has a non-finite rotation");
    }
    for (double v : img.tvec) {
      if (!std::isfinite(v)) fail("image " + std::to_string(id) + " (" + img.name + ") has a non-finite translation");
    }
    for (size_t k = 0; k < img.points2D.size(); ++k) {
      const Point2D& p = img.points2D[k];
      if (!std::isfinite(p.x) || !std::isfinite(p.y)) {
        fail("image " + std::to_string(id) + " point2D " + std::to_string(k) + " is not finite");
      }
      if (p.HasPoint3D() && !points3D.count(p.point3D_id)) {
        fail("image " + std::to_string(id) + " (" + img.name + ") point2D " + std::to_string(k) +
             " refers to missing point3D " + std::to_string(p.point3D_id));
      }
    }
  }
  for (const auto& [id, pt] : points3D) {
    for (double v : pt.xyz) {
      if (!std::isfinite(v)) fail("point3D " + std::to_string(id) + " has a non-finite position");
    }
    for (const TrackElement& t : pt.track) {
      auto it = images.find(t.image_id);
      if (it == images.end()) {
        fail("point3D " + std::to_string(id) + " track names missing image " + std::to_string(t.image_id));
      }
      if (t.point2D_idx >= it->second.points2D.size()) {
        fail("point3D " + std::to_string(id) + " track names point2D " + std::to_string(t.point2D_idx) + " of image " +
             std::to_string(t.image_id) + ", which has only " + std::to_string(it->second.points2D.size()));
      }
    }
  }
}

View Reconstruction::ViewOf(uint32_t image_id) const {
  const Image& img = images.at(image_id);
  View view;
  view.name = img.name;
  view.camera = cameras.at(img.camera_id).Pinhole();
  view.R = img.Rotation();
  view.t = img.Translation();
  return view;
}

const Image* Reconstruction::FindImageByName(const std::string& name) const {
  for (const auto& [id, img] : images) {
    if (img.name == name) return &img;
  }
  return nullptr;
}

// ---------------------------------------------------------------------------
// Binary format
// ---------------------------------------------------------------------------
namespace {}  // namespace

void ParseCamerasBinary(std::string_view bytes, const fs::path& path, Reconstruction* model) {
  BinaryReader in(bytes, path);
  const uint64_t n = in.ReadCount(4 + 4 + 8 + 8, "the number of cameras");
  for (uint64_t i = 0; i < n; ++i) {
    Camera cam;
    cam.camera_id = in.Read<uint32_t>("a camera id");
    cam.model_id = in.Read<int32_t>("a camera model id");
    cam.width = in.Read<uint64_t>("a camera width");
    cam.height = in.Read<uint64_t>("a camera height");
    const CameraModelInfo* m = FindCameraModel(cam.model_id);
    if (!m) {
      throw FileError(path, "camera " + std::to_string(cam.camera_id) + " has unknown model id " +
                                std::to_string(cam.model_id) + " (COLMAP knows ids 0..10)");
    }
    cam.params.resize(m->num_params);
    for (double& p : cam.params) p = in.Read<double>("camera parameters");
    if (!model->cameras.emplace(cam.camera_id, cam).second) {
      throw FileError(path, "duplicate camera id " + std::to_string(cam.camera_id));
    }
  }
  in.ExpectEnd();
}

void ParseImagesBinary(std::string_view bytes, const fs::path& path, Reconstruction* model) {
  BinaryReader in(bytes, path);
  const uint64_t n = in.ReadCount(4 + 7 * 8 + 4 + 1 + 8, "the number of images");
  for (uint64_t i = 0; i < n; ++i) {
    Image img;
    img.image_id = in.Read<uint32_t>("an image id");
    for (double& q : img.qvec) q = in.Read<double>("an image rotation");
    for (double& t : img.tvec) t = in.Read<double>("an image translation");
    img.camera_id = in.Read<uint32_t>("an image camera id");
    img.name = in.ReadCString("an image name");
    const uint64_t np = in.ReadCount(8 + 8 + 8, "the number of 2D points");
    img.points2D.resize(np);
    for (Point2D& p : img.points2D) {
      p.x = in.Read<double>("a 2D point");
      p.y = in.Read<double>("a 2D point");
      p.point3D_id = in.Read<uint64_t>("a 2D point's 3D point id");
    }
    const uint32_t id = img.image_id;
    if (!model->images.emplace(id, std::move(img)).second) {
      throw FileError(path, "duplicate image id " + std::to_string(id));
    }
  }
  in.ExpectEnd();
}

void ParsePoints3DBinary(std::string_view bytes, const fs::path& path, Reconstruction* model) {
  BinaryReader in(bytes, path);
  const uint64_t n = in.ReadCount(8 + 24 + 3 + 8 + 8, "the number of 3D points");
  for (uint64_t i = 0; i < n; ++i) {
    Point3D pt;
    pt.point3D_id = in.Read<uint64_t>("a point3D id");
    for (double& v : pt.xyz) v = in.Read<double>("a point3D position");
    for (uint8_t& c : pt.rgb) c = in.Read<uint8_t>("a point3D colour");
    pt.error = in.Read<double>("a point3D error");
    const uint64_t nt = in.ReadCount(8, "a track length");
    pt.track.resize(nt);
    for (TrackElement& t : pt.track) {
      t.image_id = in.Read<uint32_t>("a track image id");
      t.point2D_idx = in.Read<uint32_t>("a track point2D index");
    }
    const uint64_t id = pt.point3D_id;
    if (!model->points3D.emplace(id, std::move(pt)).second) {
      throw FileError(path, "duplicate point3D id " + std::to_string(id));
    }
  }
  in.ExpectEnd();
}

// ---------------------------------------------------------------------------
// Text format
// ---------------------------------------------------------------------------
namespace {
std::string FormatDouble(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

// Splits a data line into whitespace-separated tokens.
std::vector<std::string> Tokens(const std::string& line) {
  std::vector<std::string> tokens;
  std::istringstream ss(line);
  std::string t;
  while (ss >> t) tokens.push_back(t);
  return tokens;
}

// Line-oriented reader that skips comments and tracks line numbers for messages.
class TextReader {
 public:
  TextReader(std::string_view text, fs::path path) : path_(std::move(path)), stream_(std::string(text)) {}

  // Next data line (comments skipped). With `keep_empty`, an empty line is returned as
  // data (an image's empty 2D point list); otherwise empty lines are skipped.
  bool Next(std::string* line, bool keep_empty = false) {
    while (std::getline(stream_, *line)) {
      ++line_number_;
      if (!line->empty() && line->back() == '\r') line->pop_back();
      const auto first = line->find_first_not_of(" \t");
      if (first == std::string::npos) {
        if (keep_empty) return true;
        continue;
      }
      if ((*line)[first] == '#') continue;
      return true;
    }
    return false;
  }

  Error Fail(const std::string& what) const {
    return FileError(path_, "line " + std::to_string(line_number_) + ": " + what);
  }

  double Double(const std::string& token) const {
    char* end = nullptr;
    const double v = std::strtod(token.c_str(), &end);
    if (end != token.c_str() + token.size()) throw Fail("'" + token + "' is not a number");
    if (!std::isfinite(v)) throw Fail("non-finite number '" + token + "'");
    return v;
  }

  template <typename T>
  T Integer(const std::string& token) const {
    char* end = nullptr;
    errno = 0;
    if constexpr (std::is_signed_v<T>) {
      const long long v = std::strtoll(token.c_str(), &end, 10);
      if (end != token.c_str() + token.size() || errno || v < std::numeric_limits<T>::min() ||
          v > std::numeric_limits<T>::max()) {
        throw Fail("'" + token + "' is not a valid integer here");
      }
      return static_cast<T>(v);
    } else {
      if (!token.empty() && token[0] == '-') throw Fail("'" + token + "' must not be negative");
      const unsigned long long v = std::strtoull(token.c_str(), &end, 10);
      if (end != token.c_str() + token.size() || errno || v > std::numeric_limits<T>::max()) {
        throw Fail("'" + token + "' is not a valid integer here");
      }
      return static_cast<T>(v);
    }
  }

 private:
  fs::path path_;
  std::istringstream stream_;
  size_t line_number_ = 0;
};

}  // namespace

void ParseCamerasText(std::string_view bytes, const fs::path& path, Reconstruction* model) {
  TextReader in(bytes, path);
  std::string line;
  while (in.Next(&line)) {
    const auto tok = Tokens(line);
    if (tok.size() < 4) throw in.Fail("expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]");
    Camera cam;
    cam.camera_id = in.Integer<uint32_t>(tok[0]);
    const CameraModelInfo* m = FindCameraModel(tok[1]);
    if (!m) throw in.Fail("unknown camera model '" + tok[1] + "'");
    cam.model_id = m->id;
    cam.width = in.Integer<uint64_t>(tok[2]);
    cam.height = in.Integer<uint64_t>(tok[3]);
    if (int(tok.size()) - 4 != m->num_params) {
      throw in.Fail(std::string("camera model ") + m->name + " needs " + std::to_string(m->num_params) +
                    " parameters (" + m->params_info + "), got " + std::to_string(tok.size() - 4));
    }
    for (size_t i = 4; i < tok.size(); ++i) cam.params.push_back(in.Double(tok[i]));
    if (!model->cameras.emplace(cam.camera_id, cam).second) {
      throw in.Fail("duplicate camera id " + std::to_string(cam.camera_id));
    }
  }
}

void ParseImagesText(std::string_view bytes, const fs::path& path, Reconstruction* model) {
  TextReader in(bytes, path);
  std::string line;
  while (in.Next(&line)) {
    // IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME (the name may contain spaces? COLMAP
    // reads it as one token; we take the rest of the line to be forgiving).
    std::istringstream ss(line);
    std::vector<std::string> tok;
    std::string t;
    for (int i = 0; i < 9 && ss >> t; ++i) tok.push_back(t);
    std::string name;
    std::getline(ss, name);
    const auto first = name.find_first_not_of(" \t");
    name = first == std::string::npos ? "" : name.substr(first);
    while (!name.empty() && (name.back() == ' ' || name.back() == '\t')) name.pop_back();
    if (tok.size() < 9 || name.empty()) {
      throw in.Fail("expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
    }
    Image img;
    img.image_id = in.Integer<uint32_t>(tok[0]);
    for (int i = 0; i < 4; ++i) img.qvec[i] = in.Double(tok[1 + i]);
    for (int i = 0; i < 3; ++i) img.tvec[i] = in.Double(tok[5 + i]);
    img.camera_id = in.Integer<uint32_t>(tok[8]);
    img.name = name;
    std::string points_line;
    if (!in.Next(&points_line, /*keep_empty=*/true)) {
      throw in.Fail("image " + std::to_string(img.image_id) + " has no POINTS2D line");
    }
    const auto pts = Tokens(points_line);
    if (pts.size() % 3 != 0) throw in.Fail("POINTS2D must be triples (X, Y, POINT3D_ID)");
    img.points2D.resize(pts.size() / 3);
    for (size_t k = 0; k < img.points2D.size(); ++k) {
      Point2D& p = img.points2D[k];
      p.x = in.Double(pts[3 * k]);
      p.y = in.Double(pts[3 * k + 1]);
      const std::string& id = pts[3 * k + 2];
      p.point3D_id = id == "-1" ? kInvalidPoint3DId : in.Integer<uint64_t>(id);
    }
    if (!model->images.emplace(img.image_id, std::move(img)).second) {
      throw in.Fail("duplicate image id");
    }
  }
}

void ParsePoints3DText(std::string_view bytes, const fs::path& path, Reconstruction* model) {
  TextReader in(bytes, path);
  std::string line;
  while (in.Next(&line)) {
    const auto tok = Tokens(line);
    if (tok.size() < 8 || (tok.size() - 8) % 2 != 0) {
      throw in.Fail("expected POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX)");
    }
    Point3D pt;
    pt.point3D_id = in.Integer<uint64_t>(tok[0]);
    for (int i = 0; i < 3; ++i) pt.xyz[i] = in.Double(tok[1 + i]);
    for (int i = 0; i < 3; ++i) pt.rgb[i] = in.Integer<uint8_t>(tok[4 + i]);
    pt.error = in.Double(tok[7]);
    for (size_t k = 8; k < tok.size(); k += 2) {
      pt.track.push_back({in.Integer<uint32_t>(tok[k]), in.Integer<uint32_t>(tok[k + 1])});
    }
    if (!model->points3D.emplace(pt.point3D_id, std::move(pt)).second) {
      throw in.Fail("duplicate point3D id");
    }
  }
}

// ---------------------------------------------------------------------------
// Public readers / writers
// ---------------------------------------------------------------------------
ModelFormat DetectModelFormat(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw FileError(dir, "model folder does not exist");
  auto has_all = [&](const char* ext) {
    for (const char* f : {"cameras", "images", "points3D"}) {
      if (!fs::is_regular_file(dir / (std::string(f) + ext), ec)) return false;
    }
    return true;
  };
  if (has_all(".bin")) return ModelFormat::kBinary;
  if (has_all(".txt")) return ModelFormat::kText;
  std::string found;
  for (const char* f : {"cameras.bin", "images.bin", "points3D.bin", "cameras.txt", "images.txt", "points3D.txt"}) {
    if (fs::exists(dir / f, ec)) found += std::string(found.empty() ? "" : ", ") + f;
  }
  throw FileError(dir, "not a COLMAP model: needs cameras, images and points3D as .bin or .txt" +
                           (found.empty() ? std::string(" (folder has none)") : " (found only " + found + ")"));
}

Reconstruction ReadReconstructionBinary(const fs::path& dir) {
  Reconstruction model;
  ParseCamerasBinary(ReadFileToString(dir / "cameras.bin"), dir / "cameras.bin", &model);
  ParseImagesBinary(ReadFileToString(dir / "images.bin"), dir / "images.bin", &model);
  ParsePoints3DBinary(ReadFileToString(dir / "points3D.bin"), dir / "points3D.bin", &model);
  model.Validate(dir.string());
  return model;
}

Reconstruction ReadReconstructionText(const fs::path& dir) {
  Reconstruction model;
  ParseCamerasText(ReadFileToString(dir / "cameras.txt"), dir / "cameras.txt", &model);
  ParseImagesText(ReadFileToString(dir / "images.txt"), dir / "images.txt", &model);
  ParsePoints3DText(ReadFileToString(dir / "points3D.txt"), dir / "points3D.txt", &model);
  model.Validate(dir.string());
  return model;
}

Reconstruction ReadReconstruction(const fs::path& dir) {
  return DetectModelFormat(dir) == ModelFormat::kBinary ? ReadReconstructionBinary(dir) : ReadReconstructionText(dir);
}

ModelStatistics ComputeModelStatistics(const Reconstruction& model) {
  ModelStatistics s;
  s.num_cameras = model.cameras.size();
  s.num_images = model.images.size();
  s.num_points3D = model.points3D.size();
  for (const auto& [id, img] : model.images) s.num_observations += img.NumPoints3D();
  s.mean_observations_per_image = s.num_images ? double(s.num_observations) / double(s.num_images) : 0.0;
  s.mean_track_length = s.num_points3D ? double(s.num_observations) / double(s.num_points3D) : 0.0;
  double err = 0;
  size_t n = 0;
  for (const auto& [id, pt] : model.points3D) {
    if (pt.error >= 0) {
      err += pt.error;
      ++n;
    }
  }
  s.mean_reprojection_error = n ? err / double(n) : 0.0;
  return s;
}

void WriteReconstructionBinary(const Reconstruction& model, const fs::path& dir) {
  EnsureDirectory(dir);
  {
    BinaryWriter out;
    out.Write<uint64_t>(model.cameras.size());
    for (const auto& [id, cam] : model.cameras) {
      out.Write<uint32_t>(id);
      out.Write<int32_t>(cam.model_id);
      out.Write<uint64_t>(cam.width);
      out.Write<uint64_t>(cam.height);
      for (double p : cam.params) out.Write<double>(p);
    }
    WriteFileAtomic(dir / "cameras.bin", out.bytes());
  }
  {
    BinaryWriter out;
    out.Write<uint64_t>(model.images.size());
    for (const auto& [id, img] : model.images) {
      out.Write<uint32_t>(id);
      for (double q : ColmapCanonicalQuaternion(img.qvec)) out.Write<double>(q);
      for (double t : img.tvec) out.Write<double>(t);
      out.Write<uint32_t>(img.camera_id);
      out.WriteCString(img.name);
      out.Write<uint64_t>(img.points2D.size());
      for (const Point2D& p : img.points2D) {
        out.Write<double>(p.x);
        out.Write<double>(p.y);
        out.Write<uint64_t>(p.point3D_id);
      }
    }
    WriteFileAtomic(dir / "images.bin", out.bytes());
  }
  {
    BinaryWriter out;
    out.Write<uint64_t>(model.points3D.size());
    for (const auto& [id, pt] : model.points3D) {
      out.Write<uint64_t>(id);
      for (double v : pt.xyz) out.Write<double>(v);
      for (uint8_t c : pt.rgb) out.Write<uint8_t>(c);
      out.Write<double>(pt.error);
      out.Write<uint64_t>(pt.track.size());
      for (const TrackElement& t : pt.track) {
        out.Write<uint32_t>(t.image_id);
        out.Write<uint32_t>(t.point2D_idx);
      }
    }
    WriteFileAtomic(dir / "points3D.bin", out.bytes());
  }
}

void WriteReconstructionText(const Reconstruction& model, const fs::path& dir) {
  EnsureDirectory(dir);
  const ModelStatistics stats = ComputeModelStatistics(model);
  {
    std::string s;
    s += "# Camera list with one line of data per camera:\n";
    s += "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
    s += "# Number of cameras: " + std::to_string(model.cameras.size()) + "\n";
    for (const auto& [id, cam] : model.cameras) {
      s += std::to_string(id) + " " + cam.ModelName() + " " + std::to_string(cam.width) + " " +
           std::to_string(cam.height);
      for (double p : cam.params) s += " " + FormatDouble(p);
      s += "\n";
    }
    WriteFileAtomic(dir / "cameras.txt", s);
  }
  {
    std::string s;
    s += "# Image list with two lines of data per image:\n";
    s += "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n";
    s += "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
    s += "# Number of images: " + std::to_string(model.images.size()) +
         ", mean observations per image: " + FormatDouble(stats.mean_observations_per_image) + "\n";
    for (const auto& [id, img] : model.images) {
      s += std::to_string(id);
      for (double q : ColmapCanonicalQuaternion(img.qvec)) s += " " + FormatDouble(q);
      for (double t : img.tvec) s += " " + FormatDouble(t);
      s += " " + std::to_string(img.camera_id) + " " + img.name + "\n";
      bool first = true;
      for (const Point2D& p : img.points2D) {
        if (!first) s += " ";
        first = false;
        s += FormatDouble(p.x) + " " + FormatDouble(p.y) + " " +
             (p.HasPoint3D() ? std::to_string(p.point3D_id) : std::string("-1"));
      }
      s += "\n";
    }
    WriteFileAtomic(dir / "images.txt", s);
  }
  {
    std::string s;
    s += "# 3D point list with one line of data per point:\n";
    s += "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
    s += "# Number of points: " + std::to_string(model.points3D.size()) +
         ", mean track length: " + FormatDouble(stats.mean_track_length) + "\n";
    for (const auto& [id, pt] : model.points3D) {
      s += std::to_string(id);
      for (double v : pt.xyz) s += " " + FormatDouble(v);
      for (uint8_t c : pt.rgb) s += " " + std::to_string(int(c));
      s += " " + FormatDouble(pt.error);
      for (const TrackElement& t : pt.track) {
        s += " " + std::to_string(t.image_id) + " " + std::to_string(t.point2D_idx);
      }
      s += "\n";
    }
    WriteFileAtomic(dir / "points3D.txt", s);
  }
}

void WriteReconstruction(const Reconstruction& model, const fs::path& dir, ModelFormat format) {
  if (format == ModelFormat::kBinary)
    WriteReconstructionBinary(model, dir);
  else
    WriteReconstructionText(model, dir);
}

fs::path ResolveModelPath(const fs::path& path, std::string* note) {
  std::error_code ec;
  if (!fs::is_directory(path, ec)) throw FileError(path, "model folder does not exist");
  try {
    DetectModelFormat(path);
    return path;
  } catch (const Error&) {
  }
  // A folder of models (sparse/0, sparse/1, ...): pick the one with most images.
  std::vector<fs::path> candidates;
  for (const auto& entry : fs::directory_iterator(path)) {
    if (!entry.is_directory()) continue;
    try {
      DetectModelFormat(entry.path());
      candidates.push_back(entry.path());
    } catch (const Error&) {
    }
  }
  if (candidates.empty()) {
    throw FileError(path,
                    "no COLMAP model here: expected cameras/images/points3D (.bin or .txt) "
                    "in this folder or in a subfolder such as 0/");
  }
  std::sort(candidates.begin(), candidates.end());
  fs::path best;
  size_t best_images = 0;
  std::string summary;
  for (const fs::path& c : candidates) {
    const size_t n = ReadReconstruction(c).images.size();
    summary += (summary.empty() ? "" : ", ") + c.filename().string() + ": " + std::to_string(n);
    if (best.empty() || n > best_images) {
      best = c;
      best_images = n;
    }
  }
  if (note && candidates.size() > 1) {
    *note = "found " + std::to_string(candidates.size()) + " models in " + path.string() + " (" + summary +
            " registered images); using " + best.string();
  }
  return best;
}

}  // namespace smokegs::inline io
