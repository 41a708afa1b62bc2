// The LPIPS path on a tiny network with LPIPS' structure (AlexNet layout: conv11/s4/p2,
// relu | maxpool3/2, conv5/p2, relu | maxpool3/2, conv3/p1, relu | conv3/p1, relu |
// conv3/p1, relu, plus five 1x1 linear heads), random weights, written as ONNX by the
// test itself, against a direct double-precision LPIPS computation.
#include "smokegs/eval/lpips.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "onnx_builder.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs::eval {
namespace {

struct ConvSpec {
  int in, out, k, stride, pad;
  bool pool_before;
};
// AlexNet's layer layout with tiny channel counts.
const ConvSpec kSpecs[5] = {{3, 4, 11, 4, 2, false},
                            {4, 6, 5, 1, 2, true},
                            {6, 8, 3, 1, 1, true},
                            {8, 6, 3, 1, 1, false},
                            {6, 5, 3, 1, 1, false}};

struct TinyLpips {
  std::vector<std::vector<float>> w, b, lin;
};

TinyLpips RandomWeights(uint32_t seed) {
  std::mt19937 rng(seed);
  TinyLpips t;
  for (const ConvSpec& s : kSpecs) {
    std::normal_distribution<float> n(0.f, std::sqrt(2.f / (s.in * s.k * s.k)));
    std::vector<float> w(size_t(s.out) * s.in * s.k * s.k), b(s.out), lin(s.out);
    for (float& v : w) v = n(rng);
    std::uniform_real_distribution<float> ub(-0.05f, 0.1f), ul(0.f, 1.f);
    for (float& v : b) v = ub(rng);
    for (float& v : lin) v = ul(rng);  // LPIPS' heads are non-negative
    t.w.push_back(w);
    t.b.push_back(b);
    t.lin.push_back(lin);
  }
  return t;
}

std::string BuildOnnx(const TinyLpips& t, bool with_heads = true) {
  using test::OnnxAttribute;
  test::OnnxModelBuilder m;
  m.AddInput("input", {-1, 3, -1, -1});
  std::string x = "input";
  for (int l = 0; l < 5; ++l) {
    const ConvSpec& s = kSpecs[l];
    if (s.pool_before) {
      const std::string p = "pool" + std::to_string(l);
      m.AddNode("MaxPool", {x}, {p},
                {OnnxAttribute::Ints("kernel_shape", {3, 3}), OnnxAttribute::Ints("strides", {2, 2})});
      x = p;
    }
    const std::string wn = "w" + std::to_string(l), bn = "b" + std::to_string(l), cn = "conv" + std::to_string(l);
    m.AddInitializer(wn, {s.out, s.in, s.k, s.k}, t.w[l]);
    m.AddInitializer(bn, {s.out}, t.b[l]);
    m.AddNode("Conv", {x, wn, bn}, {cn},
              {OnnxAttribute::Ints("kernel_shape", {s.k, s.k}), OnnxAttribute::Ints("strides", {s.stride, s.stride}),
               OnnxAttribute::Ints("pads", {s.pad, s.pad, s.pad, s.pad})});
    const std::string f = "feat" + std::to_string(l);
    m.AddNode("Relu", {cn}, {f});
    m.AddOutput(f, {-1, s.out, -1, -1});
    x = f;
  }
  if (with_heads) {
    for (int l = 0; l < 5; ++l) {
      const std::string ln = "linw" + std::to_string(l), out = "lin" + std::to_string(l);
      m.AddInitializer(ln, {1, kSpecs[l].out, 1, 1}, t.lin[l]);
      m.AddNode("Conv", {"feat" + std::to_string(l), ln}, {out}, {OnnxAttribute::Ints("kernel_shape", {1, 1})});
      m.AddOutput(out, {-1, 1, -1, -1});
    }
  }
  return m.Serialize();
}

// --- direct computation ---------------------------------------------------------------
struct Tensor {
  int c = 0, h = 0, w = 0;
  std::vector<double> v;
  double& at(int ci, int y, int x) { return v[(size_t(ci) * h + y) * w + x]; }
  double at(int ci, int y, int x) const { return v[(size_t(ci) * h + y) * w + x]; }
};

Tensor Conv(const Tensor& in, const std::vector<float>& W, const std::vector<float>& B, const ConvSpec& s) {
  Tensor out;
  out.c = s.out;
  out.h = (in.h + 2 * s.pad - s.k) / s.stride + 1;
  out.w = (in.w + 2 * s.pad - s.k) / s.stride + 1;
  out.v.assign(size_t(out.c) * out.h * out.w, 0);
  for (int o = 0; o < s.out; ++o)
    for (int y = 0; y < out.h; ++y)
      for (int x = 0; x < out.w; ++x) {
        double acc = B[o];
        for (int i = 0; i < s.in; ++i)
          for (int ky = 0; ky < s.k; ++ky)
            for (int kx = 0; kx < s.k; ++kx) {
              const int yy = y * s.stride - s.pad + ky, xx = x * s.stride - s.pad + kx;
              if (yy < 0 || xx < 0 || yy >= in.h || xx >= in.w) continue;
              acc += double(W[((size_t(o) * s.in + i) * s.k + ky) * s.k + kx]) * in.at(i, yy, xx);
            }
        out.at(o, y, x) = std::max(acc, 0.0);  // + ReLU
      }
  return out;
}

Tensor MaxPool(const Tensor& in) {
  Tensor out;
  out.c = in.c;
  out.h = (in.h - 3) / 2 + 1;
  out.w = (in.w - 3) / 2 + 1;
  out.v.assign(size_t(out.c) * out.h * out.w, 0);
  for (int c = 0; c < in.c; ++c)
    for (int y = 0; y < out.h; ++y)
      for (int x = 0; x < out.w; ++x) {
        double m = -1e300;
        for (int ky = 0; ky < 3; ++ky)
          for (int kx = 0; kx < 3; ++kx) m = std::max(m, in.at(c, 2 * y + ky, 2 * x + kx));
        out.at(c, y, x) = m;
      }
  return out;
}

std::vector<Tensor> Features(const TinyLpips& t, const RgbImage& image) {
  const double shift[3] = {-0.030, -0.088, -0.188}, scale[3] = {0.458, 0.448, 0.450};
  Tensor x;
  x.c = 3;
  x.h = image.height;
  x.w = image.width;
  x.v.resize(size_t(3) * x.h * x.w);
  for (int c = 0; c < 3; ++c)
    for (int y = 0; y < x.h; ++y)
      for (int xx = 0; xx < x.w; ++xx) x.at(c, y, xx) = ((2.0 * image.pixel(xx, y)[c] - 1.0) - shift[c]) / scale[c];
  std::vector<Tensor> feats;
  for (int l = 0; l < 5; ++l) {
    if (kSpecs[l].pool_before) x = MaxPool(x);
    x = Conv(x, t.w[l], t.b[l], kSpecs[l]);
    feats.push_back(x);
  }
  return feats;
}

double DirectLpips(const TinyLpips& t, const RgbImage& a, const RgbImage& b) {
  const auto fa = Features(t, a), fb = Features(t, b);
  double total = 0;
  for (int l = 0; l < 5; ++l) {
    const Tensor &A = fa[l], &B = fb[l];
    double layer = 0;
    for (int y = 0; y < A.h; ++y)
      for (int x = 0; x < A.w; ++x) {
        double na = 0, nb = 0;
        for (int c = 0; c < A.c; ++c) na += A.at(c, y, x) * A.at(c, y, x), nb += B.at(c, y, x) * B.at(c, y, x);
        na = std::sqrt(na) + 1e-10;
        nb = std::sqrt(nb) + 1e-10;
        for (int c = 0; c < A.c; ++c) {
          const double d = A.at(c, y, x) / na - B.at(c, y, x) / nb;
          layer += t.lin[l][c] * d * d;
        }
      }
    total += layer / (A.h * A.w);
  }
  return total;
}

RgbImage Smooth(int w, int h, uint32_t seed, float noise) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.f, noise);
  RgbImage image(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c)
        image.pixel(x, y)[c] =
            std::clamp(0.5f + 0.4f * std::sin(0.2f * x + c) * std::cos(0.15f * y) + n(rng), 0.f, 1.f);
  return image;
}

TEST(Lpips, TinyAlexNetMatchesDirectComputation) {
  test::TempDir tmp("lpips");
  const TinyLpips t = RandomWeights(42);
  WriteFileAtomic(tmp / "tiny_lpips.onnx", BuildOnnx(t));
  LpipsModel model(tmp / "tiny_lpips.onnx");
  ASSERT_EQ(model.num_layers(), 5);
  EXPECT_EQ(model.channels(), (std::vector<int>{4, 6, 8, 6, 5}));
  const RgbImage a = Smooth(72, 64, 1, 0.02f), b = Smooth(72, 64, 2, 0.15f);
  const double direct = DirectLpips(t, a, b);
  const double got = model.Distance(a, b);
  EXPECT_NEAR(got, direct, 1e-4 * std::max(1.0, direct)) << "direct " << direct;
  std::printf("LPIPS tiny AlexNet: OpenCV DNN %.9f, direct %.9f, |diff| %.3g\n", got, direct, std::abs(got - direct));
  EXPECT_GT(direct, 1e-3);  // a real, non-trivial distance
  EXPECT_NEAR(model.Distance(a, a), 0.0, 1e-9);
  EXPECT_NEAR(model.Distance(b, a), got, 1e-6);
  // A different image size on the same model (fully convolutional).
  const RgbImage c = Smooth(96, 80, 3, 0.05f), d = Smooth(96, 80, 4, 0.1f);
  EXPECT_NEAR(model.Distance(c, d), DirectLpips(t, c, d), 1e-4);
}

TEST(Lpips, BadModelsAreClearErrors) {
  test::TempDir tmp("lpips_bad");
  EXPECT_THROW(LpipsModel(tmp / "missing.onnx"), Error);
  WriteFileAtomic(tmp / "garbage.onnx", "not a protobuf at all");
  EXPECT_THROW(LpipsModel(tmp / "garbage.onnx"), Error);
  WriteFileAtomic(tmp / "noheads.onnx", BuildOnnx(RandomWeights(1), /*with_heads=*/false));
  EXPECT_ERROR_CONTAINS(LpipsModel m(tmp / "noheads.onnx"), "linear heads");
}

TEST(Lpips, EvaluateCliReportsLpipsFromTheModel) {
  if (!std::filesystem::exists(test::SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built";
  test::TempDir tmp("lpips_cli");
  const TinyLpips t = RandomWeights(7);
  WriteFileAtomic(tmp / "tiny_lpips.onnx", BuildOnnx(t));
  EnsureDirectory(tmp / "pred");
  EnsureDirectory(tmp / "ref");
  double expected = 0;
  for (int i = 0; i < 2; ++i) {
    WritePng(tmp / "ref" / ("000" + std::to_string(i) + ".JPG"), Smooth(64, 48, 10 + i, 0.01f));
    WritePng(tmp / "pred" / ("test_000" + std::to_string(i) + ".JPG.png"), Smooth(64, 48, 20 + i, 0.1f));
    // Direct LPIPS of the 8-bit images as read back.
    expected += DirectLpips(t, ReadImage(tmp / "pred" / ("test_000" + std::to_string(i) + ".JPG.png")),
                            ReadImage(tmp / "ref" / ("000" + std::to_string(i) + ".JPG"))) /
                2;
  }
  std::string out;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " evaluate --pred_path " + (tmp / "pred").string() +
                                 " --ref_path " + (tmp / "ref").string() + " --output_path " + (tmp / "res").string() +
                                 " --Eval.lpips_model " + (tmp / "tiny_lpips.onnx").string(),
                             &out),
            0)
      << out;
  EXPECT_EQ(out.find("LPIPS not computed"), std::string::npos) << out;
  const auto results = nlohmann::json::parse(ReadFileToString(tmp / "res" / "results.json"));
  ASSERT_TRUE(results["LPIPS"].is_number()) << results.dump();
  EXPECT_NEAR(results["LPIPS"].get<double>(), expected, 1e-4);
  const auto per_view = nlohmann::json::parse(ReadFileToString(tmp / "res" / "per_view.json"));
  EXPECT_EQ(per_view["LPIPS"].size(), 2u);
}

}  // namespace
}  // namespace smokegs::eval
