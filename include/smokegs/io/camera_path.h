// Camera paths for fly-throughs: a smooth spline through the capture's poses (in their
// order), or an orbit around the point the capture looks at.
//
// Spline: centres by uniform Catmull-Rom (the end tangents from repeated end points),
// rotations by Catmull-Rom on sign-aligned unit quaternions, renormalised; intrinsics
// linearly. The path passes exactly through every key view.
// Orbit: the centre is the least-squares point nearest to all optical axes; "up" is
// orthogonal to every camera's image x axis (cameras held without roll), else their mean
// up; radius and height are the cameras' mean distance from
// the centre across and along up; each orbit camera looks at the centre.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "smokegs/io/view.h"

namespace smokegs::inline io {

struct PathView {
  View view;           // named path_<index>.png
  double key = 0;      // position along the key views (k + fraction; orbit: the nearest)
  size_t nearest = 0;  // index of the key view nearest to this frame
};

// (n - 1) * frames_per_key + 1 views through the n key views (n >= 2, one image size).
// Throws Error when there are fewer than 2 keys, frames_per_key < 1 or the sizes differ.
std::vector<PathView> SplinePath(const std::vector<View>& keys, int frames_per_key);

// The point nearest (least squares) to every key view's optical axis; when the axes are
// (nearly) parallel, a point in front of the cameras at the spread of their centres.
Eigen::Vector3d LookAtCentre(const std::vector<View>& keys);

// `frames` views on a full circle around LookAtCentre (keys' first camera model).
std::vector<PathView> OrbitPath(const std::vector<View>& keys, int frames);

}  // namespace smokegs::inline io
