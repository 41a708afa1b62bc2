// The `depth_prior` command's work: ray-cast depth priors (Embree) for every view of a
// camera set, from a user mesh (PLY/OBJ) or a model's Gaussians as opaque ellipsoids, plus
// the sparse depth of the COLMAP points when the camera set has them:
//   DIR/depth/<stem>.tiff         float32 camera-space z, 0 = no hit
//   DIR/mask/<stem>.png           255 where the ray hit something
//   DIR/sparse_depth/<stem>.tiff  projected COLMAP track points (0 elsewhere)
//   DIR/depth_prior.json          options, per-view coverage
#pragma once

#include <cstddef>
#include <string>

#include "smokegs/priors/depth_prior.h"

namespace smokegs::priors {

struct DepthPriorFolderOptions {
  std::string model_path;  // model folder or .ply (needed without mesh_path)
  std::string mesh_path;   // a triangle mesh to ray cast instead of the Gaussians
  std::string input_path;  // cameras: COLMAP model, transforms .json or RealX3D scene
  std::string output_path;
  std::string split = "train";  // of a RealX3D scene
  EllipsoidOptions ellipsoid;
  bool write_sparse = true;  // sparse_depth/ from the COLMAP points when present
  void Check() const;        // throws Error
};

struct DepthPriorFolderSummary {
  size_t num_views = 0, num_primitives = 0;
  size_t num_gaussians = 0, num_ellipsoids = 0;  // when cast from a model
  bool sparse = false;                           // sparse_depth/ written
  double build_seconds = 0, cast_seconds = 0;    // BVH build, all casts
};

DepthPriorFolderSummary WriteDepthPriors(const DepthPriorFolderOptions& options);

}  // namespace smokegs::priors
