// A posed pinhole view: the camera description every stage after I/O works with.
// Convention (COLMAP / OpenCV): x_cam = R * x_world + t, camera looks down +z,
// image x right, y down; pixel centres at integer + 0.5 (COLMAP's convention:
// u = fx * x/z + cx addresses the continuous image plane whose top-left corner is 0,0).
#pragma once

#include <filesystem>
#include <string>

#include <Eigen/Core>

namespace smokegs::inline io {

struct PinholeCamera {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
};

struct View {
  std::string name;  // image file name as in the model ("0016.JPG")
  PinholeCamera camera;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // world -> camera rotation
  Eigen::Vector3d t = Eigen::Vector3d::Zero();      // world -> camera translation
  std::filesystem::path image_path;                 // where the pixels are (may be empty)

  Eigen::Vector3d Center() const { return -R.transpose() * t; }
};

// The one wording of "this image does not fit its view's camera" (images, pseudo-clean
// frames, depth maps): "<what> is WxH but its camera is CWxCH", or "" when they fit.
inline std::string CameraSizeMismatch(const std::string& what, int width, int height, int camera_width,
                                      int camera_height) {
  if (width == camera_width && height == camera_height) return "";
  return what + " is " + std::to_string(width) + "x" + std::to_string(height) + " but its camera is " +
         std::to_string(camera_width) + "x" + std::to_string(camera_height);
}

}  // namespace smokegs::inline io
