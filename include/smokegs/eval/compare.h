// Comparing evaluation files: ours against RealX3D's official baselines, per scene and
// on average, with the scene-wise best baseline (an oracle that picks, per scene, the
// best official method for that metric).
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "smokegs/eval/plots.h"

namespace smokegs::eval {

struct EvalSummary {
  std::optional<double> psnr, ssim, lpips;
  std::optional<size_t> num_views;
  std::filesystem::path source;
};

// Reads an evaluation JSON tolerantly: our results.json / eval_test.json, 3DGS'
// results.json ({"ours_30000": {"PSNR": ..}}), or files whose metric keys (any case)
// hold per-view maps (averaged). Throws Error naming the file when no PSNR is found.
EvalSummary ReadEvalSummary(const std::filesystem::path& path);

enum class Metric { kPsnr, kSsim, kLpips };
const char* MetricName(Metric m);
bool HigherIsBetter(Metric m);
std::optional<double> Get(const EvalSummary& s, Metric m);

// scene -> summary for ours; method -> scene -> summary for the baselines.
struct Comparison {
  std::map<std::string, EvalSummary> ours;
  std::map<std::string, std::map<std::string, EvalSummary>> baselines;
  std::vector<std::string> notes;

  std::vector<std::string> Scenes() const;   // ours' scenes, sorted
  std::vector<std::string> Methods() const;  // baseline names, sorted
};

// Our scenes: `path` is one eval file (scene = its folder's name, or `scene` if given)
// or a folder with <scene>/eval_test.json (or results.json) underneath.
std::map<std::string, EvalSummary> ReadOurResults(const std::filesystem::path& path, const std::string& scene = "");

// Finds every `file_name` under `root` (RealX3D baseline_results/ tree). The path
// component that names one of `scenes` (case-insensitive) is the scene, the others
// (split names train/test/val left out) form the method name.
std::map<std::string, std::map<std::string, EvalSummary>> ReadBaselineTree(const std::filesystem::path& root,
                                                                           const std::vector<std::string>& scenes,
                                                                           const std::string& file_name,
                                                                           std::vector<std::string>* notes);

// Markdown table for one metric: scene rows + mean, columns ours | baselines... |
// best baseline | ours - best. Means are over our scenes; a baseline missing a scene
// shows "-" there and its mean is over the scenes it has (marked with *).
std::string ComparisonMarkdown(const Comparison& c, Metric m);
// Long CSV: scene,method,PSNR,SSIM,LPIPS (ours as method "ours", plus "best_baseline").
std::string ComparisonCsv(const Comparison& c);
// Per-scene bar chart data for one metric (ours first, then each baseline).
BarChart ComparisonBarChart(const Comparison& c, Metric m);

}  // namespace smokegs::eval
