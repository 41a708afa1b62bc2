// smokegs deveil: the smoky training frames with a fitted medium's smoke removed (see
// include/smokegs/splat/medium_deveil.h): OUT/<image name> in the frames' format, plus
// OUT/deveil.json. The frames and cameras are given as to `train`.
#include <cstdio>
#include <filesystem>
#include <string>

#include "../command.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/splat/medium_deveil.h"

namespace smokegs {
namespace {

int RunDeveil(int argc, char** argv) {
  std::string model_path, scene_path, image_path, input_path, output_path, background = "white";
  splat::DeveilOptions o;
  OptionManager options("deveil",
                        "De-veil the smoky training frames with the medium of a --Train.branch medium model: J = (I - "
                        "V) / max(T, floor), V the medium's in-scattered light and T its transmission at each pixel. "
                        "Same file names in the output folder, plus deveil.json.");
  options.AddRequired("model_path", &model_path, "model folder of --Train.branch medium (point_cloud.ply, medium.bin)");
  options.AddDefault("scene_path", &scene_path, "RealX3D scene (its train/ frames and cameras), or:");
  options.AddDefault("image_path", &image_path, "smoky frames, with input_path ...");
  options.AddDefault("input_path", &input_path, "... their cameras: COLMAP model or transforms .json");
  options.AddRequired("output_path", &output_path, "output folder");
  options.AddDefault("Deveil.transmission_floor", &o.transmission_floor,
                     "T below this is raised to it (1 / T would amplify the noise without bound)");
  options.AddDefault("Deveil.background", &background, "white, black or r,g,b (the model's --Train.background)");
  std::string detail_path;
  options.AddDefault("Deveil.detail_path", &detail_path,
                     "frames of the same names (e.g. `dehaze` output) whose detail above --Deveil.detail_sigma px "
                     "replaces the de-veiled frame's");
  options.AddDefault("Deveil.detail_sigma", &o.detail_sigma,
                     "px: the Gaussian low pass below which the de-veiled frame is kept (0: no detail transfer)");
  options.AddDefault("Deveil.detail_min_side", &o.detail_min_side,
                     "px: frames with a shorter short side keep their own detail (the dark channel prior's constants "
                     "are in pixels)");
  if (HandleHelp(options, argc, argv)) return 0;
  ParseColorOption("Deveil.background", background, o.background);
  o.detail_path = detail_path;
  o.Check();

  const Scene scene = LoadSceneFromOptions(scene_path, image_path, input_path);
  const std::filesystem::path out(output_path);
  CheckOutputNotInsideInputFolders(out, {scene_path.empty() ? image_path : scene_path, model_path, detail_path});
  const auto records = splat::DeveilFrames(model_path, scene.train_views, out, o,
                                           [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
  double sum = 0;
  for (const auto& r : records) sum += r.mean_transmission;
  std::fprintf(stderr, "deveil: %zu frames, mean transmission %.3f -> %s\n", records.size(),
               records.empty() ? 0.0 : sum / double(records.size()), output_path.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("deveil", "remove a fitted medium's smoke from the training frames", RunDeveil);

}  // namespace smokegs
