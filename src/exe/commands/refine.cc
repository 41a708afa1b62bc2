// smokegs refine: photometric camera + exposure refinement of the training views against
// their (pseudo-clean) frames with the trained source model. Writes OUT/sparse/ (COLMAP
// model with refined poses), OUT/transforms_train.json, OUT/exposure.json and
// OUT/refine_summary.json (per view: initial/final cost and PSNR, iterations, renders).
#include <cstdio>

#include "../command.h"
#include "smokegs/io/options.h"
#include "smokegs/refine/refine_cameras.h"

namespace smokegs {
namespace {

int RunRefine(int argc, char** argv) {
  refine::RefineCamerasOptions o;
  std::string images, background = "white";
  refine::PhotometricRefineOptions& ro = o.photometric;
  OptionManager options("refine",
                        "Refine training cameras (6-DoF) and per-channel exposure (gain, bias) by "
                        "robust photometric alignment of the model's renders to the frames, coarse "
                        "to fine (Ceres).");
  options.AddRequired("model_path", &o.model_path, "trained model folder (point_cloud.ply) or a .ply file");
  options.AddDefault("scene_path", &o.scene_path, "RealX3D scene (train views)");
  options.AddDefault("image_path", &o.image_path, "folder of target frames (e.g. pseudo-clean) for --input_path");
  options.AddDefault("input_path", &o.input_path, "COLMAP model or transforms .json of the frames");
  options.AddRequired("output_path", &o.output_path, "output folder");
  options.AddDefault("Refine.images", &images, "a.jpg,b.jpg: only these views");
  options.AddDefault("Refine.jacobian", &ro.jacobian, refine::RefineJacobians(),
                     "numeric (LM, per-pixel central differences) or analytic (rasterizer gradient, L-BFGS)");
  options.AddDefault("Refine.num_levels", &ro.num_levels, "pyramid levels");
  options.AddDefault("Refine.max_iterations", &ro.max_iterations, "solver iterations per level");
  options.AddDefault("Refine.loss", &ro.loss, "huber, cauchy or none");
  options.AddDefault("Refine.loss_scale", &ro.loss_scale, "robust loss scale (intensity)");
  options.AddDefault("Refine.refine_pose", &ro.refine_pose, "refine the 6-DoF pose");
  options.AddDefault("Refine.refine_exposure", &ro.refine_exposure, "refine per-channel gain and bias");
  options.AddDefault("Refine.background", &background, "white, black or r,g,b (match training)");
  if (HandleHelp(options, argc, argv)) return 0;
  o.images = SplitList(images);
  ParseColorOption("Refine.background", background, ro.render.background);

  const refine::RefineCamerasSummary summary =
      refine::RefineCameras(o, [](const View& view, const refine::ViewRefinement& r) {
        std::fprintf(stderr,
                     "refine %s: cost %.4g -> %.4g, PSNR %.2f -> %.2f dB, %d iterations, moved %.3f deg "
                     "/ %.4g, gain %.3f %.3f %.3f bias %+.3f %+.3f %+.3f\n",
                     view.name.c_str(), r.initial_cost, r.final_cost, r.initial_psnr, r.final_psnr, r.iterations,
                     r.rotation_change_deg, r.translation_change, r.exposure.gain[0], r.exposure.gain[1],
                     r.exposure.gain[2], r.exposure.bias[0], r.exposure.bias[1], r.exposure.bias[2]);
      });
  std::fprintf(stderr, "refine: %zu views, mean PSNR %.2f -> %.2f dB -> %s\n", summary.num_views,
               summary.mean_initial_psnr, summary.mean_final_psnr, o.output_path.c_str());
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("refine", "refine training cameras and exposure photometrically (Ceres)", RunRefine);
}  // namespace smokegs
