// The O(1) filters against naive window scans (and against OpenCV where the conventions
// match), on odd shapes: 1-pixel images, single rows/columns, windows larger than the image.
#include "smokegs/dehaze/filters.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "smokegs/io/error.h"

namespace smokegs::dehaze {
namespace {

FloatImage RandomImage(int w, int h, unsigned seed, bool quantized = false) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  FloatImage image(w, h);
  for (float& v : image.data) v = quantized ? std::round(u(rng) * 8.f) / 8.f : u(rng);
  return image;
}

FloatImage NaiveMin(const FloatImage& in, const FilterWindow& w) {
  FloatImage out(in.width, in.height);
  for (int y = 0; y < in.height; ++y) {
    for (int x = 0; x < in.width; ++x) {
      float m = std::numeric_limits<float>::infinity();
      for (int yy = std::max(0, y - w.before); yy <= std::min(in.height - 1, y + w.after); ++yy) {
        for (int xx = std::max(0, x - w.before); xx <= std::min(in.width - 1, x + w.after); ++xx) {
          m = std::min(m, in.at(xx, yy));
        }
      }
      out.at(x, y) = m;
    }
  }
  return out;
}

// Mean over the window with reflect-101 indices, in double: the definition of BoxMean.
double NaiveMeanAt(const FloatImage& in, const FilterWindow& w, int x, int y) {
  double sum = 0.0;
  for (int dy = -w.before; dy <= w.after; ++dy) {
    for (int dx = -w.before; dx <= w.after; ++dx) {
      sum += in.at(Reflect101(x + dx, in.width), Reflect101(y + dy, in.height));
    }
  }
  return sum / (double(w.size()) * w.size());
}

std::vector<double> NaiveMean(const FloatImage& in, const FilterWindow& w) {
  std::vector<double> out(size_t(in.width) * in.height);
  for (int y = 0; y < in.height; ++y) {
    for (int x = 0; x < in.width; ++x) out[size_t(y) * in.width + x] = NaiveMeanAt(in, w, x, y);
  }
  return out;
}

// He et al.'s Algorithm 1 written out with naive double-precision means.
FloatImage NaiveGuided(const FloatImage& I, const FloatImage& p, const FilterWindow& w, double eps) {
  FloatImage II(I.width, I.height), Ip(I.width, I.height);
  for (size_t i = 0; i < I.data.size(); ++i) {
    II.data[i] = I.data[i] * I.data[i];
    Ip.data[i] = I.data[i] * p.data[i];
  }
  const auto mI = NaiveMean(I, w), mp = NaiveMean(p, w), mII = NaiveMean(II, w), mIp = NaiveMean(Ip, w);
  FloatImage a(I.width, I.height), b(I.width, I.height);
  for (size_t i = 0; i < I.data.size(); ++i) {
    const double ai = (mIp[i] - mI[i] * mp[i]) / (mII[i] - mI[i] * mI[i] + eps);
    a.data[i] = float(ai);
    b.data[i] = float(mp[i] - ai * mI[i]);
  }
  const auto ma = NaiveMean(a, w), mb = NaiveMean(b, w);
  FloatImage q(I.width, I.height);
  for (size_t i = 0; i < I.data.size(); ++i) q.data[i] = float(ma[i] * I.data[i] + mb[i]);
  return q;
}

struct Shape {
  int w, h;
};
const Shape kShapes[] = {{1, 1}, {1, 9}, {13, 1}, {2, 3}, {7, 5}, {40, 33}, {64, 17}};
const FilterWindow kWindows[] = {{0, 0}, {1, 1}, {7, 7}, {30, 29}, {2, 1}, {0, 3}, {45, 45}};

TEST(MinFilter, MatchesNaiveScanOnAllShapesAndWindows) {
  unsigned seed = 1;
  for (const Shape& s : kShapes) {
    for (const FilterWindow& w : kWindows) {
      // Quantised values create many ties, the case where off-by-one bugs hide.
      for (bool quantized : {false, true}) {
        const FloatImage in = RandomImage(s.w, s.h, seed++, quantized);
        const FloatImage fast = MinFilter(in, w);
        const FloatImage slow = NaiveMin(in, w);
        FloatImage in_place = in;
        MinFilterInPlace(&in_place, w);
        ASSERT_EQ(in_place.data, fast.data);
        ASSERT_EQ(fast.width, s.w);
        ASSERT_EQ(fast.height, s.h);
        for (size_t i = 0; i < in.data.size(); ++i) {
          ASSERT_EQ(fast.data[i], slow.data[i])
              << s.w << "x" << s.h << " window " << w.before << "/" << w.after << " at " << i;
        }
      }
    }
  }
}

TEST(MinFilter, WideImageCrossesColumnStrips) {
  // The vertical pass works in 256-column strips; 600 columns exercise a partial strip.
  const FloatImage in = RandomImage(600, 31, 99);
  const FilterWindow w = AnchoredWindow(15);
  const FloatImage fast = MinFilter(in, w), slow = NaiveMin(in, w);
  for (size_t i = 0; i < in.data.size(); ++i) ASSERT_EQ(fast.data[i], slow.data[i]) << i;
}

TEST(MinFilter, MatchesOpenCvErodeDefaultBorder) {
  // cv::erode with a rectangular kernel and its default border (+inf) is what the
  // He-Zhang reference uses for the dark channel.
  const FloatImage in = RandomImage(50, 41, 5);
  for (int k : {15, 4}) {
    cv::Mat eroded;
    cv::erode(ToMat(in), eroded, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k)));
    const FloatImage ours = MinFilter(in, AnchoredWindow(k));
    const FloatImage cv_out = FloatFromMat(eroded);
    for (size_t i = 0; i < in.data.size(); ++i) ASSERT_EQ(ours.data[i], cv_out.data[i]) << k << " " << i;
  }
}

TEST(Windows, CenteredAndAnchoredExtents) {
  EXPECT_EQ(CenteredWindow(61).before, 61);
  EXPECT_EQ(CenteredWindow(61).size(), 123);
  EXPECT_EQ(AnchoredWindow(15).before, 7);
  EXPECT_EQ(AnchoredWindow(15).after, 7);
  EXPECT_EQ(AnchoredWindow(60).before, 30);  // cv::boxFilter ksize 60: x-30 .. x+29
  EXPECT_EQ(AnchoredWindow(60).after, 29);
  EXPECT_THROW(CenteredWindow(-1), Error);
  EXPECT_THROW(AnchoredWindow(0), Error);
}

TEST(Reflect101, MatchesOpenCvBorderInterpolate) {
  for (int len : {1, 2, 3, 7, 50}) {
    for (int p = -130; p < 130; ++p) {
      ASSERT_EQ(Reflect101(p, len), cv::borderInterpolate(p, len, cv::BORDER_REFLECT_101)) << p << " in " << len;
    }
  }
}

TEST(BoxMean, MatchesNaiveMean) {
  unsigned seed = 100;
  for (const Shape& s : kShapes) {
    for (const FilterWindow& w : kWindows) {
      const FloatImage in = RandomImage(s.w, s.h, seed++);
      const FloatImage fast = BoxMean(in, w);
      const auto slow = NaiveMean(in, w);
      for (size_t i = 0; i < in.data.size(); ++i) {
        ASSERT_NEAR(fast.data[i], slow[i], 1e-6)
            << s.w << "x" << s.h << " window " << w.before << "/" << w.after << " at " << i;
      }
    }
  }
}

TEST(BoxMean, MatchesOpenCvBoxFilterWithEvenKernel) {
  // The reference's cv2.boxFilter(img, CV_64F, (60, 60)): default anchor and border.
  const FloatImage in = RandomImage(97, 75, 3);
  cv::Mat src64;
  ToMat(in).convertTo(src64, CV_64F);
  cv::Mat ref;
  cv::boxFilter(src64, ref, CV_64F, cv::Size(60, 60));
  const FloatImage ours = BoxMean(in, AnchoredWindow(60));
  for (int y = 0; y < in.height; ++y) {
    for (int x = 0; x < in.width; ++x) {
      ASSERT_NEAR(ours.at(x, y), ref.at<double>(y, x), 1e-6) << x << "," << y;
    }
  }
}

TEST(BoxMean, LongRowsDoNotDrift) {
  // 1-D running sums over 20000 columns: compare the far end with a direct sum.
  FloatImage in = RandomImage(20000, 2, 11);
  const FilterWindow w = CenteredWindow(61);
  const FloatImage fast = BoxMean(in, w);
  for (int x : {0, 5000, 19990, 19999}) {
    EXPECT_NEAR(fast.at(x, 1), NaiveMeanAt(in, w, x, 1), 1e-7) << x;
  }
}

TEST(GuidedFilter, MatchesNaiveReference) {
  unsigned seed = 200;
  for (const Shape& s : {Shape{1, 1}, Shape{3, 2}, Shape{31, 23}, Shape{40, 57}}) {
    for (const FilterWindow& w : {FilterWindow{1, 1}, FilterWindow{7, 7}, FilterWindow{30, 29}}) {
      for (double eps : {1e-4, 1e-3, 1e-1}) {
        const FloatImage I = RandomImage(s.w, s.h, seed++);
        FloatImage p = RandomImage(s.w, s.h, seed++);
        // Make p partly follow I so a is far from 0 (the interesting regime).
        for (size_t i = 0; i < p.data.size(); ++i) p.data[i] = 0.7f * I.data[i] + 0.3f * p.data[i];
        const FloatImage fast = GuidedFilter(I, p, w, eps);
        const FloatImage slow = NaiveGuided(I, p, w, eps);
        for (size_t i = 0; i < p.data.size(); ++i) {
          ASSERT_NEAR(fast.data[i], slow.data[i], 2e-5)
              << s.w << "x" << s.h << " w " << w.before << " eps " << eps << " at " << i;
        }
      }
    }
  }
}

TEST(GuidedFilter, ConstantInputStaysConstantAndEdgesArePreserved) {
  const FloatImage I = RandomImage(64, 48, 8);
  FloatImage p(64, 48, 0.42f);
  const FloatImage q = GuidedFilter(I, p, CenteredWindow(10), 1e-3);
  for (float v : q.data) ASSERT_NEAR(v, 0.42f, 1e-6);
  // A step edge in both guide and input survives a small eps (edge-preserving), while a
  // plain box mean of the same size would smear it over 21 pixels.
  FloatImage step(64, 48);
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 64; ++x) step.at(x, y) = x < 32 ? 0.1f : 0.9f;
  }
  const FloatImage qs = GuidedFilter(step, step, CenteredWindow(10), 1e-4);
  EXPECT_NEAR(qs.at(28, 20), 0.1f, 0.01);
  EXPECT_NEAR(qs.at(35, 20), 0.9f, 0.01);
}

TEST(GuidedFilter, AgreesWithOpenCvXimgprocAwayFromBorders) {
  // ximgproc uses BORDER_REFLECT (we use REFLECT_101); pixels more than 2r+1 from the
  // border see no border in either stage, so there the two must agree.
  const FloatImage I = RandomImage(96, 80, 21);
  FloatImage p = RandomImage(96, 80, 22);
  for (size_t i = 0; i < p.data.size(); ++i) p.data[i] = 0.5f * I.data[i] + 0.5f * p.data[i];
  const int r = 8;
  const FloatImage ours = GuidedFilter(I, p, CenteredWindow(r), 1e-3);
  const FloatImage cv_out = GuidedFilterOpenCv(I, p, r, 1e-3);
  double max_diff = 0.0;
  for (int y = 2 * r + 1; y < 80 - 2 * r - 1; ++y) {
    for (int x = 2 * r + 1; x < 96 - 2 * r - 1; ++x) {
      max_diff = std::max(max_diff, double(std::abs(ours.at(x, y) - cv_out.at(x, y))));
    }
  }
  EXPECT_LT(max_diff, 1e-4);
}

TEST(GuidedFilter, RejectsMismatchedSizesAndBadEps) {
  const FloatImage a = RandomImage(10, 10, 1), b = RandomImage(10, 11, 2);
  EXPECT_THROW(GuidedFilter(a, b, CenteredWindow(2), 1e-3), Error);
  EXPECT_THROW(GuidedFilter(a, a, CenteredWindow(2), 0.0), Error);
  EXPECT_THROW(MinFilter(FloatImage(), CenteredWindow(2)), Error);
  EXPECT_THROW(BoxMean(FloatImage(), CenteredWindow(2)), Error);
}

}  // namespace
}  // namespace smokegs::dehaze
