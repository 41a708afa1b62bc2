#include "smokegs/dehaze/filters.h"

#include <algorithm>
#include <array>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/ximgproc.hpp>

#include "smokegs/io/error.h"

namespace smokegs::dehaze {

FilterWindow CenteredWindow(int radius) {
  if (radius < 0) throw Error("filter radius must be >= 0, got " + std::to_string(radius));
  return FilterWindow{radius, radius};
}

FilterWindow AnchoredWindow(int ksize) {
  if (ksize < 1) throw Error("filter window must be >= 1 pixel wide, got " + std::to_string(ksize));
  const int before = ksize / 2;
  return FilterWindow{before, ksize - 1 - before};
}

namespace {

void CheckWindow(const FilterWindow& window) {
  if (window.before < 0 || window.after < 0) {
    throw Error("filter window extents must be >= 0 (before " + std::to_string(window.before) + ", after " +
                std::to_string(window.after) + ")");
  }
}

void CheckImage(const FloatImage& image, const char* what) {
  if (image.width <= 0 || image.height <= 0 || image.data.size() != size_t(image.width) * image.height) {
    throw Error(std::string(what) + ": empty or malformed image (" + std::to_string(image.width) + "x" +
                std::to_string(image.height) + ")");
  }
}

// van Herk / Gil-Werman along one line of `n` values with stride 1. `g` and `h` are scratch
// of at least n + k - 1 values. The line is padded with +inf (pixels outside the image do
// not take part in the minimum).
void MinFilterLine(const float* in, float* out, int n, const FilterWindow& w, float* g, float* h) {
  const int k = w.size();
  const int padded = n + k - 1;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  auto value = [&](int i) {
    const int src = i - w.before;
    return (src >= 0 && src < n) ? in[src] : kInf;
  };
  for (int i = 0; i < padded; ++i) {
    const float v = value(i);
    g[i] = (i % k == 0) ? v : std::min(g[i - 1], v);
  }
  for (int i = padded - 1; i >= 0; --i) {
    const float v = value(i);
    h[i] = (i % k == k - 1 || i == padded - 1) ? v : std::min(h[i + 1], v);
  }
  for (int x = 0; x < n; ++x) out[x] = std::min(h[x], g[x + k - 1]);
}

}  // namespace

FloatImage MinFilter(const FloatImage& image, const FilterWindow& window) {
  FloatImage out = image;
  MinFilterInPlace(&out, window);
  return out;
}

void MinFilterInPlace(FloatImage* image_ptr, const FilterWindow& window) {
  if (!image_ptr) throw Error("MinFilterInPlace: no image");
  FloatImage& image = *image_ptr;
  CheckImage(image, "MinFilter");
  CheckWindow(window);
  const int width = image.width, height = image.height, k = window.size();
  if (k == 1) return;
  // Both passes read a whole line (or strip) into the g/h scratch before writing any
  // output, so they can work in place.
  {
    std::vector<float> g(size_t(width) + k), h(size_t(width) + k);
    for (int y = 0; y < height; ++y) {
      float* row = image.data.data() + size_t(y) * width;
      MinFilterLine(row, row, width, window, g.data(), h.data());
    }
  }
  // Vertical pass: the same recurrence with whole row segments as the elements, in column
  // strips so the scratch rows stay in cache; the inner loops are contiguous and vectorise.
  float* data = image.data.data();
  constexpr int kStrip = 256;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  const int padded = height + k - 1;
  std::vector<float> g(size_t(padded) * kStrip), h(size_t(padded) * kStrip);
  for (int x0 = 0; x0 < width; x0 += kStrip) {
    const int sw = std::min(kStrip, width - x0);
    auto row_in = [&](int i) -> const float* {
      const int src = i - window.before;
      return (src >= 0 && src < height) ? data + size_t(src) * width + x0 : nullptr;
    };
    for (int i = 0; i < padded; ++i) {
      float* gi = g.data() + size_t(i) * kStrip;
      const float* in = row_in(i);
      if (i % k == 0) {
        if (in)
          std::copy(in, in + sw, gi);
        else
          std::fill(gi, gi + sw, kInf);
      } else {
        const float* prev = gi - kStrip;
        if (in) {
          for (int x = 0; x < sw; ++x) gi[x] = std::min(prev[x], in[x]);
        } else {
          std::copy(prev, prev + sw, gi);
        }
      }
    }
    for (int i = padded - 1; i >= 0; --i) {
      float* hi = h.data() + size_t(i) * kStrip;
      const float* in = row_in(i);
      if (i % k == k - 1 || i == padded - 1) {
        if (in)
          std::copy(in, in + sw, hi);
        else
          std::fill(hi, hi + sw, kInf);
      } else {
        const float* next = hi + kStrip;
        if (in) {
          for (int x = 0; x < sw; ++x) hi[x] = std::min(next[x], in[x]);
        } else {
          std::copy(next, next + sw, hi);
        }
      }
    }
    for (int y = 0; y < height; ++y) {
      const float* hy = h.data() + size_t(y) * kStrip;
      const float* gy = g.data() + size_t(y + k - 1) * kStrip;
      float* o = data + size_t(y) * width + x0;
      for (int x = 0; x < sw; ++x) o[x] = std::min(hy[x], gy[x]);
    }
  }
}

int Reflect101(int p, int len) {
  if (len == 1) return 0;
  while (p < 0 || p >= len) {
    if (p < 0)
      p = -p;
    else
      p = 2 * (len - 1) - p;
  }
  return p;
}

namespace {

// Box means of N planes over the window with reflect-101 borders. The planes are not
// passed directly: add_rows(sums, r_in, r_out) adds row r_in of every plane to the column
// sums and subtracts row r_out (none when r_out < 0), so derived planes such as I*p are
// formed on the fly instead of being stored. For each output row y, row_done(y, means)
// gets means[c][x], in double. Vertical sums are updated by one row in, one row out per
// step; the horizontal pass slides along the row. Both in double, so no drift.
template <int N, typename AddRows, typename RowDone>
void BoxMeans(int width, int height, const FilterWindow& w, AddRows&& add_rows, RowDone&& row_done) {
  const int k = w.size();
  const double inv_area = 1.0 / (double(k) * k);
  std::array<std::vector<double>, N> column_sums;
  std::array<std::vector<double>, N> means;
  std::array<double*, N> sum_ptrs, mean_ptrs;
  for (int c = 0; c < N; ++c) {
    column_sums[c].assign(width, 0.0);
    means[c].assign(width, 0.0);
    sum_ptrs[c] = column_sums[c].data();
    mean_ptrs[c] = means[c].data();
  }
  // xmap[j] = source column of padded position j - before - 1, j in [0, width + k].
  std::vector<int> xmap(size_t(width) + k + 1);
  for (int j = 0; j < int(xmap.size()); ++j) xmap[j] = Reflect101(j - w.before - 1, width);
  for (int r = -w.before; r <= w.after; ++r) add_rows(sum_ptrs, Reflect101(r, height), -1);
  const int interior_begin = std::max(1, w.before + 1);  // x-1-before >= 0
  const int interior_end = width - w.after;              // x+after < width
  for (int y = 0; y < height; ++y) {
    if (y > 0) {
      add_rows(sum_ptrs, Reflect101(y + w.after, height), Reflect101(y - 1 - w.before, height));
    }
    // Horizontal: s(x) = sum of column sums over x-before .. x+after (reflected).
    std::array<double, N> s;
    for (int c = 0; c < N; ++c) {
      double acc = 0.0;
      for (int j = -w.before; j <= w.after; ++j) acc += column_sums[c][Reflect101(j, width)];
      s[c] = acc;
      means[c][0] = acc * inv_area;
    }
    auto step = [&](int x, int in_col, int out_col) {
      for (int c = 0; c < N; ++c) {
        s[c] += sum_ptrs[c][in_col] - sum_ptrs[c][out_col];
        mean_ptrs[c][x] = s[c] * inv_area;
      }
    };
    int x = 1;
    for (; x < std::min(interior_begin, width); ++x) step(x, xmap[x + k], xmap[x]);
    for (; x < interior_end; ++x) step(x, x + w.after, x - 1 - w.before);
    for (; x < width; ++x) step(x, xmap[x + k], xmap[x]);
    row_done(y, mean_ptrs);
  }
}

// add_rows for stored planes.
template <int N>
auto PlaneRows(const std::array<const float*, N>& planes, int width) {
  return [planes, width](const std::array<double*, N>& sums, int r_in, int r_out) {
    for (int c = 0; c < N; ++c) {
      const float* in = planes[c] + size_t(r_in) * width;
      double* cs = sums[c];
      if (r_out < 0) {
        for (int x = 0; x < width; ++x) cs[x] += double(in[x]);
      } else {
        const float* out = planes[c] + size_t(r_out) * width;
        for (int x = 0; x < width; ++x) cs[x] += double(in[x]) - double(out[x]);
      }
    }
  };
}

}  // namespace

FloatImage BoxMean(const FloatImage& image, const FilterWindow& window) {
  CheckImage(image, "BoxMean");
  CheckWindow(window);
  FloatImage out(image.width, image.height);
  BoxMeans<1>(image.width, image.height, window, PlaneRows<1>({image.data.data()}, image.width),
              [&](int y, const std::array<double*, 1>& means) {
                float* o = out.data.data() + size_t(y) * image.width;
                for (int x = 0; x < image.width; ++x) o[x] = float(means[0][x]);
              });
  return out;
}

void Reshape(FloatImage* image, int width, int height) {
  image->width = width;
  image->height = height;
  image->data.resize(size_t(width) * height);
}

FloatImage GuidedFilter(const FloatImage& guide, const FloatImage& input, const FilterWindow& window, double eps) {
  FloatImage q;
  std::vector<float> a, b;
  GuidedFilterInto(guide, input, window, eps, &q, &a, &b);
  return q;
}

void GuidedFilterInto(const FloatImage& guide, const FloatImage& input, const FilterWindow& window, double eps,
                      FloatImage* output, std::vector<float>* scratch_a, std::vector<float>* scratch_b) {
  if (!output || !scratch_a || !scratch_b) throw Error("GuidedFilterInto: missing buffer");
  if (output == &guide || output == &input) throw Error("GuidedFilterInto: output aliases an input");
  CheckImage(guide, "GuidedFilter guide");
  CheckImage(input, "GuidedFilter input");
  CheckWindow(window);
  if (guide.width != input.width || guide.height != input.height) {
    throw Error("GuidedFilter: guide is " + std::to_string(guide.width) + "x" + std::to_string(guide.height) +
                " but input is " + std::to_string(input.width) + "x" + std::to_string(input.height));
  }
  if (!(eps > 0.0)) throw Error("GuidedFilter: eps must be > 0, got " + std::to_string(eps));
  const int width = guide.width, height = guide.height;
  const size_t n = size_t(width) * height;
  const float* I = guide.data.data();
  const float* p = input.data.data();
  // First sweep: means of I, p, I*I, I*p (products formed on the fly), then a and b.
  auto guide_rows = [I, p, width](const std::array<double*, 4>& sums, int r_in, int r_out) {
    const float* Ii = I + size_t(r_in) * width;
    const float* pi = p + size_t(r_in) * width;
    double* s0 = sums[0];
    double* s1 = sums[1];
    double* s2 = sums[2];
    double* s3 = sums[3];
    if (r_out < 0) {
      for (int x = 0; x < width; ++x) {
        const double i = Ii[x], v = pi[x];
        s0[x] += i;
        s1[x] += v;
        s2[x] += i * i;
        s3[x] += i * v;
      }
    } else {
      const float* Io = I + size_t(r_out) * width;
      const float* po = p + size_t(r_out) * width;
      for (int x = 0; x < width; ++x) {
        const double i = Ii[x], v = pi[x], io = Io[x], vo = po[x];
        s0[x] += i - io;
        s1[x] += v - vo;
        s2[x] += i * i - io * io;
        s3[x] += i * v - io * vo;
      }
    }
  };
  std::vector<float>& a = *scratch_a;
  std::vector<float>& b = *scratch_b;
  a.resize(n);
  b.resize(n);
  BoxMeans<4>(width, height, window, guide_rows, [&](int y, const std::array<double*, 4>& m) {
    float* ay = a.data() + size_t(y) * width;
    float* by = b.data() + size_t(y) * width;
    for (int x = 0; x < width; ++x) {
      const double mean_I = m[0][x], mean_p = m[1][x];
      const double var_I = m[2][x] - mean_I * mean_I;
      const double cov_Ip = m[3][x] - mean_I * mean_p;
      const double ax = cov_Ip / (var_I + eps);
      ay[x] = float(ax);
      by[x] = float(mean_p - ax * mean_I);
    }
  });
  FloatImage& q = *output;
  Reshape(&q, width, height);
  BoxMeans<2>(width, height, window, PlaneRows<2>({a.data(), b.data()}, width),
              [&](int y, const std::array<double*, 2>& m) {
                const float* Iy = I + size_t(y) * width;
                float* qy = q.data.data() + size_t(y) * width;
                for (int x = 0; x < width; ++x) qy[x] = float(m[0][x] * Iy[x] + m[1][x]);
              });
}

FloatImage GuidedFilterOpenCv(const FloatImage& guide, const FloatImage& input, int radius, double eps) {
  CheckImage(guide, "GuidedFilterOpenCv guide");
  CheckImage(input, "GuidedFilterOpenCv input");
  cv::Mat dst;
  cv::ximgproc::guidedFilter(ToMat(guide), ToMat(input), dst, radius, eps, CV_32F);
  return FloatFromMat(dst);
}

}  // namespace smokegs::dehaze
