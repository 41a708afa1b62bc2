// smokegs model_info: summary statistics of a COLMAP model (like `colmap model_analyzer`).
#include <cstdio>
#include <iostream>
#include <map>

#include "../command.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/options.h"

namespace smokegs {
namespace {

int RunModelInfo(int argc, char** argv) {
  std::string input_path;
  OptionManager options("model_info",
                        "Print cameras, registered images, points, mean track length and mean "
                        "reprojection error of a COLMAP model (or the largest model of a sparse/ folder).");
  options.AddRequired("input_path", &input_path, "model folder, or a sparse/ folder of models");
  if (HandleHelp(options, argc, argv)) return 0;

  std::string note;
  const std::filesystem::path path = ResolveModelPath(input_path, &note);
  if (!note.empty()) std::cerr << note << "\n";
  const Reconstruction model = ReadReconstruction(path);
  const ModelStatistics s = ComputeModelStatistics(model);
  std::map<std::string, int> models;
  for (const auto& [id, cam] : model.cameras) models[cam.ModelName()]++;
  std::string model_list;
  for (const auto& [name, n] : models) {
    model_list += (model_list.empty() ? "" : ", ") + name + " x" + std::to_string(n);
  }
  std::printf("Model:              %s (%s)\n", path.c_str(),
              DetectModelFormat(path) == ModelFormat::kBinary ? "BIN" : "TXT");
  std::printf("Cameras:            %zu (%s)\n", s.num_cameras, model_list.c_str());
  std::printf("Registered images:  %zu\n", s.num_images);
  std::printf("Points:             %zu\n", s.num_points3D);
  std::printf("Observations:       %zu\n", s.num_observations);
  std::printf("Mean track length:  %.6f\n", s.mean_track_length);
  std::printf("Mean observations per image: %.6f\n", s.mean_observations_per_image);
  std::printf("Mean reprojection error: %.6f px\n", s.mean_reprojection_error);
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("model_info", "statistics of a COLMAP model", RunModelInfo);
}  // namespace smokegs
