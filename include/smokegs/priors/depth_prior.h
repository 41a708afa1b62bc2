// Depth priors by ray casting (Embree): a user mesh or the model's Gaussians as opaque
// ellipsoids, every pixel-centre ray of a view, camera-space z (0 = no hit).
//
//   priors::DepthCaster caster = priors::DepthCaster::FromModel(model, {});
//   FloatImage depth = caster.CastDepth(view);   // depth.at(x, y) = z of pixel (x, y)
#pragma once

#include <cstddef>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "smokegs/io/image.h"
#include "smokegs/io/view.h"
#include "smokegs/priors/mesh.h"
#include "smokegs/splat/train_model.h"

namespace smokegs::glue {
class EmbreeScene;
}

namespace smokegs::priors {

// Which Gaussians become opaque ellipsoids and how large.
struct EllipsoidOptions {
  float min_opacity = 0.5f;  // keep sigmoid(opacity_logit) >= this
  // Semi-axes = sigma_scale * exp(log_scale) ("k sigma"). 2 measured best on the
  // synthetic default scene (COLMAP points as Gaussians: AbsRel 2.7 % at 94 % coverage,
  // vs 3.6 % / 61 % at k = 1 and 4.1 % / 98 % at k = 3).
  float sigma_scale = 2.0f;
  float min_semi_axis = 1e-6f;  // semi-axes are clamped from below (degenerate splats)
  void Check() const;           // throws smokegs::Error on a value out of range
};

struct Ellipsoids {
  std::vector<Eigen::Vector3f> centres;
  std::vector<Eigen::Quaternionf> rotations;  // unit, local -> world (3DGS convention)
  std::vector<Eigen::Vector3f> scales;        // semi-axis lengths
  std::vector<size_t> source;                 // index of the Gaussian in the model
  size_t size() const { return centres.size(); }
};

// The Gaussians passing the opacity threshold (and with a non-zero quaternion) as
// ellipsoids {x : |S^-1 R^T (x - mu)| = 1}, S = k * diag(exp(log_scale)), R from the
// normalised (w, x, y, z) quaternion.
Ellipsoids GaussiansToEllipsoids(const splat::GaussianModel& model, const EllipsoidOptions& options);

// Camera-space z from a closest-hit query of the ray through the pixel centre.
struct CastOptions {
  // Rows traced between two synchronisation points (rounded up to a multiple of 8, the
  // tracer's tile height). Rays are generated inside the tracer's tasks, so memory does
  // not depend on it.
  int rows_per_batch = 64;
};

class DepthCaster {
 public:
  static DepthCaster FromMesh(const TriangleMesh& mesh);
  static DepthCaster FromEllipsoids(const Ellipsoids& ellipsoids);
  static DepthCaster FromModel(const splat::GaussianModel& model, const EllipsoidOptions& options);
  DepthCaster(DepthCaster&&) noexcept;
  DepthCaster& operator=(DepthCaster&&) noexcept;
  ~DepthCaster();

  // z of the first surface along the ray through each pixel centre (x + 0.5, y + 0.5);
  // 0 where nothing is hit. Rays are traced in parallel (TBB).
  FloatImage CastDepth(const View& view, const CastOptions& options = {}) const;
  size_t num_primitives() const { return num_primitives_; }

 private:
  DepthCaster();
  std::unique_ptr<glue::EmbreeScene> scene_;
  size_t num_primitives_ = 0;
};

// 1 where depth > 0, else 0 (the validity mask written beside a depth prior).
FloatImage ValidityMask(const FloatImage& depth);

}  // namespace smokegs::priors
