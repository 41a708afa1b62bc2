// Scene inputs a user points the toolkit at:
//  * a RealX3D scene: <Scene>/{train,val,test}/, transforms_{train,val,test}.json,
//    optional sparse/0 (the challenge layout has only train/ smoky + test/);
//  * a COLMAP workspace: an image folder + a sparse model;
//  * an image folder + transforms JSON.
// A Scene exposes train/test views, their image paths, the clean references when
// present, and the SfM points when present.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/view.h"

namespace smokegs::inline io {

struct SfmPoint {
  Eigen::Vector3d xyz;
  Eigen::Vector3f rgb;  // [0,1]
};

struct Scene {
  std::filesystem::path root;
  std::vector<View> train_views;                         // image_path -> the (smoky) training frame
  std::vector<std::filesystem::path> train_clean_paths;  // val/<name> per train view, or empty
  std::vector<View> test_views;                          // image_path -> clean test image if present
  std::vector<SfmPoint> points;                          // from sparse/0 when present
  std::optional<Reconstruction> sparse;                  // the model the train views came from, if any
  std::vector<std::string> notes;                        // what the loader decided (model choice, skips)

  bool HasCleanTrain() const { return !train_clean_paths.empty(); }
  bool HasTestImages() const;
};

// True when `dir` looks like a RealX3D scene (train/ plus a transforms or sparse model).
bool IsRealX3DScene(const std::filesystem::path& dir);

// Loads a RealX3D-layout scene. Train cameras come from transforms_train.json, or from
// sparse/0 when there is no JSON; test cameras from transforms_test.json.
Scene LoadRealX3DScene(const std::filesystem::path& dir);

// A COLMAP workspace: `model_path` is a model folder or a sparse/ folder of models.
// Non-pinhole cameras throw an Error that names the model and the fix, unless
// their distortion is zero.
Scene LoadColmapScene(const std::filesystem::path& image_dir, const std::filesystem::path& model_path);

// Image folder + transforms JSON.
Scene LoadTransformsScene(const std::filesystem::path& json_path);

// Loads any of the above from the usual CLI options: scene_path (RealX3D) or
// image_path + input_path (COLMAP model or transforms .json).
Scene LoadSceneFromOptions(const std::string& scene_path, const std::string& image_path, const std::string& input_path);

// Views of any camera set: a COLMAP model folder, a transforms JSON, or a RealX3D scene
// (its test split). Used by render-like commands.
std::vector<View> LoadCameraSet(const std::filesystem::path& path, const std::string& split = "test");

// The views named in `names` (all when empty), in their order in `views`; a name with
// no view is an Error naming `option` and `source`.
std::vector<View> SelectViewsByName(const std::vector<View>& views, const std::vector<std::string>& names,
                                    const std::string& option, const std::string& source);

// Points of a reconstruction as SfmPoints.
std::vector<SfmPoint> PointsOf(const Reconstruction& model);

}  // namespace smokegs::inline io
