// smokegs evaluate: PSNR (float and 8-bit), SSIM, LPIPS of predictions vs references.
#include <filesystem>
#include <iostream>
#include <memory>

#include "../command.h"
#include "smokegs/eval/evaluate.h"
#include "smokegs/eval/lpips.h"
#include "smokegs/harmonize/harmonize.h"
#include "smokegs/io/error.h"
#include "smokegs/io/options.h"

namespace smokegs {
namespace {

int RunEvaluate(int argc, char** argv) {
  std::string pred_path, ref_path, scene_path, output_path;
  bool color_oracle = false;
  eval::EvalOptions o;
  OptionManager options("evaluate",
                        "Evaluate predicted views against clean references: PSNR on float and on 8-bit\n"
                        "images, SSIM (Gaussian 11x11 INRIA or uniform 7x7 scikit-image), LPIPS (AlexNet\n"
                        "v0.1, ONNX via OpenCV DNN). Views are matched by name (0031.JPG ~ test_0031.JPG.png).\n"
                        "Writes results.json, per_view.json and eval_test.json.");
  options.AddRequired("pred_path", &pred_path, "folder of predicted images");
  options.AddDefault("ref_path", &ref_path, "folder of reference images");
  options.AddDefault("scene_path", &scene_path, "a RealX3D scene: its test/ folder holds the references");
  options.AddDefault("output_path", &output_path, "folder for the result files (default: pred_path)");
  options.AddDefault("Eval.ssim_window", &o.ssim_window,
                     "SSIM convention: torchmetrics (11x11 Gaussian sigma 1.5, border windows dropped: the RealX3D / "
                     "NTIRE 3DRR scorer), inria (11x11 Gaussian, zero padding, whole map: gaussian-splatting's "
                     "metrics) or skimage (7x7 uniform, sample covariance)");
  options.AddDefault("Eval.lpips_model", &o.lpips_model,
                     "LPIPS AlexNet ONNX file (scripts/export_lpips_onnx.py); empty: LPIPS is null");
  options.AddDefault("Eval.match_by_order", &o.match_by_order, "pair sorted file lists when no view names match");
  options.AddDefault("Eval.allow_missing", &o.allow_missing, "skip references that have no prediction");
  options.AddDefault("Eval.scene_name", &o.scene_name,
                     "scene name for eval_test.json (default: from the reference path)");
  options.AddDefault("Eval.color_oracle", &color_oracle,
                     "also score the predictions given each reference's own LAB mean/std (Reinhard transfer) into "
                     "OUT/color_oracle/: a DIAGNOSTIC that reads the reference (how much error is global colour), "
                     "never a result");
  if (HandleHelp(options, argc, argv)) return 0;
  o.Check();
  if (ref_path.empty() == scene_path.empty()) throw Error("give exactly one of --ref_path and --scene_path");
  if (ref_path.empty()) {
    ref_path = (std::filesystem::path(scene_path) / "test").string();
    if (!std::filesystem::is_directory(ref_path)) throw FileError(scene_path, "has no test/ folder of reference views");
  }
  if (output_path.empty()) output_path = pred_path;

  std::unique_ptr<eval::LpipsModel> lpips;
  if (!o.lpips_model.empty()) lpips = std::make_unique<eval::LpipsModel>(o.lpips_model);
  const eval::EvalResult result = eval::EvaluateFolders(pred_path, ref_path, o, lpips.get());
  for (const std::string& note : result.notes) std::cout << "note: " << note << "\n";
  if (!lpips) {
    std::cout
        << "note: LPIPS not computed (no --Eval.lpips_model; see scripts/export_lpips_onnx.py), reported as null\n";
  }
  std::cout << "SSIM: " << result.ssim_description << "\n" << eval::FormatEvalTable(result);
  eval::WriteEvalFiles(result, output_path);
  std::cout << "wrote results.json, per_view.json, eval_test.json to " << output_path << "\n";
  if (color_oracle) {
    const auto to_reference_colours = [](const RgbImage& pred, const RgbImage& ref) {
      return harmonize::ReinhardTransfer(pred, ref);
    };
    eval::EvalResult oracle = eval::EvaluateFolders(pred_path, ref_path, o, lpips.get(), to_reference_colours);
    oracle.notes.push_back("DIAGNOSTIC, reads the references: predictions given each reference's LAB statistics");
    const std::filesystem::path dir = std::filesystem::path(output_path) / "color_oracle";
    eval::WriteEvalFiles(oracle, dir);
    std::cout << "color_oracle (DIAGNOSTIC: reads the references, not a result): PSNR " << oracle.psnr << " SSIM "
              << oracle.ssim << " -> " << dir.string() << "\n";
  }
  return 0;
}

SMOKEGS_REGISTER_COMMAND("evaluate", "PSNR / SSIM / LPIPS of predicted views against references", RunEvaluate);

}  // namespace
}  // namespace smokegs
