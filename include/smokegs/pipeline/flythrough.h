// A fly-through of a trained model along the capture (io/camera_path.h): PNG frames, an
// MP4 and the path's cameras, optionally with the restored views' colour and the nearest
// smoky input beside each frame.
//
//   OUT/frames/path_<i>.png   each frame (side by side: smoky input | restored)
//   OUT/path.mp4              the frames at --Path.fps
//   OUT/path.json             per frame: key position, nearest capture view, centre
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "smokegs/io/view.h"
#include "smokegs/splat/train_trainer.h"

namespace smokegs::pipeline {

struct FlythroughOptions {
  int frames_per_view = 4;    // spline: frames from one capture view to the next
  bool orbit = false;         // a circle around the scene centre instead of the capture path
  int orbit_frames = 120;     // frames of the orbit
  double fps = 24;            // of path.mp4
  bool side_by_side = false;  // the nearest smoky input left of each frame (needs smoky_path)
  std::string smoky_path;     // folder of the smoky frames (names as the views)
  std::string color_path;     // folder of restored views (e.g. WS/final): each frame gets their LAB
                              // statistics, interpolated between the two nearest views (empty: raw)
  float background[3] = {1, 1, 1};
  void Check() const;  // throws Error naming the --Path.<option>
};

struct FlythroughResult {
  size_t frames = 0;
  int width = 0, height = 0;
  std::filesystem::path video;
};

// Renders the path through `keys` (sorted by name: capture order) of `model` into `output_dir`.
FlythroughResult RenderFlythrough(const splat::GaussianModel& model, std::vector<View> keys,
                                  const FlythroughOptions& options, const std::filesystem::path& output_dir,
                                  const std::function<void(const std::string&)>& progress = {});

}  // namespace smokegs::pipeline
