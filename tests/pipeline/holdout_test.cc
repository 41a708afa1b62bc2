// The hold-out check: a held-out frame is re-smoked with the learned smoke of the nearest
// training frame; a smoky frame made by exactly that composite scores near-lossless.
#include "smokegs/pipeline/holdout.h"

#include "smokegs/eval/metrics.h"

#include <cmath>

#include <gtest/gtest.h>

#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/transforms.h"
#include "smokegs/splat/train_smoke.h"
#include "test_util.h"

namespace smokegs::pipeline {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

TEST(Holdout, ResmokesWithTheNearestTrainingFramesSmoke) {
  test::TempDir dir;
  // Three cameras along x; b is held out, a (0.2 away) is nearer to it than c (0.8 away).
  std::vector<View> views;
  for (const auto& [name, x] :
       std::vector<std::pair<std::string, double>>{{"a.png", 0}, {"b.png", 0.2}, {"c.png", 1}}) {
    View v;
    v.name = name;
    v.camera = {16, 12, 16, 16, 8, 6};
    v.t = Eigen::Vector3d(-x, 0, 3);
    views.push_back(v);
  }
  WriteTransforms(TransformsFromViews(views, "images/"), dir / "transforms.json");
  const json smoke = json::array({{{"name", "a.png"}, {"beta", 0.3}, {"offset", 0.1}, {"airlight", {0.9, 0.8, 0.7}}},
                                  {{"name", "c.png"}, {"beta", 1.5}, {"offset", 0.0}, {"airlight", {0.2, 0.3, 0.2}}}});
  EnsureDirectory(dir / "model");
  WriteFileAtomic(dir / "model/options.json", json{{"smoke", smoke}, {"test_view_names", {"b.png"}}}.dump());
  RgbImage clean(16, 12);
  for (size_t i = 0; i < clean.data.size(); ++i) clean.data[i] = float((i * 7) % 11) / 10.f;
  FloatImage depth(16, 12, 2.0f);
  EnsureDirectory(dir / "render" / layout::kRgb);
  EnsureDirectory(dir / "render" / layout::kDepth);
  WritePng(layout::RgbFile(dir / "render", "b"), clean);
  WriteFloatTiff(layout::DepthFile(dir / "render", "b"), depth);
  // The real smoky b: a's smoke over the clean render.
  splat::SmokeViewParams a;
  a.beta = 0.3f;
  a.offset = 0.1f;
  a.airlight[0] = 0.9f, a.airlight[1] = 0.8f, a.airlight[2] = 0.7f;
  RgbImage smoky(16, 12);
  std::vector<float> t(clean.num_pixels());
  splat::SmokeCompositeForward(clean.data.data(), depth.data.data(), 16, 12, a, splat::SmokeOptions{}.min_transmission,
                               smoky.data.data(), t.data());
  EnsureDirectory(dir / "smoky");
  WritePng(dir / "smoky/b.png", smoky);

  const json r = EvaluateHoldout({{"depth_prior", dir / "model", dir / "render"}}, dir / "transforms.json", "train",
                                 dir / "smoky", dir / "holdout");
  ASSERT_EQ(r["donors"].size(), 1u);
  const json& view = r["donors"][0]["views"][0];
  EXPECT_EQ(view["name"], "b.png");
  EXPECT_EQ(view["nearest_train_view"], "a.png");
  EXPECT_GT(view["smoky_psnr"].get<double>(), 45.0);  // only 8-bit rounding between them
  EXPECT_DOUBLE_EQ(r["smoky_psnr"].get<double>(), view["smoky_psnr"].get<double>());
  EXPECT_TRUE(fs::exists(dir / "holdout/depth_prior/b.png"));
  EXPECT_TRUE(fs::exists(dir / "holdout/results.json"));
  // The clean render itself is far from the smoky frame: the composite is what scores.
  EXPECT_LT(eval::Psnr(clean, smoky) + 10, view["smoky_psnr"].get<double>());

  WriteFileAtomic(dir / "model/options.json", json{{"smoke", smoke}, {"test_view_names", json::array()}}.dump());
  EXPECT_ERROR_CONTAINS(EvaluateHoldout({{"depth_prior", dir / "model", dir / "render"}}, dir / "transforms.json",
                                        "train", dir / "smoky", dir / "holdout"),
                        "holds no training frame out");
}

}  // namespace
}  // namespace smokegs::pipeline
