// smokegs compare: tables (Markdown + CSV) and a per-scene PSNR bar chart of our
// evaluation files against RealX3D's official baselines (baseline_results/ tree).
#include <cmath>
#include <cstdio>
#include <iostream>

#include "../command.h"
#include "smokegs/eval/compare.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/options.h"

namespace smokegs {
namespace {

std::string Cell(std::optional<double> v, const char* fmt) {
  if (!v || !std::isfinite(*v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, fmt, *v);
  return b;
}

int RunCompare(int argc, char** argv) {
  std::string input_paths, ours_path, baseline_path, output_path, scene, eval_file_name = "eval_test.json";
  OptionManager options("compare",
                        "Compare evaluation files. --input_paths: a table of any eval files (results.json,\n"
                        "eval_test.json, 3DGS results.json). --ours_path + --baseline_path: per-scene and mean\n"
                        "tables of ours against each official RealX3D baseline and the scene-wise best baseline\n"
                        "(Markdown and CSV), plus per-scene PSNR bar charts (SVG, PNG) with --output_path.");
  options.AddDefault("input_paths", &input_paths, "evaluation files, comma separated");
  options.AddDefault("ours_path", &ours_path, "our eval file, or a folder of <scene>/eval_test.json|results.json");
  options.AddDefault("baseline_path", &baseline_path, "RealX3D baseline_results/ folder (searched recursively)");
  options.AddDefault("output_path", &output_path, "folder for compare.md, compare.csv, psnr_per_scene.svg/.png");
  options.AddDefault("Compare.scene", &scene, "scene name when --ours_path is a single file");
  options.AddDefault("Compare.eval_file_name", &eval_file_name, "file name of the baselines' evaluation files");
  if (HandleHelp(options, argc, argv)) return 0;
  if (input_paths.empty() && ours_path.empty())
    throw Error("give --input_paths or --ours_path (see smokegs compare -h)");

  if (!input_paths.empty()) {
    std::printf("| file | PSNR | SSIM | LPIPS | views |\n|---|---:|---:|---:|---:|\n");
    for (const std::string& p : SplitList(input_paths)) {
      const eval::EvalSummary s = eval::ReadEvalSummary(p);
      std::printf("| %s | %s | %s | %s | %s |\n", p.c_str(), Cell(s.psnr, "%.3f").c_str(), Cell(s.ssim, "%.4f").c_str(),
                  Cell(s.lpips, "%.4f").c_str(), s.num_views ? std::to_string(*s.num_views).c_str() : "-");
    }
  }
  if (ours_path.empty()) return 0;

  eval::Comparison c;
  c.ours = eval::ReadOurResults(ours_path, scene);
  if (!baseline_path.empty()) c.baselines = eval::ReadBaselineTree(baseline_path, c.Scenes(), eval_file_name, &c.notes);
  for (const std::string& n : c.notes) std::cout << "note: " << n << "\n";
  std::string markdown;
  for (eval::Metric m : {eval::Metric::kPsnr, eval::Metric::kSsim, eval::Metric::kLpips})
    markdown += eval::ComparisonMarkdown(c, m) + "\n";
  std::cout << "\n" << markdown;
  const std::string csv = eval::ComparisonCsv(c);
  std::cout << csv;
  if (!output_path.empty()) {
    EnsureDirectory(output_path);
    const std::filesystem::path out(output_path);
    WriteFileAtomic(out / "compare.md", markdown);
    WriteFileAtomic(out / "compare.csv", csv);
    eval::WriteBarChart(eval::ComparisonBarChart(c, eval::Metric::kPsnr), out / "psnr_per_scene.svg",
                        out / "psnr_per_scene.png");
    std::cout << "wrote compare.md, compare.csv, psnr_per_scene.svg, psnr_per_scene.png to " << output_path << "\n";
  }
  return 0;
}

SMOKEGS_REGISTER_COMMAND("compare", "tables and bar charts of our results against RealX3D baselines", RunCompare);

}  // namespace
}  // namespace smokegs
