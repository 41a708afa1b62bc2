#include "smokegs/splat/train_trainer.h"

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "known_gaussians.h"
#include "smokegs/io/error.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

// 20 known Gaussians in front of a few 32x24 cameras looking down +z.
GaussianModel GroundTruth() {
  std::mt19937_64 rng(11);
  return KnownGaussians(rng);
}

std::vector<TrainView> MakeViews(const GaussianModel& truth, const float background[3]) {
  std::vector<TrainView> views;
  RasterContext ctx;
  RenderOptions ro;
  std::copy(background, background + 3, ro.background);
  for (int k = 0; k < 4; ++k) {
    TrainView v;
    v.name = std::string(1, char('a' + k));
    Camera& c = v.camera;
    c.width = 32;
    c.height = 24;
    c.fx = c.fy = 30.f;
    c.cx = 16.f;
    c.cy = 12.f;
    c.t[0] = 0.15f * (k % 2) - 0.07f;
    c.t[1] = 0.1f * (k / 2) - 0.05f;
    c.t[2] = 3.f;
    RenderModel(truth, c, ro, ctx);
    v.image = RgbImage(32, 24);
    v.image.data = ctx.rgb;
    views.push_back(std::move(v));
  }
  return views;
}

GaussianModel Initial() {
  const float lo[3] = {-1.f, -0.8f, -0.3f}, hi[3] = {1.f, 0.8f, 0.3f};
  GaussianModel m = RandomModel(40, lo, hi, 1, 5);
  return m;
}

TEST(Trainer, FitsASyntheticImage) {
  TrainOptions o;
  o.iterations = 300;
  o.densify = false;
  o.lr_means = 1.6e-3f;  // a tiny scene: a faster position rate than INRIA's
  o.lr_means_final = 1.6e-5f;
  o.sh_increase_every = 100;
  const GaussianModel truth = GroundTruth();
  Trainer trainer(Initial(), MakeViews(truth, o.background), o, 1.f);
  StepStats first = trainer.Step();
  double early = 0, late = 0, late_psnr = 0;
  for (int i = 1; i < o.iterations; ++i) {
    const StepStats s = trainer.Step();
    if (i < 10) early += s.loss / 9;
    if (i >= o.iterations - 20) {
      late += s.loss / 20;
      late_psnr += s.psnr / 20;
    }
  }
  std::printf("fit: first loss %.4f PSNR %.2f, early loss %.4f, late loss %.4f PSNR %.2f\n", first.loss, first.psnr,
              early, late, late_psnr);
  EXPECT_EQ(trainer.step(), o.iterations);
  EXPECT_EQ(trainer.model().active_sh_degree, 1);
  EXPECT_LT(late, 0.35 * early) << "first " << first.loss;
  EXPECT_GT(late_psnr, 24.0) << "first step PSNR " << first.psnr;
}

// 120 steps on the 32x24 views, densifying every 20 steps from step 20 to 100.
TrainOptions ShortDensifyingRun(float densify_grad_threshold) {
  TrainOptions o;
  o.iterations = 120;
  o.densify_from = 20;
  o.densify_every = 20;
  o.densify_until = 100;
  o.densify_grad_threshold = densify_grad_threshold;
  o.lr_means = 1.6e-3f;
  o.seed = 3;
  return o;
}

TEST(Trainer, DensifiesAndResumesBitIdentically) {
  TrainOptions o = ShortDensifyingRun(2e-5f);
  o.opacity_reset_every = 60;
  const GaussianModel truth = GroundTruth();
  const auto views = MakeViews(truth, o.background);
  Trainer straight(Initial(), views, o, 1.f);
  for (int i = 0; i < o.iterations; ++i) straight.Step();
  EXPECT_NE(straight.model().size(), 40u) << "densification did nothing";
  std::printf("densify: 40 -> %zu Gaussians\n", straight.model().size());

  test::TempDir dir;
  {
    Trainer first(Initial(), views, o, 1.f);
    for (int i = 0; i < 70; ++i) first.Step();
    first.SaveCheckpoint(dir / "ckpt.bin");
    for (int i = 0; i < 5; ++i) first.Step();  // work after the checkpoint is lost
  }
  Trainer resumed(Initial(), views, o, 1.f);
  resumed.LoadCheckpoint(dir / "ckpt.bin");
  EXPECT_EQ(resumed.step(), 70);
  while (resumed.step() < o.iterations) resumed.Step();
  const GaussianModel& a = straight.model();
  const GaussianModel& b = resumed.model();
  EXPECT_EQ(a.means, b.means);
  EXPECT_EQ(a.log_scales, b.log_scales);
  EXPECT_EQ(a.quats, b.quats);
  EXPECT_EQ(a.opacity_logits, b.opacity_logits);
  EXPECT_EQ(a.sh, b.sh);

  EXPECT_THROW(resumed.LoadCheckpoint(dir / "missing.bin"), Error);
}

// Loss weights (--Train.transmission_path): a view whose left half is wrong (a veil left in
// a de-veiled frame) pulls the fit toward it unless those pixels weigh 0; weights of 1 train
// bit-identically to none.
TEST(Trainer, LossWeightsKeepWrongPixelsOutOfTheFit) {
  TrainOptions o;
  o.iterations = 300;
  o.densify = false;
  o.lr_means = 1.6e-3f;
  o.lr_means_final = 1.6e-5f;
  o.sh_increase_every = 100;
  const GaussianModel truth = GroundTruth();
  const std::vector<TrainView> clean = MakeViews(truth, o.background);
  std::vector<TrainView> veiled = clean;
  for (TrainView& v : veiled) {
    for (int y = 0; y < v.image.height; ++y) {
      for (int x = 0; x < v.image.width / 2; ++x) {
        for (int c = 0; c < 3; ++c) v.image.data[(size_t(y) * v.image.width + x) * 3 + c] = c == 0 ? 1.f : 0.2f;
      }
    }
  }
  // Each view veiled on its left half, except the last, which sees everything clearly.
  std::vector<TrainView> unweighted(veiled.begin(), veiled.end() - 1);
  unweighted.push_back(clean.back());
  std::vector<TrainView> weighted = unweighted;
  for (size_t k = 0; k + 1 < weighted.size(); ++k) {
    TrainView& v = weighted[k];
    v.loss_weight = FloatImage(v.image.width, v.image.height, 1.f);
    for (int y = 0; y < v.image.height; ++y) {
      for (int x = 0; x < v.image.width / 2; ++x) v.loss_weight.at(x, y) = 0.f;
    }
  }
  auto error_to_truth = [&](const std::vector<TrainView>& views) {
    Trainer trainer(Initial(), views, o, 1.f);
    for (int i = 0; i < o.iterations; ++i) trainer.Step();
    RasterContext ctx;
    double se = 0;
    size_t n = 0;
    for (const TrainView& v : clean) {
      RenderModel(trainer.model(), v.camera, trainer.options().render, ctx);
      for (size_t i = 0; i < ctx.rgb.size(); ++i, ++n)
        se += (ctx.rgb[i] - v.image.data[i]) * (ctx.rgb[i] - v.image.data[i]);
    }
    return se / double(n);
  };
  const double mse_unweighted = error_to_truth(unweighted), mse_weighted = error_to_truth(weighted);
  std::printf("loss weights: MSE to the clean views %.5f unweighted, %.5f weighted\n", mse_unweighted, mse_weighted);
  EXPECT_LT(mse_weighted, 0.5 * mse_unweighted);

  std::vector<TrainView> ones = clean;
  for (TrainView& v : ones) v.loss_weight = FloatImage(v.image.width, v.image.height, 1.f);
  TrainOptions brief = o;
  brief.iterations = 30;
  Trainer a(Initial(), clean, brief, 1.f), b(Initial(), ones, brief, 1.f);
  for (int i = 0; i < brief.iterations; ++i) EXPECT_EQ(a.Step().loss, b.Step().loss) << "step " << i;
  EXPECT_EQ(a.model().means, b.model().means);
}

TEST(Trainer, DensifyGradientScale) {
  EXPECT_FLOAT_EQ(DensifyGradientScale(320, 240, 1000.f), std::sqrt(320.f * 240.f) / 1000.f);
  EXPECT_FLOAT_EQ(DensifyGradientScale(1800, 1200, 1000.f), 1.f);  // RealX3D size: INRIA's threshold
  EXPECT_FLOAT_EQ(DensifyGradientScale(32, 24, 0.f), 1.f);         // off
  TrainOptions o;
  o.densify_reference_side = -1.f;
  EXPECT_THROW(o.Check(), Error);
}

// Small frames scale their gradient statistic: fewer Gaussians grow from the same
// threshold; a reference at or below the frames' size changes nothing, to the bit.
TEST(Trainer, SmallFramesDensifyLessAtTheSameThreshold) {
  const TrainOptions o = ShortDensifyingRun(2e-4f);
  const auto views = MakeViews(GroundTruth(), o.background);
  auto train = [&](float reference_side) {
    TrainOptions oo = o;
    oo.densify_reference_side = reference_side;
    Trainer t(Initial(), views, oo, 1.f);
    while (t.step() < oo.iterations) t.Step();
    return t.model();
  };
  const GaussianModel off = train(0.f), below = train(std::sqrt(32.f * 24.f)), scaled = train(1000.f);
  std::printf("densify 32x24: off %zu Gaussians, reference 27.7 px %zu, 1000 px %zu\n", off.size(), below.size(),
              scaled.size());
  EXPECT_GT(off.size(), 40u) << "densification did nothing";
  EXPECT_EQ(below.means, off.means);
  EXPECT_EQ(below.sh, off.sh);
  EXPECT_LT(scaled.size() - 40, (off.size() - 40) / 2);
}

TEST(Trainer, CapsTheGaussianCount) {
  TrainOptions o;
  o.iterations = 60;
  o.densify_from = 10;
  o.densify_every = 10;
  o.densify_grad_threshold = 1e-9f;
  o.prune_opacity = 1e-6f;
  o.max_gaussians = 50;
  const auto views = MakeViews(GroundTruth(), o.background);
  Trainer t(Initial(), views, o, 1.f);
  for (int i = 0; i < o.iterations; ++i) {
    t.Step();
    ASSERT_LE(t.model().size(), 50u);
  }
  EXPECT_GT(t.model().size(), 40u);
}

TEST(Trainer, InitialisationFromPoints) {
  const std::vector<float> xyz = {0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3};
  const std::vector<float> rgb = {0.5f, 1.f, 0.f, 0, 0, 0, 1, 1, 1, 0.2f, 0.4f, 0.6f};
  const auto dist = MeanNeighbourDistanceBruteForce(xyz, 3);
  // Point 0: neighbours at 1, 2, 3 -> sqrt((1 + 4 + 9) / 3).
  EXPECT_NEAR(dist[0], std::sqrt(14.f / 3.f), 1e-6);
  const GaussianModel m = ModelFromPoints(xyz, rgb, dist, 3);
  ASSERT_EQ(m.size(), 4u);
  EXPECT_EQ(m.sh_stride(), 16);
  EXPECT_NEAR(m.sh[1], (1.f - 0.5f) / kShC0, 1e-5);
  EXPECT_NEAR(m.sh[0], 0.f, 1e-7);
  EXPECT_NEAR(Sigmoid(m.opacity_logits[2]), 0.1f, 1e-6);
  EXPECT_NEAR(std::exp(m.log_scales[0]), dist[0], 1e-5);
  EXPECT_EQ(m.quats[0], 1.f);
  EXPECT_EQ(m.sh[16 * 3 * 1 + 3], 0.f);  // higher SH start at zero
}

TEST(Trainer, SceneExtentAndRandomInitialisation) {
  std::vector<Camera> cameras(2);
  cameras[0].t[0] = 1.f;   // centre (-1, 0, 0)
  cameras[1].t[0] = -1.f;  // centre (1, 0, 0)
  EXPECT_NEAR(SceneExtent(cameras), 1.1f, 1e-6);
  const float lo[3] = {-1, 2, 3}, hi[3] = {1, 4, 7};
  const GaussianModel m = RandomModel(500, lo, hi, 2, 9);
  ASSERT_EQ(m.size(), 500u);
  EXPECT_EQ(m.sh_stride(), 9);
  for (size_t i = 0; i < m.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      ASSERT_GE(m.means[i * 3 + c], lo[c]);
      ASSERT_LE(m.means[i * 3 + c], hi[c]);
    }
  // Spacing (volume / N)^(1/3) = (2 * 2 * 4 / 500)^(1/3).
  EXPECT_NEAR(std::exp(m.log_scales[0]), std::cbrt(16.0 / 500.0), 1e-5);
  const GaussianModel again = RandomModel(500, lo, hi, 2, 9);
  EXPECT_EQ(m.means, again.means);
}

}  // namespace
}  // namespace smokegs::splat
