// Photometric camera + exposure refinement of one view against its (pseudo-clean) frame:
// minimises 1/2 sum_p rho(|gain * render_p(pose) + bias - target_p|^2) over a 6-DoF pose
// update and a per-channel affine exposure, coarse to fine over an image pyramid.
//
// Pose update: exponential coordinates xi = (w, v) around the level's start pose (R0, t0),
//   R = Exp(w) R0,  t = Exp(w) t0 + v  (camera frame; the rasterizer's left perturbation),
// re-centred at every pyramid level, so it always lives on SE(3) near the identity.
//
// Two Jacobian sources (PhotometricRefineOptions::jacobian):
//  * "numeric": per-pixel Jacobians by central differences of renders (12 renders per
//    Jacobian), solved by Ceres Levenberg-Marquardt with the robust loss per pixel;
//  * "analytic": the rasterizer's backward pass (pose_twist) gives the exact gradient of
//    the robust cost in one render + backward; as it is a vector-Jacobian product (no
//    per-pixel Jacobian), it drives Ceres' L-BFGS instead of LM.
#pragma once

#include <string>

#include <Eigen/Core>

#include "smokegs/io/enum_table.h"
#include "smokegs/io/image.h"
#include "smokegs/io/view.h"
#include "smokegs/refine/exposure.h"
#include "smokegs/splat/rasterizer.h"

namespace smokegs::refine {

// numeric: central differences, Levenberg-Marquardt; analytic: the rasterizer's gradient, L-BFGS.
enum class RefineJacobian { kNumeric, kAnalytic };
const EnumTable<RefineJacobian>& RefineJacobians();  // "numeric", "analytic"

struct PhotometricRefineOptions {
  bool refine_pose = true;
  bool refine_exposure = true;
  int num_levels = 3;          // pyramid levels, each half the size of the one below
  int min_level_size = 16;     // coarser levels whose width or height is smaller are skipped
  int max_iterations = 30;     // per level
  std::string loss = "huber";  // huber, cauchy or none, per pixel on the RGB residual norm
  double loss_scale = 0.05;    // intensity units
  RefineJacobian jacobian = RefineJacobian::kNumeric;
  double rotation_step = 1e-3;     // numeric: central-difference step (rad) at full resolution
  double translation_step = 1e-3;  // numeric: step as a fraction of the mean view depth
  // Target pixels within clip_margin of 0 or 1 in any channel are left out (clipped).
  double clip_margin = 0.002;
  splat::RenderOptions render;  // sh_degree is capped at what the model stores
  void Check() const;           // throws smokegs::Error
};

struct ViewRefinement {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // refined world -> camera
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Exposure exposure;  // target ~ gain * render + bias
  // Full resolution, mean per used pixel of 1/2 rho(|r|^2), at the start and the end.
  double initial_cost = 0, final_cost = 0;
  double initial_psnr = 0, final_psnr = 0;  // exposure-applied render vs target (dB)
  int iterations = 0;                       // solver iterations over all levels
  int renders = 0;                          // forward renders (numeric) / render+backward (analytic)
  double rotation_change_deg = 0;           // |refined vs initial| orientation
  double translation_change = 0;            // |refined vs initial| camera centre
};

// Throws smokegs::Error naming view.name when the target is empty or its size differs
// from the camera, the model is empty, or the model covers too little of the view.
ViewRefinement RefineViewPhotometric(const splat::GaussianParams& gaussians, const View& view, const RgbImage& target,
                                     const PhotometricRefineOptions& options, const Exposure& initial_exposure = {});

// SO(3) exponential map and its left Jacobian (Exp(w + dw) ~ Exp(J_l(w) dw) Exp(w)).
Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w);
Eigen::Matrix3d LeftJacobianSO3(const Eigen::Vector3d& w);

// For tests: the robust cost (Ceres' 1/2 sum rho) of a view at exposure-space parameters
// x = (w, v, gain[3], bias[3]) around (R0, t0) at full resolution, and its analytic
// gradient (rasterizer backward) when gradient != null.
double PhotometricCost(const splat::GaussianParams& gaussians, const View& view, const RgbImage& target,
                       const PhotometricRefineOptions& options, const double x[12], double gradient[12]);

}  // namespace smokegs::refine
