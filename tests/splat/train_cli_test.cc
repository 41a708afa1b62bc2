// `smokegs train` / `smokegs render` end to end on a tiny transforms scene: outputs,
// interrupted + resumed run identical to an uninterrupted one, render file names.
#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/transforms.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/train_trainer.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

using test::RunCommand;
using test::SmokegsBinary;

class TrainCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built: " << SmokegsBinary();
    std::mt19937_64 rng(2);
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    GaussianModel truth;
    truth.max_sh_degree = truth.active_sh_degree = 0;
    truth.Resize(15);
    for (size_t i = 0; i < 15; ++i) {
      for (int c = 0; c < 3; ++c) {
        truth.means[i * 3 + c] = 0.5f * u(rng);
        truth.log_scales[i * 3 + c] = std::log(0.15f);
        truth.sh[i * 3 + c] = 1.5f * u(rng);
      }
      truth.quats[i * 4] = 1.f;
      truth.quats[i * 4 + 1] = truth.quats[i * 4 + 2] = truth.quats[i * 4 + 3] = 0.f;
      truth.opacity_logits[i] = 2.f;
    }
    std::vector<View> views;
    EnsureDirectory(dir_ / "images");
    RasterContext ctx;
    RenderOptions ro;
    ro.background[0] = ro.background[1] = ro.background[2] = 1.f;
    for (int k = 0; k < 5; ++k) {
      View v;
      v.name = "v" + std::to_string(k) + ".png";
      v.camera = {24, 20, 25, 25, 12, 10};
      v.t = Eigen::Vector3d(0.3 * (k % 3) - 0.3, 0.2 * (k / 3), 3.0);
      RenderModel(truth, Camera::FromView(v), ro, ctx);
      RgbImage image(24, 20);
      image.data = ctx.rgb;
      WritePng(dir_ / "images" / v.name, image);
      views.push_back(v);
    }
    WriteTransforms(TransformsFromViews(views, "images/"), dir_ / "transforms.json");
  }
  std::string Train(const std::string& out, const std::string& extra) {
    return SmokegsBinary() + " train --input_path " + (dir_ / "transforms.json").string() +
           " --output_path " + (dir_ / out).string() +
           " --Train.iterations 40 --Train.random_points 80 --Train.densify_from 10"
           " --Train.densify_every 10 --Train.densify_grad_threshold 0.00001"
           " --Train.test_every 5 --Train.checkpoint_every 15 --Train.eval_every 20 " + extra;
  }
  test::TempDir dir_;
};

TEST_F(TrainCli, TrainsResumesExactlyAndRenders) {
  std::string log;
  ASSERT_EQ(RunCommand(Train("a", ""), &log), 0) << log;
  EXPECT_NE(log.find("step 40/40"), std::string::npos) << log;
  EXPECT_NE(log.find("test PSNR"), std::string::npos) << log;  // v0 is held out
  for (const char* f : {"point_cloud.ply", "cameras.json", "options.json", "train_log.jsonl", "checkpoint.bin"}) {
    EXPECT_TRUE(fs::exists(dir_ / "a" / f)) << f;
  }
  const GaussianModel a = ReadPly(dir_ / "a" / "point_cloud.ply");
  EXPECT_EQ(a.max_sh_degree, 3);
  const std::string jsonl = ReadFileToString(dir_ / "a" / "train_log.jsonl");
  EXPECT_NE(jsonl.find("\"step\":40"), std::string::npos) << jsonl;
  EXPECT_NE(jsonl.find("\"test_psnr\""), std::string::npos) << jsonl;

  // Interrupted after step 22 (last checkpoint at 15 is superseded by the stop), resumed:
  // same model bytes, and the log has each step once.
  ASSERT_EQ(RunCommand(Train("b", "--Train.stop_at 22"), &log), 0) << log;
  EXPECT_FALSE(fs::exists(dir_ / "b" / "point_cloud.ply"));
  ASSERT_EQ(RunCommand(Train("b", "--resume 1"), &log), 0) << log;
  EXPECT_NE(log.find("resumed at step 22"), std::string::npos) << log;
  EXPECT_EQ(ReadFileToString(dir_ / "a" / "point_cloud.ply"), ReadFileToString(dir_ / "b" / "point_cloud.ply"));
  const std::string jsonl_b = ReadFileToString(dir_ / "b" / "train_log.jsonl");
  EXPECT_EQ(std::count(jsonl.begin(), jsonl.end(), '\n'), std::count(jsonl_b.begin(), jsonl_b.end(), '\n')) << jsonl_b;

  ASSERT_EQ(RunCommand(SmokegsBinary() + " render --model_path " + (dir_ / "a").string() + " --input_path " +
                           (dir_ / "transforms.json").string() + " --output_path " + (dir_ / "r").string() +
                           " --Render.images v1.png,v3.png", &log), 0) << log;
  EXPECT_TRUE(fs::exists(dir_ / "r" / "rgb" / "v1.png"));
  EXPECT_TRUE(fs::exists(dir_ / "r" / "depth" / "v3.tiff"));
  EXPECT_FALSE(fs::exists(dir_ / "r" / "rgb" / "v0.png"));
  const FloatImage depth = ReadFloatTiff(dir_ / "r" / "depth" / "v3.tiff");
  EXPECT_EQ(depth.width, 24);
  EXPECT_NE(RunCommand(SmokegsBinary() + " render --model_path " + (dir_ / "a").string() + " --input_path " +
                           (dir_ / "transforms.json").string() + " --output_path " + (dir_ / "r").string() +
                           " --Render.images nope.png", &log), 0);
  EXPECT_NE(log.find("nope.png"), std::string::npos) << log;
}

}  // namespace
}  // namespace smokegs::splat
