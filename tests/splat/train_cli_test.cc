// `smokegs train` / `smokegs render` end to end on a tiny transforms scene: outputs,
// interrupted + resumed run identical to an uninterrupted one, render file names.
#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/transforms.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/train_trainer.h"
#include "test_util.h"

namespace fs = std::filesystem;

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
      std::string stem = "v";
      stem += std::to_string(k);  // (not "v" + to_string(k): a GCC 12 -Wrestrict false positive)
      v.name = stem + ".png";
      v.camera = {24, 20, 25, 25, 12, 10};
      v.t = Eigen::Vector3d(0.3 * (k % 3) - 0.3, 0.2 * (k / 3), 3.0);
      RenderModel(truth, Camera::FromView(v), ro, ctx);
      RgbImage image(24, 20);
      image.data = ctx.rgb;
      WritePng(dir_ / "images" / v.name, image);
      // Donor inputs: two "DCP variants" (darker / brighter copies) and depth maps.
      for (const auto& [folder, gain] : {std::pair{"pc1", 0.9f}, std::pair{"pc2", 1.05f}}) {
        RgbImage pc = image;
        for (float& x : pc.data) x = std::clamp(x * gain, 0.f, 1.f);
        EnsureDirectory(dir_ / folder);
        WritePng(dir_ / folder / v.name, pc);
      }
      FloatImage depth(24, 20);
      depth.data = ctx.depth;
      EnsureDirectory(dir_ / "prior" / "depth");
      EnsureDirectory(dir_ / "prior" / "sparse_depth");
      WriteFloatTiff(dir_ / "prior" / "depth" / (stem + ".tiff"), depth);
      for (size_t i = 0; i < depth.data.size(); ++i)
        if (i % 7) depth.data[i] = 0.f;  // sparse
      WriteFloatTiff(dir_ / "prior" / "sparse_depth" / (stem + ".tiff"), depth);
      views.push_back(v);
    }
    WriteTransforms(TransformsFromViews(views, "images/"), dir_ / "transforms.json");
  }
  std::string Train(const std::string& out, const std::string& extra) {
    return SmokegsBinary() + " train --input_path " + (dir_ / "transforms.json").string() + " --output_path " +
           (dir_ / out).string() +
           " --Train.iterations 40 --Train.random_points 80 --Train.densify_from 10"
           " --Train.densify_every 10 --Train.densify_grad_threshold 0.00001"
           " --Train.test_every 5 --Train.checkpoint_every 15 --Train.eval_every 20 " +
           extra;
  }
  test::TempDir dir_;
};

TEST_F(TrainCli, TrainsResumesExactlyAndRenders) {
  std::string log;
  ASSERT_EQ(RunCommand(Train("a", ""), &log), 0) << log;
  EXPECT_NE(log.find("step 40/40"), std::string::npos) << log;
  EXPECT_NE(log.find("test PSNR"), std::string::npos) << log;  // v0 is held out
  // Not a terminal: plain progress lines (one per evaluation at least), no \r live line.
  EXPECT_EQ(log.find('\r'), std::string::npos) << log;
  EXPECT_NE(log.find("step 20/40"), std::string::npos) << log;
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
                           " --Render.images v1.png,v3.png",
                       &log),
            0)
      << log;
  EXPECT_TRUE(fs::exists(dir_ / "r" / "rgb" / "v1.png"));
  EXPECT_TRUE(fs::exists(dir_ / "r" / "depth" / "v3.tiff"));
  EXPECT_FALSE(fs::exists(dir_ / "r" / "rgb" / "v0.png"));
  const FloatImage depth = ReadFloatTiff(dir_ / "r" / "depth" / "v3.tiff");
  EXPECT_EQ(depth.width, 24);
  EXPECT_NE(RunCommand(SmokegsBinary() + " render --model_path " + (dir_ / "a").string() + " --input_path " +
                           (dir_ / "transforms.json").string() + " --output_path " + (dir_ / "r").string() +
                           " --Render.images nope.png",
                       &log),
            0);
  EXPECT_NE(log.find("nope.png"), std::string::npos) << log;
}

// --Train.transmission_path: the maps render writes weight the source's loss; a missing or
// wrongly sized map names its file; the donor branches and a power of 0 are refused.
TEST_F(TrainCli, TransmissionWeightsTheSourceLossAndNamesBadMaps) {
  for (int k = 0; k < 5; ++k) {
    const std::string stem = "v" + std::to_string(k);
    FloatImage t(24, 20, 0.2f);
    for (int y = 0; y < 20; ++y)
      for (int x = 12; x < 24; ++x) t.at(x, y) = 0.9f;
    EnsureDirectory(dir_ / "tm" / "transmission");
    WriteFloatTiff(dir_ / "tm" / "transmission" / (stem + ".tiff"), t);
  }
  std::string log;
  const std::string tm = " --Train.transmission_path " + (dir_ / "tm").string();
  ASSERT_EQ(RunCommand(Train("w", tm + " --Train.transmission_power 2"), &log), 0) << log;
  ASSERT_EQ(RunCommand(Train("u", ""), &log), 0) << log;
  EXPECT_NE(ReadFileToString(dir_ / "w" / "point_cloud.ply"), ReadFileToString(dir_ / "u" / "point_cloud.ply"));
  const auto options = nlohmann::json::parse(ReadFileToString(dir_ / "w" / "options.json"));
  EXPECT_EQ(options["options"]["Train.transmission_power"], "2") << options.dump();

  EXPECT_NE(RunCommand(Train("x", tm + " --Train.transmission_power 0"), &log), 0);
  EXPECT_NE(log.find("--Train.transmission_power"), std::string::npos) << log;
  EXPECT_NE(RunCommand(Train("x", tm + " --Train.branch ensemble_spatial --Train.pseudo_clean_path " +
                                      (dir_ / "pc1").string()),
                       &log),
            0);
  EXPECT_NE(log.find("--Train.transmission_path"), std::string::npos) << log;
  WriteFloatTiff(dir_ / "tm" / "transmission" / "v3.tiff", FloatImage(12, 10, 0.5f));
  EXPECT_NE(RunCommand(Train("x", tm), &log), 0);
  EXPECT_NE(log.find("v3.tiff"), std::string::npos) << log;
  fs::remove(dir_ / "tm" / "transmission" / "v3.tiff");
  EXPECT_NE(RunCommand(Train("x", tm), &log), 0);
  EXPECT_NE(log.find("v3.tiff"), std::string::npos) << log;
  EXPECT_NE(log.find("no transmission map"), std::string::npos) << log;
}

TEST_F(TrainCli, SecondProcessOnTheSameModelFolderIsRefused) {
  std::string pid_text;
  ASSERT_EQ(RunCommand(Train("locked", "--Train.iterations 1000000") + " >/dev/null 2>&1 & echo $!", &pid_text), 0);
  const std::string pid = pid_text.substr(0, pid_text.find_first_of("\r\n"));
  const fs::path lock = dir_ / "locked" / ".smokegs.lock";
  for (int i = 0; i < 200 && !fs::exists(lock); ++i) RunCommand("sleep 0.05");
  ASSERT_TRUE(fs::exists(lock)) << "first run never started";
  std::string log;
  EXPECT_NE(RunCommand(Train("locked", ""), &log), 0);
  EXPECT_NE(log.find("in use by another smokegs process (pid " + pid + ")"), std::string::npos) << log;
  RunCommand("kill -9 " + pid);
}

TEST_F(TrainCli, DonorBranchesTrainAndResumeExactly) {
  std::string log;
  const std::string donor = "--Train.branch depth_ensemble --Smoke.warmup 5 --Train.pseudo_clean_path " +
                            (dir_ / "pc1").string() + "," + (dir_ / "pc2").string() + " --Train.depth_prior_path " +
                            (dir_ / "prior").string();
  ASSERT_EQ(RunCommand(Train("d", donor), &log), 0) << log;
  EXPECT_NE(log.find("step 40/40"), std::string::npos) << log;  // explicit iterations win over 1000
  const std::string summary = ReadFileToString(dir_ / "d" / "options.json");
  EXPECT_NE(summary.find("\"smoke\""), std::string::npos) << summary;
  EXPECT_NE(summary.find("depth_ensemble"), std::string::npos) << summary;
  const std::string jsonl = ReadFileToString(dir_ / "d" / "train_log.jsonl");
  EXPECT_NE(jsonl.find("\"depth_prior_l1\""), std::string::npos) << jsonl;
  ASSERT_EQ(RunCommand(Train("e", donor + " --Train.stop_at 22"), &log), 0) << log;
  ASSERT_EQ(RunCommand(Train("e", donor + " --resume 1"), &log), 0) << log;
  EXPECT_NE(log.find("resumed at step 22"), std::string::npos) << log;
  EXPECT_EQ(ReadFileToString(dir_ / "d" / "point_cloud.ply"), ReadFileToString(dir_ / "e" / "point_cloud.ply"));
  // The learned per-view smoke parameters (in the checkpoint) resumed exactly too.
  const auto smoke_d = nlohmann::json::parse(summary)["smoke"];
  const auto smoke_e = nlohmann::json::parse(ReadFileToString(dir_ / "e" / "options.json"))["smoke"];
  ASSERT_EQ(smoke_d.size(), 4u);  // 5 views, v0 held out
  EXPECT_EQ(smoke_d.dump(), smoke_e.dump());
  EXPECT_NE(smoke_d[0]["beta"].get<double>(), 0.18f) << "the smoke did not learn";
  // dual_depth reads prior/sparse_depth; a missing folder is a clear error naming the file.
  ASSERT_EQ(
      RunCommand(Train("f", "--Train.branch dual_depth --Smoke.warmup 5 --Train.pseudo_clean_path " +
                                (dir_ / "pc1").string() + " --Train.depth_prior_path " + (dir_ / "prior").string()),
                 &log),
      0)
      << log;
  EXPECT_NE(RunCommand(Train("g", "--Train.branch depth_prior --Train.pseudo_clean_path " + (dir_ / "nope").string() +
                                      " --Train.depth_prior_path " + (dir_ / "prior").string()),
                       &log),
            0);
  EXPECT_NE(log.find("nope"), std::string::npos) << log;
  EXPECT_NE(RunCommand(Train("h", "--Train.branch ensemble"), &log), 0);
  EXPECT_NE(log.find("--Train.branch"), std::string::npos) << log;
}

TEST_F(TrainCli, MediumPerGaussianFormTrainsAndRendersItsSmokyViews) {
  std::string log;
  const std::string medium =
      "--Train.branch medium --Smoke.warmup 5 --Medium.grid_size 6 --Medium.per_gaussian 1 "
      "--Train.pseudo_clean_path " +
      (dir_ / "pc1").string();
  ASSERT_EQ(RunCommand(Train("m", medium), &log), 0) << log;
  const auto options = nlohmann::json::parse(ReadFileToString(dir_ / "m" / "options.json"));
  EXPECT_EQ(options["medium"]["per_gaussian"], true);
  // render re-smokes with the form the model was trained with: the per-Gaussian smoky view
  // of a test camera differs from the surface form's of the same model.
  const std::string render = SmokegsBinary() + " render --model_path " + (dir_ / "m").string() + " --input_path " +
                             (dir_ / "transforms.json").string() + " --output_path ";
  ASSERT_EQ(RunCommand(render + (dir_ / "r").string(), &log), 0) << log;
  const RgbImage per_gaussian = ReadImage(dir_ / "r" / "smoky" / "v0.png");
  auto surface_options = options;
  surface_options["medium"]["per_gaussian"] = false;
  WriteFileAtomic(dir_ / "m" / "options.json", surface_options.dump());
  ASSERT_EQ(RunCommand(render + (dir_ / "s").string(), &log), 0) << log;
  const RgbImage surface = ReadImage(dir_ / "s" / "smoky" / "v0.png");
  EXPECT_NE(per_gaussian.data, surface.data);
  EXPECT_GT(Psnr(per_gaussian.data.data(), surface), 20.0);  // yet close: mostly one opaque layer
  EXPECT_NE(RunCommand(Train("n", medium + " --Medium.linearize 2.2"), &log), 0);
  EXPECT_NE(log.find("--Medium.per_gaussian"), std::string::npos) << log;
}

}  // namespace
}  // namespace smokegs::splat
