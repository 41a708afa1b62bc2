// smokegs model_aligner: similarity-align an SfM model (e.g. COLMAP on dehazed frames) to
// a dataset's given cameras by camera centres matched by image name; writes the aligned
// model and OUT/alignment.json (transform, RMS, inliers/outliers).
#include <cctype>
#include <cstdio>
#include <iostream>

#include <nlohmann/json.hpp>

#include "../command.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/refine/sim3.h"

namespace smokegs {
namespace {

int RunModelAligner(int argc, char** argv) {
  std::string input_path, ref_path, output_path, output_type = "BIN", split = "train";
  refine::Sim3AlignmentOptions align;
  OptionManager options("model_aligner",
                        "Align a COLMAP model to reference cameras (COLMAP model, transforms JSON "
                        "or RealX3D scene) by camera centres matched by image name: RANSAC + "
                        "Umeyama, then robust Ceres refinement.");
  options.AddRequired("input_path", &input_path, "model to align (folder, or sparse/ of models)");
  options.AddRequired("ref_path", &ref_path, "reference cameras: COLMAP model, transforms .json or RealX3D scene");
  options.AddRequired("output_path", &output_path, "output folder for the aligned model");
  options.AddDefault("output_type", &output_type, "BIN or TXT");
  options.AddDefault("Align.ref_split", &split, "split of a RealX3D reference scene");
  options.AddDefault("Align.max_error", &align.max_error, "inlier threshold in reference units (0: auto)");
  options.AddDefault("Align.max_error_fraction", &align.max_error_fraction,
                     "auto threshold as a fraction of the reference cameras' RMS spread");
  options.AddDefault("Align.ransac_iterations", &align.ransac_iterations, "minimal-sample RANSAC iterations (0: none)");
  options.AddDefault("Align.loss", &align.loss, "robust loss of the Ceres stage: cauchy, huber, none");
  if (HandleHelp(options, argc, argv)) return 0;
  align.Check();

  std::string type = output_type;
  for (char& c : type) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (type != "BIN" && type != "TXT") throw Error("--output_type must be BIN or TXT, got '" + output_type + "'");

  std::string note;
  const std::filesystem::path model_path = ResolveModelPath(input_path, &note);
  if (!note.empty()) std::cerr << note << "\n";
  std::error_code ec;
  if (std::filesystem::equivalent(output_path, model_path, ec)) {
    throw Error("--output_path " + output_path + " is the input model folder; refusing to overwrite it");
  }
  const Reconstruction model = ReadReconstruction(model_path);
  const std::filesystem::path ref(ref_path);
  const std::vector<View> reference = LoadCameraSet(ref, split);
  const refine::ModelAlignment a = refine::AlignModelToCameras(model, reference, align, model_path.string());
  const refine::Sim3AlignmentResult& r = a.result;

  const Reconstruction aligned = refine::TransformReconstruction(model, r.sim3);
  WriteReconstruction(aligned, output_path, type == "BIN" ? ModelFormat::kBinary : ModelFormat::kText);

  nlohmann::json report;
  report["model"] = model_path.string();
  report["reference"] = ref.string();
  report["scale"] = r.sim3.scale;
  nlohmann::json m = nlohmann::json::array();
  const Eigen::Matrix4d M = r.sim3.Matrix();
  for (int i = 0; i < 4; ++i) m.push_back({M(i, 0), M(i, 1), M(i, 2), M(i, 3)});
  report["matrix"] = m;
  report["max_error"] = r.max_error;
  report["num_matches"] = a.matches.size();
  report["num_inliers"] = r.num_inliers;
  report["rms_inliers"] = r.rms_inliers;
  report["rms_all"] = r.rms_all;
  nlohmann::json cams = nlohmann::json::array();
  std::vector<std::string> outliers;
  for (size_t i = 0; i < a.matches.size(); ++i) {
    cams.push_back({{"name", a.matches[i].name}, {"error", r.errors[i]}, {"inlier", bool(r.inlier[i])}});
    if (!r.inlier[i]) outliers.push_back(a.matches[i].name);
  }
  report["cameras"] = cams;
  report["outliers"] = outliers;
  WriteFileAtomic(std::filesystem::path(output_path) / "alignment.json", report.dump(2) + "\n");

  std::fprintf(stderr,
               "model_aligner: %zu of %zu images matched; scale %.6g; %zu inliers (max error "
               "%.4g), RMS %.4g (inliers) / %.4g (all); %zu outliers%s\n",
               a.matches.size(), model.images.size(), r.sim3.scale, r.num_inliers, r.max_error, r.rms_inliers,
               r.rms_all, outliers.size(), outliers.empty() ? "" : ":");
  for (const std::string& name : outliers) std::fprintf(stderr, "  outlier %s\n", name.c_str());
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("model_aligner", "similarity-align a COLMAP model to reference cameras by image name",
                         RunModelAligner);
}  // namespace smokegs
