// Videos in and out (OpenCV videoio, FFmpeg backend): smoky clips become frames for SfM,
// restored frames and fly-throughs become MP4 files.
//
// Frame extraction keeps one frame per window of `every` consecutive frames: the sharpest
// one (variance of the Laplacian of its grey image), so motion-blurred frames are not used.
// Frames are named frame_<index>.png by their index in the clip (zero-padded: name order is
// time order, which COLMAP's sequential matcher relies on). Frames larger than `max_side`
// are downscaled (area filter) after the selection: a 4K phone clip would otherwise cost
// SfM and every trainer ~4x the work of the RealX3D-size frames the method is tuned for.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace smokegs::inline io {

struct VideoFrameOptions {
  double fps = 0;               // keep about this many frames per second of video (0: use `every`)
  int every = 1;                // window length in frames: one frame kept per window
  int max_frames = 0;           // stop after this many kept frames (0: all)
  bool select_sharpest = true;  // the sharpest frame of each window (else its first)
  int max_side = 1920;          // longest side of the written frames (0: keep the clip's size)
  void Check() const;           // throws Error naming the --Video.<option>
};

struct ExtractedFrame {
  std::string name;  // frame_000123.png
  int index = 0;     // in the clip
  double sharpness = 0;
};

struct ExtractedFrames {
  std::vector<ExtractedFrame> frames;
  int frames_read = 0;
  int width = 0, height = 0;                // of the written frames
  int source_width = 0, source_height = 0;  // of the clip
  double source_fps = 0;                    // as the container says (0 when unknown)
  int window = 1;                           // frames per window actually used
  double output_fps = 0;                    // source_fps / window: the kept frames' rate
};

// Variance of the 3x3 Laplacian of an 8-bit BGR or grey image (higher: sharper).
double LaplacianVariance(const cv::Mat& image);

// The written size of a width x height frame under max_side (aspect kept, rounded; the
// size itself when it fits or max_side is 0).
cv::Size FrameOutputSize(int width, int height, int max_side);

// Window length for the options and the clip's frame rate.
int FrameWindow(const VideoFrameOptions& options, double source_fps);

// Reads `video` and writes the kept frames as PNG (atomically) into `output_dir`. Throws
// Error naming the file when it cannot be opened or holds no frame.
ExtractedFrames ExtractVideoFrames(const std::filesystem::path& video, const std::filesystem::path& output_dir,
                                   const VideoFrameOptions& options);

// The JSON written beside the frames (frames.json): names, indices, sharpness, rates.
std::string ExtractedFramesJson(const ExtractedFrames& extracted);

// Writes the images (8-bit, all of one size; the first sets it) as an MP4 at `fps`,
// atomically. Returns the codec used ("mp4v"). Throws Error naming the odd image.
std::string WriteVideo(const std::vector<std::filesystem::path>& images, const std::filesystem::path& mp4, double fps);
// Same, from frames in memory (8-bit BGR).
std::string WriteVideo(const std::vector<cv::Mat>& frames, const std::filesystem::path& mp4, double fps);

struct VideoInfo {
  int frames = 0;  // counted by decoding (the container's count can be wrong)
  int width = 0, height = 0;
  double fps = 0;
};
// Throws Error naming the file when it cannot be opened.
VideoInfo ReadVideoInfo(const std::filesystem::path& video);

}  // namespace smokegs::inline io
