// `smokegs sfm` end to end with the installed COLMAP on the clean val/ frames of a tiny
// synthetic scene, plus its failure modes (no images, unreadable images, no COLMAP,
// a failing COLMAP of the 3.13 flag generation).
//
// The scene is the `tiny` preset enlarged to 320x240 with 8 views on a 60-degree arc:
// at the preset's 96x64 SIFT finds ~60 features per frame and no initial pair.
#include <cmath>
#include <fstream>
#include <map>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/scene.h"
#include "smokegs/refine/sim3.h"
#include "test_util.h"

namespace smokegs {
namespace {

namespace fs = std::filesystem;

std::map<std::string, std::string> Snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const fs::directory_entry& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = ReadFileToString(e.path());
  }
  return files;
}

nlohmann::json ReadJson(const fs::path& path) { return nlohmann::json::parse(ReadFileToString(path)); }

class SfmCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!test::HaveProgram("colmap")) return;
    dir_ = new test::TempDir("smokegs_sfm_cli");
    std::string log;
    const int rc = test::RunCommand(test::SmokegsBinary() + " synthesize_scene --preset tiny --seed 0 --output_path " +
                                        (dir_->path() / "scene").string() +
                                        " --Synth.width 320 --Synth.height 240 --Synth.num_train 8 --Synth.arc_deg 60"
                                        // The realistic look's warm, low-texture clean frames left COLMAP
                                        // registering 3 of the 8 in ~1 of 4 runs (any thread count); the
                                        // classic look's register all 8 (10 of 10 runs).
                                        " --Synth.look classic",
                                    &log);
    ASSERT_EQ(rc, 0) << log;
    scene_ = dir_->path() / "scene" / "SmokeRoom";
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (!test::HaveProgram("colmap")) GTEST_SKIP() << "colmap is not installed";
  }

  static std::string Sfm(const fs::path& images, const fs::path& ws, const std::string& extra = "") {
    return test::SmokegsBinary() + " sfm --image_path " + images.string() + " --workspace_path " + ws.string() +
           " --SfM.num_threads 2 " + extra;
  }

  static test::TempDir* dir_;
  static fs::path scene_;
};
test::TempDir* SfmCliTest::dir_ = nullptr;
fs::path SfmCliTest::scene_;

TEST_F(SfmCliTest, RegistersCleanFramesWithGoodPosesAndRerunsClean) {
  const fs::path images = scene_ / "val";
  const auto before = Snapshot(images);
  const fs::path ws = dir_->path() / "ws";
  std::string log;
  ASSERT_EQ(test::RunCommand(Sfm(images, ws), &log), 0) << log;
  EXPECT_NE(log.find("sfm: feature_extractor"), std::string::npos) << log;
  EXPECT_NE(log.find("sfm: exhaustive_matcher"), std::string::npos) << log;
  EXPECT_NE(log.find("sfm: mapper"), std::string::npos) << log;

  const nlohmann::json s = ReadJson(ws / "sfm_summary.json");
  EXPECT_EQ(s["colmap_version"], "3.8");
  EXPECT_EQ(s["images_total"], 8);
  EXPECT_EQ(s["images_registered"], 8);  // clean, textured frames: all of them
  EXPECT_EQ(s["matcher"], "exhaustive");
  EXPECT_EQ(s["camera_model"], "PINHOLE");
  EXPECT_EQ(s["undistorted"], false);
  EXPECT_GT(s["points3D"].get<int>(), 50);
  EXPECT_GT(s["mean_reprojection_error"].get<double>(), 0.0);
  EXPECT_LT(s["mean_reprojection_error"].get<double>(), 1.5);
  EXPECT_TRUE(fs::exists(ws / "database.db"));
  EXPECT_TRUE(fs::exists(ws / "colmap.log"));
  EXPECT_TRUE(fs::exists(ws / "sparse_all" / std::to_string(s["model_index"].get<int>()) / "images.bin"));
  EXPECT_FALSE(fs::exists(ws / "images"));
  EXPECT_FALSE(fs::exists(ws / ".sfm_work"));

  // The summary describes WS/sparse/0, which is BIN and pinhole.
  const Reconstruction model = ReadReconstruction(ws / "sparse" / "0");
  EXPECT_EQ(DetectModelFormat(ws / "sparse" / "0"), ModelFormat::kBinary);
  EXPECT_EQ(model.images.size(), s["images_registered"].get<size_t>());
  EXPECT_EQ(model.points3D.size(), s["points3D"].get<size_t>());
  for (const auto& [id, cam] : model.cameras) EXPECT_STREQ(cam.ModelName(), "PINHOLE");

  // Poses agree with the ground truth up to a similarity: camera-centre RMS after
  // alignment is small against the spread of the cameras.
  const std::vector<View> truth = LoadCameraSet(scene_ / "transforms_val.json");
  const std::vector<refine::CameraCorrespondence> matches = refine::MatchCamerasByName(model, truth);
  ASSERT_EQ(matches.size(), model.images.size());
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& m : matches) src.push_back(m.model_center), dst.push_back(m.reference_center);
  const refine::Sim3 sim3 = refine::EstimateSim3Umeyama(src, dst);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& d : dst) mean += d / double(dst.size());
  double err = 0, spread = 0;
  for (size_t i = 0; i < src.size(); ++i) {
    err += (sim3 * src[i] - dst[i]).squaredNorm();
    spread += (dst[i] - mean).squaredNorm();
  }
  EXPECT_LT(std::sqrt(err / spread), 0.02) << "RMS centre error / spread";

  // Re-run into the same workspace with a distortion model: a fresh database (a reused
  // one would keep the first run's PINHOLE camera), undistorted frames in WS/images.
  ASSERT_EQ(test::RunCommand(Sfm(images, ws, "--SfM.camera_model SIMPLE_RADIAL"), &log), 0) << log;
  EXPECT_NE(log.find("sfm: image_undistorter"), std::string::npos) << log;
  const nlohmann::json s2 = ReadJson(ws / "sfm_summary.json");
  EXPECT_EQ(s2["camera_model"], "SIMPLE_RADIAL");
  EXPECT_EQ(s2["undistorted"], true);
  EXPECT_EQ(fs::path(s2["image_path"].get<std::string>()), fs::absolute(ws / "images"));
  const Reconstruction undistorted = ReadReconstruction(ws / "sparse" / "0");
  EXPECT_EQ(undistorted.images.size(), s2["images_registered"].get<size_t>());
  for (const auto& [id, cam] : undistorted.cameras) EXPECT_STREQ(cam.ModelName(), "PINHOLE");
  for (const auto& [id, im] : undistorted.images) EXPECT_TRUE(fs::exists(ws / "images" / im.name)) << im.name;

  // Back to PINHOLE, with the sequential matcher (frames are in capture order): the
  // stale undistorted frames go.
  ASSERT_EQ(test::RunCommand(Sfm(images, ws, "--SfM.matcher sequential --SfM.sequential_overlap 5"), &log), 0) << log;
  EXPECT_NE(log.find("sfm: sequential_matcher"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(ws / "images"));
  const nlohmann::json s3 = ReadJson(ws / "sfm_summary.json");
  EXPECT_EQ(s3["camera_model"], "PINHOLE");
  EXPECT_EQ(s3["matcher"], "sequential");
  EXPECT_EQ(s3["images_registered"], 8);

  EXPECT_EQ(Snapshot(images), before) << "the image folder was modified";
}

TEST_F(SfmCliTest, EmptyFolderIsAClearError) {
  const fs::path empty = dir_->path() / "empty";
  fs::create_directories(empty);
  std::ofstream(empty / "notes.txt") << "not an image\n";
  const fs::path ws = dir_->path() / "ws_empty";
  std::string log;
  EXPECT_NE(test::RunCommand(Sfm(empty, ws), &log), 0);
  EXPECT_NE(log.find(empty.string() + ": no image files"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(ws / "database.db"));
  EXPECT_FALSE(fs::exists(ws / "sfm_summary.json"));
}

TEST_F(SfmCliTest, AUsersOwnModelInTheWorkspaceIsRefusedNotReplaced) {
  const fs::path ws = dir_->path() / "ws_user_model";
  fs::create_directories(ws / "sparse" / "0");
  std::ofstream(ws / "sparse" / "0" / "cameras.txt") << "# the user's own model\n";
  const auto before = Snapshot(ws);
  std::string log;
  EXPECT_NE(test::RunCommand(Sfm(scene_ / "val", ws), &log), 0);
  EXPECT_NE(log.find((ws / "sparse").string() + ": exists and was not written by smokegs sfm"), std::string::npos)
      << log;
  EXPECT_EQ(Snapshot(ws), before);
}

TEST_F(SfmCliTest, GarbageImagesAreAClearErrorWithTheLogKept) {
  const fs::path garbage = dir_->path() / "garbage";
  fs::create_directories(garbage);
  for (int i = 0; i < 4; ++i) {
    std::ofstream f(garbage / ("frame" + std::to_string(i) + ".jpg"), std::ios::binary);
    for (int k = 0; k < 3000; ++k) f.put(static_cast<char>((k * 7919 + i * 31) & 0xff));
  }
  const fs::path ws = dir_->path() / "ws_garbage";
  std::string log;
  EXPECT_NE(test::RunCommand(Sfm(garbage, ws), &log), 0);
  EXPECT_NE(log.find("COLMAP could not read any of the 4 images"), std::string::npos) << log;
  EXPECT_NE(log.find((ws / "colmap.log").string()), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(ws / "colmap.log"));
  EXPECT_FALSE(fs::exists(ws / "database.db"));
  EXPECT_FALSE(fs::exists(ws / "sfm_summary.json"));
  EXPECT_FALSE(fs::exists(ws / ".sfm_work"));
}

TEST_F(SfmCliTest, MissingColmapBinaryIsAClearError) {
  const fs::path ws = dir_->path() / "ws_nocolmap";
  std::string log;
  EXPECT_NE(test::RunCommand(Sfm(scene_ / "val", ws, "--SfM.colmap_path /nonexistent/bin/colmap"), &log), 0);
  EXPECT_NE(log.find("COLMAP binary '/nonexistent/bin/colmap'"), std::string::npos) << log;
  EXPECT_NE(log.find("No such file or directory"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(ws / "database.db"));
}

TEST_F(SfmCliTest, TooFewRegisteredIsAnError) {
  // Two frames cannot reach --SfM.min_registered 3 however well they match.
  const fs::path two = dir_->path() / "two";
  fs::create_directories(two);
  const std::vector<fs::path> frames = ListImageFiles(scene_ / "val");
  ASSERT_GE(frames.size(), 2u);
  fs::copy_file(frames[0], two / frames[0].filename());
  fs::copy_file(frames[1], two / frames[1].filename());
  const fs::path ws = dir_->path() / "ws_two";
  std::string log;
  EXPECT_NE(test::RunCommand(Sfm(two, ws), &log), 0);
  EXPECT_NE(log.find("COLMAP registered only"), std::string::npos) << log;
  EXPECT_NE(log.find("--SfM.min_registered 3"), std::string::npos) << log;
  EXPECT_FALSE(fs::exists(ws / "sfm_summary.json"));
}

// COLMAP's matching and mapping are not deterministic; about one run in 15 of the frames test's
// scene left the mapper with a model of 3 of its 8 frames (9 points). A stand-in COLMAP
// whose first attempt registers only the initial pair: the second attempt is kept.
TEST_F(SfmCliTest, AWeakModelIsMatchedAndMappedAgain) {
  const fs::path fake = dir_->path() / "weak first colmap";
  {
    std::ofstream f(fake);
    f << "#!/bin/sh\n"
      << "case \"$*\" in mapper*/trial1/*) exec colmap \"$@\" --Mapper.abs_pose_min_num_inliers 100000 ;; esac\n"
      << "exec colmap \"$@\"\n";
  }
  fs::permissions(fake, fs::perms::owner_all);
  const std::string colmap = " --SfM.colmap_path '" + fake.string() + "' --SfM.min_registered 2";
  const fs::path ws = dir_->path() / "ws_retry";
  std::string log;
  ASSERT_EQ(test::RunCommand(Sfm(scene_ / "val", ws, colmap), &log), 0) << log;
  EXPECT_NE(log.find("2 of 8 images registered (under --SfM.retry_below 0.75): matching and mapping again, attempt "
                     "2 of 3"),
            std::string::npos)
      << log;
  const nlohmann::json s = ReadJson(ws / "sfm_summary.json");
  EXPECT_EQ(s["trials_run"], 2) << s.dump();
  EXPECT_EQ(s["trial_kept"], 2) << s.dump();
  EXPECT_GE(s["images_registered"].get<int>(), 6) << s.dump();
  EXPECT_EQ(ReadReconstruction(ws / "sparse" / "0").images.size(), s["images_registered"].get<size_t>());
  EXPECT_FALSE(fs::exists(ws / ".sfm_work"));

  // One attempt only: the weak model is what there is.
  const fs::path ws_once = dir_->path() / "ws_once";
  ASSERT_EQ(test::RunCommand(Sfm(scene_ / "val", ws_once, colmap + " --SfM.trials 1"), &log), 0) << log;
  EXPECT_EQ(log.find("matching and mapping again"), std::string::npos) << log;
  const nlohmann::json once = ReadJson(ws_once / "sfm_summary.json");
  EXPECT_EQ(once["images_registered"], 2) << once.dump();
  EXPECT_EQ(once["trials_run"], 1) << once.dump();
  EXPECT_NE(test::RunCommand(Sfm(scene_ / "val", ws_once, "--SfM.trials 0"), &log), 0);
  EXPECT_NE(log.find("--SfM.trials must be >= 1"), std::string::npos) << log;
}

TEST_F(SfmCliTest, NewerColmapGetsFeatureOptionsAndItsFailureNamesTheStep) {
  // A stand-in COLMAP 3.13: answers `help`, records the arguments of every step and fails it.
  const fs::path fake = dir_->path() / "fake colmap";  // a space: no shell is involved
  const fs::path args_file = dir_->path() / "fake_args.txt";
  {
    std::ofstream f(fake);
    f << "#!/bin/sh\n"
      << "if [ \"$1\" = help ]; then echo 'COLMAP 3.13.0 -- Structure-from-Motion and Multi-View Stereo'; exit 0; fi\n"
      << "echo \"$@\" >> '" << args_file.string() << "'\n"
      << "echo \"ERROR: fake COLMAP refuses $1\" >&2\nexit 2\n";
  }
  fs::permissions(fake, fs::perms::owner_all);
  const fs::path ws = dir_->path() / "ws_fake";
  std::string log;
  EXPECT_NE(test::RunCommand(Sfm(scene_ / "val", ws, "--SfM.colmap_path '" + fake.string() + "'"), &log), 0);
  EXPECT_NE(log.find("COLMAP feature_extractor failed (exit code 2): ERROR: fake COLMAP refuses feature_extractor"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find((ws / "colmap.log").string()), std::string::npos) << log;
  const std::string args = ReadFileToString(args_file);
  EXPECT_NE(args.find("--FeatureExtraction.use_gpu 0"), std::string::npos) << args;
  EXPECT_EQ(args.find("SiftExtraction"), std::string::npos) << args;
  EXPECT_NE(ReadFileToString(ws / "colmap.log").find("fake COLMAP refuses"), std::string::npos);
  EXPECT_FALSE(fs::exists(ws / "database.db"));
}

}  // namespace
}  // namespace smokegs
