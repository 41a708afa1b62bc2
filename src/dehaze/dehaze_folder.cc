#include "smokegs/dehaze/dehaze_folder.h"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <optional>
#include <set>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/dehaze/haze_lines.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"

namespace smokegs::dehaze {

namespace fs = std::filesystem;

fs::path ResolveDehazeInputFolder(const fs::path& image_path) {
  std::error_code ec;
  if (!fs::exists(image_path, ec)) throw FileError(image_path, "input folder does not exist");
  if (!fs::is_directory(image_path, ec)) {
    throw FileError(image_path, "is not a folder (--image_path takes a folder of images)");
  }
  if (!ListImageFiles(image_path).empty()) return image_path;
  const fs::path train = image_path / "train";
  if (fs::is_directory(train, ec) && !ListImageFiles(train).empty()) return train;
  throw FileError(image_path, "contains no images (jpg/png/tif/bmp), nor does a train/ subfolder");
}

namespace {

// Writes J in the format of `path`'s extension; 16-bit inputs stay 16-bit where the
// format allows.
void WriteLikeInput(const fs::path& path, const RgbImage& J, int input_bit_depth) {
  const std::string ext = LowerExtension(path);
  if (ext == ".jpg" || ext == ".jpeg") {
    JpegOptions jpeg;
    jpeg.quality = 95;
    WriteJpeg(path, J, jpeg);
  } else if (ext == ".png") {
    WritePng(path, J, input_bit_depth == 16 ? 16 : 8);
  } else if (ext == ".tif" || ext == ".tiff" || ext == ".bmp") {
    const bool sixteen = input_bit_depth == 16 && ext != ".bmp";
    cv::Mat rgb(J.height, J.width, CV_32FC3, const_cast<float*>(J.data.data()));
    cv::Mat quantised, bgr;
    rgb.convertTo(quantised, sixteen ? CV_16UC3 : CV_8UC3, sixteen ? 65535.0 : 255.0);
    cv::cvtColor(quantised, bgr, cv::COLOR_RGB2BGR);
    WriteFileAtomicVia(path, [&](const fs::path& temp) {
      if (!cv::imwrite(temp.string(), bgr)) throw FileError(path, "OpenCV could not write image");
    });
  } else {
    throw FileError(path, "unsupported output extension '" + ext + "'");
  }
}

nlohmann::json OptionsJson(const DehazeOptions& o) {
  return nlohmann::json{
      {"Dehaze.patch_size", o.patch_size},
      {"Dehaze.omega", o.omega},
      {"Dehaze.airlight_fraction", o.airlight_fraction},
      {"Dehaze.airlight_method", EnumName(AirlightMethods(), o.airlight_method)},
      {"Dehaze.airlight_clip", o.airlight_clip},
      {"Dehaze.airlight_scope", EnumName(AirlightScopes(), o.airlight_scope)},
      {"Dehaze.guided_radius", o.guided_radius},
      {"Dehaze.guided_window", o.guided_window},
      {"Dehaze.guided_eps", o.guided_eps},
      {"Dehaze.t_min", o.t_min},
      {"Dehaze.gamma", o.gamma},
      {"Dehaze.linearize", o.linearize},
      {"Dehaze.airlight",
       o.airlight ? nlohmann::json{(*o.airlight)[0], (*o.airlight)[1], (*o.airlight)[2]} : nlohmann::json("")}};
}

}  // namespace

namespace {

void CheckTransmissionStemsUnique(const std::vector<fs::path>& files) {
  std::set<std::string> stems;
  for (const fs::path& f : files) {
    if (!stems.insert(f.stem().string()).second) {
      throw FileError(f, "another input has the same stem; transmission maps (<stem>.tiff) would collide");
    }
  }
}

// Runs body(i) for every file index in the arena's threads.
template <typename Body>
void ForEachFile(tbb::task_arena& arena, size_t count, const Body& body) {
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, count, 1), [&](const tbb::blocked_range<size_t>& range) {
      for (size_t i = range.begin(); i != range.end(); ++i) body(i);
    });
  });
}

// "scene" scope: every frame's own estimate (into frame_airlight; failures into errors),
// then one A for all, their median. Empty when every frame failed.
std::optional<Airlight> EstimateSceneAirlight(const std::vector<fs::path>& files, const DehazeOptions& options,
                                              tbb::task_arena& arena, bool progress,
                                              std::vector<Airlight>& frame_airlight, std::vector<std::string>& errors) {
  frame_airlight.resize(files.size());
  ForEachFile(arena, files.size(), [&](size_t i) {
    try {
      const RgbImage image = ReadImage(files[i]);
      frame_airlight[i] = EstimateAirlight(image, DarkChannel(image, options.patch_size), options);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  });
  std::vector<Airlight> estimated;
  for (size_t i = 0; i < files.size(); ++i) {
    if (errors[i].empty()) estimated.push_back(frame_airlight[i]);
  }
  if (estimated.empty()) return std::nullopt;
  const Airlight scene = MedianAirlight(estimated);
  if (progress) {
    std::fprintf(stderr, "dehaze: scene airlight A = (%.3f, %.3f, %.3f), median over %zu frames\n", scene[0], scene[1],
                 scene[2], estimated.size());
  }
  return scene;
}

nlohmann::json AirlightTriple(const Airlight& a) { return {a[0], a[1], a[2]}; }

// The haze lines' COLMAP model folder (see DehazeFolderOptions::sparse_path), if any.
std::optional<fs::path> FindSparsePath(const DehazeFolderOptions& folder_options, const fs::path& input_dir) {
  if (!folder_options.sparse_path.empty()) return folder_options.sparse_path;
  const fs::path scene = folder_options.image_path;
  for (const fs::path& candidate :
       {scene / "sparse" / "0", scene / "sparse", input_dir.parent_path() / "sparse" / "0"}) {
    if (fs::exists(candidate / "images.bin") || fs::exists(candidate / "images.txt")) return candidate;
  }
  return std::nullopt;
}

fs::path ResolveSparsePath(const DehazeFolderOptions& folder_options, const fs::path& input_dir) {
  if (const auto found = FindSparsePath(folder_options, input_dir)) return *found;
  const fs::path scene = folder_options.image_path;
  throw Error("--Dehaze.airlight_scope haze_lines needs a COLMAP model of the frames: none under " + scene.string() +
              " (sparse/0, sparse) or beside " + input_dir.string() + "; give --Dehaze.sparse_path");
}

// "haze_lines": the fit over the model's tracks (throws when it has no answer), then the
// frames' estimates for the brightness; `record` receives the fit for airlight.json.
std::optional<Airlight> HazeLinesAirlight(const std::vector<fs::path>& files, const DehazeOptions& options,
                                          const fs::path& model_dir, tbb::task_arena& arena, bool progress,
                                          std::vector<Airlight>& frame_airlight, std::vector<std::string>& errors,
                                          nlohmann::json& record) {
  const Reconstruction model = ReadReconstruction(model_dir);
  HazeLinesOptions lines;
  lines.linearize = options.linearize;
  const HazeLinesFit fit = IntersectHazeLines(SampleTrackColours(model, files), lines);
  const std::optional<Airlight> median = EstimateSceneAirlight(files, options, arena, progress, frame_airlight, errors);
  if (!median) return std::nullopt;
  const Airlight a = AirlightFromHazeLines(fit, *median, options.linearize);
  record = {{"model", model_dir.string()},
            {"lines", fit.lines},
            {"intersection_radiance", AirlightTriple(fit.point)},
            {"condition", fit.condition},
            {"alignment", fit.alignment}};
  if (progress) {
    std::fprintf(stderr, "dehaze: haze-line airlight A = (%.3f, %.3f, %.3f) from %zu lines of %s\n", a[0], a[1], a[2],
                 fit.lines, model_dir.string().c_str());
  }
  return a;
}

void ThrowIfAnyFailed(const std::vector<std::string>& errors) {
  size_t failed = 0;
  std::string first_error;
  for (const std::string& e : errors) {
    if (e.empty()) continue;
    if (failed++ == 0) first_error = e;
  }
  if (failed > 0) {
    throw Error(std::to_string(failed) + " of " + std::to_string(errors.size()) +
                " images failed; first: " + first_error);
  }
}

// OUT/airlight.json: the A used per image (and, in "scene" scope, the frames' own estimates).
void WriteAirlightJson(const fs::path& out_dir, const DehazeFolderSummary& summary, const DehazeOptions& options,
                       const std::optional<Airlight>& scene_airlight, const std::vector<fs::path>& files,
                       const std::vector<Airlight>& frame_airlight, const nlohmann::json& haze_lines) {
  nlohmann::json images = nlohmann::json::object();
  for (const auto& [name, a] : summary.airlight) images[name] = AirlightTriple(a);
  nlohmann::json doc = {{"airlight_order", "RGB"},
                        {"input_path", summary.input_dir.string()},
                        {"options", OptionsJson(options)},
                        {"images", images}};
  if (options.airlight) {
    doc["given_airlight"] = AirlightTriple(*options.airlight);
  } else if (scene_airlight) {
    // "images" holds the A used (the scene's); the frames' own estimates beside it.
    doc["scene_airlight"] = AirlightTriple(*scene_airlight);
    nlohmann::json frames = nlohmann::json::object();
    for (size_t i = 0; i < files.size(); ++i) frames[files[i].filename().string()] = AirlightTriple(frame_airlight[i]);
    doc["frame_airlight"] = frames;
  }
  if (!haze_lines.is_null()) doc["haze_lines"] = haze_lines;
  WriteFileAtomic(out_dir / "airlight.json", doc.dump(1) + "\n");
}

}  // namespace

DehazeFolderSummary DehazeFolder(const DehazeFolderOptions& folder_options, const DehazeOptions& options) {
  options.Check();
  if (folder_options.output_path.empty()) throw Error("dehaze: no output path given");
  DehazeFolderSummary summary;
  summary.input_dir = ResolveDehazeInputFolder(folder_options.image_path);
  // Refuse the scene folder too, not only train/: writing next to the scene's own files
  // would mix outputs with inputs.
  CheckOutputNotInsideInput(folder_options.output_path, folder_options.image_path);
  CheckOutputNotInsideInput(folder_options.output_path, summary.input_dir);
  const std::vector<fs::path> files = ListImageFiles(summary.input_dir);

  const fs::path out_dir = folder_options.output_path;
  const fs::path t_dir = out_dir / "transmission";
  if (folder_options.write_transmission) CheckTransmissionStemsUnique(files);
  EnsureDirectory(out_dir);
  if (folder_options.write_transmission) EnsureDirectory(t_dir);

  std::vector<Airlight> airlight(files.size());
  std::vector<std::string> errors(files.size());
  std::atomic<size_t> done{0};
  std::mutex print_mutex;
  const auto start = std::chrono::steady_clock::now();

  // Per worker thread: result and intermediate buffers, reused across same-size frames.
  struct Buffers {
    DehazeResult result;
    DehazeWorkspace workspace;
  };
  tbb::enumerable_thread_specific<Buffers> buffers;
  tbb::task_arena arena(folder_options.num_threads > 0 ? folder_options.num_threads : tbb::task_arena::automatic);

  std::optional<Airlight> scene_airlight;
  std::vector<Airlight> frame_airlight;
  nlohmann::json haze_lines;  // the "haze_lines" scope's fit, for airlight.json
  if (options.airlight) {
    scene_airlight = options.airlight;
  } else if (options.airlight_scope == AirlightScope::kScene) {
    scene_airlight = EstimateSceneAirlight(files, options, arena, folder_options.progress, frame_airlight, errors);
  } else if (options.airlight_scope == AirlightScope::kHazeLines) {
    scene_airlight = HazeLinesAirlight(files, options, ResolveSparsePath(folder_options, summary.input_dir), arena,
                                       folder_options.progress, frame_airlight, errors, haze_lines);
  } else if (options.airlight_scope == AirlightScope::kAuto) {
    // Haze lines where the frames have a model and it gives an answer, else one A per frame.
    std::string reason = "no COLMAP model of the frames";
    if (const auto model_dir = FindSparsePath(folder_options, summary.input_dir)) {
      try {
        scene_airlight = HazeLinesAirlight(files, options, *model_dir, arena, folder_options.progress, frame_airlight,
                                           errors, haze_lines);
      } catch (const Error& e) {
        reason = e.what();
      }
    }
    if (haze_lines.is_null()) {
      haze_lines = {{"not_used", reason}};
      frame_airlight.clear();
      if (folder_options.progress) std::fprintf(stderr, "dehaze: %s: an airlight per frame\n", reason.c_str());
    }
  }

  auto process = [&](size_t i) {
    const fs::path& in = files[i];
    if (!errors[i].empty()) return;  // failed while estimating the scene airlight
    try {
      ImageFileInfo info;
      const RgbImage image = ReadImage(in, &info);
      Buffers& buf = buffers.local();
      DehazeInto(image, options, &buf.result, &buf.workspace, scene_airlight ? &*scene_airlight : nullptr);
      const DehazeResult& result = buf.result;
      WriteLikeInput(out_dir / in.filename(), result.J, info.bit_depth);
      if (folder_options.write_transmission) {
        WriteFloatTiff(t_dir / (in.stem().string() + ".tiff"), result.t);
      }
      airlight[i] = result.A;
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
    const size_t n = ++done;
    if (folder_options.progress) {
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      std::lock_guard<std::mutex> lock(print_mutex);
      if (errors[i].empty()) {
        std::fprintf(stderr, "dehaze [%zu/%zu] %s  A = (%.3f, %.3f, %.3f)  %.1f s\n", n, files.size(),
                     in.filename().string().c_str(), airlight[i][0], airlight[i][1], airlight[i][2], seconds);
      } else {
        std::fprintf(stderr, "dehaze [%zu/%zu] %s  FAILED: %s\n", n, files.size(), in.filename().string().c_str(),
                     errors[i].c_str());
      }
    }
  };
  ForEachFile(arena, files.size(), process);
  ThrowIfAnyFailed(errors);

  for (size_t i = 0; i < files.size(); ++i) summary.airlight[files[i].filename().string()] = airlight[i];
  WriteAirlightJson(out_dir, summary, options, scene_airlight, files, frame_airlight, haze_lines);
  return summary;
}

}  // namespace smokegs::dehaze
