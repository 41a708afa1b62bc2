#include "smokegs/io/camera_path.h"

#include <cmath>
#include <cstdio>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "smokegs/io/error.h"

namespace smokegs::inline io {
namespace {

std::string PathName(size_t index) {
  char name[32];
  std::snprintf(name, sizeof(name), "path_%06zu.png", index);
  return name;
}

template <typename T>
T CatmullRom(const T& p0, const T& p1, const T& p2, const T& p3, double t) {
  const double t2 = t * t, t3 = t2 * t;
  return 0.5 * ((2.0 * p1) + (-p0 + p2) * t + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2 +
                (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t3);
}

Eigen::Vector3d Forward(const View& v) { return v.R.transpose().col(2); }  // camera +z in world
Eigen::Vector3d Up(const View& v) { return -v.R.transpose().col(1); }      // camera -y in world

// Cameras held without roll have horizontal image x axes: up is the direction orthogonal
// to all of them (the least eigenvector of sum x x^T), signed as the cameras' mean up.
// When the x axes are all parallel (no turning), the mean up itself.
Eigen::Vector3d WorldUp(const std::vector<View>& keys) {
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  Eigen::Vector3d mean_up = Eigen::Vector3d::Zero();
  for (const View& v : keys) {
    const Eigen::Vector3d x = v.R.transpose().col(0);
    scatter += x * x.transpose();
    mean_up += Up(v);
  }
  mean_up.normalize();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  if (eig.eigenvalues()[1] < 1e-4 * double(keys.size())) return mean_up;
  Eigen::Vector3d up = eig.eigenvectors().col(0);
  return up.dot(mean_up) < 0 ? -up : up;
}

size_t NearestKey(const std::vector<View>& keys, const Eigen::Vector3d& centre) {
  size_t best = 0;
  for (size_t k = 1; k < keys.size(); ++k) {
    if ((keys[k].Center() - centre).squaredNorm() < (keys[best].Center() - centre).squaredNorm()) best = k;
  }
  return best;
}

void CheckKeys(const std::vector<View>& keys, size_t at_least) {
  if (keys.size() < at_least) {
    throw Error("a camera path needs at least " + std::to_string(at_least) + " views, got " +
                std::to_string(keys.size()));
  }
  for (const View& v : keys) {
    if (v.camera.width != keys[0].camera.width || v.camera.height != keys[0].camera.height) {
      throw Error("camera path: view " + v.name + " is " + std::to_string(v.camera.width) + "x" +
                  std::to_string(v.camera.height) + " but " + keys[0].name + " is " +
                  std::to_string(keys[0].camera.width) + "x" + std::to_string(keys[0].camera.height));
    }
  }
}

}  // namespace

std::vector<PathView> SplinePath(const std::vector<View>& keys, int frames_per_key) {
  CheckKeys(keys, 2);
  if (frames_per_key < 1) throw Error("--Path.frames_per_view must be >= 1");
  const size_t n = keys.size();
  std::vector<Eigen::Vector4d> quats(n);
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Quaterniond q(keys[k].R);
    quats[k] = Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
    if (k > 0 && quats[k].dot(quats[k - 1]) < 0) quats[k] = -quats[k];  // the short way round
  }
  auto at = [&](long k) { return size_t(std::clamp<long>(k, 0, long(n) - 1)); };
  std::vector<PathView> path;
  for (size_t seg = 0; seg + 1 < n; ++seg) {
    const int steps = seg + 2 == n ? frames_per_key + 1 : frames_per_key;  // the last key closes the path
    for (int s = 0; s < steps; ++s) {
      const double t = double(s) / frames_per_key;
      const size_t i0 = at(long(seg) - 1), i1 = seg, i2 = seg + 1, i3 = at(long(seg) + 2);
      const Eigen::Vector3d centre =
          CatmullRom<Eigen::Vector3d>(keys[i0].Center(), keys[i1].Center(), keys[i2].Center(), keys[i3].Center(), t);
      Eigen::Vector4d q = CatmullRom<Eigen::Vector4d>(quats[i0], quats[i1], quats[i2], quats[i3], t);
      q.normalize();
      PathView pv;
      pv.view.name = PathName(path.size());
      pv.view.R = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).toRotationMatrix();
      pv.view.t = -pv.view.R * centre;
      const PinholeCamera& a = keys[i1].camera;
      const PinholeCamera& b = keys[i2].camera;
      pv.view.camera = a;
      pv.view.camera.fx = a.fx + t * (b.fx - a.fx);
      pv.view.camera.fy = a.fy + t * (b.fy - a.fy);
      pv.view.camera.cx = a.cx + t * (b.cx - a.cx);
      pv.view.camera.cy = a.cy + t * (b.cy - a.cy);
      pv.key = double(seg) + t;
      pv.nearest = t < 0.5 ? i1 : i2;
      path.push_back(pv);
    }
  }
  return path;
}

Eigen::Vector3d LookAtCentre(const std::vector<View>& keys) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero(), mean_centre = Eigen::Vector3d::Zero(),
                  mean_forward = Eigen::Vector3d::Zero();
  for (const View& v : keys) {
    const Eigen::Vector3d o = v.Center(), d = Forward(v);
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * o;
    mean_centre += o;
    mean_forward += d;
  }
  mean_centre /= double(keys.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A);
  // Parallel axes leave A rank 2: no intersection to find.
  if (eig.eigenvalues()[0] > 1e-3 * double(keys.size())) {
    const Eigen::Vector3d x = A.ldlt().solve(b);
    if ((x - mean_centre).dot(mean_forward) > 0) return x;  // in front of the cameras, not behind
  }
  double spread = 0;
  for (const View& v : keys) spread = std::max(spread, (v.Center() - mean_centre).norm());
  return mean_centre + mean_forward.normalized() * std::max(spread, 1.0);
}

std::vector<PathView> OrbitPath(const std::vector<View>& keys, int frames) {
  CheckKeys(keys, 1);
  if (frames < 2) throw Error("--Path.orbit_frames must be >= 2");
  const Eigen::Vector3d centre = LookAtCentre(keys);
  const Eigen::Vector3d up = WorldUp(keys);
  double radius = 0, height = 0;
  for (const View& v : keys) {
    const Eigen::Vector3d r = v.Center() - centre;
    height += r.dot(up);
    radius += (r - r.dot(up) * up).norm();
  }
  height /= double(keys.size());
  radius /= double(keys.size());
  Eigen::Vector3d e1 = keys[0].Center() - centre;
  e1 -= e1.dot(up) * up;
  if (e1.norm() < 1e-9) e1 = up.unitOrthogonal();
  e1.normalize();
  const Eigen::Vector3d e2 = up.cross(e1);
  std::vector<PathView> path;
  for (int f = 0; f < frames; ++f) {
    const double angle = 2 * M_PI * f / frames;
    const Eigen::Vector3d position = centre + height * up + radius * (std::cos(angle) * e1 + std::sin(angle) * e2);
    const Eigen::Vector3d z = (centre - position).normalized();
    Eigen::Vector3d y = -up + up.dot(z) * z;                    // image down, orthogonal to the view
    y = y.norm() > 1e-9 ? y.normalized() : z.unitOrthogonal();  // looking straight down: any roll
    const Eigen::Vector3d x = y.cross(z);
    PathView pv;
    pv.view.name = PathName(f);
    pv.view.camera = keys[0].camera;
    pv.view.R.row(0) = x;
    pv.view.R.row(1) = y;
    pv.view.R.row(2) = z;
    pv.view.t = -pv.view.R * position;
    pv.nearest = NearestKey(keys, position);
    pv.key = double(pv.nearest);
    path.push_back(pv);
  }
  return path;
}

}  // namespace smokegs::inline io
