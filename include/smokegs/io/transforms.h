// instant-ngp / nerfstudio / Blender `transforms*.json`: shared intrinsics
// (fl_x fl_y cx cy w h, or camera_angle_x[/y]), per-frame overrides, and an OpenGL
// camera-to-world `transform_matrix` (x right, y up, looking down -z). Conversion to
// COLMAP / OpenCV cameras flips the camera's y and z axes and keeps the world frame.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/view.h"

namespace smokegs::inline io {

struct TransformsFrame {
  std::string file_path;  // as written in the JSON (may lack an extension)
  PinholeCamera camera;
  Eigen::Matrix4d c2w_opengl = Eigen::Matrix4d::Identity();
};

struct Transforms {
  std::vector<TransformsFrame> frames;
};

struct TransformsReadOptions {
  // Resolve each frame's image relative to the JSON's folder; frames whose file is
  // missing are skipped with a note in *warnings (the instant-ngp fox needs this)
  // unless `require_images` is set, in which case they are an error.
  bool resolve_images = true;
  bool require_images = false;
};

// Parses and validates; throws Error naming the file for malformed JSON, missing keys,
// non-finite numbers or non-positive sizes.
Transforms ReadTransforms(const std::filesystem::path& path);
// The same on the file's text (`path` names it in errors and locates Blender-style images).
Transforms ParseTransforms(std::string_view text, const std::filesystem::path& path);
void WriteTransforms(const Transforms& transforms, const std::filesystem::path& path);

// Views in OpenCV convention; image_path resolved next to the JSON (extension guessed
// when the file_path has none). Missing images are skipped with a warning line appended
// to *warnings, or throw when options.require_images.
std::vector<View> ViewsFromTransforms(const Transforms& transforms, const std::filesystem::path& json_path,
                                      const TransformsReadOptions& options = {},
                                      std::vector<std::string>* warnings = nullptr);

// OpenCV world->camera (R, t) <-> OpenGL camera->world 4x4.
Eigen::Matrix4d OpenCvPoseToOpenGlC2W(const Eigen::Matrix3d& R, const Eigen::Vector3d& t);
void OpenGlC2WToOpenCvPose(const Eigen::Matrix4d& c2w, Eigen::Matrix3d* R, Eigen::Vector3d* t);

// Transforms from views (file_path = `path_prefix` + view name) and back to a COLMAP model
// (one PINHOLE camera per distinct intrinsics, image ids 1..N in frame order, no points).
Transforms TransformsFromViews(const std::vector<View>& views, const std::string& path_prefix = "");
Reconstruction ReconstructionFromViews(const std::vector<View>& views);
std::vector<View> ViewsFromReconstruction(const Reconstruction& model, const std::filesystem::path& image_dir = {});

}  // namespace smokegs::inline io
