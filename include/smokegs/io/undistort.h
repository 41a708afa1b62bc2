// Undistortion of COLMAP cameras to PINHOLE with OpenCV, for the models OpenCV can
// express: SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV (and zero-distortion models).
// The new camera keeps the image size and crops to pixels that are valid everywhere
// (OpenCV's getOptimalNewCameraMatrix with alpha = 0), so no black borders appear.
// Fisheye, FOV and thin-prism models are refused with a message pointing at
// `colmap image_undistorter`.
#pragma once

#include <filesystem>
#include <string>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/image.h"

namespace smokegs::inline io {

// True when UndistortCamera accepts the model.
bool CanUndistort(const Camera& camera);

class Undistorter {
 public:
  // Throws Error naming the camera model when it cannot be undistorted.
  explicit Undistorter(const Camera& camera);

  const Camera& pinhole() const { return pinhole_; }  // PINHOLE, same size
  RgbImage UndistortImage(const RgbImage& distorted) const;
  // A keypoint of the distorted image -> its position in the undistorted image.
  Eigen::Vector2d UndistortPoint(const Eigen::Vector2d& distorted) const;

 private:
  Camera distorted_;
  Camera pinhole_;
  cv::Mat K_, dist_, new_K_;  // OpenCV convention (pixel centres at integers)
  cv::Mat map_x_, map_y_;
};

// Undistorts a whole workspace like `colmap image_undistorter`: OUT/images/<name> and a
// PINHOLE model in OUT/sparse/ (binary), keypoints moved accordingly. Returns the
// number of images written.
size_t UndistortWorkspace(const std::filesystem::path& image_dir, const std::filesystem::path& model_dir,
                          const std::filesystem::path& output_dir);

}  // namespace smokegs::inline io
