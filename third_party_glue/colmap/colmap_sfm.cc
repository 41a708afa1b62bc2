#include "third_party_glue/colmap/colmap_sfm.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>

#include <fcntl.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/format.h"
#include "smokegs/io/process.h"

namespace smokegs::glue {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------
// Version and flag spelling
// ---------------------------------------------------------------------------
std::optional<ColmapVersion> ParseColmapVersion(std::string_view text) {
  const std::string_view key = "COLMAP";
  for (size_t pos = text.find(key); pos != std::string_view::npos; pos = text.find(key, pos + 1)) {
    size_t i = pos + key.size();
    if (i >= text.size() || (text[i] != ' ' && text[i] != '\t')) continue;
    while (i < text.size() && (text[i] == ' ' || text[i] == '\t')) ++i;
    if (i < text.size() && (text[i] == 'v' || text[i] == 'V')) ++i;  // "COLMAP v3.9" (defensive)
    size_t end = i;
    while (end < text.size() && (std::isalnum(static_cast<unsigned char>(text[end])) || text[end] == '.' ||
                                 text[end] == '-' || text[end] == '_')) {
      ++end;
    }
    const std::string token(text.substr(i, end - i));
    int numbers[3] = {0, 0, 0};
    int count = 0;
    size_t k = 0;
    while (count < 3 && k < token.size() && std::isdigit(static_cast<unsigned char>(token[k]))) {
      int value = 0;
      while (k < token.size() && std::isdigit(static_cast<unsigned char>(token[k]))) {
        value = value * 10 + (token[k] - '0');
        if (value > 100000) break;
        ++k;
      }
      numbers[count++] = value;
      if (k < token.size() && token[k] == '.') {
        ++k;
      } else {
        break;
      }
    }
    if (count < 2) continue;  // need at least "major.minor"
    ColmapVersion v;
    v.major = numbers[0];
    v.minor = numbers[1];
    v.patch = numbers[2];
    v.text = token;
    while (!v.text.empty() && (v.text.back() == '.' || v.text.back() == '-')) v.text.pop_back();
    return v;
  }
  return std::nullopt;
}

ColmapOptionNames OptionNamesFor(const ColmapVersion& version) {
  ColmapOptionNames names;
  const bool feature_names = version.AtLeast(3, 13);
  names.extraction = feature_names ? "FeatureExtraction" : "SiftExtraction";
  names.matching = feature_names ? "FeatureMatching" : "SiftMatching";
  names.log_to_stderr = version.AtLeast(3, 8);
  return names;
}

// ---------------------------------------------------------------------------
// Options and command lines
// ---------------------------------------------------------------------------
void SfmOptions::Check() const {
  if (colmap_path.empty()) throw Error("--SfM.colmap_path must not be empty");
  if (matcher != "auto" && matcher != "exhaustive" && matcher != "sequential") {
    throw Error("--SfM.matcher must be auto, exhaustive or sequential, got '" + matcher + "'");
  }
  if (sequential_threshold < 1) throw Error("--SfM.sequential_threshold must be >= 1");
  if (sequential_overlap < 1) throw Error("--SfM.sequential_overlap must be >= 1");
  if (!FindCameraModel(camera_model)) {
    std::string known;
    for (const CameraModelInfo& m : CameraModels()) known += std::string(known.empty() ? "" : ", ") + m.name;
    throw Error("--SfM.camera_model '" + camera_model + "' is not a COLMAP camera model (" + known + ")");
  }
  if (min_registered < 1) throw Error("--SfM.min_registered must be >= 1");
  if (!(min_registered_fraction >= 0 && min_registered_fraction <= 1)) {
    throw Error("--SfM.min_registered_fraction must be in [0, 1]");
  }
  if (num_threads == 0 || num_threads < -1) throw Error("--SfM.num_threads must be -1 (all cores) or >= 1");
  if (trials < 1) throw Error("--SfM.trials must be >= 1");
  if (!(retry_below >= 0 && retry_below <= 1)) throw Error("--SfM.retry_below must be in [0, 1]");
}

std::string ChooseMatcher(const std::string& option, size_t num_images, int sequential_threshold) {
  if (option == "auto") {
    return num_images > static_cast<size_t>(std::max(sequential_threshold, 0)) ? "sequential" : "exhaustive";
  }
  return option;
}

namespace {

void AddLogOption(const ColmapOptionNames& names, std::vector<std::string>* args) {
  if (names.log_to_stderr) args->insert(args->end(), {"--log_to_stderr", "1"});
}

bool IsPinholeModel(int model_id) {
  const CameraModelInfo* info = FindCameraModel(model_id);
  return info && (std::strcmp(info->name, "SIMPLE_PINHOLE") == 0 || std::strcmp(info->name, "PINHOLE") == 0);
}

bool IsPinholeModel(const std::string& name) { return name == "SIMPLE_PINHOLE" || name == "PINHOLE"; }

}  // namespace

std::vector<std::string> FeatureExtractorArgs(const ColmapOptionNames& names, const SfmOptions& options,
                                              const fs::path& database, const fs::path& image_path,
                                              const fs::path& image_list) {
  std::vector<std::string> args = {"feature_extractor",
                                   "--database_path",
                                   database.string(),
                                   "--image_path",
                                   image_path.string(),
                                   "--image_list_path",
                                   image_list.string(),
                                   "--ImageReader.camera_model",
                                   options.camera_model,
                                   "--ImageReader.single_camera",
                                   options.single_camera ? "1" : "0",
                                   "--" + names.extraction + ".use_gpu",
                                   "0",
                                   "--" + names.extraction + ".num_threads",
                                   std::to_string(options.num_threads)};
  AddLogOption(names, &args);
  return args;
}

std::vector<std::string> MatcherArgs(const ColmapOptionNames& names, const SfmOptions& options,
                                     const std::string& matcher, const fs::path& database) {
  if (matcher != "exhaustive" && matcher != "sequential") {
    throw Error("MatcherArgs: unknown matcher '" + matcher + "'");
  }
  std::vector<std::string> args = {matcher + "_matcher",
                                   "--database_path",
                                   database.string(),
                                   "--" + names.matching + ".use_gpu",
                                   "0",
                                   "--" + names.matching + ".num_threads",
                                   std::to_string(options.num_threads)};
  if (matcher == "sequential") {
    args.insert(args.end(), {"--SequentialMatching.overlap", std::to_string(options.sequential_overlap)});
  }
  AddLogOption(names, &args);
  return args;
}

std::vector<std::string> MapperArgs(const ColmapOptionNames& names, const SfmOptions& options, const fs::path& database,
                                    const fs::path& image_path, const fs::path& output_path) {
  std::vector<std::string> args = {"mapper", "--database_path", database.string(), "--image_path", image_path.string(),
                                   "--output_path", output_path.string(), "--Mapper.num_threads",
                                   std::to_string(options.num_threads),
                                   // COLMAP drops models under min(10, 0.8 x images); keep every
                                   // model our own --SfM.min_registered accepts, so a weak scene
                                   // reports how many it registered instead of "no model".
                                   "--Mapper.min_model_size", std::to_string(options.min_registered)};
  AddLogOption(names, &args);
  return args;
}

std::vector<std::string> UndistorterArgs(const ColmapOptionNames& names, const fs::path& image_path,
                                         const fs::path& model_path, const fs::path& output_path) {
  std::vector<std::string> args = {"image_undistorter",  "--image_path",      image_path.string(),
                                   "--input_path",       model_path.string(), "--output_path",
                                   output_path.string(), "--output_type",     "COLMAP"};
  AddLogOption(names, &args);
  return args;
}

int ChooseLargestModel(const std::vector<ModelSize>& models) {
  int best = -1;
  for (size_t i = 0; i < models.size(); ++i) {
    if (best < 0) {
      best = static_cast<int>(i);
      continue;
    }
    const ModelSize& a = models[i];
    const ModelSize& b = models[static_cast<size_t>(best)];
    if (a.num_images != b.num_images       ? a.num_images > b.num_images
        : a.num_points3D != b.num_points3D ? a.num_points3D > b.num_points3D
                                           : a.index < b.index) {
      best = static_cast<int>(i);
    }
  }
  return best;
}

// ---------------------------------------------------------------------------
// Reading COLMAP's output
// ---------------------------------------------------------------------------
namespace {

std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  size_t start = 0;
  while (start <= text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    if (end == text.size()) break;
    start = end + 1;
  }
  return lines;
}

std::string Trim(std::string_view s) {
  size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return std::string(s.substr(a, b - a));
}

}  // namespace

ExtractionLog ParseFeatureExtractionLog(std::string_view output) {
  ExtractionLog log;
  bool in_block = false, block_failed = false;
  std::string name;
  auto close_block = [&] {
    if (in_block && block_failed) ++log.num_failed;
    in_block = block_failed = false;
    name.clear();
  };
  for (std::string_view line : SplitLines(output)) {
    if (line.find("Processed file [") != std::string_view::npos) {
      close_block();
      in_block = true;
      ++log.num_processed;
      continue;
    }
    if (!in_block) continue;
    const size_t n = line.find("Name:");
    if (n != std::string_view::npos) {
      name = Trim(line.substr(n + 5));
    } else if (line.find("ERROR") != std::string_view::npos && !block_failed) {
      block_failed = true;
      if (log.first_failure.empty()) {
        std::string what = Trim(line);
        const size_t colon = what.find("ERROR:");
        if (colon != std::string::npos) what = Trim(std::string_view(what).substr(colon + 6));
        log.first_failure = (name.empty() ? std::string("an image") : name) + ": " + what;
      }
    } else if (line.find("Elapsed time") != std::string_view::npos) {
      close_block();
    }
  }
  close_block();
  return log;
}

std::string LastErrorLine(std::string_view output) {
  std::string fallback, found;
  for (std::string_view line : SplitLines(output)) {
    std::string t = Trim(line);
    if (t.empty()) continue;
    if (t.rfind("==========", 0) == 0) continue;  // COLMAP's banner rules
    fallback = t;
    if (t.find("ERROR") != std::string::npos || t.find("Check failed") != std::string::npos ||
        t.find("error") != std::string::npos || t.find("unrecognised option") != std::string::npos) {
      found = t;
    }
  }
  std::string line = found.empty() ? fallback : found;
  if (line.size() > 300) line = line.substr(0, 297) + "...";
  return line;
}

// ---------------------------------------------------------------------------
// Running the steps
// ---------------------------------------------------------------------------
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

// The open WS/colmap.log; every step appends to it.
class ColmapLog {
 public:
  explicit ColmapLog(fs::path path) : path_(std::move(path)) {
    fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
    if (fd_ < 0) throw FileError(path_, std::string("cannot create log: ") + std::strerror(errno));
  }
  ~ColmapLog() {
    if (fd_ >= 0) ::close(fd_);
  }
  ColmapLog(const ColmapLog&) = delete;
  ColmapLog& operator=(const ColmapLog&) = delete;

  int fd() const { return fd_; }
  const fs::path& path() const { return path_; }

  void Write(const std::string& text) {
    size_t done = 0;
    while (done < text.size()) {
      const ssize_t n = ::write(fd_, text.data() + done, text.size() - done);
      if (n <= 0) {
        if (n < 0 && errno == EINTR) continue;
        throw FileError(path_, std::string("cannot write log: ") + std::strerror(errno));
      }
      done += static_cast<size_t>(n);
    }
  }
  off_t Size() const { return ::lseek(fd_, 0, SEEK_END); }
  // What was appended since `offset`.
  std::string ReadFrom(off_t offset) const {
    std::string all = ReadFileToString(path_);
    return offset < static_cast<off_t>(all.size()) ? all.substr(static_cast<size_t>(offset)) : std::string();
  }

 private:
  fs::path path_;
  int fd_ = -1;
};

struct StepResult {
  std::string output;
  double seconds = 0;
};

// Runs one COLMAP step with its output in the log; throws an Error naming the step, the
// failure and the log when it does not succeed.
StepResult RunStep(const std::string& colmap, const std::vector<std::string>& args, ColmapLog& log,
                   const std::string& hint_on_failure = "") {
  std::vector<std::string> argv = {colmap};
  argv.insert(argv.end(), args.begin(), args.end());
  log.Write("\n#### smokegs sfm: " + QuoteCommandLine(argv) + "\n");
  const off_t offset = log.Size();
  const Clock::time_point start = Clock::now();
  const ProcessStatus status = RunProcess(argv, log.fd());
  StepResult result;
  result.seconds = SecondsSince(start);
  result.output = log.ReadFrom(offset);
  log.Write("#### " + args[0] + ": " + status.Describe() + " after " + std::to_string(result.seconds) + " s\n");
  if (!status.Succeeded()) {
    const std::string line = LastErrorLine(result.output);
    throw Error("COLMAP " + args[0] + " failed (" + status.Describe() + ")" +
                (line.empty() ? std::string() : ": " + line) + hint_on_failure + "; full log: " + log.path().string());
  }
  return result;
}

ColmapVersion QueryVersion(const std::string& colmap, ColmapLog& log) {
  std::string output;
  ProcessStatus status;
  try {
    status = RunProcessCapture({colmap, "help"}, &output);
  } catch (const Error& e) {
    throw Error("COLMAP binary " + std::string(e.what()).substr(std::strlen("cannot run ")) +
                " (install COLMAP or point --SfM.colmap_path at it)");
  }
  log.Write("#### smokegs sfm: " + QuoteCommandLine({colmap, "help"}) + " (" + status.Describe() + ")\n" +
            output.substr(0, output.find('\n')) + "\n");
  const std::optional<ColmapVersion> v = ParseColmapVersion(output);
  if (!v) {
    throw Error("'" + colmap + " help' printed no 'COLMAP <version>' line (" + status.Describe() + "; first line: '" +
                LastErrorLine(output.substr(0, output.find('\n'))) + "'); is --SfM.colmap_path a COLMAP binary?");
  }
  return *v;
}

// Numeric sub-folders of `dir` that hold a model, by number.
std::vector<std::pair<int, fs::path>> ListModels(const fs::path& dir) {
  std::vector<std::pair<int, fs::path>> models;
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (!e.is_directory() || name.empty() || name.size() > 6 ||
        !std::all_of(name.begin(), name.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
      continue;
    }
    if (!fs::exists(e.path() / "images.bin") && !fs::exists(e.path() / "images.txt")) continue;
    models.emplace_back(std::stoi(name), e.path());
  }
  std::sort(models.begin(), models.end());
  return models;
}

void RemoveIfExists(const fs::path& p) {
  std::error_code ec;
  fs::remove_all(p, ec);
  if (ec) throw FileError(p, "cannot remove the previous run's output: " + ec.message());
}

void Rename(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::rename(from, to, ec);
  if (ec) throw FileError(to, "cannot move " + from.string() + " here: " + ec.message());
}

// Copies a model folder's three files as BIN (converting a TXT model).
void CopyModelAsBinary(const fs::path& from, const fs::path& to) {
  EnsureDirectory(to);
  if (DetectModelFormat(from) == ModelFormat::kBinary) {
    for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"}) {
      std::error_code ec;
      fs::copy_file(from / f, to / f, fs::copy_options::overwrite_existing, ec);
      if (ec) throw FileError(to / f, "cannot copy from " + (from / f).string() + ": " + ec.message());
    }
  } else {
    WriteReconstructionBinary(ReadReconstruction(from), to);
  }
}

std::string FormatNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

// Refuses a workspace whose products smokegs sfm would replace when they are not its
// own (a user's model or database is refused, not deleted), and an image folder inside them.
void CheckWorkspaceMayBeReplaced(const fs::path& image_path_in, const fs::path& image_path, const fs::path& workspace) {
  CheckOutputNotInsideInput(workspace, image_path);
  for (const char* product : {"images", "sparse", "sparse_all", ".sfm_work"}) {
    if (IsSameOrInside(image_path, workspace / product)) {
      throw FileError(image_path_in, std::string("lies in the workspace's '") + product +
                                         "' folder, which smokegs sfm replaces; use another --workspace_path");
    }
  }
  const bool earlier_products_are_ours =
      fs::exists(workspace / ".smokegs_sfm_products") || fs::exists(workspace / "sfm_summary.json");
  for (const char* product : {"sparse", "sparse_all", "database.db"}) {
    if (!earlier_products_are_ours && fs::exists(workspace / product)) {
      throw FileError(workspace / product,
                      "exists and was not written by smokegs sfm, which replaces it: "
                      "move it away or use another --workspace_path");
    }
  }
}

// The fewest images that make up `fraction` of `total` (a hair of slack for 0.75 * 8).
size_t AtLeastFraction(double fraction, size_t total) {
  return static_cast<size_t>(std::ceil(fraction * double(total) - 1e-9));
}

void CheckRegisteredEnough(size_t registered, size_t total, const fs::path& image_path, const SfmOptions& options,
                           const fs::path& log_path) {
  const size_t need = std::max<size_t>(static_cast<size_t>(options.min_registered),
                                       AtLeastFraction(options.min_registered_fraction, total));
  if (registered < need) {
    throw Error("COLMAP registered only " + std::to_string(registered) + " of " + std::to_string(total) +
                " images of " + image_path.string() + " in its largest model (need " + std::to_string(need) +
                ": --SfM.min_registered " + std::to_string(options.min_registered) +
                ", --SfM.min_registered_fraction " + FormatNumber(options.min_registered_fraction) +
                "); full log: " + log_path.string());
  }
}

// Moves the run's products from the work folder into the workspace, replacing the
// previous run's; undistorted_images empty: the frames were not undistorted.
void PublishProducts(const fs::path& workspace, const fs::path& database, const fs::path& sparse_all,
                     const fs::path& final_model, const fs::path& undistorted_images) {
  const fs::path images_marker = workspace / ".smokegs_sfm_images";
  WriteFileAtomic(workspace / ".smokegs_sfm_products",
                  "sparse/, sparse_all/ and database.db were written by smokegs sfm\n");
  RemoveIfExists(workspace / "sfm_summary.json");
  RemoveIfExists(workspace / "database.db");
  Rename(database, workspace / "database.db");
  RemoveIfExists(workspace / "sparse_all");
  Rename(sparse_all, workspace / "sparse_all");
  RemoveIfExists(workspace / "sparse");
  EnsureDirectory(workspace / "sparse");
  Rename(final_model, workspace / "sparse" / "0");
  if (fs::exists(images_marker)) {
    RemoveIfExists(workspace / "images");
    RemoveIfExists(images_marker);
  }
  if (!undistorted_images.empty()) {
    if (fs::exists(workspace / "images")) {
      throw FileError(workspace / "images",
                      "exists and was not written by smokegs sfm; the undistorted frames "
                      "are in " +
                          undistorted_images.string());
    }
    WriteFileAtomic(images_marker, "WS/images holds frames undistorted by smokegs sfm\n");
    Rename(undistorted_images, workspace / "images");
  }
}

// COLMAP's feature_extractor on the listed images; refuses a run where none was readable.
void ExtractFeatures(const SfmOptions& options, const ColmapOptionNames& names, const fs::path& image_path_in,
                     const fs::path& image_path, size_t num_images, const fs::path& work, const fs::path& database,
                     ColmapLog& log, const std::function<void(const std::string&)>& report, SfmSummary& summary) {
  const StepResult extract = RunStep(
      options.colmap_path, FeatureExtractorArgs(names, options, database, image_path, work / "image_list.txt"), log);
  summary.step_seconds.emplace_back("feature_extractor", extract.seconds);
  const ExtractionLog extraction = ParseFeatureExtractionLog(extract.output);
  if (extraction.num_processed > 0 && extraction.num_failed >= extraction.num_processed) {
    throw FileError(image_path_in, "COLMAP could not read any of the " + std::to_string(num_images) + " images (" +
                                       extraction.first_failure + "); full log: " + log.path().string());
  }
  report("sfm: feature_extractor " + std::to_string(num_images - extraction.num_failed) + " images, " +
         FormatSeconds(extract.seconds) +
         (extraction.num_failed
              ? " (" + std::to_string(extraction.num_failed) + " unreadable, first " + extraction.first_failure + ")"
              : std::string()));
}

// The chosen model as binary in final_model, undistorted to PINHOLE (with its frames, whose
// folder is returned) when its cameras have distortion; empty: no undistortion was needed.
fs::path WritePinholeModel(const SfmOptions& options, const ColmapOptionNames& names, const fs::path& image_path,
                           const fs::path& chosen_dir, const fs::path& work, const fs::path& final_model,
                           ColmapLog& log, const std::function<void(const std::string&)>& report, SfmSummary& summary) {
  const Reconstruction chosen_model = ReadReconstruction(chosen_dir);
  summary.camera_model =
      chosen_model.cameras.empty() ? options.camera_model : chosen_model.cameras.begin()->second.ModelName();
  bool needs_undistortion = false;
  for (const auto& [id, cam] : chosen_model.cameras) needs_undistortion |= !IsPinholeModel(cam.model_id);
  if (!needs_undistortion) {
    CopyModelAsBinary(chosen_dir, final_model);
    return {};
  }
  const fs::path out = work / "undistorted";
  const StepResult undistort = RunStep(options.colmap_path, UndistorterArgs(names, image_path, chosen_dir, out), log);
  summary.step_seconds.emplace_back("image_undistorter", undistort.seconds);
  report("sfm: image_undistorter " + summary.camera_model + " -> PINHOLE, " + FormatSeconds(undistort.seconds));
  CopyModelAsBinary(out / "sparse", final_model);
  return out / "images";
}

// One matching + mapping of the extracted features, in `dir` (its own database copy).
struct MappingAttempt {
  fs::path database;
  fs::path sparse_all;
  size_t num_models = 0;
  ModelSize largest;  // num_images 0 when the mapper made no model
  double match_seconds = 0;
  double map_seconds = 0;
};

MappingAttempt MatchAndMap(const SfmOptions& options, const ColmapOptionNames& names, const std::string& matcher,
                           const fs::path& features_database, const fs::path& image_path, const fs::path& dir,
                           size_t num_images, ColmapLog& log, const std::function<void(const std::string&)>& report) {
  MappingAttempt attempt;
  attempt.database = dir / "database.db";
  attempt.sparse_all = dir / "sparse_all";
  EnsureDirectory(attempt.sparse_all);
  std::error_code ec;
  fs::copy_file(features_database, attempt.database, ec);
  if (ec) throw FileError(attempt.database, "cannot copy the feature database here: " + ec.message());

  const StepResult match = RunStep(options.colmap_path, MatcherArgs(names, options, matcher, attempt.database), log);
  attempt.match_seconds = match.seconds;
  report("sfm: " + matcher + "_matcher " + FormatSeconds(match.seconds));

  const StepResult map =
      RunStep(options.colmap_path, MapperArgs(names, options, attempt.database, image_path, attempt.sparse_all), log,
              " (no image pair with enough matches to start a model?)");
  attempt.map_seconds = map.seconds;
  std::vector<ModelSize> sizes;
  for (const auto& [index, model_dir] : ListModels(attempt.sparse_all)) {
    const Reconstruction m = ReadReconstruction(model_dir);
    sizes.push_back({index, m.images.size(), m.points3D.size()});
  }
  attempt.num_models = sizes.size();
  if (sizes.empty()) {
    report("sfm: mapper made no model, " + FormatSeconds(map.seconds));
    return attempt;
  }
  attempt.largest = sizes[static_cast<size_t>(ChooseLargestModel(sizes))];
  report("sfm: mapper " + std::to_string(sizes.size()) + " model(s), largest sparse_all/" +
         std::to_string(attempt.largest.index) + " with " + std::to_string(attempt.largest.num_images) + " of " +
         std::to_string(num_images) + " images, " + FormatSeconds(map.seconds));
  return attempt;
}

}  // namespace

SfmSummary RunSfm(const fs::path& image_path_in, const fs::path& workspace, const SfmOptions& options,
                  const std::function<void(const std::string&)>& progress) {
  options.Check();
  const Clock::time_point start = Clock::now();
  auto report = [&](const std::string& line) {
    if (progress) progress(line);
  };

  std::error_code ec;
  if (!fs::is_directory(image_path_in, ec)) throw FileError(image_path_in, "not a folder of images");
  const fs::path image_path = fs::canonical(image_path_in);
  const std::vector<fs::path> images = ListImageFiles(image_path);
  if (images.empty()) throw FileError(image_path_in, "no image files (jpg, jpeg, png, tif, tiff, bmp) in the folder");

  CheckWorkspaceMayBeReplaced(image_path_in, image_path, workspace);
  const fs::path work = workspace / ".sfm_work";
  const fs::path images_marker = workspace / ".smokegs_sfm_images";
  EnsureDirectory(workspace);
  WorkspaceLock lock(workspace);
  const bool will_undistort = !IsPinholeModel(options.camera_model);
  if (will_undistort && fs::exists(workspace / "images") && !fs::exists(images_marker)) {
    throw FileError(workspace / "images",
                    "exists and was not written by smokegs sfm; the undistorted frames of --SfM.camera_model " +
                        options.camera_model + " go there: move it away or use another --workspace_path");
  }

  ColmapLog log(workspace / "colmap.log");
  SfmSummary summary;
  summary.images_total = images.size();

  const ColmapVersion version = QueryVersion(options.colmap_path, log);
  const ColmapOptionNames names = OptionNamesFor(version);
  summary.colmap_version = version.text;
  report("sfm: COLMAP " + version.text + " (" + names.extraction + ".*/" + names.matching + ".* options), " +
         std::to_string(images.size()) + " images in " + image_path.string());

  RemoveIfExists(work);
  EnsureDirectory(work);
  struct WorkCleanup {
    fs::path dir;
    ~WorkCleanup() {
      std::error_code e;
      fs::remove_all(dir, e);
    }
  } cleanup{work};

  std::string list;
  for (const fs::path& p : images) list += p.filename().string() + "\n";
  WriteFileAtomic(work / "image_list.txt", list);
  const fs::path database = work / "database.db";

  // 1. Features.
  ExtractFeatures(options, names, image_path_in, image_path, images.size(), work, database, log, report, summary);

  // 2.-3. Matches and models, attempted again from the same features while too few register.
  const fs::path features_database = work / "features.db";
  Rename(database, features_database);
  summary.matcher = ChooseMatcher(options.matcher, images.size(), options.sequential_threshold);
  const size_t enough = AtLeastFraction(options.retry_below, images.size());
  std::optional<MappingAttempt> kept;
  double match_seconds = 0, map_seconds = 0;
  for (int trial = 1; trial <= options.trials; ++trial) {
    const fs::path trial_dir = work / ("trial" + std::to_string(trial));
    MappingAttempt attempt = MatchAndMap(options, names, summary.matcher, features_database, image_path, trial_dir,
                                         images.size(), log, report);
    match_seconds += attempt.match_seconds;
    map_seconds += attempt.map_seconds;
    summary.trials_run = trial;
    if (!kept || ChooseLargestModel({kept->largest, attempt.largest}) == 1) {
      kept = std::move(attempt);
      summary.trial_kept = trial;
    }
    if (kept->largest.num_images >= enough) break;
    if (trial < options.trials) {
      report("sfm: " + std::to_string(kept->largest.num_images) + " of " + std::to_string(images.size()) +
             " images registered (under --SfM.retry_below " + FormatNumber(options.retry_below) +
             "): matching and mapping again, attempt " + std::to_string(trial + 1) + " of " +
             std::to_string(options.trials));
    }
  }
  summary.step_seconds.emplace_back(summary.matcher + "_matcher", match_seconds);
  summary.step_seconds.emplace_back("mapper", map_seconds);
  if (kept->num_models == 0) {
    throw Error("COLMAP mapper made no model from the " + std::to_string(images.size()) + " images of " +
                image_path.string() +
                (summary.trials_run > 1 ? " in " + std::to_string(summary.trials_run) + " attempts" : std::string()) +
                "; full log: " + log.path().string());
  }
  const ModelSize chosen = kept->largest;
  const fs::path sparse_all = kept->sparse_all;
  const fs::path chosen_dir = sparse_all / std::to_string(chosen.index);
  summary.model_index = chosen.index;
  summary.num_models = kept->num_models;
  CheckRegisteredEnough(chosen.num_images, images.size(), image_path, options, log.path());

  // 4. Undistortion to a pinhole model when the estimated cameras have distortion.
  const fs::path final_model = work / "sparse0";
  const fs::path undistorted_images =
      WritePinholeModel(options, names, image_path, chosen_dir, work, final_model, log, report, summary);
  const bool needs_undistortion = !undistorted_images.empty();
  const Reconstruction final_reconstruction = ReadReconstruction(final_model);
  final_reconstruction.Validate(final_model.string());
  const ModelStatistics stats = ComputeModelStatistics(final_reconstruction);
  summary.images_registered = stats.num_images;
  summary.points3D = stats.num_points3D;
  summary.mean_reprojection_error = stats.mean_reprojection_error;
  for (const fs::path& p : images) {
    if (!final_reconstruction.FindImageByName(p.filename().string()))
      summary.unregistered.push_back(p.filename().string());
  }
  summary.undistorted = needs_undistortion;
  summary.image_path = needs_undistortion ? fs::absolute(workspace / "images") : image_path;

  // 5. Publish: replace the previous run's products, the summary last.
  PublishProducts(workspace, kept->database, sparse_all, final_model, undistorted_images);
  summary.total_seconds = SecondsSince(start);
  WriteFileAtomic(workspace / "sfm_summary.json", SummaryJson(summary));
  char line[256];
  std::snprintf(line, sizeof line,
                "sfm: registered %zu of %zu images, %zu points, mean reprojection error %.3f px, total %.1f s",
                summary.images_registered, summary.images_total, summary.points3D, summary.mean_reprojection_error,
                summary.total_seconds);
  report(line);
  if (!summary.unregistered.empty()) {
    std::string names;
    for (const std::string& n : summary.unregistered) names += (names.empty() ? "" : ", ") + n;
    report("sfm: not registered, left out: " + names);
  }
  return summary;
}

std::string SummaryJson(const SfmSummary& s) {
  nlohmann::json j;
  j["colmap_version"] = s.colmap_version;
  j["images_total"] = s.images_total;
  j["images_registered"] = s.images_registered;
  j["unregistered"] = s.unregistered;
  j["points3D"] = s.points3D;
  j["mean_reprojection_error"] = s.mean_reprojection_error;
  j["model_index"] = s.model_index;
  j["num_models"] = s.num_models;
  j["trials_run"] = s.trials_run;
  j["trial_kept"] = s.trial_kept;
  j["camera_model"] = s.camera_model;
  j["matcher"] = s.matcher;
  j["undistorted"] = s.undistorted;
  j["image_path"] = s.image_path.string();
  nlohmann::json seconds = nlohmann::json::object();
  for (const auto& [step, sec] : s.step_seconds) seconds[step] = sec;
  seconds["total"] = s.total_seconds;
  j["seconds"] = seconds;
  return j.dump(2) + "\n";
}

}  // namespace smokegs::glue
