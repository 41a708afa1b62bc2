// COLMAP 3.8 sparse models: cameras / images / points3D in .bin and .txt, read and
// written with COLMAP's exact layouts and number formatting (%.17g). Containers are
// ordered by id, so our output is deterministic (COLMAP writes in hash-map order).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "smokegs/io/view.h"

namespace smokegs::inline io {

// ---------------------------------------------------------------------------
// Camera models (ids, names and parameter counts as in COLMAP's camera_models.h)
// ---------------------------------------------------------------------------
struct CameraModelInfo {
  int id;
  const char* name;
  int num_params;
  const char* params_info;  // e.g. "fx, fy, cx, cy"
};

// All 11 models, ordered by id.
const std::vector<CameraModelInfo>& CameraModels();
// nullptr when unknown.
const CameraModelInfo* FindCameraModel(int id);
const CameraModelInfo* FindCameraModel(const std::string& name);

constexpr uint64_t kInvalidPoint3DId = std::numeric_limits<uint64_t>::max();

struct Camera {
  uint32_t camera_id = 0;
  int model_id = 1;  // PINHOLE
  uint64_t width = 0;
  uint64_t height = 0;
  std::vector<double> params;

  const char* ModelName() const;
  // Pinhole intrinsics (fx, fy, cx, cy) of the models that have a focal length and a
  // principal point (all 11 do). Distortion, if any, is ignored here.
  PinholeCamera Pinhole() const;
  // True for SIMPLE_PINHOLE/PINHOLE, and for distortion models whose distortion
  // parameters are all exactly zero.
  bool IsPinholeEquivalent() const;
};

struct Point2D {
  double x = 0;
  double y = 0;
  uint64_t point3D_id = kInvalidPoint3DId;
  bool HasPoint3D() const { return point3D_id != kInvalidPoint3DId; }
};

struct Image {
  uint32_t image_id = 0;
  std::array<double, 4> qvec{1, 0, 0, 0};  // qw, qx, qy, qz (world -> camera)
  std::array<double, 3> tvec{0, 0, 0};
  uint32_t camera_id = 0;
  std::string name;
  std::vector<Point2D> points2D;

  Eigen::Matrix3d Rotation() const;
  Eigen::Vector3d Translation() const { return {tvec[0], tvec[1], tvec[2]}; }
  Eigen::Vector3d Center() const { return -Rotation().transpose() * Translation(); }
  size_t NumPoints3D() const;
};

struct TrackElement {
  uint32_t image_id = 0;
  uint32_t point2D_idx = 0;
};

struct Point3D {
  uint64_t point3D_id = 0;
  std::array<double, 3> xyz{0, 0, 0};
  std::array<uint8_t, 3> rgb{0, 0, 0};
  double error = -1;
  std::vector<TrackElement> track;
};

struct Reconstruction {
  std::map<uint32_t, Camera> cameras;
  std::map<uint32_t, Image> images;
  std::map<uint64_t, Point3D> points3D;

  // Checks cross references (image -> camera, track -> image/point2D, point2D -> point)
  // and parameter counts; throws Error naming `source` and the offending record.
  void Validate(const std::string& source) const;

  // The view of an image as a pinhole camera (distortion ignored; see undistort.h).
  View ViewOf(uint32_t image_id) const;
  const Image* FindImageByName(const std::string& name) const;
};

enum class ModelFormat { kBinary, kText };

// Which files `dir` holds; throws Error when it has neither a full bin nor txt set.
ModelFormat DetectModelFormat(const std::filesystem::path& dir);

Reconstruction ReadReconstruction(const std::filesystem::path& dir);
Reconstruction ReadReconstructionBinary(const std::filesystem::path& dir);
Reconstruction ReadReconstructionText(const std::filesystem::path& dir);

// Parsers of one file's bytes, appending to *model (`source` names the file in errors).
// The Read* functions above use them; the fuzz targets call them directly. Counts are
// bounded by the bytes left before anything is allocated.
void ParseCamerasBinary(std::string_view bytes, const std::filesystem::path& source, Reconstruction* model);
void ParseImagesBinary(std::string_view bytes, const std::filesystem::path& source, Reconstruction* model);
void ParsePoints3DBinary(std::string_view bytes, const std::filesystem::path& source, Reconstruction* model);
void ParseCamerasText(std::string_view bytes, const std::filesystem::path& source, Reconstruction* model);
void ParseImagesText(std::string_view bytes, const std::filesystem::path& source, Reconstruction* model);
void ParsePoints3DText(std::string_view bytes, const std::filesystem::path& source, Reconstruction* model);

// Writers create `dir` if needed and write each file atomically.
void WriteReconstruction(const Reconstruction& model, const std::filesystem::path& dir, ModelFormat format);
void WriteReconstructionBinary(const Reconstruction& model, const std::filesystem::path& dir);
void WriteReconstructionText(const Reconstruction& model, const std::filesystem::path& dir);

// Given a model folder, returns it. Given a folder of models (`sparse/` with 0/, 1/, ...),
// returns the one with the most registered images and, in *note, which one and why.
std::filesystem::path ResolveModelPath(const std::filesystem::path& path, std::string* note = nullptr);

struct ModelStatistics {
  size_t num_cameras = 0;
  size_t num_images = 0;
  size_t num_points3D = 0;
  size_t num_observations = 0;
  double mean_track_length = 0;
  double mean_observations_per_image = 0;
  double mean_reprojection_error = 0;  // mean of the points' stored errors (COLMAP's)
};
ModelStatistics ComputeModelStatistics(const Reconstruction& model);

// Quaternion helpers with COLMAP's exact arithmetic (bit-compatible normalisation).
std::array<double, 4> NormalizeQuaternion(const std::array<double, 4>& q);
// What COLMAP 3.8 writes for a quaternion it read: it normalises on read and again on
// write. Our readers keep the file's bits; our writers apply this, so a conversion by us
// equals one by `colmap model_converter`, and a model written by either is a fixed point
// (writing it again changes nothing).
std::array<double, 4> ColmapCanonicalQuaternion(const std::array<double, 4>& q);
Eigen::Matrix3d QuaternionToRotation(const std::array<double, 4>& q);
std::array<double, 4> RotationToQuaternion(const Eigen::Matrix3d& R);

}  // namespace smokegs::inline io
