// smokegs sfm: COLMAP Structure-from-Motion on a folder of frames (e.g. dehazed ones):
// features, matches, mapper, the largest model, undistortion to PINHOLE when needed.
// Writes WS/sparse/0 (BIN), WS/sparse_all, WS/database.db, WS/colmap.log and
// WS/sfm_summary.json; see third_party_glue/colmap/colmap_sfm.h.
#include <iostream>

#include "../command.h"
#include "smokegs/io/options.h"
#include "third_party_glue/colmap/colmap_sfm.h"

namespace smokegs {
namespace {

int RunSfmCommand(int argc, char** argv) {
  std::string image_path, workspace_path;
  glue::SfmOptions sfm;
  OptionManager options(
      "sfm",
      "COLMAP Structure-from-Motion (CPU): feature_extractor, exhaustive or sequential "
      "matcher, mapper; keeps the model with the most registered images as "
      "WS/sparse/0 (BIN, undistorted to PINHOLE when the camera model has "
      "distortion, frames then in WS/images). Also writes WS/database.db, "
      "WS/sparse_all/N, WS/colmap.log and WS/sfm_summary.json. The image folder is "
      "never written to; a re-run starts from a fresh database. A run that registers too few frames is "
      "matched and mapped again (--SfM.trials).");
  options.AddRequired("image_path", &image_path, "folder of frames (the images directly inside it)");
  options.AddRequired("workspace_path", &workspace_path, "output workspace (not inside image_path)");
  options.AddDefault("SfM.colmap_path", &sfm.colmap_path, "COLMAP binary (PATH lookup unless it has a '/')");
  options.AddDefault("SfM.matcher", &sfm.matcher, "auto, exhaustive or sequential");
  options.AddDefault("SfM.sequential_threshold", &sfm.sequential_threshold,
                     "auto: sequential matching when there are more images than this");
  options.AddDefault("SfM.sequential_overlap", &sfm.sequential_overlap,
                     "sequential matching: neighbours matched per image (by name order)");
  options.AddDefault("SfM.camera_model", &sfm.camera_model,
                     "COLMAP camera model: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, OPENCV, ...");
  options.AddDefault("SfM.single_camera", &sfm.single_camera, "1: one camera shared by all frames");
  options.AddDefault("SfM.min_registered", &sfm.min_registered,
                     "error when the largest model has fewer registered images");
  options.AddDefault("SfM.min_registered_fraction", &sfm.min_registered_fraction,
                     "error when registered/total is below this (0: off)");
  options.AddDefault("SfM.num_threads", &sfm.num_threads, "COLMAP threads; -1: all cores");
  options.AddDefault("SfM.trials", &sfm.trials,
                     "matching + mapping attempts: COLMAP's are not deterministic, so while the largest "
                     "model registers fewer than --SfM.retry_below of the frames, both run again from the same "
                     "features; the attempt with the largest model is kept");
  options.AddDefault("SfM.retry_below", &sfm.retry_below,
                     "fraction of the frames under which another attempt is made (0: never)");
  if (HandleHelp(options, argc, argv)) return 0;
  const glue::SfmSummary summary =
      glue::RunSfm(image_path, workspace_path, sfm, [](const std::string& line) { std::cerr << line << std::endl; });
  std::cerr << "sfm: model in " << workspace_path << "/sparse/0, images in " << summary.image_path.string()
            << ", summary " << workspace_path << "/sfm_summary.json\n";
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("sfm", "COLMAP SfM on a folder of frames: features, matching, mapper, largest model",
                         RunSfmCommand);
}  // namespace smokegs
