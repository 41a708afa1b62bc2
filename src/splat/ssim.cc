#include "smokegs/splat/ssim.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "src/splat/internal.h"

namespace smokegs::splat {
namespace {

constexpr int kRadius = 5;
constexpr int kTaps = 2 * kRadius + 1;  // VerticalTaps spells the 11 out
constexpr float kC1 = 0.01f * 0.01f;
constexpr float kC2 = 0.03f * 0.03f;
// Output rows per task. A task blurs its rows plus a 2 * kRadius halo horizontally, so
// taller bands waste less; 64 rows still give 3 * 19 tasks at 1200 rows (and 15 at 300).
constexpr int kBandRows = 64;

struct Window {
  float w[kTaps];
  Window() {
    double sum = 0, tmp[kTaps];
    for (int i = -kRadius; i <= kRadius; ++i) sum += tmp[i + kRadius] = std::exp(-(i * i) / (2.0 * 1.5 * 1.5));
    for (int i = 0; i < kTaps; ++i) w[i] = static_cast<float>(tmp[i] / sum);
  }
};
const Window& GetWindow() {
  static const Window window;
  return window;
}

// The separable zero-padded blur of K quantities of one channel, streamed over a band of
// rows: each image row is blurred horizontally once into a ring of the last kTaps rows,
// and each output row is the vertical sum over the ring. Everything a band touches stays
// in cache (K * kTaps rows), where blurring whole planes streamed 15 image-sized planes
// through memory twice per pass. The kernel is symmetric, so the blur is self-adjoint
// (the backward uses it too). The order of the floating-point operations is fixed (taps
// ascending), whatever the band or thread count.
//
// `row_source(y, k, padded)` writes quantity k of image row y into padded[kRadius ..
// kRadius + width) (the kRadius floats either side stay zero).
template <int K>
class BandBlur {
 public:
  // `scratch`: reused between bands (a thread's own), resized here.
  BandBlur(int width, int height, std::vector<float>& scratch) : width_(width), height_(height) {
    const size_t ring = size_t(K) * kTaps * width, padded = size_t(K) * (width + 2 * kRadius);
    scratch.resize(ring + padded);
    ring_ = scratch.data();
    padded_ = ring_ + ring;
    std::fill(padded_, padded_ + padded, 0.f);
  }

  // Makes rows [y - kRadius, y + kRadius] (those inside the image) available, then writes
  // the blurred row y of quantity k into out[k][0 .. width).
  template <typename RowSource>
  void Row(int y, RowSource&& row_source, float* const (&out)[K]) {
    const int need = std::min(height_ - 1, y + kRadius);
    if (next_ < y - kRadius) next_ = std::max(0, y - kRadius);
    for (; next_ <= need; ++next_) BlurRowHorizontally(next_, row_source);
    const float* w = GetWindow().w;
    const int k0 = std::max(-kRadius, -y), k1 = std::min(kRadius, height_ - 1 - y);
    for (int q = 0; q < K; ++q) {
      float* d = out[q];
      if (k1 - k0 + 1 == kTaps) {  // interior row: all taps, summed in registers
        VerticalTaps(q, y, d);
        continue;
      }
      // Within kRadius of the top or bottom: the taps outside the image are zero.
      const float* r0 = RingRow(q, y + k0);
      const float w0 = w[k0 + kRadius];
      for (int x = 0; x < width_; ++x) d[x] = w0 * r0[x];
      for (int k = k0 + 1; k <= k1; ++k) {
        const float wk = w[k + kRadius];
        const float* r = RingRow(q, y + k);
        for (int x = 0; x < width_; ++x) d[x] += wk * r[x];
      }
    }
  }

 private:
  float* RingRow(int q, int y) { return ring_ + (size_t(q) * kTaps + y % kTaps) * width_; }

  // t[x] = sum_k w[k] p[x + k], taps ascending, the sum kept in a register (a tap-outer
  // loop would load and store the row once per tap). Starting from 0 pins the FMA
  // contraction to (sum + w p) at every tap, so the result is bit-identical to the
  // tap-outer loops the trainer used before (tested against them while writing this).
  void HorizontalTaps(const float* __restrict p, float* __restrict t) const {
    float w[kTaps];
    std::copy_n(GetWindow().w, kTaps, w);
    for (int x = 0; x < width_; ++x) {
      float acc = 0.f;  // 0 + w0 p0 first: every product is contracted into the running sum
#pragma GCC unroll 16
      for (int k = 0; k < kTaps; ++k) acc += w[k] * p[x + k];
      t[x] = acc;
    }
  }

  // d[x] = sum_k w[k] ring[y - kRadius + k][x] for a row with all its taps in the image.
  void VerticalTaps(int q, int y, float* __restrict d) {
    float w[kTaps];
    std::copy_n(GetWindow().w, kTaps, w);
    const float* __restrict r0 = RingRow(q, y - 5);
    const float* __restrict r1 = RingRow(q, y - 4);
    const float* __restrict r2 = RingRow(q, y - 3);
    const float* __restrict r3 = RingRow(q, y - 2);
    const float* __restrict r4 = RingRow(q, y - 1);
    const float* __restrict r5 = RingRow(q, y);
    const float* __restrict r6 = RingRow(q, y + 1);
    const float* __restrict r7 = RingRow(q, y + 2);
    const float* __restrict r8 = RingRow(q, y + 3);
    const float* __restrict r9 = RingRow(q, y + 4);
    const float* __restrict r10 = RingRow(q, y + 5);
    for (int x = 0; x < width_; ++x) {
      float acc = 0.f;
      acc += w[0] * r0[x];
      acc += w[1] * r1[x];
      acc += w[2] * r2[x];
      acc += w[3] * r3[x];
      acc += w[4] * r4[x];
      acc += w[5] * r5[x];
      acc += w[6] * r6[x];
      acc += w[7] * r7[x];
      acc += w[8] * r8[x];
      acc += w[9] * r9[x];
      acc += w[10] * r10[x];
      d[x] = acc;
    }
  }

  template <typename RowSource>
  void BlurRowHorizontally(int y, RowSource& row_source) {
    const size_t stride = size_t(width_) + 2 * kRadius;
    for (int q = 0; q < K; ++q) {
      float* p = padded_ + q * stride;
      row_source(y, q, p + kRadius);
      HorizontalTaps(p, RingRow(q, y));
    }
  }

  int width_, height_;
  int next_ = 0;             // the next image row to blur horizontally
  float* ring_ = nullptr;    // [K][kTaps][width]: horizontally blurred rows, row y in slot y % kTaps
  float* padded_ = nullptr;  // [K][kRadius + width + kRadius]
};

// Runs body(channel, y0, y1) over every (channel, band of rows) in parallel.
template <typename Body>
void ForEachChannelBand(int height, const Body& body) {
  const int bands = (height + kBandRows - 1) / kBandRows;
  tbb::parallel_for(0, 3 * bands, [&](int task) {
    const int c = task / bands, y0 = (task % bands) * kBandRows;
    body(c, y0, std::min(height, y0 + kBandRows));
  });
}

// One row of the SSIM map from its blurred moments, and (d_mu non-null) its partial
// derivatives; kWeighted: both times the pixel's weight (a template, so the unweighted loop
// stays as it was).
template <bool kWeighted>
void SsimRow(const float* mx, const float* my, const float* exx, const float* eyy, const float* exy, const float* w_row,
             int width, float* ssim_row, float* d_mu, float* d_xx, float* d_xy) {
  for (int i = 0; i < width; ++i) {
    const float ux = mx[i], uy = my[i];
    const float sx = exx[i] - ux * ux, sy = eyy[i] - uy * uy, sxy = exy[i] - ux * uy;
    const float A = 2.f * ux * uy + kC1, B = 2.f * sxy + kC2;
    const float C = ux * ux + uy * uy + kC1, D = sx + sy + kC2;
    const float CD = C * D;
    const float s = (A * B) / CD;
    float w = 1.f;
    if constexpr (kWeighted) w = w_row[i];
    ssim_row[i] = kWeighted ? w * s : s;
    if (d_mu) {
      const float ds_dux = (2.f * uy * B) / CD - s * 2.f * ux / C;
      const float ds_dsx = -s / D;
      const float ds_dsxy = 2.f * A / CD;
      const float g_mu = ds_dux - 2.f * ux * ds_dsx - uy * ds_dsxy;
      d_mu[i] = kWeighted ? w * g_mu : g_mu;
      d_xx[i] = kWeighted ? w * ds_dsx : ds_dsx;
      d_xy[i] = kWeighted ? w * ds_dsxy : ds_dsxy;
    }
  }
}

}  // namespace

double Ssim(const float* x, const float* y, int width, int height, SsimWorkspace& ws, float* d_x, float grad_scale,
            const float* weights) {
  const size_t plane = size_t(width) * height;
  const size_t n = plane * 3;  // values per image
  const bool backward = d_x != nullptr;
  // Backward: dS/dmu_x (total), dS/dE[x^2], dS/dE[xy] per pixel, [3 maps][3 channels][H][W].
  if (backward) ws.planes.resize(3 * n);
  std::vector<double>& row_sums = ws.row_sums;
  row_sums.assign(size_t(3) * height, 0.0);

  ForEachChannelBand(height, [&](int c, int y0, int y1) {
    // x, y, x^2, y^2, xy of channel c, blurred: the local means.
    thread_local std::vector<float> rows, scratch;
    rows.resize(size_t(6) * width);
    float* const out[5] = {rows.data(), rows.data() + width, rows.data() + 2 * width, rows.data() + 3 * width,
                           rows.data() + 4 * width};
    float* ssim_row = rows.data() + 5 * width;
    BandBlur<5> blur(width, height, scratch);
    auto source = [&](int yy, int q, float* dst) {
      const float* a = x + size_t(yy) * width * 3 + c;
      const float* b = y + size_t(yy) * width * 3 + c;
      switch (q) {
        case 0:
          for (int i = 0; i < width; ++i) dst[i] = a[3 * i];
          break;
        case 1:
          for (int i = 0; i < width; ++i) dst[i] = b[3 * i];
          break;
        case 2:
          for (int i = 0; i < width; ++i) dst[i] = a[3 * i] * a[3 * i];
          break;
        case 3:
          for (int i = 0; i < width; ++i) dst[i] = b[3 * i] * b[3 * i];
          break;
        default:
          for (int i = 0; i < width; ++i) dst[i] = a[3 * i] * b[3 * i];
          break;
      }
    };
    for (int yy = y0; yy < y1; ++yy) {
      blur.Row(yy, source, out);
      const float *mx = out[0], *my = out[1], *exx = out[2], *eyy = out[3], *exy = out[4];
      const size_t base = c * plane + size_t(yy) * width;
      float* d_mu = backward ? ws.planes.data() + base : nullptr;
      float* d_xx = backward ? ws.planes.data() + n + base : nullptr;
      float* d_xy = backward ? ws.planes.data() + 2 * n + base : nullptr;
      if (weights) {
        SsimRow<true>(mx, my, exx, eyy, exy, weights + size_t(yy) * width, width, ssim_row, d_mu, d_xx, d_xy);
      } else {
        SsimRow<false>(mx, my, exx, eyy, exy, nullptr, width, ssim_row, d_mu, d_xx, d_xy);
      }
      // Row sums in a fixed order keep the result independent of the thread count.
      double lanes[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      int i = 0;
      for (; i + 8 <= width; i += 8) {
        for (int l = 0; l < 8; ++l) lanes[l] += ssim_row[i + l];
      }
      for (; i < width; ++i) lanes[0] += ssim_row[i];
      row_sums[size_t(c) * height + yy] = internal::SumLanes(lanes);
    }
  });
  double total = 0;
  for (double r : row_sums) total += r;
  const double mean = total / double(n);
  if (!backward) return mean;

  // d/dx = blur(dS/dmu) + 2 x blur(dS/dE[x^2]) + y blur(dS/dE[xy]) (the blur is self-adjoint).
  const float g = grad_scale / float(n);
  ForEachChannelBand(height, [&](int c, int y0, int y1) {
    thread_local std::vector<float> rows, scratch;
    rows.resize(size_t(3) * width);
    float* const out[3] = {rows.data(), rows.data() + width, rows.data() + 2 * width};
    BandBlur<3> blur(width, height, scratch);
    auto source = [&](int yy, int q, float* dst) {
      const float* src = ws.planes.data() + q * n + c * plane + size_t(yy) * width;
      std::copy(src, src + width, dst);
    };
    for (int yy = y0; yy < y1; ++yy) {
      blur.Row(yy, source, out);
      const size_t row = size_t(yy) * width * 3 + c;
      const float* a = x + row;
      const float* b = y + row;
      float* d = d_x + row;
      for (int i = 0; i < width; ++i) d[3 * i] += g * (out[0][i] + 2.f * a[3 * i] * out[1][i] + b[3 * i] * out[2][i]);
    }
  });
  return mean;
}

}  // namespace smokegs::splat
