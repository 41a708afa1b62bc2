// Video in and out: the sharpest frame of each window is kept, the rates follow the
// options, written MP4s read back with their frame count and size, bad videos are errors.
#include "smokegs/io/video.h"

#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs {
namespace {
namespace fs = std::filesystem;

// A random texture whose blurred copy is clearly less sharp.
cv::Mat Texture(int seed) {
  cv::Mat m(96, 128, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(m, m, cv::Size(3, 3), 0.6);
  return m;
}

cv::Mat Blurred(const cv::Mat& m) {
  cv::Mat b;
  cv::GaussianBlur(m, b, cv::Size(0, 0), 4.0);
  return b;
}

TEST(Video, LaplacianVarianceRanksSharpAboveBlurred) {
  const cv::Mat sharp = Texture(1);
  EXPECT_GT(LaplacianVariance(sharp), 10 * LaplacianVariance(Blurred(sharp)));
}

TEST(Video, WindowFollowsFpsOrEvery) {
  VideoFrameOptions o;
  o.every = 3;
  EXPECT_EQ(FrameWindow(o, 30), 3);
  o.fps = 5;
  EXPECT_EQ(FrameWindow(o, 30), 6);
  EXPECT_EQ(FrameWindow(o, 0), 3);  // unknown rate: --Video.every
  o.fps = 60;
  EXPECT_EQ(FrameWindow(o, 30), 1);
  o.every = 0;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Video.every");
}

// 12 frames in windows of 2, one frame of each window blurred (first or second by turns):
// the kept frames are the sharp ones, named by their index in the clip.
TEST(Video, KeepsTheSharpestFrameOfEachWindow) {
  test::TempDir dir;
  std::vector<cv::Mat> frames;
  std::vector<int> sharp_indices;
  for (int w = 0; w < 6; ++w) {
    const cv::Mat sharp = Texture(w);
    const bool sharp_first = w % 2 == 0;
    frames.push_back(sharp_first ? sharp : Blurred(sharp));
    frames.push_back(sharp_first ? Blurred(sharp) : sharp);
    sharp_indices.push_back(2 * w + (sharp_first ? 0 : 1));
  }
  const fs::path clip = dir / "clip.mp4";
  EXPECT_EQ(WriteVideo(frames, clip, 12.0), "mp4v");
  const VideoInfo info = ReadVideoInfo(clip);
  EXPECT_EQ(info.frames, 12);
  EXPECT_EQ(info.width, 128);
  EXPECT_EQ(info.height, 96);
  EXPECT_NEAR(info.fps, 12.0, 1e-6);

  VideoFrameOptions o;
  o.every = 2;
  const ExtractedFrames e = ExtractVideoFrames(clip, dir / "frames", o);
  EXPECT_EQ(e.frames_read, 12);
  EXPECT_NEAR(e.output_fps, 6.0, 1e-6);
  ASSERT_EQ(e.frames.size(), 6u);
  for (size_t k = 0; k < e.frames.size(); ++k) {
    EXPECT_EQ(e.frames[k].index, sharp_indices[k]) << k;
    char name[32];
    std::snprintf(name, sizeof(name), "frame_%06d.png", sharp_indices[k]);
    EXPECT_EQ(e.frames[k].name, name);
    const cv::Mat read = cv::imread((dir / "frames" / name).string());
    ASSERT_FALSE(read.empty()) << name;
    EXPECT_EQ(read.size(), cv::Size(128, 96));
  }
  EXPECT_EQ(ListImageFiles(dir / "frames").size(), 6u);
  // The first frame of each window when selection is off; at most max_frames.
  o.select_sharpest = false;
  o.max_frames = 4;
  const ExtractedFrames first = ExtractVideoFrames(clip, dir / "first", o);
  ASSERT_EQ(first.frames.size(), 4u);
  for (size_t k = 0; k < 4; ++k) EXPECT_EQ(first.frames[k].index, int(2 * k));
  const auto j = nlohmann::json::parse(ExtractedFramesJson(e));
  EXPECT_EQ(j["frames"].size(), 6u);
  EXPECT_EQ(j["window"], 2);
}

// Frames larger than --Video.max_side are written downscaled (aspect kept), after the
// sharpness selection; frames.json keeps both sizes.
TEST(Video, DownscalesFramesLargerThanMaxSide) {
  EXPECT_EQ(FrameOutputSize(3840, 2160, 1920), cv::Size(1920, 1080));
  EXPECT_EQ(FrameOutputSize(1080, 1920, 1920), cv::Size(1080, 1920));  // fits: kept
  EXPECT_EQ(FrameOutputSize(1000, 333, 100), cv::Size(100, 33));
  EXPECT_EQ(FrameOutputSize(4000, 3000, 0), cv::Size(4000, 3000));
  VideoFrameOptions bad;
  bad.max_side = 8;
  EXPECT_ERROR_CONTAINS(bad.Check(), "--Video.max_side");

  test::TempDir dir;
  const cv::Mat sharp = Texture(7);
  const fs::path clip = dir / "clip.mp4";
  WriteVideo(std::vector<cv::Mat>{Blurred(sharp), sharp, Blurred(sharp), sharp}, clip, 4.0);
  VideoFrameOptions o;
  o.every = 2;
  o.max_side = 64;
  const ExtractedFrames e = ExtractVideoFrames(clip, dir / "frames", o);
  ASSERT_EQ(e.frames.size(), 2u);
  EXPECT_EQ(e.frames[0].index, 1);  // selected at the clip's size
  EXPECT_EQ(cv::Size(e.width, e.height), cv::Size(64, 48));
  EXPECT_EQ(cv::Size(e.source_width, e.source_height), cv::Size(128, 96));
  for (const ExtractedFrame& f : e.frames) {
    EXPECT_EQ(cv::imread((dir / "frames" / f.name).string()).size(), cv::Size(64, 48)) << f.name;
  }
  const auto j = nlohmann::json::parse(ExtractedFramesJson(e));
  EXPECT_EQ(j["width"], 64);
  EXPECT_EQ(j["source_width"], 128);
}

TEST(Video, OddSizesAndMixedSizes) {
  test::TempDir dir;
  cv::Mat odd(35, 47, CV_8UC3, cv::Scalar(10, 120, 200));
  WriteVideo(std::vector<cv::Mat>{odd, odd, odd}, dir / "odd.mp4", 5.0);
  const VideoInfo info = ReadVideoInfo(dir / "odd.mp4");
  EXPECT_EQ(info.frames, 3);
  EXPECT_EQ(info.width, 48);  // the last column repeated
  EXPECT_EQ(info.height, 36);
  cv::imwrite((dir / "a.png").string(), odd);
  cv::imwrite((dir / "b.png").string(), cv::Mat(20, 20, CV_8UC3, cv::Scalar(0, 0, 0)));
  EXPECT_ERROR_CONTAINS(WriteVideo(std::vector<fs::path>{dir / "a.png", dir / "b.png"}, dir / "ab.mp4", 5.0), "b.png",
                        "a video needs one size");
  EXPECT_FALSE(fs::exists(dir / "ab.mp4"));
}

TEST(Video, BadVideosAreClearErrors) {
  test::TempDir dir;
  EXPECT_ERROR_CONTAINS(ExtractVideoFrames(dir / "none.mp4", dir / "out", {}), "none.mp4", "no such video file");
  WriteFileAtomic(dir / "text.mp4", "this is not a video\n");
  EXPECT_ERROR_CONTAINS(ExtractVideoFrames(dir / "text.mp4", dir / "out", {}), "text.mp4", "cannot open");
  EXPECT_ERROR_CONTAINS(ReadVideoInfo(dir / "text.mp4"), "text.mp4");
}

}  // namespace
}  // namespace smokegs
