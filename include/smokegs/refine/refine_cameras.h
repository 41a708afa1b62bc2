// The `refine` command's work, as DehazeFolder / HarmonizeFolders are theirs: every
// (selected) training view of a scene refined against its frame with a trained model
// (RefineViewPhotometric), then written as
//   OUT/sparse/              COLMAP model with the refined poses (the scene's own model with
//                            its ids, intrinsics and points when it has one)
//   OUT/transforms_train.json
//   OUT/exposure.json        per-view gain and bias
//   OUT/refine_summary.json  per view: initial/final cost and PSNR, iterations, renders, motion
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "smokegs/io/view.h"
#include "smokegs/refine/photometric.h"

namespace smokegs::refine {

struct RefineCamerasOptions {
  std::string model_path;              // trained model folder or .ply
  std::string scene_path;              // a RealX3D scene, or:
  std::string image_path, input_path;  //   frames + their COLMAP model / transforms
  std::string output_path;
  std::vector<std::string> images;       // only these views (empty: every training view)
  PhotometricRefineOptions photometric;  // render.sh_degree is taken from the model
  void Check() const;                    // throws Error
};

struct RefineCamerasSummary {
  size_t num_views = 0;
  double mean_initial_psnr = 0, mean_final_psnr = 0;
};

// `progress` (may be empty) is called after each view. Throws Error / FileError naming the
// view or file: a view without an image, a frame of another size than its camera, an
// output folder inside an input.
RefineCamerasSummary RefineCameras(const RefineCamerasOptions& options,
                                   const std::function<void(const View&, const ViewRefinement&)>& progress = {});

}  // namespace smokegs::refine
