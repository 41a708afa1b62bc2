// Structure-from-Motion by running the `colmap` binary (no COLMAP library linkage):
// feature_extractor -> exhaustive_matcher (or sequential_matcher for many frames) ->
// mapper -> the largest model -> image_undistorter when the camera model has distortion.
//
// COLMAP renamed the generic feature options in 3.13 (SiftExtraction.use_gpu ->
// FeatureExtraction.use_gpu, SiftMatching.* -> FeatureMatching.*); the binary is asked
// its version (`colmap help` prints "COLMAP 3.8 -- ...") and the matching spelling used.
//
// Matching and mapping are attempted again (--SfM.trials) when the largest model leaves
// out too many frames: COLMAP's threaded matching and mapping are not deterministic.
//
// Workspace layout written by RunSfm (WS = workspace):
//   WS/database.db        COLMAP's database
//   WS/sparse_all/N       every model the mapper made
//   WS/sparse/0           the chosen model, BIN, pinhole (undistorted when needed)
//   WS/images             undistorted frames (only when undistortion ran)
//   WS/colmap.log         stdout+stderr of every COLMAP step (kept on failure)
//   WS/sfm_summary.json   counts, error, chosen model, timings
// Everything but the log is built in WS/.sfm_work and moved into place only when the
// run succeeded, so a failed run leaves the previous products untouched and a re-run
// always starts from a fresh database (COLMAP's database is not idempotent).
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace smokegs::glue {

struct ColmapVersion {
  int major = 0;
  int minor = 0;
  int patch = 0;
  std::string text;  // as printed: "3.8", "3.14.0.dev0"
  bool AtLeast(int major_, int minor_) const { return major != major_ ? major > major_ : minor >= minor_; }
};

// The version in the output of `colmap help` ("COLMAP 3.8 -- Structure-from-Motion ...");
// nullopt when there is no "COLMAP <major>.<minor>" in it.
std::optional<ColmapVersion> ParseColmapVersion(std::string_view help_output);

// Option sections and flags that differ between COLMAP versions.
struct ColmapOptionNames {
  std::string extraction;      // "SiftExtraction" (<= 3.12) or "FeatureExtraction" (>= 3.13)
  std::string matching;        // "SiftMatching" (<= 3.12) or "FeatureMatching" (>= 3.13)
  bool log_to_stderr = false;  // --log_to_stderr (>= 3.8): glog output into our log, not /tmp
};
ColmapOptionNames OptionNamesFor(const ColmapVersion& version);

struct SfmOptions {
  std::string colmap_path = "colmap";
  std::string matcher = "auto";          // auto, exhaustive, sequential
  int sequential_threshold = 50;         // auto: sequential matching above this many images
  int sequential_overlap = 10;           // neighbours matched by the sequential matcher
  std::string camera_model = "PINHOLE";  // any COLMAP camera model name
  bool single_camera = true;             // one shared camera for all frames
  int min_registered = 3;                // fewer registered images is an error
  double min_registered_fraction = 0;    // registered / total below this is an error (0: off)
  int num_threads = -1;                  // COLMAP's -1: all cores
  // COLMAP's threaded matching and mapping are not deterministic, and on a weak scene one
  // run in some tens ends with a model of a few frames. When the largest model registers
  // fewer than retry_below x the frames, matching and mapping run again from the same
  // features, up to `trials` times in all; the attempt with the largest model is kept.
  int trials = 3;
  double retry_below = 0.75;

  // Throws Error naming the --SfM.<option> that is invalid.
  void Check() const;
};

// "exhaustive" or "sequential" for `option` (auto/exhaustive/sequential).
std::string ChooseMatcher(const std::string& option, size_t num_images, int sequential_threshold);

// Arguments after the binary name for each step.
std::vector<std::string> FeatureExtractorArgs(const ColmapOptionNames& names, const SfmOptions& options,
                                              const std::filesystem::path& database,
                                              const std::filesystem::path& image_path,
                                              const std::filesystem::path& image_list);
std::vector<std::string> MatcherArgs(const ColmapOptionNames& names, const SfmOptions& options,
                                     const std::string& matcher, const std::filesystem::path& database);
std::vector<std::string> MapperArgs(const ColmapOptionNames& names, const SfmOptions& options,
                                    const std::filesystem::path& database, const std::filesystem::path& image_path,
                                    const std::filesystem::path& output_path);
std::vector<std::string> UndistorterArgs(const ColmapOptionNames& names, const std::filesystem::path& image_path,
                                         const std::filesystem::path& model_path,
                                         const std::filesystem::path& output_path);

struct ModelSize {
  int index = 0;  // N of sparse_all/N
  size_t num_images = 0;
  size_t num_points3D = 0;
};
// Position in `models` of the model with the most registered images (ties: more points,
// then the lower index); -1 when empty.
int ChooseLargestModel(const std::vector<ModelSize>& models);

// What feature_extractor printed about the images it could not read.
struct ExtractionLog {
  size_t num_processed = 0;   // "Processed file [i/N]" blocks
  size_t num_failed = 0;      // blocks with an ERROR line ("Failed to read image file format.")
  std::string first_failure;  // "<name>: <error>"
};
ExtractionLog ParseFeatureExtractionLog(std::string_view output);

// The most telling line of a failed step's output: the last line with "ERROR", "Check
// failed" or "error", else the last non-empty line; trimmed, at most 300 characters.
std::string LastErrorLine(std::string_view output);

struct SfmSummary {
  std::string colmap_version;
  size_t images_total = 0;
  size_t images_registered = 0;
  std::vector<std::string> unregistered;  // input frames the chosen model left out, by name
  size_t points3D = 0;
  double mean_reprojection_error = 0;
  int model_index = 0;
  size_t num_models = 0;
  int trials_run = 1;        // matching + mapping attempts made
  int trial_kept = 1;        // the attempt whose model was kept (1-based)
  std::string camera_model;  // the model COLMAP estimated (before undistortion)
  std::string matcher;
  bool undistorted = false;
  std::filesystem::path image_path;  // images of WS/sparse/0: WS/images or the input
  std::vector<std::pair<std::string, double>> step_seconds;
  double total_seconds = 0;
};

// Runs SfM on the images directly inside `image_path` (never written to) into `workspace`.
// `progress` receives one line per finished step. Throws Error when COLMAP is missing or
// fails (naming the step and WS/colmap.log), or registers too few images.
SfmSummary RunSfm(const std::filesystem::path& image_path, const std::filesystem::path& workspace,
                  const SfmOptions& options, const std::function<void(const std::string&)>& progress = {});

// The JSON written to WS/sfm_summary.json.
std::string SummaryJson(const SfmSummary& summary);

}  // namespace smokegs::glue
