// The pipeline without cameras: a smoky video (or a folder of frames) goes through frame
// selection, dehazing, COLMAP SfM on the pseudo-clean frames, the method, and comes out
// as a restored version of every registered frame plus restored.mp4. And its bad inputs.
//
// The scene is the `tiny` preset at 480x360, 8 views on a 60-degree arc in the classic
// look: at 320x240 COLMAP finds no initial pair in the dehazed medium-smoke frames, at
// 480x360 it registers all 8 (885 points); the realistic look's low-texture frames
// register unreliably (see sfm_cli_test).
#include <set>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/io/file_util.h"
#include "smokegs/io/video.h"
#include "smokegs/io/view_names.h"
#include "test_util.h"

namespace smokegs::pipeline {
namespace {
namespace fs = std::filesystem;
using test::TempDir;

nlohmann::json ReadJson(const fs::path& path) { return nlohmann::json::parse(ReadFileToString(path)); }

class FramesPipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!test::HaveProgram("colmap")) return;
    dir_ = new TempDir("smokegs_frames_pipeline");
    std::string log;
    ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " synthesize_scene --preset tiny --seed 0 --output_path " +
                                   (dir_->path() / "scene").string() +
                                   " --Synth.width 480 --Synth.height 360 --Synth.num_train 8 --Synth.arc_deg 60"
                                   " --Synth.look classic",
                               &log),
              0)
        << log;
    scene_ = dir_->path() / "scene" / "SmokeRoom";
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override {
    if (!test::HaveProgram("colmap")) GTEST_SKIP() << "colmap is not installed";
  }
  // The paper's DCP (encoded values, gamma 0.5) for this dark classic-look clip: COLMAP on
  // its radiance pseudo-clean frames (the default) registered only 3 of the 8 frames in 1 of
  // 4 runs on a loaded machine; the test is about frame selection, registration bookkeeping
  // and the videos, not the DCP (README, Troubleshooting). With gamma 0.5 one COLMAP run in
  // ~15 still stopped at 3 of 8; sfm's default --SfM.trials 3 matches and maps again then.
  static std::string Pipeline(const std::string& input, const fs::path& ws) {
    return test::SmokegsBinary() + " pipeline " + input + " --workspace_path " + ws.string() +
           " --Pipeline.iterations 120 --Pipeline.donor_iterations 40 --Pipeline.deveil_iterations 40"
           " --Pipeline.donors ensemble_spatial"
           " --Pipeline.quiet 1 --Train.eval_every 0 --SfM.num_threads 2 --Dehaze.linearize 1 --Dehaze.gamma 0.5";
  }
  static TempDir* dir_;
  static fs::path scene_;
};
TempDir* FramesPipelineTest::dir_ = nullptr;
fs::path FramesPipelineTest::scene_;

// The smoky train frames as a 10 fps clip, each followed (or preceded, by turns) by a
// motion-blurred copy: with windows of two frames only the sharp ones may be selected.
TEST_F(FramesPipelineTest, SmokyVideoToRestoredFramesAndVideo) {
  const std::vector<fs::path> train = ListImageFiles(scene_ / "train");
  ASSERT_EQ(train.size(), 8u);
  std::vector<cv::Mat> clip;
  std::set<int> sharp;
  for (size_t k = 0; k < train.size(); ++k) {
    const cv::Mat frame = cv::imread(train[k].string());
    cv::Mat blurred;
    const cv::Mat kernel = cv::Mat::ones(1, 9, CV_32F) / 9.0f;  // horizontal motion blur
    cv::filter2D(frame, blurred, -1, kernel);
    const bool sharp_first = k % 2 == 0;
    clip.push_back(sharp_first ? frame : blurred);
    clip.push_back(sharp_first ? blurred : frame);
    sharp.insert(int(2 * k + (sharp_first ? 0 : 1)));
  }
  const fs::path video = dir_->path() / "smoky_room.mp4";
  WriteVideo(clip, video, 10.0);
  const fs::path ws = dir_->path() / "ws_video";
  std::string out;
  const std::string input = "--video_path " + video.string() + " --Video.every 2 --Pipeline.holdout_every 4";
  ASSERT_EQ(test::RunCommand(Pipeline(input, ws), &out), 0) << out;

  // Frame selection: one per window, the sharp one, in time order.
  const auto frames = ReadJson(ws / "frames/images/frames.json");
  ASSERT_EQ(frames["frames"].size(), 8u) << frames.dump();
  for (const auto& f : frames["frames"]) EXPECT_TRUE(sharp.count(f["index"].get<int>())) << f.dump();
  EXPECT_NEAR(frames["output_fps"].get<double>(), 5.0, 1e-6);

  // SfM: registered + reported-as-left-out = every frame.
  const auto sfm = ReadJson(ws / "sfm/colmap/sfm_summary.json");
  const size_t registered = sfm["images_registered"].get<size_t>();
  EXPECT_GE(registered, 6u) << sfm.dump();
  EXPECT_EQ(registered + sfm["unregistered"].size(), 8u) << sfm.dump();
  for (const auto& name : sfm["unregistered"]) {
    EXPECT_NE(out.find(name.get<std::string>()), std::string::npos) << "not reported: " << name << "\n" << out;
  }

  // The models' pseudo-clean frames are made after SfM, with its model: the haze lines'
  // airlight, or why it was not used (never "no model"); SfM ran on a per-frame pass.
  EXPECT_EQ(ListImageFiles(ws / "sfm_input/frames").size(), 8u);
  EXPECT_EQ(ListImageFiles(ws / "dehaze/frames").size(), 8u);
  const auto airlight = ReadJson(ws / "dehaze/frames/airlight.json");
  ASSERT_TRUE(airlight.contains("haze_lines")) << airlight.dump();
  const auto& lines = airlight["haze_lines"];
  if (lines.contains("not_used")) {
    EXPECT_EQ(lines["not_used"].get<std::string>().find("no COLMAP model"), std::string::npos) << lines.dump();
  } else {
    EXPECT_EQ(lines["model"].get<std::string>(), (ws / "sfm/colmap/sparse/0").string()) << lines.dump();
  }

  // final/: every registered frame under its own name, and restored.mp4 of them all.
  const std::vector<fs::path> restored = ListImageFiles(ws / "final");
  EXPECT_EQ(restored.size(), registered);
  std::set<std::string> selected;
  for (const auto& f : frames["frames"]) selected.insert(f["name"].get<std::string>());
  for (const fs::path& p : restored) {
    EXPECT_TRUE(selected.count(p.stem().string() + ".png")) << p;
    const cv::Mat m = cv::imread(p.string());
    EXPECT_EQ(m.size(), cv::Size(480, 360)) << p;
  }
  const VideoInfo video_info = ReadVideoInfo(ws / "final/restored.mp4");
  EXPECT_EQ(video_info.frames, int(registered));
  EXPECT_EQ(video_info.width, 480);
  EXPECT_EQ(video_info.height, 360);
  EXPECT_NEAR(video_info.fps, 5.0, 1e-3);

  // The fly-through: a spline through the registered poses, 4 frames per step, the smoky
  // input beside each frame.
  const VideoInfo path_info = ReadVideoInfo(ws / "flythrough/path.mp4");
  EXPECT_EQ(path_info.frames, int(4 * (registered - 1) + 1));
  EXPECT_EQ(path_info.width, 2 * 480);
  EXPECT_EQ(path_info.height, 360);
  EXPECT_EQ(ListImageFiles(ws / "flythrough/frames").size(), 4 * (registered - 1) + 1);

  // The report: SfM summary, before/after sliders, the fly-through, nothing from disk.
  const std::string html = ReadFileToString(ws / "report/report.html");
  EXPECT_NE(html.find("Structure from motion"), std::string::npos);
  EXPECT_NE(html.find(std::to_string(registered) + " of 8"), std::string::npos);
  EXPECT_NE(html.find("class=\"ba-range\""), std::string::npos);
  EXPECT_NE(html.find("smokegsFly"), std::string::npos);
  EXPECT_EQ(html.find("src=\"/"), std::string::npos);
  EXPECT_EQ(html.find("http"), std::string::npos);  // no network

  // The hold-out check: frames 0 and 4 of the registered ones were left out of training
  // (the source model's test views), re-smoked from the donor and scored without a
  // reference. (A 40-step donor has not separated the smoke yet: its re-smoked render is
  // not closer to the smoky frame than its clean one, so only the plumbing is checked
  // here; holdout_test checks the composite.)
  const auto source = ReadJson(ws / "source/model/options.json");
  EXPECT_EQ(source["test_view_names"].size(), 2u) << source["test_view_names"].dump();
  const auto holdout = ReadJson(ws / "holdout/results.json");
  ASSERT_EQ(holdout["donors"].size(), 1u);
  EXPECT_EQ(holdout["donors"][0]["views"].size(), 2u);
  for (const auto& v : holdout["donors"][0]["views"]) {
    const std::string stem = fs::path(v["name"].get<std::string>()).stem().string();
    EXPECT_TRUE(source["test_view_names"].dump().find(stem) != std::string::npos) << v.dump();
    EXPECT_GT(v["smoky_psnr"].get<double>(), 8.0) << v.dump();
    EXPECT_LT(v["smoky_psnr"].get<double>(), 60.0) << v.dump();
    EXPECT_TRUE(fs::exists(ws / "holdout/ensemble_spatial" / (stem + ".png"))) << stem;
  }
  EXPECT_NE(out.find("hold-out check (no reference): smoky_psnr"), std::string::npos) << out;
  EXPECT_NE(ReadFileToString(ws / "report/report.html").find("Hold-out check"), std::string::npos);

  // A re-run skips every stage; another output rate reruns only final and what follows.
  ASSERT_EQ(test::RunCommand(Pipeline(input, ws), &out), 0) << out;
  EXPECT_EQ(out.find(": running"), std::string::npos) << out;
  ASSERT_EQ(test::RunCommand(Pipeline(input + " --Pipeline.output_fps 8", ws), &out), 0) << out;
  EXPECT_NE(out.find("final: running"), std::string::npos) << out;
  EXPECT_EQ(out.find("source: running"), std::string::npos) << out;
  EXPECT_NEAR(ReadVideoInfo(ws / "final/restored.mp4").fps, 8.0, 1e-3);
}

TEST_F(FramesPipelineTest, BadFrameInputsAreClearErrorsAndLoseNothing) {
  const fs::path ws = dir_->path() / "ws_bad";
  std::string out;
  // An unreadable video.
  WriteFileAtomic(dir_->path() / "broken.mp4", "not a video");
  EXPECT_NE(test::RunCommand(Pipeline("--video_path " + (dir_->path() / "broken.mp4").string(), ws), &out), 0);
  EXPECT_NE(out.find("broken.mp4: OpenCV (FFmpeg) cannot open this as a video"), std::string::npos) << out;
  // A video with fewer usable frames than SfM needs.
  const cv::Mat frame = cv::imread(ListImageFiles(scene_ / "train").front().string());
  WriteVideo(std::vector<cv::Mat>{frame, frame, frame, frame}, dir_->path() / "short.mp4", 10.0);
  EXPECT_NE(test::RunCommand(Pipeline("--video_path " + (dir_->path() / "short.mp4").string() + " --Video.every 2",
                                      dir_->path() / "ws_short"),
                             &out),
            0);
  EXPECT_NE(out.find("gives only 2 usable frames"), std::string::npos) << out;
  EXPECT_NE(out.find("SfM needs at least 3"), std::string::npos) << out;
  // A folder of frames of mixed sizes: refused before any stage runs.
  const fs::path mixed = dir_->path() / "mixed";
  EnsureDirectory(mixed);
  for (int k = 0; k < 3; ++k) cv::imwrite((mixed / ("f" + std::to_string(k) + ".png")).string(), frame);
  cv::Mat small;
  cv::resize(frame, small, cv::Size(160, 120));
  cv::imwrite((mixed / "f3.png").string(), small);
  EnsureDirectory(ws);
  WriteFileAtomic(ws / "notes.txt", "mine");
  EXPECT_NE(test::RunCommand(Pipeline("--image_path " + mixed.string(), ws), &out), 0);
  EXPECT_NE(out.find("f3.png: is 160x120 but f0.png is 480x360"), std::string::npos) << out;
  EXPECT_EQ(ReadFileToString(ws / "notes.txt"), "mine");
  EXPECT_FALSE(fs::exists(ws / "dehaze"));
  EXPECT_EQ(ListImageFiles(mixed).size(), 4u);
  // Too few frames in a folder.
  const fs::path two = dir_->path() / "two";
  EnsureDirectory(two);
  for (int k = 0; k < 2; ++k) cv::imwrite((two / ("f" + std::to_string(k) + ".png")).string(), frame);
  EXPECT_NE(test::RunCommand(Pipeline("--image_path " + two.string(), dir_->path() / "ws_two"), &out), 0);
  EXPECT_NE(out.find("SfM needs at least 3 frames"), std::string::npos) << out;
  // Two frames of one name stem (which would be one view), and a distorting camera model.
  const fs::path stems = dir_->path() / "stems";
  EnsureDirectory(stems);
  for (const char* name : {"a.png", "a.jpg", "b.png"}) cv::imwrite((stems / name).string(), frame);
  EXPECT_NE(test::RunCommand(Pipeline("--image_path " + stems.string(), dir_->path() / "ws_stems"), &out), 0);
  EXPECT_NE(out.find("has the same name stem as"), std::string::npos) << out;
  EXPECT_NE(test::RunCommand(Pipeline("--image_path " + mixed.string() + " --SfM.camera_model OPENCV", ws), &out), 0);
  EXPECT_NE(out.find("need a pinhole model"), std::string::npos) << out;
  // Two inputs at once.
  EXPECT_NE(test::RunCommand(Pipeline("--image_path " + two.string() + " --video_path x.mp4", ws), &out), 0);
  EXPECT_NE(out.find("give one input"), std::string::npos) << out;
}

}  // namespace
}  // namespace smokegs::pipeline
