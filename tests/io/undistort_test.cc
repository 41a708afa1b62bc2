#include "smokegs/io/undistort.h"

#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

// A smooth pattern defined on normalised image coordinates (x/z, y/z).
float Pattern(double x, double y, int c) {
  return float(0.5 + 0.4 * std::sin(9.0 * x + 2.0 * c) * std::cos(7.0 * y - c));
}

Camera OpenCvCamera() {
  Camera cam;
  cam.camera_id = 1;
  cam.model_id = 4;  // OPENCV
  cam.width = 120;
  cam.height = 90;
  cam.params = {100, 102, 60.5, 44.0, -0.12, 0.03, 0.001, -0.0015};
  return cam;
}

// Renders what the distorted camera sees of the pattern: each pixel's ray from
// OpenCV's point undistortion (its iterative inverse is accurate to << 0.01 px here).
RgbImage RenderDistorted(const Camera& cam) {
  const PinholeCamera p = cam.Pinhole();
  cv::Mat K = (cv::Mat_<double>(3, 3) << p.fx, 0, p.cx - 0.5, 0, p.fy, p.cy - 0.5, 0, 0, 1);
  cv::Mat dist = (cv::Mat_<double>(1, 4) << cam.params[4], cam.params[5], cam.params[6], cam.params[7]);
  std::vector<cv::Point2d> pix, norm;
  for (int y = 0; y < int(cam.height); ++y)
    for (int x = 0; x < int(cam.width); ++x) pix.emplace_back(x, y);
  cv::undistortPoints(pix, norm, K, dist, cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-12));
  RgbImage img(int(cam.width), int(cam.height));
  for (size_t i = 0; i < norm.size(); ++i)
    for (int c = 0; c < 3; ++c) img.data[i * 3 + c] = Pattern(norm[i].x, norm[i].y, c);
  return img;
}

TEST(Undistort, RecoversThePinholeView) {
  const Camera cam = OpenCvCamera();
  const Undistorter u(cam);
  EXPECT_EQ(u.pinhole().model_id, 1);
  EXPECT_EQ(u.pinhole().width, cam.width);
  const RgbImage out = u.UndistortImage(RenderDistorted(cam));
  // Compare with the pattern seen by the new pinhole camera (pixel centres at +0.5).
  const PinholeCamera np = u.pinhole().Pinhole();
  double se = 0;
  size_t n = 0;
  for (int y = 2; y < out.height - 2; ++y)
    for (int x = 2; x < out.width - 2; ++x)
      for (int c = 0; c < 3; ++c) {
        const double ref = Pattern((x + 0.5 - np.cx) / np.fx, (y + 0.5 - np.cy) / np.fy, c);
        se += std::pow(out.pixel(x, y)[c] - ref, 2);
        ++n;
      }
  const double psnr = 10 * std::log10(1.0 / (se / n));
  EXPECT_GT(psnr, 35.0) << "undistorted image vs analytic pinhole view";
}

TEST(Undistort, KeypointsMoveToThePinholeProjection) {
  const Camera cam = OpenCvCamera();
  const Undistorter u(cam);
  const PinholeCamera p = cam.Pinhole();
  cv::Mat K = (cv::Mat_<double>(3, 3) << p.fx, 0, p.cx - 0.5, 0, p.fy, p.cy - 0.5, 0, 0, 1);
  cv::Mat dist = (cv::Mat_<double>(1, 4) << cam.params[4], cam.params[5], cam.params[6], cam.params[7]);
  std::vector<cv::Point3d> X{{0.2, -0.1, 1.0}, {-0.3, 0.25, 1.0}};
  std::vector<cv::Point2d> proj;
  cv::projectPoints(X, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, dist, proj);
  const PinholeCamera np = u.pinhole().Pinhole();
  for (size_t i = 0; i < X.size(); ++i) {
    const Eigen::Vector2d q = u.UndistortPoint({proj[i].x + 0.5, proj[i].y + 0.5});
    EXPECT_NEAR(q.x(), np.fx * X[i].x + np.cx, 1e-3);
    EXPECT_NEAR(q.y(), np.fy * X[i].y + np.cy, 1e-3);
  }
}

TEST(Undistort, FisheyeIsRefusedWithTheFix) {
  Camera cam;
  cam.camera_id = 3;
  cam.model_id = 5;  // OPENCV_FISHEYE
  cam.width = 10;
  cam.height = 10;
  cam.params = {5, 5, 5, 5, 0.1, 0, 0, 0};
  EXPECT_ERROR_CONTAINS(Undistorter u(cam), "OPENCV_FISHEYE", "colmap image_undistorter");
}

TEST(Undistort, WorkspaceWritesPinholeModelAndImages) {
  test::TempDir dir;
  Reconstruction model;
  model.cameras[1] = OpenCvCamera();
  Image img;
  img.image_id = 1;
  img.camera_id = 1;
  img.name = "a.png";
  img.points2D.push_back({30.5, 20.5, kInvalidPoint3DId});
  model.images[1] = img;
  WriteReconstructionText(model, dir / "sparse");
  EnsureDirectory(dir / "images");
  WritePng(dir / "images" / "a.png", RenderDistorted(model.cameras[1]));
  EXPECT_EQ(UndistortWorkspace(dir / "images", dir / "sparse", dir / "out"), 1u);
  const Reconstruction out = ReadReconstruction(dir / "out" / "sparse");
  EXPECT_EQ(out.cameras.at(1).model_id, 1);
  EXPECT_TRUE(fs::exists(dir / "out" / "images" / "a.png"));
  EXPECT_NE(out.images.at(1).points2D[0].x, 30.5);
  EXPECT_THROW(UndistortWorkspace(dir / "images", dir / "sparse", dir / "images" / "x"), Error);
  // The workspace itself as output would replace images/ and sparse/ with their undistorted copies.
  const std::string before = ReadFileToString(dir / "images" / "a.png");
  EXPECT_THROW(UndistortWorkspace(dir / "images", dir / "sparse", dir.path()), Error);
  EXPECT_EQ(ReadFileToString(dir / "images" / "a.png"), before);
  EXPECT_EQ(ReadReconstruction(dir / "sparse").cameras.at(1).model_id, model.cameras.at(1).model_id);
}

}  // namespace
}  // namespace smokegs
