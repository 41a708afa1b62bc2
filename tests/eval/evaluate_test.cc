#include "smokegs/eval/evaluate.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs::eval {
namespace {

RgbImage Pattern(int w, int h, float offset, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.05f, 0.05f);
  RgbImage image(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        image.pixel(x, y)[c] =
            std::clamp(0.5f + 0.3f * std::sin(0.4f * x + c) * std::cos(0.3f * y) + offset + u(rng), 0.f, 1.f);
  return image;
}

class EvalFolders : public ::testing::Test {
 protected:
  void SetUp() override {
    EnsureDirectory(tmp_ / "scene" / "test");
    EnsureDirectory(tmp_ / "pred");
    const char* refs[] = {"0031.JPG", "0040.JPG", "0052.JPG"};
    const char* preds[] = {"test_0031.JPG.png", "test_0040.JPG.png", "test_0052.JPG.png"};
    for (int i = 0; i < 3; ++i) {
      ref_images_.push_back(Pattern(40, 32, 0.f, 10 + i));
      WritePng(tmp_ / "scene" / "test" / refs[i], ref_images_.back());  // PNG bytes, .JPG name: decoded by content
      pred_images_.push_back(Pattern(40, 32, 0.05f * (i + 1), 20 + i));
      WritePng(tmp_ / "pred" / preds[i], pred_images_.back());
    }
  }
  test::TempDir tmp_{"eval"};
  std::vector<RgbImage> ref_images_, pred_images_;
};

TEST_F(EvalFolders, MetricsAndFiles) {
  EvalOptions o;
  const EvalResult r = EvaluateFolders(tmp_ / "pred", tmp_ / "scene" / "test", o, nullptr);
  ASSERT_EQ(r.views.size(), 3u);
  EXPECT_EQ(r.scene, "scene");
  EXPECT_EQ(r.views[0].name, "0031.JPG");
  double mean = 0;
  for (int i = 0; i < 3; ++i) {
    const RgbImage p = ReadImage(tmp_ / "pred" /
                                 ("test_00" +
                                  std::string(i == 0   ? "31"
                                              : i == 1 ? "40"
                                                       : "52") +
                                  ".JPG.png"));
    const RgbImage q = ReadImage(tmp_ / "scene" / "test" /
                                 (std::string(i == 0   ? "0031"
                                              : i == 1 ? "0040"
                                                       : "0052") +
                                  ".JPG"));
    EXPECT_NEAR(r.views[i].psnr, Psnr(p, q), 1e-9);
    EXPECT_NEAR(r.views[i].ssim, Ssim(p, q, SsimOptions::Torchmetrics()), 1e-9);  // the default
    mean += r.views[i].psnr / 3;
  }
  EXPECT_NEAR(r.psnr, mean, 1e-9);
  // Worse predictions (larger offsets) give lower PSNR.
  EXPECT_GT(r.views[0].psnr, r.views[2].psnr);
  EXPECT_FALSE(r.lpips.has_value());

  WriteEvalFiles(r, tmp_ / "out");
  const auto results = nlohmann::json::parse(ReadFileToString(tmp_ / "out" / "results.json"));
  EXPECT_NEAR(results["PSNR"].get<double>(), r.psnr, 1e-9);
  EXPECT_TRUE(results["LPIPS"].is_null());
  EXPECT_EQ(results["num_views"].get<int>(), 3);
  const auto per_view = nlohmann::json::parse(ReadFileToString(tmp_ / "out" / "per_view.json"));
  EXPECT_NEAR(per_view["SSIM"]["0040.JPG"].get<double>(), r.views[1].ssim, 1e-12);
  EXPECT_EQ(per_view["PSNR"].size(), 3u);
  const auto realx3d = nlohmann::json::parse(ReadFileToString(tmp_ / "out" / "eval_test.json"));
  EXPECT_EQ(realx3d["scene"], "scene");
  EXPECT_NEAR(realx3d["per_view"]["0052.JPG"]["PSNR"].get<double>(), r.views[2].psnr, 1e-9);
  const std::string table = FormatEvalTable(r);
  EXPECT_NE(table.find("0040.JPG"), std::string::npos);
  EXPECT_NE(table.find("mean"), std::string::npos);
}

TEST_F(EvalFolders, MissingAndUnmatched) {
  std::filesystem::remove(tmp_ / "pred" / "test_0040.JPG.png");
  EvalOptions o;
  EXPECT_THROW(EvaluateFolders(tmp_ / "pred", tmp_ / "scene" / "test", o, nullptr), Error);
  o.allow_missing = true;
  const EvalResult r = EvaluateFolders(tmp_ / "pred", tmp_ / "scene" / "test", o, nullptr);
  EXPECT_EQ(r.views.size(), 2u);
  EXPECT_EQ(r.notes.size(), 1u);
  // Index-named renders (3DGS' 00000.png) match nothing by name; by order they pair up.
  test::TempDir other("eval_order");
  for (int i = 0; i < 3; ++i) WritePng(other / ("render" + std::to_string(i) + ".png"), pred_images_[i]);
  EvalOptions strict;
  EXPECT_THROW(EvaluateFolders(other.path(), tmp_ / "scene" / "test", strict, nullptr), Error);
  strict.match_by_order = true;
  const EvalResult byorder = EvaluateFolders(other.path(), tmp_ / "scene" / "test", strict, nullptr);
  ASSERT_EQ(byorder.views.size(), 3u);
  EXPECT_EQ(byorder.views[1].name, "0040.JPG");
}

TEST_F(EvalFolders, SizeMismatchNamesTheFile) {
  WritePng(tmp_ / "pred" / "test_0040.JPG.png", RgbImage(10, 10, 0.5f));
  EXPECT_ERROR_CONTAINS(EvaluateFolders(tmp_ / "pred", tmp_ / "scene" / "test", EvalOptions{}, nullptr),
                        "test_0040.JPG.png");
}

TEST_F(EvalFolders, TransformIsAppliedToEachPredictionWithItsReference) {
  const EvalResult plain = EvaluateFolders(tmp_ / "pred", tmp_ / "scene" / "test", EvalOptions{}, nullptr);
  // Halfway to the reference: every view's error halves (+6.02 dB).
  const auto halfway = [](const RgbImage& pred, const RgbImage& ref) {
    RgbImage out = pred;
    for (size_t i = 0; i < out.data.size(); ++i) out.data[i] = 0.5f * (pred.data[i] + ref.data[i]);
    return out;
  };
  const EvalResult moved = EvaluateFolders(tmp_ / "pred", tmp_ / "scene" / "test", EvalOptions{}, nullptr, halfway);
  ASSERT_EQ(moved.views.size(), plain.views.size());
  for (size_t i = 0; i < plain.views.size(); ++i) {
    EXPECT_NEAR(moved.views[i].psnr - plain.views[i].psnr, 20 * std::log10(2.0), 1e-3) << plain.views[i].name;
  }
}

TEST_F(EvalFolders, ColorOracleDiagnosticIsLabelledAndRemovesTheColourOffset) {
  if (!std::filesystem::exists(test::SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built";
  std::string out;
  const std::string cmd = test::SmokegsBinary() + " evaluate --pred_path " + (tmp_ / "pred").string() +
                          " --scene_path " + (tmp_ / "scene").string() + " --output_path " + (tmp_ / "res").string() +
                          " --Eval.color_oracle 1";
  ASSERT_EQ(test::RunCommand(cmd, &out), 0) << out;
  EXPECT_NE(out.find("color_oracle (DIAGNOSTIC: reads the references, not a result)"), std::string::npos) << out;
  const auto plain = nlohmann::json::parse(ReadFileToString(tmp_ / "res" / "results.json"));
  const auto oracle = nlohmann::json::parse(ReadFileToString(tmp_ / "res" / "color_oracle" / "results.json"));
  // The predictions are the references' pattern with other noise and a brightness offset:
  // given the references' statistics, the offset goes and PSNR rises.
  EXPECT_GT(oracle["PSNR"].get<double>(), plain["PSNR"].get<double>() + 3);
  EXPECT_NE(oracle["notes"].dump().find("DIAGNOSTIC"), std::string::npos) << oracle.dump();
  EXPECT_FALSE(plain.contains("notes") && plain["notes"].dump().find("DIAGNOSTIC") != std::string::npos);
}

TEST_F(EvalFolders, Cli) {
  if (!std::filesystem::exists(test::SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built";
  std::string out;
  const std::string cmd = test::SmokegsBinary() + " evaluate --pred_path " + (tmp_ / "pred").string() +
                          " --scene_path " + (tmp_ / "scene").string() + " --output_path " + (tmp_ / "res").string();
  ASSERT_EQ(test::RunCommand(cmd, &out), 0) << out;
  EXPECT_NE(out.find("LPIPS not computed"), std::string::npos) << out;
  EXPECT_NE(out.find("0052.JPG"), std::string::npos) << out;
  const auto results = nlohmann::json::parse(ReadFileToString(tmp_ / "res" / "results.json"));
  const EvalResult r = EvaluateFolders(tmp_ / "pred", tmp_ / "scene" / "test", EvalOptions{}, nullptr);
  EXPECT_NEAR(results["PSNR"].get<double>(), r.psnr, 1e-9);
  EXPECT_TRUE(std::filesystem::exists(tmp_ / "res" / "eval_test.json"));
  // The uniform window gives a different SSIM, recorded in the file.
  ASSERT_EQ(test::RunCommand(cmd + " --Eval.ssim_window uniform", &out), 0) << out;
  const auto uni = nlohmann::json::parse(ReadFileToString(tmp_ / "res" / "results.json"));
  EXPECT_NE(uni["SSIM"].get<double>(), results["SSIM"].get<double>());
  EXPECT_NE(uni["ssim_window"].get<std::string>().find("uniform 7x7"), std::string::npos);
  EXPECT_EQ(uni["ssim_convention"].get<std::string>(), "skimage");
  // The default is the benchmark scorer's convention, named in results.json.
  EXPECT_EQ(results["ssim_convention"].get<std::string>(), "torchmetrics");
  EXPECT_NEAR(results["SSIM"].get<double>(), r.ssim, 1e-9);
  ASSERT_EQ(test::RunCommand(cmd + " --Eval.ssim_window inria", &out), 0) << out;
  const auto inria = nlohmann::json::parse(ReadFileToString(tmp_ / "res" / "results.json"));
  EXPECT_NE(inria["SSIM"].get<double>(), results["SSIM"].get<double>());
  EXPECT_EQ(inria["ssim_convention"].get<std::string>(), "inria");
  // Errors: both reference options, a missing LPIPS model.
  EXPECT_NE(test::RunCommand(cmd + " --ref_path " + (tmp_ / "scene" / "test").string(), &out), 0);
  EXPECT_NE(test::RunCommand(cmd + " --Eval.lpips_model " + (tmp_ / "none.onnx").string(), &out), 0);
  EXPECT_NE(out.find("none.onnx"), std::string::npos) << out;
}

}  // namespace
}  // namespace smokegs::eval
