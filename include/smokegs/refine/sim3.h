// Similarity (Sim3) alignment of an SfM reconstruction (e.g. COLMAP run on dehazed frames,
// arbitrary frame and scale) to a dataset's given cameras, by the camera centres matched by
// image name: RANSAC over minimal Umeyama samples for the inlier set, Umeyama closed form
// on the inliers as the start, then Ceres refinement of (log scale, quaternion, t) over the
// inliers with a robust (Cauchy) loss scaled to their noise, relabelling the matches
// within max_error as inliers until the set is stable.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/view.h"

namespace smokegs::refine {

// x' = scale * rotation * x + translation.
struct Sim3 {
  double scale = 1.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return scale * (rotation * x) + translation; }
  Sim3 Inverse() const;
  Eigen::Matrix4d Matrix() const;
};

// Throws smokegs::Error when the point sets differ in size, have fewer than 3 points, or
// either is (near) collinear: singular values s2 <= collinear_ratio * s1 of the centred
// points (the rotation about the line is then unobservable). `what` names the data in
// the message.
void CheckSim3Observable(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                         double collinear_ratio, const std::string& what);

// Least-squares similarity dst ~ S * src (Umeyama 1991, reflection-safe). Checks
// observability first (collinear_ratio 1e-3).
Sim3 EstimateSim3Umeyama(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst);

struct Sim3AlignmentOptions {
  // Inlier threshold on |S * src - dst| in target units; <= 0: max_error_fraction times
  // the RMS distance of the target points to their centroid.
  double max_error = 0;
  double max_error_fraction = 0.05;
  int ransac_iterations = 500;  // 0: Umeyama on all matches as the start
  uint64_t seed = 1;
  std::string loss = "cauchy";  // robust loss of the Ceres stage (scale: 1.5 x median inlier error)
  int max_iterations = 100;
  double collinear_ratio = 1e-3;
  void Check() const;  // throws smokegs::Error on out-of-range values
};

struct Sim3AlignmentResult {
  Sim3 sim3;                    // final (Ceres) estimate
  Sim3 initial;                 // Umeyama on the RANSAC inliers
  double max_error = 0;         // threshold used (target units)
  std::vector<double> errors;   // |S * src_i - dst_i| per match
  std::vector<uint8_t> inlier;  // errors[i] <= max_error
  size_t num_inliers = 0;
  double rms_inliers = 0;                   // RMS error over inliers
  double rms_all = 0;                       // RMS error over all matches
  double initial_cost = 0, final_cost = 0;  // Ceres robust cost (first / last round)
  int iterations = 0;
};

Sim3AlignmentResult AlignPointSets(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                                   const Sim3AlignmentOptions& options = {});

// Camera centres of `model` images and of `reference` views with the same name (exact
// name, or, when no name matches exactly, the same file stem: frames renamed .png by a
// dehazer still match their .JPG).
struct CameraCorrespondence {
  std::string name;
  uint32_t image_id = 0;
  Eigen::Vector3d model_center, reference_center;
};
std::vector<CameraCorrespondence> MatchCamerasByName(const Reconstruction& model, const std::vector<View>& reference);

// Moves a reconstruction by S: points X' = S X, camera centres C' = S C, orientations
// R' = R S.rotation^T, translations t' = scale t - R' S.translation (images unchanged).
Reconstruction TransformReconstruction(const Reconstruction& model, const Sim3& sim3);

struct ModelAlignment {
  Sim3AlignmentResult result;
  std::vector<CameraCorrespondence> matches;
};
// Aligns `model` to `reference` by matched camera centres; throws Error naming
// `model_name` when fewer than 3 cameras match or the centres are collinear.
ModelAlignment AlignModelToCameras(const Reconstruction& model, const std::vector<View>& reference,
                                   const Sim3AlignmentOptions& options, const std::string& model_name);

}  // namespace smokegs::refine
