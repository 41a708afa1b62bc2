// Evaluating a folder of predictions against a folder of clean references: view
// matching, per-view metrics, and the result files
//   results.json   {"PSNR": mean, "PSNR_8bit": mean, "SSIM": mean, "LPIPS": mean|null,
//                   "num_views": n, "ssim_window": "...", "lpips_model": path|null}
//   per_view.json  {"PSNR": {view: value}, "PSNR_8bit": {...}, "SSIM": {...}, "LPIPS": {...}|null}
//   eval_test.json RealX3D-style: {"scene": s, "split": "test", "num_views": n,
//                   "PSNR": mean, "SSIM": mean, "LPIPS": mean|null,
//                   "per_view": {view: {"PSNR": .., "SSIM": .., "LPIPS": ..}}}
// View names in the files are the reference file names (RealX3D's "0031.JPG").
// Non-finite values (PSNR of identical images) are written as null.
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "smokegs/eval/metrics.h"

namespace smokegs::eval {

class LpipsModel;

struct EvalOptions {
  std::string ssim_window = "torchmetrics";  // torchmetrics (the benchmark's scorer) | inria | skimage
  std::string lpips_model;                   // ONNX file; empty = LPIPS not computed (null)
  bool match_by_order = false;               // pair sorted file lists when no names match
  bool allow_missing = false;                // references without a prediction are skipped, not errors
  std::string scene_name;                    // for eval_test.json (default: the reference's scene folder)
  void Check() const;
};

struct ViewPair {
  std::string name;  // reference file name
  std::filesystem::path prediction;
  std::filesystem::path reference;
};

// Matches by ViewKey; notes say what was left out. Throws Error when nothing matches
// (suggesting --Eval.match_by_order) or a reference has no prediction (unless allowed).
std::vector<ViewPair> MatchViews(const std::filesystem::path& prediction_dir,
                                 const std::filesystem::path& reference_dir, const EvalOptions& options,
                                 std::vector<std::string>* notes);

struct ViewMetrics {
  std::string name;
  double psnr = 0;
  double psnr_8bit = 0;
  double ssim = 0;
  std::optional<double> lpips;
};

struct EvalResult {
  std::vector<ViewMetrics> views;
  double psnr = 0, psnr_8bit = 0, ssim = 0;
  std::optional<double> lpips;
  std::string ssim_description;
  std::string ssim_convention;  // the --Eval.ssim_window name: torchmetrics | inria | skimage
  std::string lpips_model;      // empty when not computed
  std::string scene;
  std::vector<std::string> notes;
};

// Metrics of one pair of images (sizes must match). `lpips` may be null.
ViewMetrics EvaluatePair(const std::string& name, const RgbImage& prediction, const RgbImage& reference,
                         const SsimOptions& ssim, LpipsModel* lpips);

// Means are over views (PSNR mean of per-view PSNRs, as 3DGS and RealX3D report).
void FinalizeMeans(EvalResult* result);

// Maps a prediction before it is scored, given its reference (e.g. the color_oracle
// diagnostic: the prediction with the reference's own colour statistics).
using PredictionTransform = std::function<RgbImage(const RgbImage& prediction, const RgbImage& reference)>;

// Reads, matches, evaluates. `lpips` may be null (LPIPS then null). With `transform`, each
// prediction is scored as transform(prediction, reference).
EvalResult EvaluateFolders(const std::filesystem::path& prediction_dir, const std::filesystem::path& reference_dir,
                           const EvalOptions& options, LpipsModel* lpips, const PredictionTransform& transform = {});

nlohmann::json ResultsJson(const EvalResult& result);
nlohmann::json PerViewJson(const EvalResult& result);
nlohmann::json RealX3DEvalJson(const EvalResult& result, const std::string& split = "test");

// Writes results.json, per_view.json and eval_test.json atomically into `dir`.
void WriteEvalFiles(const EvalResult& result, const std::filesystem::path& dir);

// A short fixed-width table: one row per view and a mean row.
std::string FormatEvalTable(const EvalResult& result);

}  // namespace smokegs::eval
