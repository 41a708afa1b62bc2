#include "smokegs/splat/ssim.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace smokegs::splat {
namespace {

constexpr int kRadius = 5;
constexpr float kC1 = 0.01f * 0.01f;
constexpr float kC2 = 0.03f * 0.03f;

struct Window {
  float w[2 * kRadius + 1];
  Window() {
    double sum = 0, tmp[2 * kRadius + 1];
    for (int i = -kRadius; i <= kRadius; ++i) sum += tmp[i + kRadius] = std::exp(-(i * i) / (2.0 * 1.5 * 1.5));
    for (int i = 0; i <= 2 * kRadius; ++i) w[i] = static_cast<float>(tmp[i] / sum);
  }
};
const Window& GetWindow() {
  static const Window window;
  return window;
}

// Separable zero-padded blur of `count` planes [count][H][W] (src -> dst, tmp scratch).
// The kernel is symmetric, so this operator is self-adjoint (used in the backward too).
// Both passes run tap-outer, pixel-inner so the inner loops vectorise.
void Blur(const float* src, float* dst, float* tmp, int count, int width, int height) {
  const float* w = GetWindow().w;
  const size_t plane = size_t(width) * height;
  tbb::parallel_for(0, count * height, [&](int row_id) {
    thread_local std::vector<float> padded;
    padded.assign(size_t(width) + 2 * kRadius, 0.f);
    const int p = row_id / height, yy = row_id % height;
    const float* s = src + p * plane + size_t(yy) * width;
    float* t = tmp + p * plane + size_t(yy) * width;
    std::copy(s, s + width, padded.begin() + kRadius);
    const float* q = padded.data();
    for (int x = 0; x < width; ++x) t[x] = w[0] * q[x];
    for (int k = 1; k <= 2 * kRadius; ++k) {
      const float wk = w[k];
      const float* r = q + k;
      for (int x = 0; x < width; ++x) t[x] += wk * r[x];
    }
  });
  tbb::parallel_for(0, count * height, [&](int row_id) {
    const int p = row_id / height, yy = row_id % height;
    const float* t = tmp + p * plane;
    float* d = dst + p * plane + size_t(yy) * width;
    const int k0 = std::max(-kRadius, -yy), k1 = std::min(kRadius, height - 1 - yy);
    for (int x = 0; x < width; ++x) d[x] = 0.f;
    for (int k = k0; k <= k1; ++k) {
      const float wk = w[k + kRadius];
      const float* r = t + size_t(yy + k) * width;
      for (int x = 0; x < width; ++x) d[x] += wk * r[x];
    }
  });
}

}  // namespace

double Ssim(const float* x, const float* y, int width, int height, SsimWorkspace& ws, float* d_x, float grad_scale) {
  const size_t plane = size_t(width) * height;
  const size_t n = plane * 3;  // values per image
  // Layout: in[5][3 planes] = x, y, xx, yy, xy; out[5]; tmp[5]; (backward reuses in/out)
  ws.planes.resize(n * 15);
  float* in = ws.planes.data();
  float* out = in + 5 * n;
  float* tmp = out + 5 * n;
  tbb::parallel_for(tbb::blocked_range<size_t>(0, plane, 4096), [&](const tbb::blocked_range<size_t>& range) {
    for (size_t p = range.begin(); p != range.end(); ++p) {
      for (int c = 0; c < 3; ++c) {
        const float a = x[p * 3 + c], b = y[p * 3 + c];
        const size_t q = c * plane + p;
        in[q] = a;
        in[n + q] = b;
        in[2 * n + q] = a * a;
        in[3 * n + q] = b * b;
        in[4 * n + q] = a * b;
      }
    }
  });
  Blur(in, out, tmp, 15, width, height);
  const float* mx = out;
  const float* my = out + n;
  const float* exx = out + 2 * n;
  const float* eyy = out + 3 * n;
  const float* exy = out + 4 * n;
  // Per-pixel SSIM and, for the backward, dS/dmu_x, dS/dE[x^2], dS/dE[xy] into in[0..2].
  const bool backward = d_x != nullptr;
  // Row sums in a fixed order keep the result independent of the thread count.
  std::vector<double>& row_sums = ws.row_sums;
  const size_t rows = size_t(3) * height;
  row_sums.assign(rows, 0.0);
  tbb::parallel_for(size_t(0), rows, [&](size_t row) {
    double row_total = 0;
    for (size_t q = row * width; q < (row + 1) * width; ++q) {
      const float ux = mx[q], uy = my[q];
      const float sx = exx[q] - ux * ux, sy = eyy[q] - uy * uy, sxy = exy[q] - ux * uy;
      const float A = 2.f * ux * uy + kC1, B = 2.f * sxy + kC2;
      const float C = ux * ux + uy * uy + kC1, D = sx + sy + kC2;
      const float CD = C * D;
      const float s = (A * B) / CD;
      row_total += s;
      if (backward) {
        const float ds_dux = (2.f * uy * B) / CD - s * 2.f * ux / C;
        const float ds_dsx = -s / D;
        const float ds_dsxy = 2.f * A / CD;
        in[q] = ds_dux - 2.f * ux * ds_dsx - uy * ds_dsxy;  // d/d mu_x (total)
        in[n + q] = ds_dsx;                                 // d/d E[x^2]
        in[2 * n + q] = ds_dsxy;                            // d/d E[xy]
      }
    }
    row_sums[row] = row_total;
  });
  double total = 0;
  for (double r : row_sums) total += r;
  const double mean = total / double(n);
  if (backward) {
    Blur(in, out, tmp, 9, width, height);
    const float g = grad_scale / float(n);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, plane, 4096), [&](const tbb::blocked_range<size_t>& range) {
      for (size_t p = range.begin(); p != range.end(); ++p) {
        for (int c = 0; c < 3; ++c) {
          const size_t q = c * plane + p;
          const float a = x[p * 3 + c], b = y[p * 3 + c];
          d_x[p * 3 + c] += g * (out[q] + 2.f * a * out[n + q] + b * out[2 * n + q]);
        }
      }
    });
  }
  return mean;
}

}  // namespace smokegs::splat
