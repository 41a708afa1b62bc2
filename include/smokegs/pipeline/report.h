// What a pipeline run leaves for people: eval/summary.json + summary.md (one row per
// method), and a self-contained HTML report (metrics table, PSNR bar chart as inline SVG,
// comparison strips as embedded JPEGs, before/after sliders, the fly-through, the SfM
// summary, stage timings and peak memory) per scene and per batch. No network, no files
// linked from disk: everything is inside the one HTML file.
#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace smokegs::pipeline {

// Reads WS/eval/<method>/results.json for each method and writes WS/eval/summary.json
// {"methods": [{"name", "PSNR", "SSIM", "LPIPS", "num_views"}...]} and summary.md.
// `holdout_results` (WS/holdout/results.json, or empty): its smoky_psnr joins the summary.
nlohmann::json WriteEvalSummary(const std::filesystem::path& workspace, const std::vector<std::string>& methods,
                                const std::filesystem::path& holdout_results = {});

// Methods that read the clean references (color_oracle): diagnostics of where the error
// is, never results. Tables and charts show them under MethodLabel (" (diagnostic)"
// appended) with kReferenceDiagnosticNote beneath.
bool IsReferenceDiagnostic(const std::string& method);
std::string MethodLabel(const std::string& method);
extern const char* const kReferenceDiagnosticNote;

// Markdown table of a summary.json (methods as rows).
std::string FormatSummaryTable(const nlohmann::json& summary);

// Stage records of a workspace from its manifests (every */manifest.json), in start order.
nlohmann::json CollectStageManifests(const std::filesystem::path& workspace);

// Base64 (for the report's embedded images; exposed for tests).
std::string Base64(const std::string& bytes);

// What a scene's report shows beyond its metrics (each part only when its folder exists).
struct SceneReportMedia {
  // Smoky inputs of the restored views (same names as final/): a before/after slider per
  // view (plain HTML/JS; "#slider=P" in the URL sets every slider to P percent).
  std::filesystem::path smoky_dir;
  std::filesystem::path flythrough_dir;   // render_path output: its frames play ("#still": they do not)
  std::filesystem::path sfm_summary;      // sfm_summary.json: registered frames, points, error
  std::filesystem::path holdout_results;  // holdout/results.json: the no-reference hold-out check
};

// `panels`: (method, folder of its test renders); the reference folder may be empty.
void WriteSceneReport(const std::filesystem::path& workspace, const std::string& scene_name,
                      const std::vector<std::pair<std::string, std::filesystem::path>>& panels,
                      const std::filesystem::path& reference_dir, const std::filesystem::path& html_path,
                      const SceneReportMedia& media = {});

// A batch: one row per scene (methods as columns) and the mean row, from each scene's
// eval/summary.json; returns the table as JSON and writes summary.md, summary.csv,
// psnr_per_scene.svg/.png and report.html into `output_dir`.
nlohmann::json WriteBatchSummary(const std::vector<std::pair<std::string, std::filesystem::path>>& scene_workspaces,
                                 const std::filesystem::path& output_dir);

}  // namespace smokegs::pipeline
