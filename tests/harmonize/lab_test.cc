// CIE-LAB conversion against an independent double-precision implementation of the
// published formulas (the ones scikit-image's rgb2lab / lab2rgb implement).
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "smokegs/harmonize/lab.h"

namespace smokegs::harmonize {
namespace {

// --- reference, double precision, written from the formulas (not from lab.cc) -------
void RefRgbToLab(const double rgb[3], double lab[3]) {
  double lin[3];
  for (int c = 0; c < 3; ++c) {
    lin[c] = rgb[c] > 0.04045 ? std::pow((rgb[c] + 0.055) / 1.055, 2.4) : rgb[c] / 12.92;
  }
  const double M[3][3] = {
      {0.412453, 0.357580, 0.180423}, {0.212671, 0.715160, 0.072169}, {0.019334, 0.119193, 0.950227}};
  const double white[3] = {0.95047, 1.0, 1.08883};
  double f[3];
  for (int r = 0; r < 3; ++r) {
    const double t = (M[r][0] * lin[0] + M[r][1] * lin[1] + M[r][2] * lin[2]) / white[r];
    f[r] = t > 0.008856 ? std::cbrt(t) : 7.787 * t + 16.0 / 116.0;
  }
  lab[0] = 116.0 * f[1] - 16.0;
  lab[1] = 500.0 * (f[0] - f[1]);
  lab[2] = 200.0 * (f[1] - f[2]);
}

void RefLabToRgb(const double lab[3], double rgb[3]) {
  const double fy = (lab[0] + 16.0) / 116.0;
  const double fx = lab[1] / 500.0 + fy;
  const double fz = std::max(0.0, fy - lab[2] / 200.0);
  const double white[3] = {0.95047, 1.0, 1.08883};
  double xyz[3];
  const double fs[3] = {fx, fy, fz};
  for (int c = 0; c < 3; ++c) {
    const double f = fs[c];
    xyz[c] = (f > 0.2068966 ? f * f * f : (f - 16.0 / 116.0) / 7.787) * white[c];
  }
  // Inverse of the sRGB matrix by Cramer's rule (independent of lab.cc's code path).
  const double M[3][3] = {
      {0.412453, 0.357580, 0.180423}, {0.212671, 0.715160, 0.072169}, {0.019334, 0.119193, 0.950227}};
  const double det = M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) -
                     M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
                     M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
  double lin[3];
  for (int c = 0; c < 3; ++c) {
    double A[3][3];
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) A[r][k] = (k == c) ? xyz[r] : M[r][k];
    const double d = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
                     A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
                     A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    lin[c] = d / det;
  }
  for (int c = 0; c < 3; ++c) {
    rgb[c] = lin[c] > 0.0031308 ? 1.055 * std::pow(lin[c], 1.0 / 2.4) - 0.055 : 12.92 * lin[c];
  }
}

TEST(Lab, MatchesFormulaOnRandomColours) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  double worst = 0;
  for (int i = 0; i < 20000; ++i) {
    float rgb[3] = {u(rng), u(rng), u(rng)};
    if (i < 64) {  // dark colours exercise the linear branches of both non-linearities
      for (float& v : rgb) v *= 0.02f;
    }
    float lab[3];
    SrgbToLab(rgb, lab);
    const double rgbd[3] = {rgb[0], rgb[1], rgb[2]};
    double ref[3];
    RefRgbToLab(rgbd, ref);
    for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(lab[c] - ref[c]));
  }
  EXPECT_LE(worst, 1e-4) << "max |Lab - reference|";
}

TEST(Lab, KnownValues) {
  // Values printed by scikit-image 0.19.3's rgb2lab (Debian python3-skimage): white is
  // not exactly neutral with these constants; pure sRGB red is (53.2406, 80.0923, 67.2028).
  float lab[3];
  const float white[3] = {1, 1, 1};
  SrgbToLab(white, lab);
  EXPECT_NEAR(lab[0], 100.0, 1e-3);
  EXPECT_NEAR(lab[1], -2.45493786e-03, 1e-4);
  EXPECT_NEAR(lab[2], 4.65342115e-03, 1e-4);
  const float black[3] = {0, 0, 0};
  SrgbToLab(black, lab);
  EXPECT_NEAR(lab[0], 0.0, 1e-4);
  const float red[3] = {1, 0, 0};
  SrgbToLab(red, lab);
  EXPECT_NEAR(lab[0], 53.2405879, 1e-4);
  EXPECT_NEAR(lab[1], 80.0923082, 1e-4);
  EXPECT_NEAR(lab[2], 67.2027510, 1e-4);
}

TEST(Lab, InverseMatchesFormula) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> L(0, 100), ab(-60, 60);
  double worst = 0;
  for (int i = 0; i < 20000; ++i) {
    const float lab[3] = {float(L(rng)), float(ab(rng)), float(ab(rng))};
    float rgb[3];
    LabToSrgb(lab, rgb);
    const double labd[3] = {lab[0], lab[1], lab[2]};
    double ref[3];
    RefLabToRgb(labd, ref);
    for (int c = 0; c < 3; ++c) {
      // Compare where the reference is in a sane range (far out-of-gamut colours
      // extrapolate steeply and are clipped anyway).
      if (ref[c] > -0.5 && ref[c] < 1.5) worst = std::max(worst, std::abs(rgb[c] - ref[c]));
    }
  }
  EXPECT_LE(worst, 1e-4);
}

TEST(Lab, RoundTrip) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  RgbImage image(61, 47);
  for (float& v : image.data) v = u(rng);
  image.data[0] = image.data[1] = image.data[2] = 0.f;
  image.data[3] = image.data[4] = image.data[5] = 1.f;
  const RgbImage back = LabToRgb(RgbToLab(image), /*clip=*/false);
  double worst = 0;
  for (size_t i = 0; i < image.data.size(); ++i)
    worst = std::max(worst, double(std::abs(back.data[i] - image.data[i])));
  EXPECT_LE(worst, 1e-4);
}

TEST(Lab, ClipClamps) {
  LabImage lab(1, 1);
  lab.data = {50.f, 120.f, -120.f};  // far outside the sRGB gamut
  const RgbImage clipped = LabToRgb(lab, true);
  for (float v : clipped.data) {
    EXPECT_GE(v, 0.f);
    EXPECT_LE(v, 1.f);
  }
  const RgbImage raw = LabToRgb(lab, false);
  bool outside = false;
  for (float v : raw.data) outside |= (v < 0.f || v > 1.f);
  EXPECT_TRUE(outside);
}

}  // namespace
}  // namespace smokegs::harmonize
