// PSNR and SSIM against direct double-precision implementations written in the test.
#include "smokegs/eval/metrics.h"

#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"

namespace smokegs::eval {
namespace {

RgbImage RandomImage(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  RgbImage image(w, h);
  for (float& v : image.data) v = u(rng);
  return image;
}

// A structured image and a noisy, contrast-changed copy (realistic SSIM ~0.5-0.9).
void ImagePair(int w, int h, uint32_t seed, RgbImage* a, RgbImage* b) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0.f, 0.08f);
  *a = RgbImage(w, h);
  *b = RgbImage(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) {
        const float v = 0.5f + 0.35f * std::sin(0.37f * x + c) * std::cos(0.29f * y - c);
        a->pixel(x, y)[c] = v;
        b->pixel(x, y)[c] = std::clamp(0.8f * v + 0.15f + noise(rng), 0.f, 1.f);
      }
    }
  }
}

// --- direct SSIM --------------------------------------------------------------------
enum class Pad { kZero, kScipyReflect, kTorchReflect };

double DirectSsim(const RgbImage& X, const RgbImage& Y, const std::vector<double>& w1d, Pad pad, bool crop,
                  bool sample_cov) {
  const int W = X.width, H = X.height, k = int(w1d.size()), r = k / 2;
  auto at = [&](const RgbImage& I, int x, int y, int c, bool* inside) -> double {
    *inside = true;
    if (pad == Pad::kZero) {
      if (x < 0 || y < 0 || x >= W || y >= H) {
        *inside = false;
        return 0.0;
      }
    } else if (pad == Pad::kTorchReflect) {  // torch 'reflect': d c b | a b c d | c b a
      if (x < 0) x = -x;
      if (x >= W) x = 2 * W - x - 2;
      if (y < 0) y = -y;
      if (y >= H) y = 2 * H - y - 2;
    } else {  // scipy.ndimage 'reflect': d c b a | a b c d | d c b a
      if (x < 0) x = -x - 1;
      if (x >= W) x = 2 * W - x - 1;
      if (y < 0) y = -y - 1;
      if (y >= H) y = 2 * H - y - 1;
    }
    return I.pixel(x, y)[c];
  };
  const double C1 = 0.01 * 0.01, C2 = 0.03 * 0.03;
  const double np = double(k) * k;
  const double cov = sample_cov ? np / (np - 1) : 1.0;
  double total = 0;
  for (int c = 0; c < 3; ++c) {
    double sum = 0;
    int count = 0;
    for (int y = crop ? r : 0; y < (crop ? H - r : H); ++y) {
      for (int x = crop ? r : 0; x < (crop ? W - r : W); ++x) {
        double mx = 0, my = 0, mxx = 0, myy = 0, mxy = 0;
        for (int v = -r; v <= r; ++v) {
          for (int u = -r; u <= r; ++u) {
            bool in;
            const double a = at(X, x + u, y + v, c, &in);
            const double b = at(Y, x + u, y + v, c, &in);
            const double wt = w1d[u + r] * w1d[v + r];
            mx += wt * a;
            my += wt * b;
            mxx += wt * a * a;
            myy += wt * b * b;
            mxy += wt * a * b;
          }
        }
        const double vx = cov * (mxx - mx * mx), vy = cov * (myy - my * my), vxy = cov * (mxy - mx * my);
        sum += ((2 * mx * my + C1) * (2 * vxy + C2)) / ((mx * mx + my * my + C1) * (vx + vy + C2));
        ++count;
      }
    }
    total += sum / count;
  }
  return total / 3;
}

std::vector<double> Gaussian1d(int size, double sigma) {
  std::vector<double> g(size);
  double s = 0;
  for (int i = 0; i < size; ++i) s += (g[i] = std::exp(-std::pow(i - size / 2, 2) / (2 * sigma * sigma)));
  for (double& v : g) v /= s;
  return g;
}

TEST(Psnr, KnownValue) {
  RgbImage ref(8, 5, 0.5f), pred(8, 5, 0.6f);
  // MSE = 0.01 -> 20 dB (float rounding of 0.6 - 0.5 aside).
  EXPECT_NEAR(Psnr(pred, ref), 20.0, 1e-5);
  EXPECT_TRUE(std::isinf(Psnr(ref, ref)));
  EXPECT_TRUE(std::isinf(Psnr8Bit(ref, ref)));
}

TEST(Psnr, MatchesDirectFormula) {
  const RgbImage a = RandomImage(31, 17, 1), b = RandomImage(31, 17, 2);
  double mse = 0, mse8 = 0;
  for (size_t i = 0; i < a.data.size(); ++i) {
    mse += std::pow(double(a.data[i]) - double(b.data[i]), 2);
    const double qa = std::round(std::clamp(double(a.data[i]), 0.0, 1.0) * 255.0);
    const double qb = std::round(std::clamp(double(b.data[i]), 0.0, 1.0) * 255.0);
    mse8 += (qa - qb) * (qa - qb);
  }
  mse /= a.data.size();
  mse8 /= a.data.size();
  EXPECT_NEAR(Psnr(a, b), 10 * std::log10(1.0 / mse), 1e-4);
  EXPECT_NEAR(Psnr8Bit(a, b), 10 * std::log10(255.0 * 255.0 / mse8), 1e-4);
  // Float and 8-bit PSNR differ on float data, agree on 8-bit data.
  EXPECT_GT(std::abs(Psnr(a, b) - Psnr8Bit(a, b)), 1e-5);
  RgbImage qa = a, qb = b;
  for (float& v : qa.data) v = QuantizeTo8Bit(v) / 255.f;
  for (float& v : qb.data) v = QuantizeTo8Bit(v) / 255.f;
  EXPECT_NEAR(Psnr(qa, qb), Psnr8Bit(qa, qb), 1e-4);
}

TEST(Ssim, InriaGaussianMatchesDirect) {
  RgbImage a, b;
  ImagePair(29, 23, 3, &a, &b);
  const double direct = DirectSsim(a, b, Gaussian1d(11, 1.5), Pad::kZero, false, false);
  const double got = Ssim(a, b, SsimOptions::Inria());
  EXPECT_NEAR(got, direct, 1e-4);
  std::printf("SSIM gaussian: %.12f direct %.12f\n", got, direct);
  EXPECT_GT(direct, 0.2);
  EXPECT_LT(direct, 0.99);
  EXPECT_NEAR(Ssim(a, a, SsimOptions::Inria()), 1.0, 1e-9);
}

TEST(Ssim, SkimageUniformMatchesDirect) {
  RgbImage a, b;
  ImagePair(26, 21, 4, &a, &b);
  const double direct = DirectSsim(a, b, std::vector<double>(7, 1.0 / 7), Pad::kScipyReflect, true, true);
  const double got = Ssim(a, b, SsimOptions::Skimage());
  EXPECT_NEAR(got, direct, 1e-4);
  std::printf("SSIM uniform: %.12f direct %.12f\n", got, direct);
  // The two conventions really differ on the same pair.
  EXPECT_GT(std::abs(got - Ssim(a, b, SsimOptions::Inria())), 1e-3);
}

// The RealX3D / NTIRE scorer's convention (torchmetrics): Gaussian 11x11, sigma 1.5, torch
// reflect padding, the padded border cropped before the mean.
TEST(Ssim, TorchmetricsMatchesDirect) {
  RgbImage a, b;
  ImagePair(33, 24, 5, &a, &b);
  const double direct = DirectSsim(a, b, Gaussian1d(11, 1.5), Pad::kTorchReflect, true, false);
  const double got = Ssim(a, b, SsimOptions::Torchmetrics());
  EXPECT_NEAR(got, direct, 1e-9);
  std::printf("SSIM torchmetrics: %.12f direct %.12f inria %.12f\n", got, direct, Ssim(a, b, SsimOptions::Inria()));
  // The crop leaves only windows inside the image, so the padding mode does not matter...
  EXPECT_NEAR(got, DirectSsim(a, b, Gaussian1d(11, 1.5), Pad::kZero, true, false), 1e-9);
  // ...but dropping the border windows does: it is not INRIA's whole zero-padded map.
  EXPECT_GT(std::abs(got - Ssim(a, b, SsimOptions::Inria())), 1e-3);
  EXPECT_NEAR(Ssim(a, a, SsimOptions::Torchmetrics()), 1.0, 1e-12);
  EXPECT_EQ(SsimOptions::FromName("torchmetrics").Describe(), SsimOptions::Torchmetrics().Describe());
  EXPECT_EQ(SsimOptions::FromName("inria").Describe(), SsimOptions::FromName("gaussian").Describe());
  EXPECT_EQ(SsimOptions::FromName("skimage").Describe(), SsimOptions::FromName("uniform").Describe());
}

TEST(Ssim, RandomImagesNearZeroAndErrors) {
  const RgbImage a = RandomImage(40, 30, 5), b = RandomImage(40, 30, 6);
  EXPECT_LT(std::abs(Ssim(a, b)), 0.2);  // independent noise: no structure
  EXPECT_THROW(Ssim(a, RandomImage(41, 30, 7)), Error);
  EXPECT_THROW(SsimOptions::FromName("box"), Error);
  EXPECT_THROW(Ssim(RandomImage(5, 5, 1), RandomImage(5, 5, 2), SsimOptions::Skimage()), Error);
}

}  // namespace
}  // namespace smokegs::eval
