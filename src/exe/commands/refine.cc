// smokegs refine: photometric camera + exposure refinement of the training views against
// their (pseudo-clean) frames with the trained source model. Writes OUT/sparse/ (COLMAP
// model with refined poses), OUT/transforms_train.json, OUT/exposure.json and
// OUT/refine_summary.json (per view: initial/final cost and PSNR, iterations, renders).
#include <cstdio>
#include <set>

#include <nlohmann/json.hpp>

#include "../command.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/transforms.h"
#include "smokegs/refine/exposure.h"
#include "smokegs/refine/photometric.h"
#include "smokegs/splat/ply.h"

namespace smokegs {
namespace {

int RunRefine(int argc, char** argv) {
  std::string model_path, scene_path, image_path, input_path, output_path, images;
  std::string background = "white";
  refine::PhotometricRefineOptions ro;
  OptionManager options("refine",
                        "Refine training cameras (6-DoF) and per-channel exposure (gain, bias) by "
                        "robust photometric alignment of the model's renders to the frames, coarse "
                        "to fine (Ceres).");
  options.AddRequired("model_path", &model_path, "trained model folder (point_cloud.ply) or a .ply file");
  options.AddDefault("scene_path", &scene_path, "RealX3D scene (train views)");
  options.AddDefault("image_path", &image_path, "folder of target frames (e.g. pseudo-clean) for --input_path");
  options.AddDefault("input_path", &input_path, "COLMAP model or transforms .json of the frames");
  options.AddRequired("output_path", &output_path, "output folder");
  options.AddDefault("Refine.images", &images, "a.jpg,b.jpg: only these views");
  options.AddDefault("Refine.jacobian", &ro.jacobian, refine::RefineJacobians(), "numeric (LM, per-pixel central differences) or analytic (rasterizer gradient, L-BFGS)");
  options.AddDefault("Refine.num_levels", &ro.num_levels, "pyramid levels");
  options.AddDefault("Refine.max_iterations", &ro.max_iterations, "solver iterations per level");
  options.AddDefault("Refine.loss", &ro.loss, "huber, cauchy or none");
  options.AddDefault("Refine.loss_scale", &ro.loss_scale, "robust loss scale (intensity)");
  options.AddDefault("Refine.refine_pose", &ro.refine_pose, "refine the 6-DoF pose");
  options.AddDefault("Refine.refine_exposure", &ro.refine_exposure, "refine per-channel gain and bias");
  options.AddDefault("Refine.background", &background, "white, black or r,g,b (match training)");
  if (HandleHelp(options, argc, argv)) return 0;
  ro.Check();
  const std::filesystem::path out(output_path);
  // OUT/sparse must never replace a scene's own sparse/ (or write into the image folder).
  CheckOutputNotInsideInputFolders(out, {scene_path, image_path, input_path});
  if (!input_path.empty()) CheckInputNotWrittenOver(input_path, out / "sparse");

  ParseColorOption("Refine.background", background, ro.render.background);
  const splat::GaussianModel model = splat::ReadModel(model_path);
  ro.render.sh_degree = model.active_sh_degree;

  Scene scene = LoadSceneFromOptions(scene_path, image_path, input_path);
  std::vector<View> views =
      SelectViewsByName(scene.train_views, SplitList(images), "Refine.images", "the training views");
  if (views.empty()) throw Error("refine: the scene has no training views");

  EnsureDirectory(out);
  std::vector<refine::NamedExposure> table;
  nlohmann::json summary = nlohmann::json::array();
  double sum_initial_psnr = 0, sum_final_psnr = 0;
  for (View& view : views) {
    if (view.image_path.empty()) throw Error(view.name + ": no image file for this view");
    const RgbImage target = ReadImage(view.image_path);
    const std::string mismatch =
        CameraSizeMismatch("image", target.width, target.height, view.camera.width, view.camera.height);
    if (!mismatch.empty()) throw FileError(view.image_path, mismatch);
    const refine::ViewRefinement r = refine::RefineViewPhotometric(model.Params(), view, target, ro);
    view.R = r.R;
    view.t = r.t;
    table.push_back({view.name, r.exposure, r.initial_cost, r.final_cost});
    summary.push_back({{"name", view.name},
                       {"initial_cost", r.initial_cost},
                       {"final_cost", r.final_cost},
                       {"initial_psnr", r.initial_psnr},
                       {"final_psnr", r.final_psnr},
                       {"iterations", r.iterations},
                       {"renders", r.renders},
                       {"rotation_change_deg", r.rotation_change_deg},
                       {"translation_change", r.translation_change},
                       {"gain", r.exposure.gain},
                       {"bias", r.exposure.bias}});
    sum_initial_psnr += r.initial_psnr;
    sum_final_psnr += r.final_psnr;
    std::fprintf(stderr,
                 "refine %s: cost %.4g -> %.4g, PSNR %.2f -> %.2f dB, %d iterations, moved %.3f deg "
                 "/ %.4g, gain %.3f %.3f %.3f bias %+.3f %+.3f %+.3f\n",
                 view.name.c_str(), r.initial_cost, r.final_cost, r.initial_psnr, r.final_psnr,
                 r.iterations, r.rotation_change_deg, r.translation_change, r.exposure.gain[0],
                 r.exposure.gain[1], r.exposure.gain[2], r.exposure.bias[0], r.exposure.bias[1],
                 r.exposure.bias[2]);
  }

  // Refined cameras: the scene's own model with updated poses when it has one (ids,
  // intrinsics and points kept), else a model made from the views.
  Reconstruction refined;
  if (scene.sparse) {
    refined = *scene.sparse;
    for (const View& v : views) {
      for (auto& [id, image] : refined.images) {
        if (image.name != v.name) continue;
        image.qvec = RotationToQuaternion(v.R);
        image.tvec = {v.t.x(), v.t.y(), v.t.z()};
      }
    }
  } else {
    refined = ReconstructionFromViews(views);
  }
  WriteReconstruction(refined, out / "sparse", ModelFormat::kBinary);
  WriteTransforms(TransformsFromViews(views), out / "transforms_train.json");
  refine::WriteExposureTable(out / "exposure.json", table);
  WriteFileAtomic(out / "refine_summary.json", summary.dump(2) + "\n");
  std::fprintf(stderr, "refine: %zu views, mean PSNR %.2f -> %.2f dB -> %s\n", views.size(),
               sum_initial_psnr / views.size(), sum_final_psnr / views.size(), output_path.c_str());
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("refine", "refine training cameras and exposure photometrically (Ceres)",
                         RunRefine);
}  // namespace smokegs
