#include "smokegs/splat/train_model.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>

#include "smokegs/io/error.h"

namespace smokegs::splat {

float Sigmoid(float x) { return 1.f / (1.f + std::exp(-x)); }
float InverseSigmoid(float y) { return std::log(y / (1.f - y)); }

GaussianParams GaussianModel::Params() const {
  GaussianParams p;
  p.count = size();
  p.means = means.data();
  p.log_scales = log_scales.data();
  p.quats = quats.data();
  p.opacity_logits = opacity_logits.data();
  p.sh = sh.data();
  p.sh_stride = sh_stride();
  return p;
}

void GaussianModel::Resize(size_t n) {
  means.resize(n * 3);
  log_scales.resize(n * 3);
  quats.resize(n * 4);
  opacity_logits.resize(n);
  sh.resize(n * sh_stride() * 3);
}

void GaussianModel::Check() const {
  const size_t n = size();
  if (max_sh_degree < 0 || max_sh_degree > 3) throw Error("Gaussian model: SH degree must be 0..3");
  if (active_sh_degree < 0 || active_sh_degree > max_sh_degree) {
    throw Error("Gaussian model: active SH degree " + std::to_string(active_sh_degree) + " exceeds the stored degree " +
                std::to_string(max_sh_degree));
  }
  if (means.size() != n * 3 || log_scales.size() != n * 3 || quats.size() != n * 4 ||
      sh.size() != n * sh_stride() * 3) {
    throw Error("Gaussian model: parameter arrays disagree in size");
  }
  if (!AllFinite()) throw Error("Gaussian model: a parameter is not finite");
}

namespace {
// Branch-free test of the exponent bits (all ones = Inf or NaN): it vectorises, unlike an
// early-exit std::isfinite loop (5-8x slower on 59M floats); the trainer runs it every step.
bool ArrayFinite(const std::vector<float>& v) {
  uint32_t bad = 0;
  for (const float x : v) {
    uint32_t bits;
    std::memcpy(&bits, &x, sizeof bits);
    bad |= uint32_t((bits & 0x7f800000u) == 0x7f800000u);
  }
  return bad == 0;
}
}  // namespace

bool GaussianModel::AllFinite() const {
  return ArrayFinite(means) && ArrayFinite(log_scales) && ArrayFinite(quats) && ArrayFinite(opacity_logits) &&
         ArrayFinite(sh);
}

namespace {
template <typename T>
void AppendRow(std::vector<T>& dst, const std::vector<T>& src, size_t i, size_t width) {
  dst.insert(dst.end(), src.begin() + i * width, src.begin() + (i + 1) * width);
}
}  // namespace

void GaussianModel::Compact(const std::vector<uint8_t>& keep) {
  const size_t stride = size_t(sh_stride()) * 3;
  CompactRows(means, keep, 3);
  CompactRows(log_scales, keep, 3);
  CompactRows(quats, keep, 4);
  CompactRows(opacity_logits, keep, 1);
  CompactRows(sh, keep, stride);
}

void GaussianModel::AppendFrom(const GaussianModel& from, size_t src) {
  AppendRow(means, from.means, src, 3);
  AppendRow(log_scales, from.log_scales, src, 3);
  AppendRow(quats, from.quats, src, 4);
  AppendRow(opacity_logits, from.opacity_logits, src, 1);
  AppendRow(sh, from.sh, src, size_t(sh_stride()) * 3);
}

GaussianModel ModelFromPoints(const std::vector<float>& xyz, const std::vector<float>& rgb,
                              const std::vector<float>& neighbour_distance, int max_sh_degree) {
  const size_t n = xyz.size() / 3;
  if (xyz.size() != n * 3 || rgb.size() != n * 3 || neighbour_distance.size() != n) {
    throw Error("ModelFromPoints: xyz, rgb and neighbour distances disagree in size");
  }
  GaussianModel m;
  m.max_sh_degree = max_sh_degree;
  m.active_sh_degree = 0;
  m.Resize(n);
  std::fill(m.sh.begin(), m.sh.end(), 0.f);
  const size_t stride = m.sh_stride();
  const float logit = InverseSigmoid(0.1f);
  for (size_t i = 0; i < n; ++i) {
    const float s = std::log(std::max(neighbour_distance[i], 1e-7f));
    for (int c = 0; c < 3; ++c) {
      m.means[i * 3 + c] = xyz[i * 3 + c];
      m.log_scales[i * 3 + c] = s;
      m.sh[i * stride * 3 + c] = (rgb[i * 3 + c] - 0.5f) / kShC0;
    }
    m.quats[i * 4 + 0] = 1.f;
    m.quats[i * 4 + 1] = m.quats[i * 4 + 2] = m.quats[i * 4 + 3] = 0.f;
    m.opacity_logits[i] = logit;
  }
  return m;
}

std::vector<float> MeanNeighbourDistanceBruteForce(const std::vector<float>& xyz, int k) {
  const size_t n = xyz.size() / 3;
  std::vector<float> out(n, 0.f);
  std::vector<double> d2;
  for (size_t i = 0; i < n; ++i) {
    d2.clear();
    for (size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      double s = 0;
      for (int c = 0; c < 3; ++c) {
        const double d = double(xyz[i * 3 + c]) - xyz[j * 3 + c];
        s += d * d;
      }
      d2.push_back(s);
    }
    const size_t kk = std::min<size_t>(k, d2.size());
    if (kk == 0) continue;
    std::partial_sort(d2.begin(), d2.begin() + kk, d2.end());
    double mean = 0;
    for (size_t j = 0; j < kk; ++j) mean += d2[j];
    out[i] = static_cast<float>(std::sqrt(mean / kk));
  }
  return out;
}

GaussianModel RandomModel(size_t count, const float lo[3], const float hi[3], int max_sh_degree, uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto uniform = [&rng]() { return float((rng() >> 11) * (1.0 / 9007199254740992.0)); };
  std::vector<float> xyz(count * 3), rgb(count * 3);
  for (size_t i = 0; i < count; ++i) {
    for (int c = 0; c < 3; ++c) {
      xyz[i * 3 + c] = lo[c] + (hi[c] - lo[c]) * uniform();
      rgb[i * 3 + c] = uniform();
    }
  }
  double volume = 1;
  for (int c = 0; c < 3; ++c) volume *= std::max(1e-6f, hi[c] - lo[c]);
  const float spacing = static_cast<float>(std::cbrt(volume / std::max<size_t>(count, 1)));
  return ModelFromPoints(xyz, rgb, std::vector<float>(count, spacing), max_sh_degree);
}

}  // namespace smokegs::splat
