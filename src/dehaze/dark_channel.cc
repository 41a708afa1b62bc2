#include "smokegs/dehaze/dark_channel.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <vector>

#include "smokegs/io/error.h"
#include "smokegs/io/options.h"

namespace smokegs::dehaze {

namespace {

// Below this an airlight channel would make I / A blow up; only reached by (nearly)
// black frames or frames with an empty colour channel.
constexpr float kMinAirlight = 1.f / 1024.f;

template <typename T>
std::string Text(T value) {
  std::ostringstream s;
  s << value;
  return s.str();
}

void CheckRgb(const RgbImage& image, const char* what) {
  if (image.width <= 0 || image.height <= 0 || image.data.size() != image.num_pixels() * 3) {
    throw Error(std::string(what) + ": empty or malformed image (" + Text(image.width) + "x" + Text(image.height) +
                ")");
  }
}

void CheckSameSize(const RgbImage& image, const FloatImage& map, const char* what) {
  if (map.width != image.width || map.height != image.height || map.data.size() != image.num_pixels()) {
    throw Error(std::string(what) + ": map is " + Text(map.width) + "x" + Text(map.height) + " but the image is " +
                Text(image.width) + "x" + Text(image.height));
  }
}

}  // namespace

const EnumTable<AirlightMethod>& AirlightMethods() {
  static const EnumTable<AirlightMethod> table = {{AirlightMethod::kBrightest, "brightest"},
                                                  {AirlightMethod::kMean, "mean"}};
  return table;
}

const EnumTable<AirlightScope>& AirlightScopes() {
  static const EnumTable<AirlightScope> table = {{AirlightScope::kFrame, "frame"},
                                                 {AirlightScope::kScene, "scene"},
                                                 {AirlightScope::kHazeLines, "haze_lines"},
                                                 {AirlightScope::kAuto, "auto"}};
  return table;
}

std::optional<Airlight> ParseAirlight(const std::string& text, const std::string& option) {
  if (text.empty()) return std::nullopt;
  float rgb[3];
  ParseColorOption(option, text, rgb);
  for (float v : rgb) {
    if (!(v > 0.f && v <= 2.f)) {
      throw Error("--" + option + " must be three numbers R,G,B in (0, 2], got '" + text + "'");
    }
  }
  return Airlight{rgb[0], rgb[1], rgb[2]};
}

void DehazeOptions::Check() const {
  auto fail = [](const std::string& name, const std::string& what) { throw Error("Dehaze." + name + " " + what); };
  if (patch_size < 1 || patch_size > 4001) {
    fail("patch_size", "must be in [1, 4001], got " + Text(patch_size));
  }
  if (!(omega > 0.0 && omega <= 1.0)) fail("omega", "must be in (0, 1], got " + Text(omega));
  if (!(airlight_fraction > 0.0 && airlight_fraction <= 1.0)) {
    fail("airlight_fraction", "must be in (0, 1], got " + Text(airlight_fraction));
  }
  if (!(airlight_clip > 0.0 && airlight_clip <= 1.0)) {
    fail("airlight_clip", "must be in (0, 1] (1 = keep every pixel), got " + Text(airlight_clip));
  }
  if (guided_radius < 0 || guided_radius > 4000) {
    fail("guided_radius", "must be in [0, 4000], got " + Text(guided_radius));
  }
  if (guided_window < 0 || guided_window > 8001) {
    fail("guided_window", "must be 0 (use guided_radius) or in [1, 8001], got " + Text(guided_window));
  }
  if (!(guided_eps > 0.0) || !std::isfinite(guided_eps)) {
    fail("guided_eps", "must be > 0, got " + Text(guided_eps));
  }
  if (!(t_min > 0.0 && t_min <= 1.0)) fail("t_min", "must be in (0, 1], got " + Text(t_min));
  if (!(gamma > 0.0) || !std::isfinite(gamma)) fail("gamma", "must be > 0, got " + Text(gamma));
  if (!(linearize >= 1.0 && linearize <= 4.0)) {
    fail("linearize", "must be in [1, 4] (1: encoded values as they are, 2.2: sRGB-like), got " + Text(linearize));
  }
  if (airlight) {
    for (float v : *airlight) {
      if (!(v > 0.f && v <= 2.f)) fail("airlight", "channels must be in (0, 2], got " + Text(v));
    }
  }
}

namespace {

void MinOverChannelsInto(const RgbImage& image, const Airlight& scale, FloatImage* out_image) {
  CheckRgb(image, "MinOverChannels");
  Reshape(out_image, image.width, image.height);
  const float* in = image.data.data();
  float* o = out_image->data.data();
  const size_t n = image.num_pixels();
  if (scale[0] == 1.f && scale[1] == 1.f && scale[2] == 1.f) {
    for (size_t i = 0; i < n; ++i) {
      o[i] = std::min(std::min(in[3 * i], in[3 * i + 1]), in[3 * i + 2]);
    }
  } else {
    // Divide (not multiply by a reciprocal) so I == A gives exactly 1, as in the reference.
    const float s0 = scale[0], s1 = scale[1], s2 = scale[2];
    for (size_t i = 0; i < n; ++i) {
      o[i] = std::min(std::min(in[3 * i] / s0, in[3 * i + 1] / s1), in[3 * i + 2] / s2);
    }
  }
}

void DarkChannelInto(const RgbImage& image, int patch_size, FloatImage* dark) {
  MinOverChannelsInto(image, {1.f, 1.f, 1.f}, dark);
  MinFilterInPlace(dark, AnchoredWindow(patch_size));
}

void EstimateTransmissionInto(const RgbImage& image, const Airlight& airlight, const DehazeOptions& options,
                              FloatImage* t) {
  Airlight scale = airlight;
  for (float& a : scale) {
    if (!std::isfinite(a)) throw Error("EstimateTransmission: airlight is not finite");
    a = std::max(a, kMinAirlight);
  }
  MinOverChannelsInto(image, scale, t);
  MinFilterInPlace(t, options.PatchWindow());
  const float omega = float(options.omega);
  for (float& v : t->data) v = 1.f - omega * v;
}

void GreyInto(const RgbImage& image, FloatImage* grey) {
  CheckRgb(image, "GreyFromRgb");
  Reshape(grey, image.width, image.height);
  const float* in = image.data.data();
  float* g = grey->data.data();
  const size_t n = image.num_pixels();
  for (size_t i = 0; i < n; ++i) {
    g[i] = 0.299f * in[3 * i] + 0.587f * in[3 * i + 1] + 0.114f * in[3 * i + 2];
  }
}

}  // namespace

FloatImage MinOverChannels(const RgbImage& image, const Airlight& scale) {
  FloatImage out;
  MinOverChannelsInto(image, scale, &out);
  return out;
}

FloatImage DarkChannel(const RgbImage& image, int patch_size) {
  FloatImage dark;
  DarkChannelInto(image, patch_size, &dark);
  return dark;
}

Airlight EstimateAirlight(const RgbImage& image, const FloatImage& dark, const DehazeOptions& options) {
  CheckRgb(image, "EstimateAirlight");
  CheckSameSize(image, dark, "EstimateAirlight");
  options.Check();
  const size_t total = image.num_pixels();
  size_t count = size_t(std::floor(double(total) * options.airlight_fraction + 1e-9));
  count = std::clamp<size_t>(count, 1, total);

  // The `count` pixels of highest dark channel, ties by lower index. A histogram finds
  // the threshold bin in one pass so only that bin's ties need sorting (a full
  // nth_element over all pixels would cost more than the rest of the pipeline's steps).
  const float* d = dark.data.data();
  std::vector<float> unclipped;  // dark with the clipped pixels sent to the bottom
  if (options.airlight_clip < 1.0) {
    // Clipped: the patch (dark channel) or the pixel itself (its darkest channel: the rim
    // of a window, whose patch reaches outside it) at or above the clip level.
    const float clip = float(options.airlight_clip);
    const float* px = image.data.data();
    unclipped.assign(d, d + total);
    size_t kept = 0;
    for (size_t i = 0; i < total; ++i) {
      const float own = std::min({px[3 * i], px[3 * i + 1], px[3 * i + 2]});
      if (unclipped[i] >= clip || own >= clip)
        unclipped[i] = -1.f;  // below every real value
      else
        ++kept;
    }
    if (kept > 0) {
      count = std::min(count, kept);
      d = unclipped.data();
    }
  }
  float lo = d[0], hi = d[0];
  for (size_t i = 1; i < total; ++i) {
    lo = std::min(lo, d[i]);
    hi = std::max(hi, d[i]);
  }
  std::vector<uint32_t> candidates;
  if (hi > lo) {
    constexpr int kBins = 4096;
    const double scale = kBins / (double(hi) - double(lo));
    auto bin_of = [&](float v) { return std::min(kBins - 1, int((double(v) - lo) * scale)); };
    std::vector<size_t> histogram(kBins, 0);
    for (size_t i = 0; i < total; ++i) ++histogram[bin_of(d[i])];
    int threshold_bin = kBins - 1;
    size_t above = histogram[threshold_bin];
    while (above < count && threshold_bin > 0) above += histogram[--threshold_bin];
    candidates.reserve(above);
    for (size_t i = 0; i < total; ++i) {
      if (bin_of(d[i]) >= threshold_bin) candidates.push_back(uint32_t(i));
    }
  } else {
    candidates.resize(total);
    for (size_t i = 0; i < total; ++i) candidates[i] = uint32_t(i);
  }
  auto higher = [&](uint32_t a, uint32_t b) { return d[a] > d[b] || (d[a] == d[b] && a < b); };
  if (candidates.size() > count) {
    std::nth_element(candidates.begin(), candidates.begin() + (count - 1), candidates.end(), higher);
    candidates.resize(count);
  }

  Airlight airlight{};
  const float* px = image.data.data();
  if (options.airlight_method == AirlightMethod::kMean) {
    double sum[3] = {0, 0, 0};
    for (uint32_t i : candidates) {
      for (int c = 0; c < 3; ++c) sum[c] += px[3 * size_t(i) + c];
    }
    for (int c = 0; c < 3; ++c) airlight[c] = float(sum[c] / double(candidates.size()));
  } else {  // "brightest"
    uint32_t best = candidates[0];
    double best_intensity = -1.0;
    for (uint32_t i : candidates) {
      const double intensity = double(px[3 * size_t(i)]) + px[3 * size_t(i) + 1] + px[3 * size_t(i) + 2];
      if (intensity > best_intensity || (intensity == best_intensity && i < best)) {
        best_intensity = intensity;
        best = i;
      }
    }
    for (int c = 0; c < 3; ++c) airlight[c] = px[3 * size_t(best) + c];
  }
  for (float& a : airlight) a = std::max(a, kMinAirlight);
  return airlight;
}

FloatImage EstimateTransmission(const RgbImage& image, const Airlight& airlight, const DehazeOptions& options) {
  CheckRgb(image, "EstimateTransmission");
  options.Check();
  FloatImage t;
  EstimateTransmissionInto(image, airlight, options, &t);
  return t;
}

FloatImage GreyFromRgb(const RgbImage& image) {
  FloatImage grey;
  GreyInto(image, &grey);
  return grey;
}

FloatImage RefineTransmission(const RgbImage& image, const FloatImage& raw_transmission, const DehazeOptions& options) {
  CheckRgb(image, "RefineTransmission");
  CheckSameSize(image, raw_transmission, "RefineTransmission");
  options.Check();
  return GuidedFilter(GreyFromRgb(image), raw_transmission, options.GuidedWindow(), options.guided_eps);
}

namespace {

// The recovery loop with the gamma curve as a compile-time choice, so the common cases
// (off, sqrt) vectorise.
template <typename Curve>
void RecoverLoop(const float* in, float* out, float* t, size_t n, const Airlight& A, float tm, Curve curve) {
  const float a0 = A[0], a1 = A[1], a2 = A[2];
  for (size_t i = 0; i < n; ++i) {
    const float ti = std::max(t[i], tm);
    t[i] = ti;
    const float inv = 1.f / ti;
    out[3 * i] = curve(std::clamp((in[3 * i] - a0) * inv + a0, 0.f, 1.f));
    out[3 * i + 1] = curve(std::clamp((in[3 * i + 1] - a1) * inv + a1, 0.f, 1.f));
    out[3 * i + 2] = curve(std::clamp((in[3 * i + 2] - a2) * inv + a2, 0.f, 1.f));
  }
}

}  // namespace

namespace {

void RecoverRadianceInto(const RgbImage& image, FloatImage* t, const Airlight& airlight, double t_min, double gamma,
                         RgbImage* J_out) {
  CheckRgb(image, "RecoverRadiance");
  if (!t) throw Error("RecoverRadiance: no transmission map");
  CheckSameSize(image, *t, "RecoverRadiance");
  if (!(t_min > 0.0)) throw Error("RecoverRadiance: t_min must be > 0, got " + Text(t_min));
  if (!(gamma > 0.0)) throw Error("RecoverRadiance: gamma must be > 0, got " + Text(gamma));
  RgbImage& J = *J_out;
  J.width = image.width;
  J.height = image.height;
  J.data.resize(image.data.size());
  const float tm = float(t_min);
  const float* in = image.data.data();
  float* out = J.data.data();
  const size_t n = image.num_pixels();
  if (gamma == 1.0) {
    RecoverLoop(in, out, t->data.data(), n, airlight, tm, [](float v) { return v; });
  } else if (gamma == 0.5) {
    RecoverLoop(in, out, t->data.data(), n, airlight, tm, [](float v) { return std::sqrt(v); });
  } else {
    const float g = float(gamma);
    RecoverLoop(in, out, t->data.data(), n, airlight, tm, [g](float v) { return std::pow(v, g); });
  }
}

}  // namespace

RgbImage RecoverRadiance(const RgbImage& image, FloatImage* t, const Airlight& airlight, double t_min, double gamma) {
  RgbImage J;
  RecoverRadianceInto(image, t, airlight, t_min, gamma, &J);
  return J;
}

void ApplyGamma(RgbImage* image, double gamma) {
  if (!image) return;
  if (!(gamma > 0.0)) throw Error("ApplyGamma: gamma must be > 0, got " + Text(gamma));
  if (gamma == 1.0) return;
  if (gamma == 0.5) {
    for (float& v : image->data) v = std::sqrt(std::max(v, 0.f));
    return;
  }
  const float g = float(gamma);
  for (float& v : image->data) v = std::pow(std::max(v, 0.f), g);
}

DehazeResult Dehaze(const RgbImage& image, const DehazeOptions& options) {
  DehazeResult result;
  DehazeWorkspace workspace;
  DehazeInto(image, options, &result, &workspace);
  return result;
}

Airlight MedianAirlight(const std::vector<Airlight>& frames) {
  if (frames.empty()) throw Error("MedianAirlight: no frames");
  Airlight median{};
  std::vector<float> values(frames.size());
  for (int c = 0; c < 3; ++c) {
    for (size_t i = 0; i < frames.size(); ++i) values[i] = frames[i][c];
    std::sort(values.begin(), values.end());
    const size_t n = values.size();
    median[c] = n % 2 ? values[n / 2] : 0.5f * (values[n / 2 - 1] + values[n / 2]);
  }
  return median;
}

void DehazeInto(const RgbImage& image, const DehazeOptions& options, DehazeResult* result, DehazeWorkspace* ws,
                const Airlight* given_airlight) {
  if (!result || !ws) throw Error("DehazeInto: missing result or workspace");
  CheckRgb(image, "Dehaze");
  options.Check();
  for (float v : image.data) {
    if (!std::isfinite(v)) throw Error("Dehaze: input image contains NaN or Inf values");
  }
  const bool linear = options.linearize != 1.0;
  const float decode = float(options.linearize);
  const RgbImage& in = linear ? ws->linear : image;
  if (linear) {
    ws->linear.width = image.width;
    ws->linear.height = image.height;
    ws->linear.data.resize(image.data.size());
    for (size_t i = 0; i < image.data.size(); ++i) ws->linear.data[i] = std::pow(std::max(image.data[i], 0.f), decode);
  }
  Airlight airlight;
  if (given_airlight) {
    airlight = *given_airlight;
    if (linear) {
      for (float& a : airlight) a = std::pow(a, decode);
    }
  } else {
    DarkChannelInto(in, options.patch_size, &ws->dark);
    airlight = EstimateAirlight(in, ws->dark, options);
  }
  EstimateTransmissionInto(in, airlight, options, &ws->raw_transmission);
  GreyInto(in, &ws->grey);
  GuidedFilterInto(ws->grey, ws->raw_transmission, options.GuidedWindow(), options.guided_eps, &result->t, &ws->a,
                   &ws->b);
  RecoverRadianceInto(in, &result->t, airlight, options.t_min, options.gamma / options.linearize, &result->J);
  if (given_airlight) {
    result->A = *given_airlight;
  } else {
    result->A = airlight;
    if (linear) {
      for (float& a : result->A) a = std::pow(a, 1.f / decode);
    }
  }
}

}  // namespace smokegs::dehaze
