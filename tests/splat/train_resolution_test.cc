#include "smokegs/splat/train_resolution.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "known_gaussians.h"
#include "smokegs/io/error.h"
#include "smokegs/splat/train_trainer.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

TEST(ResolutionSchedule, ParsesFormatsAndRejects) {
  const auto stages = ParseResolutionStages("4:0.3,2:0.6");
  ASSERT_EQ(stages.size(), 2u);
  EXPECT_EQ(stages[0].factor, 4);
  EXPECT_FLOAT_EQ(stages[0].until, 0.3f);
  EXPECT_EQ(stages[1].factor, 2);
  EXPECT_EQ(FormatResolutionStages(stages), "4:0.3,2:0.6");
  EXPECT_TRUE(ParseResolutionStages("full").empty());
  EXPECT_TRUE(ParseResolutionStages("").empty());
  EXPECT_EQ(FormatResolutionStages({}), "full");
  for (const char* bad : {"4", "4:0.3x", "1:0.5", "4:0", "4:1.5", "2:0.3,4:0.6", "4:0.6,2:0.3", "a:b"}) {
    EXPECT_THROW(ParseResolutionStages(bad), Error) << bad;
  }
}

TEST(ResolutionSchedule, FactorPerStepAndImageSize) {
  ResolutionSchedule s;
  s.stages = ParseResolutionStages("4:0.3,2:0.6");
  s.min_side = 240;
  // 1800x1200: both stages fit (300 and 600 px short sides).
  EXPECT_EQ(DownscaleFactorAt(s, 1, 100, 1800, 1200), 4);
  EXPECT_EQ(DownscaleFactorAt(s, 30, 100, 1800, 1200), 4);
  EXPECT_EQ(DownscaleFactorAt(s, 31, 100, 1800, 1200), 2);
  EXPECT_EQ(DownscaleFactorAt(s, 60, 100, 1800, 1200), 2);
  EXPECT_EQ(DownscaleFactorAt(s, 61, 100, 1800, 1200), 1);
  EXPECT_EQ(UsedDownscaleFactors(s, 1800, 1200), (std::vector<int>{4, 2}));
  // 640x480: 1/4 would be 120 px high, so the run starts at 1/2.
  EXPECT_EQ(DownscaleFactorAt(s, 1, 100, 640, 480), 2);
  EXPECT_EQ(DownscaleFactorAt(s, 61, 100, 640, 480), 1);
  EXPECT_EQ(UsedDownscaleFactors(s, 640, 480), (std::vector<int>{2}));
  // 320x240: full size throughout.
  EXPECT_EQ(DownscaleFactorAt(s, 1, 100, 320, 240), 1);
  EXPECT_TRUE(UsedDownscaleFactors(s, 320, 240).empty());
}

TEST(ResolutionSchedule, DownscaledViewIsTheBlockMean) {
  TrainView v;
  v.name = "a";
  v.camera.width = 9;  // the last column and row of pixels are dropped at factor 2
  v.camera.height = 5;
  v.camera.fx = v.camera.fy = 10.f;
  v.camera.cx = 4.5f;
  v.camera.cy = 2.5f;
  v.image = RgbImage(9, 5);
  for (size_t i = 0; i < v.image.data.size(); ++i) v.image.data[i] = float(i % 7) / 7.f;
  v.depth_prior = FloatImage(9, 5, 0.f);
  v.depth_prior.at(2, 0) = 2.f;  // block (1, 0): one valid pixel of four
  v.depth_prior.at(3, 1) = 4.f;  // and a second one
  v.depth_prior.at(4, 2) = NAN;  // block (2, 1): invalid only
  const TrainView d = DownscaleTrainView(v, 2);
  EXPECT_EQ(d.camera.width, 4);
  EXPECT_EQ(d.camera.height, 2);
  EXPECT_FLOAT_EQ(d.camera.fx, 5.f);
  EXPECT_FLOAT_EQ(d.camera.cx, 2.25f);
  ASSERT_EQ(d.image.width, 4);
  ASSERT_EQ(d.image.height, 2);
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 4; ++x) {
      for (int c = 0; c < 3; ++c) {
        const float mean = (v.image.pixel(2 * x, 2 * y)[c] + v.image.pixel(2 * x + 1, 2 * y)[c] +
                            v.image.pixel(2 * x, 2 * y + 1)[c] + v.image.pixel(2 * x + 1, 2 * y + 1)[c]) /
                           4;
        EXPECT_NEAR(d.image.pixel(x, y)[c], mean, 1e-6f);
      }
    }
  }
  EXPECT_FLOAT_EQ(d.depth_prior.at(1, 0), 3.f);
  EXPECT_EQ(d.depth_prior.at(2, 1), 0.f);
  EXPECT_EQ(d.depth_prior.at(0, 0), 0.f);
  EXPECT_TRUE(d.pseudo_clean.empty());
  EXPECT_TRUE(d.sparse_depth.empty());
}

// The scaled camera sees the same scene: its render matches the box-filtered full-size
// render (a half-pixel error in the principal point would not).
TEST(ResolutionSchedule, CoarseCameraRendersTheDownscaledImage) {
  std::mt19937_64 rng(5);
  const GaussianModel truth = KnownGaussians(rng);
  TrainView full;
  Camera& c = full.camera;
  c.width = 128;
  c.height = 96;
  c.fx = c.fy = 120.f;
  c.cx = 64.f;
  c.cy = 48.f;
  c.t[2] = 3.f;
  RenderOptions ro;
  RasterContext ctx;
  RenderModel(truth, c, ro, ctx);
  full.image = RgbImage(c.width, c.height);
  full.image.data = ctx.rgb;
  for (int factor : {2, 4}) {
    const TrainView coarse = DownscaleTrainView(full, factor);
    RenderModel(truth, coarse.camera, ro, ctx);
    const double psnr = Psnr(ctx.rgb.data(), coarse.image);
    Camera shifted = coarse.camera;
    shifted.cx += 0.5f;
    shifted.cy += 0.5f;
    RenderModel(truth, shifted, ro, ctx);
    const double shifted_psnr = Psnr(ctx.rgb.data(), coarse.image);
    EXPECT_GT(psnr, 30.0) << "factor " << factor;
    EXPECT_GT(psnr, shifted_psnr + 3.0) << "factor " << factor;
  }
}

std::vector<TrainView> FourViews(const GaussianModel& truth, int width, int height) {
  std::vector<TrainView> views;
  RasterContext ctx;
  RenderOptions ro;
  std::fill(ro.background, ro.background + 3, 1.f);
  for (int k = 0; k < 4; ++k) {
    TrainView v;
    v.name = std::string(1, char('a' + k));
    v.camera.width = width;
    v.camera.height = height;
    v.camera.fx = v.camera.fy = width * 0.9f;
    v.camera.cx = width / 2.f;
    v.camera.cy = height / 2.f;
    v.camera.t[0] = 0.15f * (k % 2) - 0.07f;
    v.camera.t[1] = 0.1f * (k / 2) - 0.05f;
    v.camera.t[2] = 3.f;
    RenderModel(truth, v.camera, ro, ctx);
    v.image = RgbImage(width, height);
    v.image.data = ctx.rgb;
    views.push_back(std::move(v));
  }
  return views;
}

TrainOptions CoarseToFineOptions() {
  TrainOptions o;
  o.iterations = 90;
  o.densify_from = 10;
  o.densify_every = 15;
  o.densify_until = 70;
  o.opacity_reset_every = 0;
  o.densify_grad_threshold = 2e-5f;
  o.lr_means = 1.6e-3f;
  o.seed = 4;
  o.resolution.stages = ParseResolutionStages("4:0.3,2:0.6");
  o.resolution.min_side = 8;
  return o;
}

// Coarse steps fit the scene (the full-size PSNR at the end is what a full-size run
// reaches), and a resume across the stage changes is exact.
TEST(ResolutionSchedule, TrainerFitsCoarseToFineAndResumesExactly) {
  std::mt19937_64 rng(11);
  const GaussianModel truth = KnownGaussians(rng);
  const auto views = FourViews(truth, 64, 48);
  const float lo[3] = {-1.f, -0.8f, -0.3f}, hi[3] = {1.f, 0.8f, 0.3f};
  const GaussianModel initial = RandomModel(40, lo, hi, 0, 5);
  TrainOptions o = CoarseToFineOptions();
  Trainer straight(initial, views, o, 1.f);
  std::vector<int> factors;
  for (int i = 0; i < o.iterations; ++i) factors.push_back(straight.Step().downscale);
  EXPECT_EQ(factors[0], 4);
  EXPECT_EQ(factors[26], 4);  // step 27 of 90 ends the 1/4 stage
  EXPECT_EQ(factors[27], 2);
  EXPECT_EQ(factors[53], 2);
  EXPECT_EQ(factors[54], 1);
  EXPECT_EQ(factors.back(), 1);
  TrainOptions full_size = o;
  full_size.resolution.stages.clear();
  Trainer reference(initial, views, full_size, 1.f);
  for (int i = 0; i < o.iterations; ++i) reference.Step();
  RasterContext ctx;
  double psnr = 0, reference_psnr = 0;
  for (const TrainView& v : views) {
    RenderModel(straight.model(), v.camera, straight.options().render, ctx);
    psnr += Psnr(ctx.rgb.data(), v.image) / views.size();
    RenderModel(reference.model(), v.camera, reference.options().render, ctx);
    reference_psnr += Psnr(ctx.rgb.data(), v.image) / views.size();
  }
  std::printf("coarse-to-fine: train PSNR %.2f dB (full size throughout: %.2f dB), %zu / %zu Gaussians\n", psnr,
              reference_psnr, straight.model().size(), reference.model().size());
  EXPECT_GT(psnr, 20.0);
  EXPECT_GT(psnr, reference_psnr - 2.0);

  test::TempDir dir;
  {
    Trainer first(initial, views, o, 1.f);
    for (int i = 0; i < 40; ++i) first.Step();  // inside the 1/2 stage
    first.SaveCheckpoint(dir / "ckpt.bin");
  }
  Trainer resumed(initial, views, o, 1.f);
  resumed.LoadCheckpoint(dir / "ckpt.bin");
  while (resumed.step() < o.iterations) resumed.Step();
  EXPECT_EQ(straight.model().means, resumed.model().means);
  EXPECT_EQ(straight.model().sh, resumed.model().sh);
  EXPECT_EQ(straight.model().opacity_logits, resumed.model().opacity_logits);
}

}  // namespace
}  // namespace smokegs::splat
