#include "smokegs/io/scene.h"

#include <algorithm>
#include <set>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/transforms.h"

namespace smokegs::inline io {
namespace fs = std::filesystem;

namespace {

bool IsFile(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}
bool IsDir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

// Refuses distorted cameras: every later stage assumes a pinhole projection.
void CheckPinhole(const Reconstruction& model, const fs::path& source) {
  for (const auto& [id, cam] : model.cameras) {
    if (!cam.IsPinholeEquivalent()) {
      throw FileError(source, "camera " + std::to_string(id) + " uses the " + cam.ModelName() +
                                  " model with non-zero distortion; SmokeGS needs pinhole images. "
                                  "Undistort first: `colmap image_undistorter --image_path IMAGES "
                                  "--input_path " +
                                  source.string() +
                                  " --output_path DENSE` (or "
                                  "`smokegs undistort` for OpenCV-type models) and use DENSE/images "
                                  "with DENSE/sparse");
    }
  }
}

// Views of a transforms file, with the frame images resolved next to it.
std::vector<View> TransformsViews(const fs::path& json, bool require_images, Scene* scene) {
  TransformsReadOptions options;
  options.resolve_images = true;
  options.require_images = require_images;
  std::vector<std::string> warnings;
  auto views = ViewsFromTransforms(ReadTransforms(json), json, options, &warnings);
  for (auto& w : warnings) scene->notes.push_back(w);
  return views;
}

// Views of a transforms file whose images may be absent (test poses of the challenge
// layout): names from file_path, image_path set only when the file exists.
std::vector<View> TransformsPoses(const fs::path& json, const fs::path& image_dir) {
  TransformsReadOptions options;
  options.resolve_images = false;
  const Transforms transforms = ReadTransforms(json);
  std::vector<View> views = ViewsFromTransforms(transforms, json, options, nullptr);
  for (size_t i = 0; i < views.size(); ++i) {
    const std::string& file_path = transforms.frames[i].file_path;
    fs::path resolved;
    for (const fs::path& base : {json.parent_path() / file_path, image_dir / fs::path(file_path).filename()}) {
      if (IsFile(base)) {
        resolved = base;
        break;
      }
      for (const char* ext : {".JPG", ".jpg", ".png", ".PNG", ".jpeg"}) {
        fs::path c = base;
        c += ext;
        if (IsFile(c)) {
          resolved = c;
          break;
        }
      }
      if (!resolved.empty()) break;
    }
    if (!resolved.empty()) {
      views[i].image_path = resolved.lexically_normal();
      views[i].name = resolved.filename().string();
    }
  }
  return views;
}

void SortByName(std::vector<View>* views) {
  std::stable_sort(views->begin(), views->end(), [](const View& a, const View& b) { return a.name < b.name; });
}

}  // namespace

bool Scene::HasTestImages() const {
  if (test_views.empty()) return false;
  for (const View& v : test_views) {
    if (v.image_path.empty() || !IsFile(v.image_path)) return false;
  }
  return true;
}

std::vector<View> SelectViewsByName(const std::vector<View>& views, const std::vector<std::string>& names,
                                    const std::string& option, const std::string& source) {
  if (names.empty()) return views;
  std::set<std::string> wanted(names.begin(), names.end());
  std::vector<View> kept;
  for (const View& v : views) {
    if (wanted.erase(v.name)) kept.push_back(v);
  }
  if (!wanted.empty()) throw Error("--" + option + ": no view named '" + *wanted.begin() + "' in " + source);
  return kept;
}

std::vector<SfmPoint> PointsOf(const Reconstruction& model) {
  std::vector<SfmPoint> points;
  points.reserve(model.points3D.size());
  for (const auto& [id, p] : model.points3D) {
    points.push_back(
        {Eigen::Vector3d(p.xyz[0], p.xyz[1], p.xyz[2]), Eigen::Vector3f(p.rgb[0], p.rgb[1], p.rgb[2]) / 255.f});
  }
  return points;
}

bool IsRealX3DScene(const fs::path& dir) {
  return IsDir(dir / "train") && (IsFile(dir / "transforms_train.json") || IsDir(dir / "sparse"));
}

Scene LoadRealX3DScene(const fs::path& dir) {
  if (!IsDir(dir)) throw FileError(dir, "scene folder does not exist");
  if (!IsDir(dir / "train")) throw FileError(dir, "not a RealX3D scene: no train/ folder");
  Scene scene;
  scene.root = dir;
  const fs::path sparse_dir = dir / "sparse";
  if (IsDir(sparse_dir)) {
    std::string note;
    const fs::path model_path = ResolveModelPath(sparse_dir, &note);
    if (!note.empty()) scene.notes.push_back(note);
    scene.sparse = ReadReconstruction(model_path);
    CheckPinhole(*scene.sparse, model_path);
    scene.points = PointsOf(*scene.sparse);
  }
  if (IsFile(dir / "transforms_train.json")) {
    scene.train_views = TransformsViews(dir / "transforms_train.json", /*require_images=*/false, &scene);
  } else if (scene.sparse) {
    scene.train_views = ViewsFromReconstruction(*scene.sparse, dir / "train");
    for (const View& v : scene.train_views) {
      if (!IsFile(v.image_path)) throw FileError(v.image_path, "image listed in the sparse model is missing");
    }
  } else {
    throw FileError(dir, "no transforms_train.json and no sparse/ model: the train cameras are unknown");
  }
  if (scene.train_views.empty()) throw FileError(dir, "the scene has no train views with images");
  SortByName(&scene.train_views);
  if (IsDir(dir / "val")) {
    std::vector<fs::path> clean;
    for (const View& v : scene.train_views) {
      const fs::path p = dir / "val" / v.name;
      if (!IsFile(p)) {
        clean.clear();
        break;
      }
      clean.push_back(p);
    }
    if (clean.empty()) scene.notes.push_back("val/ does not hold every train image; no clean train references");
    scene.train_clean_paths = std::move(clean);
  }
  if (IsFile(dir / "transforms_test.json")) {
    scene.test_views = TransformsPoses(dir / "transforms_test.json", dir / "test");
    SortByName(&scene.test_views);
  }
  return scene;
}

Scene LoadColmapScene(const fs::path& image_dir, const fs::path& model_path) {
  if (!IsDir(image_dir)) throw FileError(image_dir, "image folder does not exist");
  Scene scene;
  scene.root = image_dir.parent_path();
  std::string note;
  const fs::path resolved = ResolveModelPath(model_path, &note);
  if (!note.empty()) scene.notes.push_back(note);
  scene.sparse = ReadReconstruction(resolved);
  CheckPinhole(*scene.sparse, resolved);
  scene.points = PointsOf(*scene.sparse);
  scene.train_views = ViewsFromReconstruction(*scene.sparse, image_dir);
  for (const View& v : scene.train_views) {
    if (!IsFile(v.image_path)) {
      throw FileError(v.image_path, "image listed in " + resolved.string() + " is missing");
    }
  }
  SortByName(&scene.train_views);
  return scene;
}

Scene LoadTransformsScene(const fs::path& json_path) {
  Scene scene;
  scene.root = json_path.parent_path();
  scene.train_views = TransformsViews(json_path, /*require_images=*/false, &scene);
  if (scene.train_views.empty()) throw FileError(json_path, "no frame has an existing image");
  SortByName(&scene.train_views);
  return scene;
}

Scene LoadSceneFromOptions(const std::string& scene_path, const std::string& image_path,
                           const std::string& input_path) {
  if (!scene_path.empty()) return LoadRealX3DScene(scene_path);
  if (input_path.empty()) throw Error("give --scene_path, or --input_path (COLMAP model or transforms JSON)");
  if (LowerExtension(input_path) == ".json") {
    Scene scene = LoadTransformsScene(input_path);
    if (!image_path.empty()) {
      // Images in another folder than the JSON's: re-point by file name.
      for (View& v : scene.train_views) v.image_path = fs::path(image_path) / v.name;
    }
    return scene;
  }
  if (image_path.empty()) throw Error("--image_path is required with a COLMAP model as --input_path");
  return LoadColmapScene(image_path, input_path);
}

std::vector<View> LoadCameraSet(const fs::path& path, const std::string& split) {
  if (LowerExtension(path) == ".json") {
    return TransformsPoses(path, path.parent_path());
  }
  if (IsRealX3DScene(path)) {
    const Scene scene = LoadRealX3DScene(path);
    if (split == "train") return scene.train_views;
    if (split == "test") {
      if (scene.test_views.empty()) throw FileError(path, "scene has no transforms_test.json");
      return scene.test_views;
    }
    throw Error("unknown split '" + split + "' (train or test)");
  }
  std::string note;
  const Reconstruction model = ReadReconstruction(ResolveModelPath(path, &note));
  CheckPinhole(model, path);
  return ViewsFromReconstruction(model);
}

}  // namespace smokegs::inline io
