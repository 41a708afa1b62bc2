#include "smokegs/splat/train_resolution.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "smokegs/io/error.h"
#include "smokegs/io/options.h"
#include "smokegs/splat/train_trainer.h"

namespace smokegs::splat {
namespace {

constexpr const char* kOption = "--Train.resolution_schedule";

bool StageFits(const ResolutionStage& stage, int min_side, int width, int height) {
  return std::min(width, height) / stage.factor >= min_side;
}

// Box filter of an interleaved [h][w][channels] image over factor x factor blocks.
std::vector<float> BoxDownscale(const std::vector<float>& data, int width, int channels, int factor, int out_w,
                                int out_h) {
  std::vector<float> out(size_t(out_w) * out_h * channels, 0.f);
  const float inv = 1.f / float(factor * factor);
  for (int y = 0; y < out_h; ++y) {
    float* row = &out[size_t(y) * out_w * channels];
    for (int dy = 0; dy < factor; ++dy) {
      const float* src = &data[(size_t(y) * factor + dy) * width * channels];
      for (int x = 0; x < out_w; ++x) {
        for (int dx = 0; dx < factor; ++dx) {
          const float* p = src + (size_t(x) * factor + dx) * channels;
          for (int c = 0; c < channels; ++c) row[size_t(x) * channels + c] += p[c];
        }
      }
    }
    for (size_t i = 0; i < size_t(out_w) * channels; ++i) row[i] *= inv;
  }
  return out;
}

RgbImage DownscaleRgb(const RgbImage& image, int factor) {
  if (image.empty()) return {};
  RgbImage out;
  out.width = image.width / factor;
  out.height = image.height / factor;
  out.data = BoxDownscale(image.data, image.width, 3, factor, out.width, out.height);
  return out;
}

// Box mean of a dense one-channel map (loss weights).
FloatImage DownscaleMean(const FloatImage& map, int factor) {
  if (map.empty()) return {};
  FloatImage out(map.width / factor, map.height / factor, 0.f);
  out.data = BoxDownscale(map.data, map.width, 1, factor, out.width, out.height);
  return out;
}

// Mean of the valid depths of each block (a sparse map keeps every block that has a point).
FloatImage DownscaleDepth(const FloatImage& depth, int factor) {
  if (depth.empty()) return {};
  FloatImage out(depth.width / factor, depth.height / factor, 0.f);
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      double sum = 0;
      int valid = 0;
      for (int dy = 0; dy < factor; ++dy) {
        for (int dx = 0; dx < factor; ++dx) {
          const float d = depth.at(x * factor + dx, y * factor + dy);
          if (d > 0 && std::isfinite(d)) {
            sum += d;
            ++valid;
          }
        }
      }
      if (valid > 0) out.at(x, y) = float(sum / valid);
    }
  }
  return out;
}

}  // namespace

void ResolutionSchedule::Check() const {
  if (min_side < 1) throw Error("--Train.coarse_min_side must be >= 1");
  float previous = 0;
  int previous_factor = 0;
  for (const ResolutionStage& s : stages) {
    if (s.factor < 2) throw Error(std::string(kOption) + ": a stage's factor must be >= 2");
    if (!(s.until > previous && s.until <= 1)) {
      throw Error(std::string(kOption) + ": stage ends must increase within (0, 1]");
    }
    if (previous_factor > 0 && s.factor >= previous_factor) {
      throw Error(std::string(kOption) + ": factors must decrease (coarsest stage first)");
    }
    previous = s.until;
    previous_factor = s.factor;
  }
}

std::vector<ResolutionStage> ParseResolutionStages(const std::string& text) {
  std::vector<ResolutionStage> stages;
  if (text.empty() || text == "full") return stages;
  for (const std::string& item : SplitList(text)) {
    ResolutionStage s;
    char tail = 0;
    if (std::sscanf(item.c_str(), "%d:%f%c", &s.factor, &s.until, &tail) != 2) {
      throw Error(std::string(kOption) + ": '" + item + "' is not factor:until (e.g. 4:0.3)");
    }
    stages.push_back(s);
  }
  ResolutionSchedule{stages}.Check();
  return stages;
}

std::string FormatResolutionStages(const std::vector<ResolutionStage>& stages) {
  if (stages.empty()) return "full";
  std::string out;
  for (const ResolutionStage& s : stages) {
    char item[48];
    std::snprintf(item, sizeof item, "%s%d:%g", out.empty() ? "" : ",", s.factor, s.until);
    out += item;
  }
  return out;
}

int DownscaleFactorAt(const ResolutionSchedule& schedule, int iteration, int iterations, int width, int height) {
  for (const ResolutionStage& s : schedule.stages) {
    // Stage k covers the 1-based iterations with iteration <= until * iterations.
    if (double(iteration) > double(s.until) * iterations) continue;
    if (StageFits(s, schedule.min_side, width, height)) return s.factor;
  }
  return 1;
}

std::vector<int> UsedDownscaleFactors(const ResolutionSchedule& schedule, int width, int height) {
  std::vector<int> factors;
  for (const ResolutionStage& s : schedule.stages) {
    if (StageFits(s, schedule.min_side, width, height)) factors.push_back(s.factor);
  }
  return factors;
}

Camera DownscaleCamera(const Camera& camera, int factor) {
  Camera c = camera;
  c.width = camera.width / factor;
  c.height = camera.height / factor;
  const float inv = 1.f / float(factor);
  c.fx *= inv;
  c.fy *= inv;
  c.cx *= inv;
  c.cy *= inv;
  return c;
}

TrainView DownscaleTrainView(const TrainView& view, int factor) {
  TrainView out;
  out.name = view.name;
  out.camera = DownscaleCamera(view.camera, factor);
  out.image = DownscaleRgb(view.image, factor);
  out.pseudo_clean = DownscaleRgb(view.pseudo_clean, factor);
  out.depth_prior = DownscaleDepth(view.depth_prior, factor);
  out.sparse_depth = DownscaleDepth(view.sparse_depth, factor);
  out.loss_weight = DownscaleMean(view.loss_weight, factor);
  return out;
}

}  // namespace smokegs::splat
