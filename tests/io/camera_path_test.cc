// Fly-through paths: the spline passes through every key view and moves smoothly between
// them; the orbit circles the point the cameras look at, each camera looking at it.
#include "smokegs/io/camera_path.h"

#include <cmath>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "test_util.h"

namespace smokegs {
namespace {

// A camera at `centre` looking at `target`, image y pointing down (world up is +y here).
View LookAt(const std::string& name, const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d y = (Eigen::Vector3d(0, -1, 0) - Eigen::Vector3d(0, -1, 0).dot(z) * z).normalized();
  View v;
  v.name = name;
  v.camera = {64, 48, 50, 50, 32, 24};
  v.R.row(0) = y.cross(z);
  v.R.row(1) = y;
  v.R.row(2) = z;
  v.t = -v.R * centre;
  return v;
}

// Five cameras on an arc of radius 3 at height 1, all looking at (0.2, 0, 0.1).
std::vector<View> Arc(const Eigen::Vector3d& target) {
  std::vector<View> keys;
  for (int k = 0; k < 5; ++k) {
    const double a = 0.3 * k;
    keys.push_back(LookAt("v" + std::to_string(k) + ".png",
                          target + Eigen::Vector3d(3 * std::sin(a), 1.0, -3 * std::cos(a)), target));
  }
  return keys;
}

TEST(CameraPath, SplinePassesThroughEveryKeyAndMovesSmoothly) {
  const std::vector<View> keys = Arc({0.2, 0, 0.1});
  const std::vector<PathView> path = SplinePath(keys, 4);
  ASSERT_EQ(path.size(), 17u);  // (5 - 1) * 4 + 1
  EXPECT_EQ(path.front().view.name, "path_000000.png");
  for (size_t k = 0; k < keys.size(); ++k) {
    const View& v = path[4 * k].view;
    EXPECT_NEAR((v.Center() - keys[k].Center()).norm(), 0, 1e-9) << k;
    EXPECT_NEAR((v.R - keys[k].R).norm(), 0, 1e-9) << k;
    EXPECT_DOUBLE_EQ(path[4 * k].key, double(k));
    EXPECT_EQ(path[4 * k].nearest, k);
  }
  // Between keys the step is about a quarter of the key spacing, never a jump.
  const double spacing = (keys[1].Center() - keys[0].Center()).norm();
  for (size_t f = 1; f < path.size(); ++f) {
    const double step = (path[f].view.Center() - path[f - 1].view.Center()).norm();
    EXPECT_GT(step, 0.15 * spacing) << f;
    EXPECT_LT(step, 0.35 * spacing) << f;
    const Eigen::AngleAxisd turn(path[f].view.R * path[f - 1].view.R.transpose());
    EXPECT_LT(turn.angle(), 0.15) << f;
    EXPECT_NEAR((path[f].view.R * path[f].view.R.transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-9);
  }
  EXPECT_ERROR_CONTAINS(SplinePath({keys[0]}, 4), "at least 2 views");
  std::vector<View> mixed = keys;
  mixed[2].camera.width = 32;
  EXPECT_ERROR_CONTAINS(SplinePath(mixed, 4), "v2.png is 32x48 but v0.png is 64x48");
}

TEST(CameraPath, OrbitCirclesTheLookAtCentre) {
  const Eigen::Vector3d target(0.2, 0, 0.1);
  const std::vector<View> keys = Arc(target);
  EXPECT_NEAR((LookAtCentre(keys) - target).norm(), 0, 1e-9);
  const std::vector<PathView> orbit = OrbitPath(keys, 36);
  ASSERT_EQ(orbit.size(), 36u);
  for (const PathView& pv : orbit) {
    const Eigen::Vector3d c = pv.view.Center(), r = c - target;
    EXPECT_NEAR(r.y(), 1.0, 1e-9);                              // the cameras' height
    EXPECT_NEAR(std::hypot(r.x(), r.z()), 3.0, 1e-9);           // their distance across up
    const Eigen::Vector3d axis = pv.view.R.row(2).transpose();  // looks at the centre
    EXPECT_NEAR((axis - (-r).normalized()).norm(), 0, 1e-9);
    EXPECT_LT(pv.view.R.row(1).dot(Eigen::Vector3d(0, 1, 0)), 0);  // image down is world down
  }
  EXPECT_NEAR((orbit[0].view.Center() - keys[0].Center()).norm(), 0, 1e-9);  // starts at the first view
  // Parallel axes (a forward-facing capture): a point in front of the cameras.
  std::vector<View> parallel;
  for (int k = 0; k < 3; ++k) {
    parallel.push_back(LookAt("p" + std::to_string(k), {double(k), 0, 0}, {double(k), 0, 5}));
  }
  EXPECT_GT(LookAtCentre(parallel).z(), 0.5);
  // Diverging axes meet behind the cameras: the centre is put in front of them instead.
  const std::vector<View> diverging = {LookAt("l", {-1, 0, 0}, {-3, 0, 4}), LookAt("r", {1, 0, 0}, {3, 0, 4})};
  EXPECT_GT(LookAtCentre(diverging).z(), 0.5);
}

}  // namespace
}  // namespace smokegs
