#include "smokegs/harmonize/lab.h"

#include <array>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace smokegs::harmonize {
namespace {

using Mat3 = std::array<std::array<double, 3>, 3>;

constexpr Mat3 kXyzFromRgb = {
    {{0.412453, 0.357580, 0.180423}, {0.212671, 0.715160, 0.072169}, {0.019334, 0.119193, 0.950227}}};
constexpr double kWhite[3] = {0.95047, 1.0, 1.08883};

// skimage computes rgb_from_xyz = linalg.inv(xyz_from_rgb) in double; so do we.
Mat3 Inverse(const Mat3& m) {
  const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                     m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                     m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  Mat3 r;
  r[0][0] = (m[1][1] * m[2][2] - m[1][2] * m[2][1]) / det;
  r[0][1] = (m[0][2] * m[2][1] - m[0][1] * m[2][2]) / det;
  r[0][2] = (m[0][1] * m[1][2] - m[0][2] * m[1][1]) / det;
  r[1][0] = (m[1][2] * m[2][0] - m[1][0] * m[2][2]) / det;
  r[1][1] = (m[0][0] * m[2][2] - m[0][2] * m[2][0]) / det;
  r[1][2] = (m[0][2] * m[1][0] - m[0][0] * m[1][2]) / det;
  r[2][0] = (m[1][0] * m[2][1] - m[1][1] * m[2][0]) / det;
  r[2][1] = (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det;
  r[2][2] = (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det;
  return r;
}

struct Constants {
  float xyz_from_rgb[3][3];  // rows pre-divided by the white point (folds xyz / white)
  float rgb_from_xyz[3][3];  // columns pre-multiplied by the white point
  Constants() {
    const Mat3 inv = Inverse(kXyzFromRgb);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        xyz_from_rgb[r][c] = static_cast<float>(kXyzFromRgb[r][c] / kWhite[r]);
        rgb_from_xyz[r][c] = static_cast<float>(inv[r][c] * kWhite[c]);
      }
    }
  }
};

const Constants& K() {
  static const Constants constants;
  return constants;
}

inline float SrgbToLinear(float c) { return c > 0.04045f ? std::pow((c + 0.055f) / 1.055f, 2.4f) : c / 12.92f; }

inline float LinearToSrgb(float c) { return c > 0.0031308f ? 1.055f * std::pow(c, 1.f / 2.4f) - 0.055f : c * 12.92f; }

inline float LabF(float t) { return t > 0.008856f ? std::cbrt(t) : 7.787f * t + 16.f / 116.f; }

inline float LabFInverse(float f) {
  // skimage: out = f^3 where f > 0.2068966, else (f - 16/116) / 7.787.
  return f > 0.2068966f ? f * f * f : (f - 16.f / 116.f) / 7.787f;
}

}  // namespace

void SrgbToLab(const float rgb[3], float lab[3]) {
  const Constants& k = K();
  const float lin[3] = {SrgbToLinear(rgb[0]), SrgbToLinear(rgb[1]), SrgbToLinear(rgb[2])};
  float f[3];
  for (int r = 0; r < 3; ++r) {
    const float t = k.xyz_from_rgb[r][0] * lin[0] + k.xyz_from_rgb[r][1] * lin[1] + k.xyz_from_rgb[r][2] * lin[2];
    f[r] = LabF(t);
  }
  lab[0] = 116.f * f[1] - 16.f;
  lab[1] = 500.f * (f[0] - f[1]);
  lab[2] = 200.f * (f[1] - f[2]);
}

void LabToSrgb(const float lab[3], float rgb[3]) {
  const Constants& k = K();
  const float fy = (lab[0] + 16.f) / 116.f;
  const float fx = lab[1] / 500.f + fy;
  float fz = fy - lab[2] / 200.f;
  if (fz < 0.f) fz = 0.f;  // skimage clamps negative z (with a warning)
  const float t[3] = {LabFInverse(fx), LabFInverse(fy), LabFInverse(fz)};
  for (int r = 0; r < 3; ++r) {
    const float lin = k.rgb_from_xyz[r][0] * t[0] + k.rgb_from_xyz[r][1] * t[1] + k.rgb_from_xyz[r][2] * t[2];
    rgb[r] = LinearToSrgb(lin);
  }
}

LabImage RgbToLab(const RgbImage& image) {
  LabImage lab(image.width, image.height);
  const size_t n = image.num_pixels();
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i < r.end(); ++i) SrgbToLab(&image.data[3 * i], &lab.data[3 * i]);
  });
  return lab;
}

RgbImage LabToRgb(const LabImage& lab, bool clip) {
  RgbImage image(lab.width, lab.height);
  const size_t n = lab.num_pixels();
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 4096), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i < r.end(); ++i) {
      float* out = &image.data[3 * i];
      LabToSrgb(&lab.data[3 * i], out);
      if (clip) {
        for (int c = 0; c < 3; ++c) out[c] = out[c] < 0.f ? 0.f : (out[c] > 1.f ? 1.f : out[c]);
      }
    }
  });
  return image;
}

}  // namespace smokegs::harmonize
