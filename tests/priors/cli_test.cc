// The depth_prior and depth_consistency commands on a tiny synthetic scene.
#include <cmath>
#include <cstdio>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/scene.h"
#include "smokegs/priors/depth_inputs.h"
#include "smokegs/priors/depth_metrics.h"
#include "smokegs/splat/ply.h"
#include "test_util.h"

namespace smokegs::priors {
namespace {

namespace fs = std::filesystem;

class DepthCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir("smokegs_priors_cli");
    scene_ = dir_->path() / "scene";
    std::string log;
    ASSERT_EQ(
        test::RunCommand(
            test::SmokegsBinary() + " synthesize_scene --preset tiny --seed 0 --output_path " + scene_.string(), &log),
        0)
        << log;
    // A "source model": one small, nearly opaque isotropic Gaussian per COLMAP point.
    scene_ /= "SmokeRoom";  // synthesize_scene writes <output_path>/<scene name>
    const Scene scene = LoadRealX3DScene(scene_);
    ASSERT_TRUE(scene.sparse.has_value());
    std::vector<float> xyz, rgb;
    for (const SfmPoint& p : scene.points) {
      for (int k = 0; k < 3; ++k) xyz.push_back(float(p.xyz[k])), rgb.push_back(p.rgb[k]);
    }
    std::vector<float> nd = splat::MeanNeighbourDistanceBruteForce(xyz, 3);
    for (float& d : nd) d *= 0.5f;
    splat::GaussianModel model = splat::ModelFromPoints(xyz, rgb, nd, 0);
    for (float& o : model.opacity_logits) o = splat::InverseSigmoid(0.95f);
    ply_ = dir_->path() / "model.ply";
    splat::WritePly(ply_, model);
    num_points_ = scene.points.size();
  }
  static void TearDownTestSuite() { delete dir_; }

  static test::TempDir* dir_;
  static fs::path scene_, ply_;
  static size_t num_points_;
};
test::TempDir* DepthCliTest::dir_ = nullptr;
fs::path DepthCliTest::scene_, DepthCliTest::ply_;
size_t DepthCliTest::num_points_ = 0;

TEST_F(DepthCliTest, DepthPriorFromGaussiansMatchesGroundTruth) {
  const fs::path out = dir_->path() / "prior";
  std::string log;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " depth_prior --model_path " + ply_.string() + " --input_path " +
                                 scene_.string() + " --output_path " + out.string() +
                                 " --DepthPrior.min_opacity 0.5 --DepthPrior.sigma_scale 1",
                             &log),
            0)
      << log;
  const std::vector<View> views = LoadCameraSet(scene_, "train");
  ASSERT_FALSE(views.empty());
  DepthErrorAccumulator dense, sparse;
  double coverage = 0;
  for (const View& v : views) {
    const std::string stem = fs::path(v.name).stem().string();
    const FloatImage depth = ReadFloatTiff(out / "depth" / (stem + ".tiff"));
    const FloatImage gt = ReadFloatTiff(scene_ / "depth" / "train" / (stem + ".tiff"));
    ASSERT_EQ(depth.width, v.camera.width);
    ASSERT_EQ(depth.height, v.camera.height);
    const RgbImage mask = ReadImage(out / "mask" / (stem + ".png"));
    size_t hits = 0;
    for (size_t i = 0; i < depth.data.size(); ++i) {
      EXPECT_EQ(mask.data[3 * i] > 0.5f, depth.data[i] > 0.f);
      hits += depth.data[i] > 0.f;
    }
    coverage += double(hits) / depth.data.size();
    dense.Merge(CompareDepthMaps(depth, gt));
    // Sparse depth of the COLMAP points against GT: the points lie on the surfaces.
    const FloatImage sd = ReadFloatTiff(out / "sparse_depth" / (stem + ".tiff"));
    sparse.Merge(CompareDepthMaps(sd, gt));
  }
  coverage /= views.size();
  const DepthErrorStats d = dense.Stats(), s = sparse.Stats();
  std::printf(
      "tiny scene, %zu points as Gaussians: ray-cast coverage %.3f, AbsRel %.4f RMSE %.4f d1 %.4f (n=%zu); "
      "sparse AbsRel %.4f d1 %.4f (n=%zu)\n",
      num_points_, coverage, d.abs_rel, d.rmse, d.delta1, d.count, s.abs_rel, s.delta1, s.count);
  EXPECT_GT(coverage, 0.05);
  EXPECT_LT(d.abs_rel, 0.25);
  EXPECT_GT(d.delta1, 0.7);
  EXPECT_GT(s.count, 10u * views.size());
  EXPECT_LT(s.abs_rel, 0.01);
  const auto manifest = nlohmann::json::parse(ReadFileToString(out / "depth_prior.json"));
  EXPECT_EQ(manifest["views"].size(), views.size());
  EXPECT_EQ(manifest["source"]["gaussians"].get<size_t>(), num_points_);
}

TEST_F(DepthCliTest, DepthPriorFromMeshBoxMatchesAnalytic) {
  // A closed box [-40, 40]^3 (triangles are two-sided) encloses every camera: each ray
  // hits it at t = min over axes of (+-40 - o_k) / d_k with d in camera z units.
  const fs::path obj = dir_->path() / "box.obj";
  {
    std::ofstream f(obj);
    for (int i = 0; i < 8; ++i)
      f << "v " << (i & 1 ? 40 : -40) << " " << (i & 2 ? 40 : -40) << " " << (i & 4 ? 40 : -40) << "\n";
    const int quads[6][4] = {{0, 1, 3, 2}, {4, 6, 7, 5}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 5, 7, 3}};
    for (const auto& q : quads) f << "f " << q[0] + 1 << " " << q[1] + 1 << " " << q[2] + 1 << " " << q[3] + 1 << "\n";
  }
  const fs::path out = dir_->path() / "prior_mesh";
  std::string log;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " depth_prior --mesh_path " + obj.string() + " --input_path " +
                                 scene_.string() + " --output_path " + out.string() + " --DepthPrior.split test",
                             &log),
            0)
      << log;
  double max_err = 0;
  for (const View& v : LoadCameraSet(scene_, "test")) {
    const FloatImage depth = ReadFloatTiff(out / "depth" / (fs::path(v.name).stem().string() + ".tiff"));
    const Eigen::Vector3d o = v.Center();
    for (int y = 0; y < depth.height; y += 3) {
      for (int x = 0; x < depth.width; x += 3) {
        const Eigen::Vector3d dc((x + 0.5 - v.camera.cx) / v.camera.fx, (y + 0.5 - v.camera.cy) / v.camera.fy, 1);
        const Eigen::Vector3d d = v.R.transpose() * dc;
        double t = 1e30;
        for (int k = 0; k < 3; ++k) {
          if (d[k] > 1e-12) t = std::min(t, (40 - o[k]) / d[k]);
          if (d[k] < -1e-12) t = std::min(t, (-40 - o[k]) / d[k]);
        }
        max_err = std::max(max_err, std::abs(depth.at(x, y) - t) / t);
      }
    }
  }
  std::printf("box mesh via CLI: max relative depth error %.2e\n", max_err);
  EXPECT_LT(max_err, 1e-5);
  EXPECT_FALSE(fs::exists(out / "sparse_depth"));  // test split: not views of the sparse model
}

TEST_F(DepthCliTest, DepthConsistencyAgreesWithLibrary) {
  const fs::path json = dir_->path() / "consistency.json";
  std::string log;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " depth_consistency --model_path " + ply_.string() +
                                 " --input_path " + scene_.string() + " --depth_path " + (scene_ / "depth").string() +
                                 " --output_path " + json.string(),
                             &log),
            0)
      << log;
  EXPECT_NE(log.find("overall (pooled)"), std::string::npos) << log;
  const auto doc = nlohmann::json::parse(ReadFileToString(json));
  const std::vector<View> views = LoadCameraSet(scene_, "train");
  ASSERT_EQ(doc["views"].size(), views.size());
  // Recompute the pooled dense numbers with the library.
  const splat::GaussianModel model = splat::ReadPly(ply_);
  DepthErrorAccumulator acc;
  for (const View& v : views) {
    acc.Merge(CompareDepthMaps(RenderModelDepth(model, v, 0.5f),
                               ReadFloatTiff(scene_ / "depth/train" / (fs::path(v.name).stem().string() + ".tiff"))));
  }
  const DepthErrorStats s = acc.Stats();
  const auto& dense = doc["overall"]["dense"];
  EXPECT_EQ(dense["count"].get<size_t>(), s.count);
  EXPECT_NEAR(dense["abs_rel"].get<double>(), s.abs_rel, 1e-9);
  EXPECT_NEAR(dense["rmse"].get<double>(), s.rmse, 1e-9);
  EXPECT_NEAR(dense["delta1"].get<double>(), s.delta1, 1e-9);
  const auto& sparse = doc["overall"]["sparse"];
  EXPECT_GT(sparse["count"].get<size_t>(), 0u);
  std::printf(
      "depth_consistency (points-as-Gaussians model, tiny): dense AbsRel %.4f RMSE %.4f d1 %.4f; "
      "sparse AbsRel %.4f d1 %.4f (n=%zu)\n",
      s.abs_rel, s.rmse, s.delta1, sparse["abs_rel"].get<double>(), sparse["delta1"].get<double>(),
      sparse["count"].get<size_t>());
}

TEST_F(DepthCliTest, ColmapModelInputGivesSparseOnly) {
  // A COLMAP model folder as the camera set: the points are the reference, and the
  // depth_prior command writes sparse depth for every image of the model.
  const fs::path model = scene_ / "sparse" / "0";
  const fs::path json = dir_->path() / "sparse_only.json";
  const fs::path out = dir_->path() / "prior_colmap";
  std::string log;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " depth_consistency --model_path " + ply_.string() +
                                 " --input_path " + model.string() + " --output_path " + json.string(),
                             &log),
            0)
      << log;
  const auto doc = nlohmann::json::parse(ReadFileToString(json));
  EXPECT_FALSE(doc["overall"].contains("dense"));
  // Same views and poses as the scene's train split: the same point count as the library.
  const CameraSetWithPoints set = LoadCameraSetWithPoints(model, "train");
  ASSERT_TRUE(set.sparse.has_value());
  const splat::GaussianModel gaussians = splat::ReadPly(ply_);
  DepthErrorAccumulator acc;
  for (const View& v : set.views) {
    acc.Merge(CompareDepthAtSamples(RenderModelDepth(gaussians, v, 0.5f), SparseSamplesForView(*set.sparse, v)));
  }
  EXPECT_EQ(doc["overall"]["sparse"]["count"].get<size_t>(), acc.Stats().count);
  EXPECT_NEAR(doc["overall"]["sparse"]["abs_rel"].get<double>(), acc.Stats().abs_rel, 1e-9);
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " depth_prior --model_path " + ply_.string() + " --input_path " +
                                 model.string() + " --output_path " + out.string(),
                             &log),
            0)
      << log;
  for (const View& v : set.views) {
    const FloatImage sd = ReadFloatTiff(out / "sparse_depth" / (fs::path(v.name).stem().string() + ".tiff"));
    const FloatImage expected = SparseDepthMap(SparseSamplesForView(*set.sparse, v), v.camera.width, v.camera.height);
    EXPECT_EQ(sd.data, expected.data) << v.name;
  }
  // A transforms JSON has no points: without --depth_path there is nothing to compare.
  EXPECT_NE(test::RunCommand(test::SmokegsBinary() + " depth_consistency --model_path " + ply_.string() +
                                 " --input_path " + (scene_ / "transforms_train.json").string() + " --output_path " +
                                 (dir_->path() / "none.json").string(),
                             &log),
            0);
  EXPECT_NE(log.find("no COLMAP points"), std::string::npos) << log;
}

TEST_F(DepthCliTest, BadInputsFailWithOneLineErrors) {
  std::string log;
  const std::string bin = test::SmokegsBinary();
  EXPECT_NE(test::RunCommand(bin + " depth_prior --input_path " + scene_.string() + " --output_path " +
                                 (dir_->path() / "x").string(),
                             &log),
            0);
  EXPECT_NE(log.find("--model_path or --mesh_path"), std::string::npos) << log;
  EXPECT_NE(test::RunCommand(bin + " depth_prior --model_path " + ply_.string() + " --input_path " + scene_.string() +
                                 " --output_path " + (scene_ / "priors").string(),
                             &log),
            0);
  EXPECT_FALSE(fs::exists(scene_ / "priors"));
  EXPECT_NE(test::RunCommand(bin + " depth_prior --model_path " + ply_.string() + " --input_path " + scene_.string() +
                                 " --output_path " + (dir_->path() / "y").string() + " --DepthPrior.sigma_scale 0",
                             &log),
            0);
  EXPECT_NE(log.find("sigma_scale"), std::string::npos) << log;
  // A depth folder without the views' TIFFs.
  const fs::path empty = dir_->path() / "empty_depth";
  fs::create_directories(empty);
  EXPECT_NE(
      test::RunCommand(bin + " depth_consistency --model_path " + ply_.string() + " --input_path " + scene_.string() +
                           " --depth_path " + empty.string() + " --output_path " + (dir_->path() / "c.json").string(),
                       &log),
      0);
  EXPECT_NE(log.find("no depth TIFF"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(dir_->path() / "c.json"));
}

}  // namespace
}  // namespace smokegs::priors
