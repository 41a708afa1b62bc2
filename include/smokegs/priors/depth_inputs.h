// Inputs shared by the depth_prior and depth_consistency commands: a camera set with
// its SfM model when there is one, the rendered depth of a model, and the lookup of a
// per-view depth TIFF by image stem.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/image.h"
#include "smokegs/io/view.h"
#include "smokegs/priors/sparse_depth.h"
#include "smokegs/splat/train_model.h"

namespace smokegs::priors {

struct CameraSetWithPoints {
  std::vector<View> views;
  std::optional<Reconstruction> sparse;  // COLMAP model (with points) behind the views, if any
};

// LoadCameraSet(path, split) plus the reconstruction: the model itself for a COLMAP
// model folder, sparse/0 of a RealX3D scene; none for a transforms JSON.
CameraSetWithPoints LoadCameraSetWithPoints(const std::filesystem::path& path, const std::string& split);

// The COLMAP points the image named view.name observes, projected with `view`'s pose;
// empty when the model has no such image.
std::vector<DepthSample> SparseSamplesForView(const Reconstruction& model, const View& view);

// <dir>/<stem>.tiff or .tif, or <dir>/<split>/<stem>.tiff (a synthetic scene's depth/);
// nullopt when none exists.
std::optional<std::filesystem::path> FindDepthTiff(const std::filesystem::path& dir, const std::string& stem,
                                                   const std::string& split);

// Expected depth of the model rendered for `view` (splat::Render, default 3DGS
// thresholds, active SH degree), zeroed where the accumulated alpha < min_alpha.
FloatImage RenderModelDepth(const splat::GaussianModel& model, const View& view, float min_alpha);

}  // namespace smokegs::priors
