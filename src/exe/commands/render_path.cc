// smokegs render_path: a fly-through of a trained model along the capture (a spline
// through the registered poses, or an orbit), as PNG frames and an MP4; see
// include/smokegs/pipeline/flythrough.h.
#include <cstdio>
#include <iostream>
#include <string>

#include "../command.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/options.h"
#include "smokegs/io/scene.h"
#include "smokegs/pipeline/flythrough.h"
#include "smokegs/splat/ply.h"

namespace smokegs {
namespace {

int RunRenderPath(int argc, char** argv) {
  std::string model_path, input_path, output_path, split = "train", background = "white";
  pipeline::FlythroughOptions path;
  OptionManager options("render_path",
                        "A smooth fly-through of a trained model: a Catmull-Rom spline through the capture's "
                        "poses (views in name order) with more frames than captured, or --Path.orbit 1 around "
                        "the point the cameras look at. Writes OUT/frames/path_<i>.png, OUT/path.mp4 and "
                        "OUT/path.json.");
  options.AddRequired("model_path", &model_path, "model folder (point_cloud.ply) or a .ply file");
  options.AddRequired("input_path", &input_path, "the capture's cameras: COLMAP model, transforms .json or scene");
  options.AddRequired("output_path", &output_path, "output folder");
  options.AddDefault("image_path", &path.smoky_path, "the smoky frames (for --Path.side_by_side)");
  options.AddDefault("Path.split", &split, "split of a RealX3D scene whose cameras are the path");
  options.AddDefault("Path.frames_per_view", &path.frames_per_view, "spline: frames from one view to the next");
  options.AddDefault("Path.orbit", &path.orbit, "1: a full circle around the scene centre instead");
  options.AddDefault("Path.orbit_frames", &path.orbit_frames, "frames of the orbit");
  options.AddDefault("Path.fps", &path.fps, "frame rate of path.mp4");
  options.AddDefault("Path.side_by_side", &path.side_by_side, "1: the nearest smoky input left of each frame");
  options.AddDefault("Path.color_path", &path.color_path,
                     "restored views (e.g. WS/final): frames take their LAB statistics, interpolated along "
                     "the path (empty: the model's raw colours)");
  options.AddDefault("Path.background", &background, "white, black or r,g,b (match training)");
  if (HandleHelp(options, argc, argv)) return 0;
  ParseColorOption("Path.background", background, path.background);
  path.Check();
  CheckOutputNotInsideInputFolders(output_path, {input_path, path.smoky_path, path.color_path});
  const splat::GaussianModel model = splat::ReadModel(model_path);
  const pipeline::FlythroughResult r =
      pipeline::RenderFlythrough(model, LoadCameraSet(input_path, split), path, output_path,
                                 [](const std::string& line) { std::cerr << line << std::endl; });
  std::fprintf(stderr, "render_path: %zu frames %dx%d -> %s\n", r.frames, r.width, r.height, r.video.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("render_path", "a fly-through of a trained model along the capture (spline or orbit), MP4",
                         RunRenderPath);

}  // namespace smokegs
