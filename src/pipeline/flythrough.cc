#include "smokegs/pipeline/flythrough.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/harmonize/harmonize.h"
#include "smokegs/harmonize/lab.h"
#include "smokegs/io/camera_path.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/video.h"
#include "smokegs/io/view_names.h"

namespace smokegs::pipeline {
namespace fs = std::filesystem;

void FlythroughOptions::Check() const {
  if (frames_per_view < 1) throw Error("--Path.frames_per_view must be >= 1");
  if (orbit_frames < 2) throw Error("--Path.orbit_frames must be >= 2");
  if (!(fps > 0) || !std::isfinite(fps)) throw Error("--Path.fps must be > 0");
  if (side_by_side && smoky_path.empty()) throw Error("--Path.side_by_side 1 needs --image_path (the smoky frames)");
}

namespace {

// The image of each key view in `dir`, by view key; throws naming the first view without one.
std::vector<fs::path> KeyImages(const std::vector<View>& keys, const fs::path& dir, const std::string& what) {
  const auto index = IndexImagesByViewKey(dir);
  std::vector<fs::path> out;
  for (const View& v : keys) {
    const auto it = index.find(ViewKey(v.name));
    if (it == index.end()) throw FileError(dir, "no " + what + " image for view " + v.name);
    out.push_back(it->second);
  }
  return out;
}

harmonize::ChannelStats Lerp(const harmonize::ChannelStats& a, const harmonize::ChannelStats& b, double t) {
  harmonize::ChannelStats s;
  for (int c = 0; c < 3; ++c) {
    s.mean[c] = a.mean[c] + t * (b.mean[c] - a.mean[c]);
    s.stddev[c] = a.stddev[c] + t * (b.stddev[c] - a.stddev[c]);
  }
  return s;
}

cv::Mat ToBgr8(const RgbImage& image) {
  cv::Mat rgb8, bgr;
  ToMat(image).convertTo(rgb8, CV_8UC3, 255.0);
  cv::cvtColor(rgb8, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

}  // namespace

FlythroughResult RenderFlythrough(const splat::GaussianModel& model, std::vector<View> keys, const FlythroughOptions& o,
                                  const fs::path& output_dir, const std::function<void(const std::string&)>& progress) {
  o.Check();
  std::sort(keys.begin(), keys.end(), [](const View& a, const View& b) { return a.name < b.name; });
  const std::vector<PathView> path = o.orbit ? OrbitPath(keys, o.orbit_frames) : SplinePath(keys, o.frames_per_view);
  std::vector<harmonize::ChannelStats> key_stats;
  if (!o.color_path.empty()) {
    for (const fs::path& p : KeyImages(keys, o.color_path, "restored")) {
      key_stats.push_back(harmonize::ComputeChannelStats(harmonize::RgbToLab(ReadImage(p))));
    }
  }
  std::vector<fs::path> smoky;
  if (o.side_by_side) smoky = KeyImages(keys, o.smoky_path, "smoky");

  EnsureDirectory(output_dir / "frames");
  splat::RenderOptions ro;
  std::copy(o.background, o.background + 3, ro.background);
  splat::RasterContext ctx;
  nlohmann::json cameras = nlohmann::json::array();
  std::vector<fs::path> frame_files;
  // The path visits the capture views in order: one decoded smoky frame at a time.
  size_t cached_view = SIZE_MAX;
  cv::Mat cached_smoky;
  FlythroughResult result;
  for (size_t f = 0; f < path.size(); ++f) {
    const PathView& pv = path[f];
    const splat::Camera camera = splat::Camera::FromView(pv.view);
    splat::RenderModel(model, camera, ro, ctx);
    RgbImage rgb(camera.width, camera.height);
    rgb.data = ctx.rgb;
    if (!key_stats.empty()) {
      const size_t k0 = std::min(size_t(std::floor(pv.key)), keys.size() - 1), k1 = std::min(k0 + 1, keys.size() - 1);
      const harmonize::ChannelStats target = Lerp(key_stats[k0], key_stats[k1], pv.key - double(k0));
      rgb = harmonize::LabToRgb(harmonize::ReinhardTransferLab(harmonize::RgbToLab(rgb), target));
    }
    cv::Mat frame = ToBgr8(rgb);
    if (o.side_by_side) {
      if (cached_view != pv.nearest) {
        cv::resize(ToBgr8(ReadImage(smoky[pv.nearest])), cached_smoky, frame.size(), 0, 0, cv::INTER_AREA);
        cached_view = pv.nearest;
      }
      cv::hconcat(cached_smoky, frame, frame);
    }
    const fs::path file = output_dir / "frames" / pv.view.name;
    WriteFileAtomicVia(file, [&](const fs::path& temp) {
      if (!cv::imwrite(temp.string(), frame)) throw FileError(file, "cannot write the frame");
    });
    frame_files.push_back(file);
    const Eigen::Vector3d c = pv.view.Center();
    cameras.push_back({{"frame", pv.view.name},
                       {"key", pv.key},
                       {"nearest_view", keys[pv.nearest].name},
                       {"center", {c.x(), c.y(), c.z()}}});
    result.width = frame.cols;
    result.height = frame.rows;
    if (progress && (f + 1 == path.size() || (f + 1) % 10 == 0)) {
      progress("render_path: " + std::to_string(f + 1) + "/" + std::to_string(path.size()) + " frames");
    }
  }
  result.frames = path.size();
  result.video = output_dir / "path.mp4";
  WriteVideo(frame_files, result.video, o.fps);
  const nlohmann::json meta = {
      {"mode", o.orbit ? "orbit" : "spline"}, {"key_views", keys.size()},    {"fps", o.fps},
      {"side_by_side", o.side_by_side},       {"colour_from", o.color_path}, {"frames", cameras}};
  WriteFileAtomic(output_dir / "path.json", meta.dump(2) + "\n");
  return result;
}

}  // namespace smokegs::pipeline
