// smokegs extract_frames: the frames of a smoky video for SfM, the sharpest of each window
// (see include/smokegs/io/video.h), plus OUT/frames.json (indices, sharpness, rates).
#include <cstdio>
#include <string>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/options.h"
#include "smokegs/io/video.h"

namespace smokegs {
namespace {

int RunExtractFrames(int argc, char** argv) {
  std::string video_path, output_path;
  VideoFrameOptions video;
  int min_frames = 3;
  OptionManager options("extract_frames",
                        "Frames of a video (OpenCV/FFmpeg) as OUT/frame_<index>.png: one per window of "
                        "--Video.every frames (or of the length that gives --Video.fps), the sharpest of the "
                        "window by the variance of the Laplacian, so motion-blurred frames are left out. Also "
                        "writes OUT/frames.json. Names keep the clip's time order.");
  options.AddRequired("video_path", &video_path, "the video (mp4, avi, mkv, ... anything FFmpeg reads)");
  options.AddRequired("output_path", &output_path, "output folder (created)");
  options.AddDefault("Video.fps", &video.fps, "frames kept per second of video (0: use --Video.every)");
  options.AddDefault("Video.every", &video.every, "window length in frames: one frame kept per window");
  options.AddDefault("Video.max_frames", &video.max_frames, "stop after this many kept frames (0: all)");
  options.AddDefault("Video.select_sharpest", &video.select_sharpest,
                     "1: the sharpest frame of each window; 0: its first");
  options.AddDefault("Video.max_side", &video.max_side,
                     "longest side of the written frames in px, downscaled with an area filter (0: the clip's size)");
  options.AddDefault("Video.min_frames", &min_frames, "error when fewer frames are kept (SfM needs several)");
  if (HandleHelp(options, argc, argv)) return 0;
  video.Check();
  const ExtractedFrames e = ExtractVideoFrames(video_path, output_path, video);
  if (int(e.frames.size()) < min_frames) {
    throw FileError(video_path, "gives only " + std::to_string(e.frames.size()) + " usable frames (" +
                                    std::to_string(e.frames_read) + " read, one kept per " + std::to_string(e.window) +
                                    "); SfM needs at least " + std::to_string(min_frames) + " (--Video.min_frames)");
  }
  WriteFileAtomic(std::filesystem::path(output_path) / "frames.json", ExtractedFramesJson(e));
  const std::string scaled = e.width == e.source_width
                                 ? ""
                                 : " from " + std::to_string(e.source_width) + "x" + std::to_string(e.source_height);
  std::fprintf(stderr, "extract_frames: kept %zu of %d frames (%dx%d%s, window %d, %.3g -> %.3g fps) -> %s\n",
               e.frames.size(), e.frames_read, e.width, e.height, scaled.c_str(), e.window, e.source_fps, e.output_fps,
               output_path.c_str());
  return 0;
}

}  // namespace

SMOKEGS_REGISTER_COMMAND("extract_frames", "frames of a video for SfM, the sharpest of each window", RunExtractFrames);

}  // namespace smokegs
