#include "smokegs/io/video.h"

#include <cmath>
#include <cstdio>
#include <functional>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::inline io {
namespace fs = std::filesystem;

void VideoFrameOptions::Check() const {
  if (!(fps >= 0) || !std::isfinite(fps)) throw Error("--Video.fps must be >= 0 (0: use --Video.every)");
  if (every < 1) throw Error("--Video.every must be >= 1");
  if (max_frames < 0) throw Error("--Video.max_frames must be >= 0 (0: all)");
  if (max_side < 0 || (max_side > 0 && max_side < 16)) {
    throw Error("--Video.max_side must be 0 (keep the size) or >= 16, got " + std::to_string(max_side));
  }
}

cv::Size FrameOutputSize(int width, int height, int max_side) {
  const int longest = std::max(width, height);
  if (max_side <= 0 || longest <= max_side) return {width, height};
  const double s = double(max_side) / longest;
  return {std::max(1, int(std::lround(width * s))), std::max(1, int(std::lround(height * s)))};
}

double LaplacianVariance(const cv::Mat& image) {
  cv::Mat grey, laplacian;
  if (image.channels() == 3) {
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  } else {
    grey = image;
  }
  cv::Laplacian(grey, laplacian, CV_32F, 1);
  cv::Scalar mean, stddev;
  cv::meanStdDev(laplacian, mean, stddev);
  return stddev[0] * stddev[0];
}

int FrameWindow(const VideoFrameOptions& options, double source_fps) {
  if (options.fps > 0 && source_fps > 0) return std::max(1, int(std::lround(source_fps / options.fps)));
  return options.every;
}

namespace {

cv::VideoCapture OpenVideo(const fs::path& video) {
  if (!fs::is_regular_file(video)) throw FileError(video, "no such video file");
  cv::VideoCapture capture(video.string(), cv::CAP_FFMPEG);
  if (!capture.isOpened()) throw FileError(video, "OpenCV (FFmpeg) cannot open this as a video");
  return capture;
}

void WriteFramePng(const fs::path& path, const cv::Mat& bgr) {
  WriteFileAtomicVia(path, [&](const fs::path& temp) {
    if (!cv::imwrite(temp.string(), bgr)) throw FileError(path, "cannot write the frame");
  });
}

}  // namespace

ExtractedFrames ExtractVideoFrames(const fs::path& video, const fs::path& output_dir,
                                   const VideoFrameOptions& options) {
  options.Check();
  cv::VideoCapture capture = OpenVideo(video);
  ExtractedFrames out;
  out.source_fps = capture.get(cv::CAP_PROP_FPS);
  if (!(out.source_fps > 0) || !std::isfinite(out.source_fps)) out.source_fps = 0;
  out.window = FrameWindow(options, out.source_fps);
  out.output_fps = out.source_fps / out.window;
  EnsureDirectory(output_dir);
  cv::Mat frame, best;
  ExtractedFrame best_info;
  auto flush = [&] {
    if (best.empty()) return;
    char name[32];
    std::snprintf(name, sizeof(name), "frame_%06d.png", best_info.index);
    best_info.name = name;
    const cv::Size written(out.width, out.height);  // every frame has the first one's size
    if (written != best.size()) cv::resize(best, best, written, 0, 0, cv::INTER_AREA);
    WriteFramePng(output_dir / name, best);
    out.frames.push_back(best_info);
    best.release();
  };
  while (options.max_frames == 0 || int(out.frames.size()) < options.max_frames) {
    if (!capture.read(frame) || frame.empty()) break;
    const int index = out.frames_read++;
    if (out.source_width == 0) {
      out.source_width = frame.cols;
      out.source_height = frame.rows;
      const cv::Size written = FrameOutputSize(frame.cols, frame.rows, options.max_side);
      out.width = written.width;
      out.height = written.height;
    } else if (frame.cols != out.source_width || frame.rows != out.source_height) {
      throw FileError(video, "frame " + std::to_string(index) + " is " + std::to_string(frame.cols) + "x" +
                                 std::to_string(frame.rows) + " but the first is " + std::to_string(out.source_width) +
                                 "x" + std::to_string(out.source_height));
    }
    const bool window_start = index % out.window == 0;
    if (window_start) flush();
    const double sharpness = options.select_sharpest ? LaplacianVariance(frame) : 0;
    if (best.empty() || (options.select_sharpest && sharpness > best_info.sharpness)) {
      best = frame.clone();
      best_info = {"", index, sharpness};
    }
  }
  if (options.max_frames == 0 || int(out.frames.size()) < options.max_frames) flush();
  if (out.frames_read == 0) throw FileError(video, "holds no readable frame");
  return out;
}

std::string ExtractedFramesJson(const ExtractedFrames& e) {
  nlohmann::json j = {{"frames_read", e.frames_read},
                      {"width", e.width},
                      {"height", e.height},
                      {"source_width", e.source_width},
                      {"source_height", e.source_height},
                      {"source_fps", e.source_fps},
                      {"window", e.window},
                      {"output_fps", e.output_fps},
                      {"frames", nlohmann::json::array()}};
  for (const ExtractedFrame& f : e.frames) {
    j["frames"].push_back({{"name", f.name}, {"index", f.index}, {"sharpness", f.sharpness}});
  }
  return j.dump(2) + "\n";
}

namespace {

// Streams frame_at(0..count-1) (8-bit BGR, one size) into an MP4, atomically; frames are
// produced one at a time so a long clip never sits in memory.
std::string WriteVideoFrames(const fs::path& mp4, double fps, size_t count,
                             const std::function<cv::Mat(size_t)>& frame_at, const std::string& what) {
  if (count == 0) throw FileError(mp4, "no frames to write");
  if (!(fps > 0) || !std::isfinite(fps)) throw FileError(mp4, "frame rate must be > 0");
  const std::string codec = "mp4v";
  EnsureDirectory(mp4.parent_path().empty() ? fs::path(".") : mp4.parent_path());
  WriteFileAtomicVia(mp4, [&](const fs::path& temp) {
    cv::VideoWriter writer;
    cv::Size size, even;
    cv::Mat padded;
    for (size_t k = 0; k < count; ++k) {
      const cv::Mat f = frame_at(k);
      if (k == 0) {
        size = f.size();
        // MPEG-4 Part 2 wants even sizes: odd ones get their last row / column repeated.
        even = cv::Size(size.width + size.width % 2, size.height + size.height % 2);
        writer.open(temp.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), fps, even);
        if (!writer.isOpened()) throw FileError(mp4, "OpenCV (FFmpeg) cannot write an " + codec + " MP4 here");
      }
      if (f.size() != size || f.type() != CV_8UC3) {
        throw FileError(mp4, what + " " + std::to_string(k) + " is " + std::to_string(f.cols) + "x" +
                                 std::to_string(f.rows) + " (8-bit colour expected) but the first is " +
                                 std::to_string(size.width) + "x" + std::to_string(size.height) +
                                 ": a video needs one size");
      }
      cv::copyMakeBorder(f, padded, 0, even.height - size.height, 0, even.width - size.width, cv::BORDER_REPLICATE);
      writer.write(padded);
    }
    writer.release();
  });
  return codec;
}

}  // namespace

std::string WriteVideo(const std::vector<cv::Mat>& frames, const fs::path& mp4, double fps) {
  return WriteVideoFrames(
      mp4, fps, frames.size(), [&](size_t k) { return frames[k]; }, "frame");
}

std::string WriteVideo(const std::vector<fs::path>& images, const fs::path& mp4, double fps) {
  return WriteVideoFrames(
      mp4, fps, images.size(),
      [&, first = cv::Size()](size_t k) mutable {
        cv::Mat bgr = cv::imread(images[k].string(), cv::IMREAD_COLOR);
        if (bgr.empty()) throw FileError(images[k], "cannot read the image for the video");
        if (k == 0) first = bgr.size();
        if (bgr.size() != first) {
          throw FileError(images[k], "is " + std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows) + " but " +
                                         images[0].filename().string() + " is " + std::to_string(first.width) + "x" +
                                         std::to_string(first.height) + ": a video needs one size");
        }
        return bgr;
      },
      "image");
}

VideoInfo ReadVideoInfo(const fs::path& video) {
  cv::VideoCapture capture = OpenVideo(video);
  VideoInfo info;
  info.fps = capture.get(cv::CAP_PROP_FPS);
  cv::Mat frame;
  while (capture.read(frame) && !frame.empty()) {
    if (info.frames++ == 0) {
      info.width = frame.cols;
      info.height = frame.rows;
    }
  }
  return info;
}

}  // namespace smokegs::inline io
