#include "smokegs/refine/refine_cameras.h"

#include <nlohmann/json.hpp>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/transforms.h"
#include "smokegs/refine/exposure.h"
#include "smokegs/splat/ply.h"

namespace smokegs::refine {
namespace {

nlohmann::json SummaryRow(const View& view, const ViewRefinement& r) {
  return {{"name", view.name},
          {"initial_cost", r.initial_cost},
          {"final_cost", r.final_cost},
          {"initial_psnr", r.initial_psnr},
          {"final_psnr", r.final_psnr},
          {"iterations", r.iterations},
          {"renders", r.renders},
          {"rotation_change_deg", r.rotation_change_deg},
          {"translation_change", r.translation_change},
          {"gain", r.exposure.gain},
          {"bias", r.exposure.bias}};
}

// The scene's own model with updated poses when it has one (ids, intrinsics and points
// kept), else a model made from the views.
Reconstruction RefinedModel(const Scene& scene, const std::vector<View>& views) {
  if (!scene.sparse) return ReconstructionFromViews(views);
  Reconstruction refined = *scene.sparse;
  for (const View& v : views) {
    for (auto& [id, image] : refined.images) {
      if (image.name != v.name) continue;
      image.qvec = RotationToQuaternion(v.R);
      image.tvec = {v.t.x(), v.t.y(), v.t.z()};
    }
  }
  return refined;
}

}  // namespace

void RefineCamerasOptions::Check() const {
  if (model_path.empty()) throw Error("refine: --model_path is required");
  if (output_path.empty()) throw Error("refine: --output_path is required");
  photometric.Check();
}

RefineCamerasSummary RefineCameras(const RefineCamerasOptions& options,
                                   const std::function<void(const View&, const ViewRefinement&)>& progress) {
  options.Check();
  const std::filesystem::path out(options.output_path);
  // OUT/sparse must never replace a scene's own sparse/ (or write into the image folder).
  CheckOutputNotInsideInputFolders(out, {options.scene_path, options.image_path, options.input_path});
  if (!options.input_path.empty()) CheckInputNotWrittenOver(options.input_path, out / "sparse");

  const splat::GaussianModel model = splat::ReadModel(options.model_path);
  PhotometricRefineOptions ro = options.photometric;
  ro.render.sh_degree = model.active_sh_degree;
  const Scene scene = LoadSceneFromOptions(options.scene_path, options.image_path, options.input_path);
  std::vector<View> views = SelectViewsByName(scene.train_views, options.images, "Refine.images", "the training views");
  if (views.empty()) throw Error("refine: the scene has no training views");

  EnsureDirectory(out);
  std::vector<NamedExposure> table;
  nlohmann::json summary = nlohmann::json::array();
  RefineCamerasSummary result;
  for (View& view : views) {
    if (view.image_path.empty()) throw Error(view.name + ": no image file for this view");
    const RgbImage target = ReadImage(view.image_path);
    const std::string mismatch =
        CameraSizeMismatch("image", target.width, target.height, view.camera.width, view.camera.height);
    if (!mismatch.empty()) throw FileError(view.image_path, mismatch);
    const ViewRefinement r = RefineViewPhotometric(model.Params(), view, target, ro);
    view.R = r.R;
    view.t = r.t;
    table.push_back({view.name, r.exposure, r.initial_cost, r.final_cost});
    summary.push_back(SummaryRow(view, r));
    result.mean_initial_psnr += r.initial_psnr;  // sums until the end
    result.mean_final_psnr += r.final_psnr;
    if (progress) progress(view, r);
  }
  WriteReconstruction(RefinedModel(scene, views), out / "sparse", ModelFormat::kBinary);
  WriteTransforms(TransformsFromViews(views), out / "transforms_train.json");
  WriteExposureTable(out / "exposure.json", table);
  WriteFileAtomic(out / "refine_summary.json", summary.dump(2) + "\n");
  result.num_views = views.size();
  result.mean_initial_psnr /= double(views.size());
  result.mean_final_psnr /= double(views.size());
  return result;
}

}  // namespace smokegs::refine
