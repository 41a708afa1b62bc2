#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "model_fixtures.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/transforms.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

using test::TempDir;

std::vector<View> RandomViews(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<View> views;
  for (int i = 0; i < n; ++i) {
    View v;
    char name[32];
    std::snprintf(name, sizeof name, "%04d.JPG", i + 1);
    v.name = name;
    v.camera = {8, 6, 10.0 + i, 11.0, 4.1, 2.9};
    v.R = Eigen::Quaterniond(Eigen::Vector4d(u(rng), u(rng), u(rng), u(rng)).normalized()).toRotationMatrix();
    v.t = Eigen::Vector3d(u(rng), u(rng), u(rng) * 4);
    views.push_back(v);
  }
  return views;
}

void WriteDummyImages(const fs::path& dir, const std::vector<View>& views) {
  EnsureDirectory(dir);
  for (const View& v : views) WriteJpeg(dir / v.name, RgbImage(v.camera.width, v.camera.height, 0.5f));
}

TEST(Transforms, OpenGlOpenCvConversionKeepsTheWorldFrame) {
  const View v = RandomViews(1, 1)[0];
  const Eigen::Matrix4d c2w = OpenCvPoseToOpenGlC2W(v.R, v.t);
  // Camera centre is the same point in both conventions.
  EXPECT_LT((c2w.topRightCorner<3, 1>() - v.Center()).norm(), 1e-12);
  // OpenGL looks down -z: the OpenCV optical axis (R^T e_z) is minus the GL z column.
  EXPECT_LT((c2w.block<3, 1>(0, 2) + v.R.transpose().col(2)).norm(), 1e-12);
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  OpenGlC2WToOpenCvPose(c2w, &R, &t);
  EXPECT_LT((R - v.R).norm(), 1e-12);
  EXPECT_LT((t - v.t).norm(), 1e-12);
}

TEST(Transforms, WriteReadRoundTripAndCameraAngle) {
  TempDir dir;
  const auto views = RandomViews(4, 2);
  WriteDummyImages(dir / "train", views);
  WriteTransforms(TransformsFromViews(views, "train/"), dir / "transforms.json");
  std::vector<std::string> warnings;
  const auto back =
      ViewsFromTransforms(ReadTransforms(dir / "transforms.json"), dir / "transforms.json", {}, &warnings);
  ASSERT_EQ(back.size(), 4u);
  EXPECT_TRUE(warnings.empty());
  for (size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(back[i].name, views[i].name);
    EXPECT_EQ(back[i].camera.fx, views[i].camera.fx) << "per-frame intrinsics";
    EXPECT_LT((back[i].R - views[i].R).norm(), 1e-12);
    EXPECT_LT((back[i].t - views[i].t).norm(), 1e-12);
    EXPECT_EQ(back[i].image_path, (dir / "train" / views[i].name).lexically_normal());
  }
  // Blender style: camera_angle_x only, no w/h (size read from the image), path without extension.
  WriteFileAtomic(dir / "blender.json", R"({"camera_angle_x": 0.5, "frames": [
      {"file_path": "./train/0001", "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,2],[0,0,0,1]]}]})");
  const auto b = ViewsFromTransforms(ReadTransforms(dir / "blender.json"), dir / "blender.json");
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(b[0].camera.width, 8);
  EXPECT_NEAR(b[0].camera.fx, 0.5 * 8 / std::tan(0.25), 1e-12);
  EXPECT_EQ(b[0].camera.cx, 4.0);
  EXPECT_EQ(b[0].name, "0001.JPG");
  EXPECT_LT((b[0].Center() - Eigen::Vector3d(0, 0, 2)).norm(), 1e-12);
}

TEST(Transforms, MissingImagesAreSkippedWithAWarning) {
  TempDir dir;
  auto views = RandomViews(3, 3);
  WriteDummyImages(dir / "img", {views[0], views[2]});
  WriteTransforms(TransformsFromViews(views, "img/"), dir / "t.json");
  std::vector<std::string> warnings;
  const auto back = ViewsFromTransforms(ReadTransforms(dir / "t.json"), dir / "t.json", {}, &warnings);
  EXPECT_EQ(back.size(), 2u);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("0002.JPG"), std::string::npos) << warnings[0];
  TransformsReadOptions strict;
  strict.require_images = true;
  EXPECT_THROW(ViewsFromTransforms(ReadTransforms(dir / "t.json"), dir / "t.json", strict), Error);
}

TEST(Transforms, MalformedFilesAreClearErrors) {
  TempDir dir;
  auto expect = [&](const std::string& text, const std::string& needle) {
    WriteFileAtomic(dir / "bad.json", text);
    EXPECT_ERROR_CONTAINS(ReadTransforms(dir / "bad.json"), "bad.json", needle);
  };
  expect("{\"frames\": [", "malformed JSON");
  expect("[1,2]", "JSON object");
  expect("{\"fl_x\": 1}", "'frames'");
  expect(R"({"w":4,"h":4,"fl_x":2,"frames":[{"file_path":"a"}]})", "transform_matrix");
  expect(R"({"w":4,"h":4,"frames":[{"file_path":"a","transform_matrix":[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})",
         "fl_x");
  expect(
      R"({"w":4,"h":4,"fl_x":2,"k1":0.1,"frames":[{"file_path":"a","transform_matrix":[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})",
      "distortion");
  expect(
      R"({"w":4,"h":4,"fl_x":-2,"frames":[{"file_path":"a","transform_matrix":[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})",
      "positive");
}

TEST(Transforms, ColmapConversionBothWays) {
  const auto views = RandomViews(5, 4);
  const Reconstruction model = ReconstructionFromViews(views);
  EXPECT_EQ(model.cameras.size(), 5u) << "distinct intrinsics -> distinct cameras";
  model.Validate("test");
  const auto back = ViewsFromReconstruction(model);
  ASSERT_EQ(back.size(), 5u);
  for (size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(back[i].name, views[i].name);
    EXPECT_LT((back[i].R - views[i].R).norm(), 1e-12);
    EXPECT_LT((back[i].t - views[i].t).norm(), 1e-12);
    EXPECT_EQ(back[i].camera.cy, views[i].camera.cy);
  }
}

// A tiny RealX3D-layout scene written with the public writers.
void WriteRealX3DScene(const fs::path& root, bool with_val, bool with_test_images) {
  const auto train = RandomViews(4, 5);
  auto test = RandomViews(2, 6);
  test[0].name = "0100.JPG";
  test[1].name = "0101.JPG";
  WriteDummyImages(root / "train", train);
  if (with_val) WriteDummyImages(root / "val", train);
  if (with_test_images) WriteDummyImages(root / "test", test);
  WriteTransforms(TransformsFromViews(train, "train/"), root / "transforms_train.json");
  WriteTransforms(TransformsFromViews(test, "test/"), root / "transforms_test.json");
  Reconstruction model = ReconstructionFromViews(train);
  Point3D p;
  p.point3D_id = 1;
  p.xyz = {0.1, 0.2, 0.3};
  p.rgb = {255, 0, 0};
  p.error = 0.5;
  model.points3D[1] = p;
  WriteReconstructionBinary(model, root / "sparse" / "0");
}

TEST(Scene, LoadsRealX3DLayoutWithCleanReferencesAndPoints) {
  TempDir dir;
  WriteRealX3DScene(dir.path(), true, true);
  ASSERT_TRUE(IsRealX3DScene(dir.path()));
  const Scene scene = LoadRealX3DScene(dir.path());
  ASSERT_EQ(scene.train_views.size(), 4u);
  EXPECT_EQ(scene.train_views[0].name, "0001.JPG");
  ASSERT_TRUE(scene.HasCleanTrain());
  EXPECT_EQ(scene.train_clean_paths[2], dir / "val" / "0003.JPG");
  ASSERT_EQ(scene.test_views.size(), 2u);
  EXPECT_TRUE(scene.HasTestImages());
  ASSERT_EQ(scene.points.size(), 1u);
  EXPECT_NEAR(scene.points[0].rgb.x(), 1.0f, 1e-6);
  // LoadCameraSet on the scene gives its test split; on the JSON the same poses.
  EXPECT_EQ(LoadCameraSet(dir.path()).size(), 2u);
  EXPECT_EQ(LoadCameraSet(dir / "transforms_test.json")[1].name, "0101.JPG");
}

TEST(Scene, ChallengeLayoutWithoutCleanImages) {
  TempDir dir;
  WriteRealX3DScene(dir.path(), false, false);
  fs::remove_all(dir / "sparse");
  const Scene scene = LoadRealX3DScene(dir.path());
  EXPECT_FALSE(scene.HasCleanTrain());
  EXPECT_FALSE(scene.HasTestImages());
  EXPECT_EQ(scene.test_views.size(), 2u) << "test poses are known without images";
  EXPECT_TRUE(scene.points.empty());
}

TEST(Scene, ColmapWorkspaceErrors) {
  TempDir dir;
  const auto views = RandomViews(3, 7);
  WriteDummyImages(dir / "images", {views[0], views[1]});
  WriteReconstructionText(ReconstructionFromViews(views), dir / "sparse" / "0");
  EXPECT_ERROR_CONTAINS(LoadColmapScene(dir / "images", dir / "sparse"), "0003.JPG", "missing");
  // A distorted camera is refused with the model name and the fix.
  Reconstruction model = ReconstructionFromViews({views[0]});
  Camera& cam = model.cameras.begin()->second;
  cam.model_id = 2;  // SIMPLE_RADIAL
  cam.params = {10, 4, 3, 0.05};
  WriteReconstructionBinary(model, dir / "distorted");
  EXPECT_ERROR_CONTAINS(LoadColmapScene(dir / "images", dir / "distorted"), "SIMPLE_RADIAL", "image_undistorter");
}

TEST(Scene, SharedWorkshopDenseLoadsAndSparseIsRefused) {
  SMOKEGS_REQUIRE_SHARED("datasets/workshop_colmap");
  const fs::path ws = test::SharedDir() / "datasets" / "workshop_colmap";
  const Scene scene = LoadColmapScene(ws / "dense/0/images", ws / "dense/0/sparse");
  EXPECT_EQ(scene.train_views.size(), 23u);
  EXPECT_GT(scene.points.size(), 1000u);
  EXPECT_THROW(LoadColmapScene(ws / "dense/0/images", ws / "sparse"), Error) << "SIMPLE_RADIAL";
}

TEST(Scene, SharedTempleAndFoxLoad) {
  SMOKEGS_REQUIRE_SHARED("datasets/templeRing");
  const fs::path d = test::SharedDir() / "datasets";
  const Scene temple = LoadColmapScene(d / "templeRing/images", d / "templeRing/sparse");
  EXPECT_EQ(temple.train_views.size(), 47u);
  EXPECT_EQ(temple.points.size(), 7715u);
  EXPECT_EQ(temple.train_views[0].camera.width, 640);
  if (fs::exists(d / "fox_colmap")) {
    const Scene fox = LoadColmapScene(d / "fox_colmap/images", d / "fox_colmap/sparse/0");
    EXPECT_EQ(fox.train_views.size(), 25u);
    EXPECT_EQ(fox.points.size(), 4362u);
  }
}

}  // namespace
}  // namespace smokegs
