#include "smokegs/io/undistort.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::inline io {
namespace fs = std::filesystem;

namespace {

// OpenCV distortion vector (k1, k2, p1, p2[, k3, k4, k5, k6]) of a COLMAP camera.
cv::Mat OpenCvDistortion(const Camera& c) {
  const auto& p = c.params;
  switch (c.model_id) {
    case 0:
    case 1: return cv::Mat::zeros(1, 4, CV_64F);
    case 2: return (cv::Mat_<double>(1, 4) << p[3], 0, 0, 0);
    case 3: return (cv::Mat_<double>(1, 4) << p[3], p[4], 0, 0);
    case 4: return (cv::Mat_<double>(1, 4) << p[4], p[5], p[6], p[7]);
    case 6: return (cv::Mat_<double>(1, 8) << p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11]);
    case 7:
      if (p[4] == 0) return cv::Mat::zeros(1, 4, CV_64F);
      break;
    default: break;
  }
  return {};
}

}  // namespace

bool CanUndistort(const Camera& camera) {
  const CameraModelInfo* m = FindCameraModel(camera.model_id);
  return m && int(camera.params.size()) == m->num_params && !OpenCvDistortion(camera).empty();
}

Undistorter::Undistorter(const Camera& camera) : distorted_(camera) {
  if (!CanUndistort(camera)) {
    throw Error(std::string("camera ") + std::to_string(camera.camera_id) + " uses the " + camera.ModelName() +
                " model, which SmokeGS cannot undistort; run `colmap image_undistorter` and use its "
                "PINHOLE output");
  }
  const PinholeCamera pin = camera.Pinhole();
  // COLMAP puts pixel centres at +0.5, OpenCV at integers.
  K_ = (cv::Mat_<double>(3, 3) << pin.fx, 0, pin.cx - 0.5, 0, pin.fy, pin.cy - 0.5, 0, 0, 1);
  dist_ = OpenCvDistortion(camera);
  const cv::Size size(int(camera.width), int(camera.height));
  new_K_ = cv::getOptimalNewCameraMatrix(K_, dist_, size, /*alpha=*/0.0, size);
  cv::initUndistortRectifyMap(K_, dist_, cv::Mat(), new_K_, size, CV_32FC1, map_x_, map_y_);
  pinhole_.camera_id = camera.camera_id;
  pinhole_.model_id = 1;
  pinhole_.width = camera.width;
  pinhole_.height = camera.height;
  pinhole_.params = {new_K_.at<double>(0, 0), new_K_.at<double>(1, 1), new_K_.at<double>(0, 2) + 0.5,
                     new_K_.at<double>(1, 2) + 0.5};
}

RgbImage Undistorter::UndistortImage(const RgbImage& distorted) const {
  if (distorted.width != int(distorted_.width) || distorted.height != int(distorted_.height)) {
    throw Error("image is " + std::to_string(distorted.width) + "x" + std::to_string(distorted.height) +
                " but camera " + std::to_string(distorted_.camera_id) + " is " + std::to_string(distorted_.width) +
                "x" + std::to_string(distorted_.height));
  }
  cv::Mat out;
  cv::remap(ToMat(distorted), out, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  return RgbFromMat(out);
}

Eigen::Vector2d Undistorter::UndistortPoint(const Eigen::Vector2d& distorted) const {
  std::vector<cv::Point2d> in{{distorted.x() - 0.5, distorted.y() - 0.5}}, out;
  cv::undistortPoints(in, out, K_, dist_, cv::Mat(), new_K_);
  return {out[0].x + 0.5, out[0].y + 0.5};
}

size_t UndistortWorkspace(const fs::path& image_dir, const fs::path& model_dir, const fs::path& output_dir) {
  CheckOutputNotInsideInput(output_dir, image_dir);
  CheckInputNotWrittenOver(image_dir, output_dir / "images");
  CheckInputNotWrittenOver(model_dir, output_dir / "sparse");
  std::string note;
  Reconstruction model = ReadReconstruction(ResolveModelPath(model_dir, &note));
  std::map<uint32_t, Undistorter> undistorters;
  for (auto& [id, cam] : model.cameras) undistorters.emplace(id, Undistorter(cam));
  // Images go to a staging folder first and move into place only when every one has
  // succeeded, so a bad image leaves no partial output behind.
  std::error_code ec;
  const bool created_output = !fs::exists(output_dir, ec);
  const fs::path staging = output_dir / ".undistort.partial";
  auto cleanup = [&] {
    fs::remove_all(staging, ec);
    if (created_output) fs::remove_all(output_dir, ec);
  };
  size_t written = 0;
  try {
    EnsureDirectory(staging);
    for (auto& [id, img] : model.images) {
      const Undistorter& u = undistorters.at(img.camera_id);
      const fs::path src = image_dir / img.name;
      const RgbImage image = ReadImage(src);
      const fs::path dst = staging / "images" / img.name;
      EnsureDirectory(dst.parent_path());
      try {
        WriteImage(dst, u.UndistortImage(image));
      } catch (const Error& e) {
        throw FileError(src, e.what());
      }
      for (Point2D& p : img.points2D) {
        const Eigen::Vector2d q = u.UndistortPoint({p.x, p.y});
        p.x = q.x();
        p.y = q.y();
      }
      ++written;
    }
    for (auto& [id, cam] : model.cameras) cam = undistorters.at(id).pinhole();
    WriteReconstructionBinary(model, staging / "sparse");
    for (const char* sub : {"images", "sparse"}) {
      for (const auto& e : fs::recursive_directory_iterator(staging / sub)) {
        if (!e.is_regular_file()) continue;
        const fs::path target = output_dir / sub / fs::relative(e.path(), staging / sub);
        EnsureDirectory(target.parent_path());
        fs::rename(e.path(), target);
      }
    }
    fs::remove_all(staging, ec);
  } catch (...) {
    cleanup();
    throw;
  }
  return written;
}

}  // namespace smokegs::inline io
