#include "smokegs/splat/medium_deveil.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>

#include <tbb/parallel_for.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/splat/ply.h"
#include "smokegs/splat/train_run.h"
#include "smokegs/splat/train_trainer.h"

namespace smokegs::splat {

namespace fs = std::filesystem;

void RenderWithMedium(const GaussianModel& model, const MediumFile& medium, const MediumOptions& options,
                      const View& view, const RenderOptions& render_options, MediumWorkspace& ws, RasterContext& ctx,
                      MediumRender* out) {
  const Camera camera = Camera::FromView(view);
  RenderModel(model, camera, render_options, ctx);
  out->clean = RgbImage(camera.width, camera.height);
  out->clean.data = ctx.rgb;
  out->depth = FloatImage(camera.width, camera.height);
  out->depth.data = ctx.depth;
  out->smoky = RgbImage(camera.width, camera.height);
  out->transmission = FloatImage(camera.width, camera.height);
  const MediumView part = medium.ViewFor(view.name);
  if (options.per_gaussian) {  // ctx still holds this view's projection
    MediumGaussianForward(camera, medium.grid, part, options, ws, ctx, out->smoky.data.data(),
                          out->transmission.data.data());
  } else {
    MediumCompositeForward(out->clean.data.data(), out->depth.data.data(), camera, medium.grid, part, options, ws,
                           out->smoky.data.data(), out->transmission.data.data());
  }
}

void DeveilOptions::Check() const {
  if (!(transmission_floor > 0.f && transmission_floor <= 1.f)) {
    throw Error("--Deveil.transmission_floor must be in (0, 1]");
  }
  if (!(std::isfinite(detail_sigma) && detail_sigma >= 0.f)) throw Error("--Deveil.detail_sigma must be >= 0");
  if (detail_min_side < 0) throw Error("--Deveil.detail_min_side must be >= 0");
  if (!detail_path.empty() && detail_sigma == 0.f) {
    throw Error("--Deveil.detail_path needs --Deveil.detail_sigma > 0 (the scale above which its detail is taken)");
  }
}

RgbImage TransferDetail(const RgbImage& frame, const RgbImage& detail, float sigma) {
  if (frame.width != detail.width || frame.height != detail.height) {
    throw Error("TransferDetail: the frame is " + std::to_string(frame.width) + "x" + std::to_string(frame.height) +
                ", the detail frame " + std::to_string(detail.width) + "x" + std::to_string(detail.height));
  }
  RgbImage difference(frame.width, frame.height);
  for (size_t i = 0; i < frame.data.size(); ++i) difference.data[i] = frame.data[i] - detail.data[i];
  cv::Mat low;
  cv::GaussianBlur(ToMat(difference), low, cv::Size(), sigma, sigma, cv::BORDER_REFLECT_101);
  RgbImage out = RgbFromMat(low);
  for (size_t i = 0; i < out.data.size(); ++i) out.data[i] = std::clamp(detail.data[i] + out.data[i], 0.f, 1.f);
  return out;
}

RgbImage DeveilFrame(const RgbImage& frame, const MediumRender& render, float linearize, const DeveilOptions& options) {
  const int w = frame.width, h = frame.height;
  if (render.clean.width != w || render.clean.height != h || render.smoky.width != w || render.smoky.height != h ||
      render.transmission.width != w || render.transmission.height != h) {
    throw Error("DeveilFrame: the frame is " + std::to_string(w) + "x" + std::to_string(h) + ", its renders " +
                std::to_string(render.clean.width) + "x" + std::to_string(render.clean.height));
  }
  const float g = linearize;
  const bool encoded = g == 1.f;  // no pow on the default's path
  const auto to_linear = [&](float v) { return encoded ? v : std::pow(std::max(v, 0.f), g); };
  RgbImage J(w, h);
  tbb::parallel_for(0, h, [&](int y) {
    for (int x = 0; x < w; ++x) {
      const size_t p = size_t(y) * w + x;
      const float t = render.transmission.data[p];
      const float inv_t = 1.f / std::max(t, options.transmission_floor);
      for (int c = 0; c < 3; ++c) {
        const size_t i = p * 3 + c;
        const float veil = to_linear(render.smoky.data[i]) - to_linear(render.clean.data[i]) * t;
        const float j = std::clamp((to_linear(frame.data[i]) - veil) * inv_t, 0.f, 1.f);
        J.data[i] = encoded ? j : std::pow(j, 1.f / g);
      }
    }
  });
  return J;
}

std::vector<DeveilFrameRecord> DeveilFrames(const fs::path& model_dir, const std::vector<View>& views,
                                            const fs::path& output_dir, const DeveilOptions& options,
                                            const std::function<void(const std::string&)>& progress) {
  options.Check();
  const fs::path medium_path = model_dir / kMediumFileName;
  if (!fs::exists(medium_path)) {
    throw FileError(medium_path, "missing: de-veiling needs a model trained with --Train.branch medium");
  }
  const GaussianModel model = ReadModel(model_dir);
  const MediumFile medium = ReadMediumFile(medium_path);
  const MediumOptions medium_options = MediumCompositeOptions(model_dir);
  RenderOptions render_options;
  std::copy(std::begin(options.background), std::end(options.background), std::begin(render_options.background));
  EnsureDirectory(output_dir);
  MediumWorkspace ws;
  RasterContext ctx;
  MediumRender render;
  std::vector<DeveilFrameRecord> records;
  for (size_t k = 0; k < views.size(); ++k) {
    const View& v = views[k];
    const RgbImage frame = ReadImage(v.image_path);
    const std::string mismatch =
        CameraSizeMismatch("the frame", frame.width, frame.height, v.camera.width, v.camera.height);
    if (!mismatch.empty()) throw FileError(v.image_path, mismatch);
    RenderWithMedium(model, medium, medium_options, v, render_options, ws, ctx, &render);
    RgbImage J = DeveilFrame(frame, render, medium_options.linearize, options);
    const bool detail = !options.detail_path.empty() && std::min(frame.width, frame.height) >= options.detail_min_side;
    if (detail) {
      const fs::path detail_file = options.detail_path / v.name;
      const RgbImage detail_frame = ReadImage(detail_file);
      const std::string wrong =
          CameraSizeMismatch("the detail frame", detail_frame.width, detail_frame.height, frame.width, frame.height);
      if (!wrong.empty()) throw FileError(detail_file, wrong);
      J = TransferDetail(J, detail_frame, options.detail_sigma);
    }
    EnsureDirectory((output_dir / v.name).parent_path());
    WriteImage(output_dir / v.name, J);
    double sum = 0;
    for (float t : render.transmission.data) sum += t;
    records.push_back({v.name, sum / double(render.transmission.data.size()), detail});
    if (progress) {
      char line[256];
      std::snprintf(line, sizeof line, "deveil [%zu/%zu] %s  mean transmission %.3f", k + 1, views.size(),
                    v.name.c_str(), records.back().mean_transmission);
      progress(line);
    }
  }
  nlohmann::json frames = nlohmann::json::array();
  for (const DeveilFrameRecord& r : records)
    frames.push_back({{"name", r.name}, {"mean_transmission", r.mean_transmission}, {"detail", r.detail}});
  const nlohmann::json summary{{"model_path", model_dir.string()},
                               {"Deveil.transmission_floor", options.transmission_floor},
                               {"Deveil.detail_path", options.detail_path.string()},
                               {"Deveil.detail_sigma", options.detail_sigma},
                               {"Deveil.detail_min_side", options.detail_min_side},
                               {"linearize", medium_options.linearize},
                               {"frames", frames}};
  WriteFileAtomic(output_dir / "deveil.json", summary.dump(2) + "\n");
  return records;
}

}  // namespace smokegs::splat
