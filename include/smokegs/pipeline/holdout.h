// A no-reference check that the model generalizes (--Pipeline.holdout_every N): every
// N-th training frame is left out of every trainer (--Train.test_every N); each donor's
// clean render of a held-out frame is re-smoked with the learned smoke of the nearest
// training frame (by camera centre),
//
//   smoky' = clean * T + A * (1 - T),   T = clamp(exp(-beta * (depth + b)), t_min, 1)
//
// (splat/train_smoke.h, without the spatial grid, which belongs to its own view), and
// compared with the real smoky frame: smoky_psnr. A medium donor (--Train.branch medium)
// needs no nearest frame: its render of the held-out camera re-smokes it with the scene's
// 3D medium (render's smoky/). No clean reference is read.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace smokegs::pipeline {

struct HoldoutDonor {
  std::string name;                  // "depth_prior"
  std::filesystem::path model_dir;   // its options.json: held-out names, learned smoke per training view
  std::filesystem::path render_dir;  // its render of the training cameras (rgb/, depth/)
};

// Re-smokes and scores the held-out frames of each donor; writes the re-smoked frames to
// output_dir/<donor>/<stem>.png and returns (and writes output_dir/results.json)
//   {"smoky_psnr": mean over donors, "donors": [{"name", "smoky_psnr", "views": [{"name",
//    "nearest_train_view", "smoky_psnr"}]}]}.
// Throws Error when a donor held nothing out or a frame/render is missing.
nlohmann::json EvaluateHoldout(const std::vector<HoldoutDonor>& donors, const std::filesystem::path& cameras,
                               const std::string& camera_split, const std::filesystem::path& smoky_dir,
                               const std::filesystem::path& output_dir);

}  // namespace smokegs::pipeline
