// The trainer's medium branch (issue 17): a tiny scene behind a known 3D medium (thicker
// on one side), trained through the medium composite; exact resume; checkpoint errors.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "known_gaussians.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/splat/medium.h"
#include "smokegs/splat/train_run.h"
#include "smokegs/splat/train_trainer.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

GaussianModel Initial() {
  const float lo[3] = {-2.6f, -2.f, -0.3f}, hi[3] = {2.6f, 2.f, 1.f};
  return RandomModel(200, lo, hi, 1, 5);
}

struct MediumScene {
  std::vector<TrainView> views;
  std::vector<RgbImage> clean;
  std::vector<FloatImage> depth;  // the true camera z (0: nothing hit)
  MediumGrid truth;
};

Camera ViewCamera(int k) {
  Camera c;
  c.width = 32;
  c.height = 24;
  c.fx = c.fy = 30.f;
  c.cx = 16.f;
  c.cy = 12.f;
  c.t[0] = 0.12f * (k % 3) - 0.12f;
  c.t[1] = 0.1f * (k / 3) - 0.05f;
  c.t[2] = 3.f + 0.4f * (k % 2);
  return c;
}

// The true medium: over the cameras and the scene, thicker towards +x (optical depth to
// the backdrop from about 0.3 on the left to 1.2 on the right), warm airlight.
MediumGrid TrueMedium() {
  MediumGrid g;
  g.size = 8;
  const float origin[3] = {-3.f, -2.5f, -4.f}, extent[3] = {6.f, 5.f, 5.5f};
  std::copy(origin, origin + 3, g.origin);
  std::copy(extent, extent + 3, g.extent);
  g.scale = 0.2f;
  const float air[3] = {0.85f, 0.78f, 0.7f};
  std::copy(air, air + 3, g.airlight);
  for (int z = 0; z < 8; ++z)
    for (int y = 0; y < 8; ++y)
      for (int x = 0; x < 8; ++x) g.raw.push_back(-1.f + 0.4f * x);
  return g;
}

MediumScene MakeMediumScene(const float background[3], const MediumGrid& medium = TrueMedium()) {
  const GaussianModel truth = KnownGaussiansWithBackdrop();
  MediumScene scene;
  scene.truth = medium;
  RasterContext ctx;
  RenderOptions ro;
  std::copy(background, background + 3, ro.background);
  MediumOptions mo;
  mo.grid_size = 8;
  mo.drift_size = 0;
  mo.lattice_stride = 1;
  mo.ray_samples = 64;
  MediumWorkspace ws;
  std::mt19937_64 rng(3);
  std::normal_distribution<float> noise;
  for (int k = 0; k < 6; ++k) {
    TrainView v;
    v.name = std::string(1, char('a' + k));
    v.camera = ViewCamera(k);
    RenderModel(truth, v.camera, ro, ctx);
    RgbImage clean(32, 24);
    clean.data = ctx.rgb;
    v.image = RgbImage(32, 24);
    std::vector<float> t(32 * 24);
    MediumCompositeForward(ctx.rgb.data(), ctx.depth.data(), v.camera, scene.truth, MediumView{}, mo, ws,
                           v.image.data.data(), t.data());
    v.pseudo_clean = RgbImage(32, 24);
    for (size_t i = 0; i < clean.data.size(); ++i) {
      v.pseudo_clean.data[i] = std::clamp(0.9f * clean.data[i] + 0.05f + 0.05f * noise(rng), 0.f, 1.f);
    }
    FloatImage depth(32, 24);
    depth.data = ctx.depth;
    scene.depth.push_back(std::move(depth));
    scene.clean.push_back(std::move(clean));
    scene.views.push_back(std::move(v));
  }
  return scene;
}

TrainOptions MediumTinyOptions(TrainBranch branch, int iterations) {
  TrainOptions o;
  o.branch = branch;
  o.iterations = iterations;
  o.densify = false;
  o.lr_means = 1.6e-3f;
  o.lr_means_final = 1.6e-5f;
  o.sh_increase_every = 100;
  o.medium.grid_size = 8;
  o.medium.drift_size = 2;
  o.medium.lattice_stride = 2;
  o.medium.ray_samples = 32;
  o.medium.lr_density = 0.05f;
  o.medium.lr_airlight = 0.02f;
  return o;
}

// Runs `iterations` steps; the last step's statistics.
StepStats Train(Trainer& t, int iterations) {
  StepStats last;
  for (int i = 0; i < iterations; ++i) last = t.Step();
  return last;
}

double CleanPsnr(const Trainer& t, const MediumScene& scene) {
  RasterContext ctx;
  double sum = 0;
  for (size_t k = 0; k < scene.views.size(); ++k) {
    RenderModel(t.model(), scene.views[k].camera, t.options().render, ctx);
    sum += Psnr(ctx.rgb.data(), scene.clean[k]);
  }
  return sum / scene.views.size();
}

// Sums of the learned node densities over the box's left (x < G/2) and right halves.
std::pair<double, double> DensityLeftRight(const MediumGrid& g) {
  std::vector<float> sigma;
  MediumNodeDensities(g, MediumView{}, sigma);
  double left = 0, right = 0;
  for (int z = 0; z < g.size; ++z)
    for (int y = 0; y < g.size; ++y)
      for (int x = 0; x < g.size; ++x) (x < g.size / 2 ? left : right) += sigma[(size_t(z) * g.size + y) * g.size + x];
  return {left, right};
}

TEST(MediumTrainer, LearnsTheMediumAndBeatsTheSourceOnSmokyFrames) {
  const int iterations = 600;
  TrainOptions o = MediumTinyOptions(TrainBranch::kMedium, iterations);
  const MediumScene scene = MakeMediumScene(o.background);
  Trainer medium(Initial(), scene.views, o, 1.f);
  const StepStats last = Train(medium, iterations);
  Trainer source(Initial(), scene.views, MediumTinyOptions(TrainBranch::kSource, iterations), 1.f);
  Train(source, iterations);
  const double medium_psnr = CleanPsnr(medium, scene), source_psnr = CleanPsnr(source, scene);

  // The learned density should rise towards +x like the truth's: compare the mean node
  // density of the box's right and left halves (the learned box differs from the truth's,
  // so compare within the learned grid).
  const MediumGrid& g = medium.medium();
  const auto [left, right] = DensityLeftRight(g);
  std::printf(
      "medium: clean PSNR %.2f dB (source on smoky frames %.2f), composite PSNR %.2f, A %.3f %.3f %.3f "
      "(true 0.85 0.78 0.70), density right/left %.2f\n",
      medium_psnr, source_psnr, last.psnr, g.airlight[0], g.airlight[1], g.airlight[2], right / left);
  EXPECT_GT(medium_psnr, source_psnr + 5.0);
  EXPECT_GT(last.psnr, 28.0);
  // The truth's ratio is 2.8 (softplus of -1 + 0.4 x); the fit finds the direction but only
  // about 1.2 of it, and rounding moves it: 1.20 with the scalar projection backward, 1.19
  // without -march=native and with the lane-wise backward (ulp-level differences over 600
  // steps). The bound tests the direction, with room for that.
  EXPECT_GT(right, 1.1 * left);
  // The airlight the frames show is A * exposure (their gauge is fixed by the exposure prior).
  double exposure = 0;
  for (const MediumView& v : medium.medium_views()) exposure += std::exp(v.log_exposure) / scene.views.size();
  std::printf("medium: mean exposure %.3f, effective airlight %.3f %.3f %.3f\n", exposure, g.airlight[0] * exposure,
              g.airlight[1] * exposure, g.airlight[2] * exposure);
  // Measured: about 0.15 too bright in every channel, with a thinner medium to match (a
  // brighter veil of lower opacity looks alike; the biased pseudo-clean prior tips it).
  EXPECT_NEAR(g.airlight[0] * exposure, 0.85, 0.2);
  EXPECT_NEAR(g.airlight[2] * exposure, 0.70, 0.2);
  EXPECT_GT(g.airlight[0], g.airlight[2] + 0.05f);  // warm
  for (const MediumView& v : medium.medium_views()) EXPECT_GT(v.mean_optical_depth, 0.f);
}

// Mean PSNR of the trainer's re-smoked renders against the smoky training frames.
double CompositePsnr(const Trainer& t, const MediumScene& scene) {
  RasterContext ctx;
  MediumWorkspace ws;
  double sum = 0;
  for (size_t k = 0; k < scene.views.size(); ++k) {
    const TrainView& v = scene.views[k];
    RenderModel(t.model(), v.camera, t.options().render, ctx);
    std::vector<float> composite(ctx.rgb.size()), transmission(ctx.depth.size());
    MediumCompositeForward(ctx.rgb.data(), ctx.depth.data(), v.camera, t.medium(), t.medium_views()[k],
                           t.options().medium, ws, composite.data(), transmission.data());
    sum += Psnr(composite.data(), v.image);
  }
  return sum / double(scene.views.size());
}

TEST(MediumTrainer, AnAirlightFieldLearnsAVeilLitUnevenly) {
  // The true veil brightens toward +y: log multiplier 0.5 * world y (x1.8 across the rays'
  // midpoints, which lie within y = +-0.6). Both media reproduce the smoky frames (the
  // Gaussians can take up the veil's gradient), but with one airlight the clean render
  // keeps it: --Medium.airlight_field_size 4 learns the direction and a cleaner render
  // (measured 21.5 against 17.9 dB).
  const int iterations = 600;
  MediumGrid lit = TrueMedium();
  lit.airlight_field_size = 8;
  for (int z = 0; z < 8; ++z)
    for (int y = 0; y < 8; ++y)
      for (int x = 0; x < 8; ++x) {
        const float f = 0.5f * (lit.origin[1] + lit.extent[1] * float(y) / 7.f);
        lit.airlight_field.insert(lit.airlight_field.end(), {f, f, f});
      }
  TrainOptions o = MediumTinyOptions(TrainBranch::kMedium, iterations);
  const MediumScene scene = MakeMediumScene(o.background, lit);
  Trainer one(Initial(), scene.views, o, 1.f);
  Train(one, iterations);
  o.medium.airlight_field_size = 4;
  o.medium.lr_airlight_field = 0.05f;
  Trainer field(Initial(), scene.views, o, 1.f);
  Train(field, iterations);
  const double one_psnr = CompositePsnr(one, scene), field_psnr = CompositePsnr(field, scene);
  const MediumGrid& g = field.medium();
  ASSERT_EQ(g.airlight_field.size(), size_t(4 * 4 * 4 * 3));
  // Mean log multiplier of the two middle node layers along y (the rays' midpoints lie
  // between them; the box spans the cameras and the scene).
  double below = 0, above = 0;
  for (size_t j = 0; j < g.airlight_field.size(); ++j) {
    const int y = int(j / 3 / 4) % 4;
    if (y == 1) below += g.airlight_field[j] / 48.0;
    if (y == 2) above += g.airlight_field[j] / 48.0;
  }
  std::printf(
      "airlight field: composite PSNR %.2f dB (one airlight %.2f), clean %.2f (%.2f), log multiplier %.3f "
      "below the middle, %.3f above\n",
      field_psnr, one_psnr, CleanPsnr(field, scene), CleanPsnr(one, scene), below, above);
  EXPECT_GT(CleanPsnr(field, scene), CleanPsnr(one, scene) + 2.0);
  EXPECT_GT(field_psnr, 33.0);
  EXPECT_GT(one_psnr, 33.0);
  EXPECT_GT(above, below + 0.1);
}

TEST(MediumTrainer, PerGaussianFormLearnsTheMediumToo) {
  // --Medium.per_gaussian 1 on the same scene (made with the surface form: one opaque
  // backdrop behind a few Gaussians, where the two forms nearly agree).
  const int iterations = 600;
  TrainOptions o = MediumTinyOptions(TrainBranch::kMedium, iterations);
  o.medium.per_gaussian = true;
  const MediumScene scene = MakeMediumScene(o.background);
  Trainer medium(Initial(), scene.views, o, 1.f);
  const StepStats last = Train(medium, iterations);
  Trainer source(Initial(), scene.views, MediumTinyOptions(TrainBranch::kSource, iterations), 1.f);
  Train(source, iterations);
  const double medium_psnr = CleanPsnr(medium, scene), source_psnr = CleanPsnr(source, scene);
  const MediumGrid& g = medium.medium();
  const auto [left, right] = DensityLeftRight(g);
  std::printf("per-Gaussian medium: clean PSNR %.2f dB (source %.2f), composite PSNR %.2f, density right/left %.2f\n",
              medium_psnr, source_psnr, last.psnr, right / left);
  EXPECT_GT(medium_psnr, source_psnr + 5.0);
  EXPECT_GT(last.psnr, 28.0);
  EXPECT_GT(right, 1.2 * left);
  EXPECT_GT(g.airlight[0], g.airlight[2] + 0.05f);  // warm
}

// Mean |rendered depth - true depth| over the pixels that hit the scene.
double DepthError(const Trainer& t, const MediumScene& scene) {
  RasterContext ctx;
  double sum = 0;
  size_t n = 0;
  for (size_t k = 0; k < scene.views.size(); ++k) {
    RenderModel(t.model(), scene.views[k].camera, t.options().render, ctx);
    for (size_t i = 0; i < ctx.depth.size(); ++i) {
      if (scene.depth[k].data[i] <= 0) continue;
      sum += std::abs(ctx.depth[i] - scene.depth[k].data[i]);
      ++n;
    }
  }
  return sum / double(n);
}

TEST(MediumTrainer, MediumDepthFollowsTheDepthPriors) {
  // medium_depth: the medium with the depth donors' ray-cast and sparse depth terms. Given
  // the true depth as both priors (sparse: every 7th pixel), its depth is closer to the
  // truth than the plain medium's (measured 0.08 vs 0.70) and its clean render stays close
  // (26.7 vs 27.7 dB: the depth terms compete with the photometric fit in 400 steps).
  const int iterations = 400;
  TrainOptions o = MediumTinyOptions(TrainBranch::kMediumDepth, iterations);
  o.smoke.depth_prior_weight = o.smoke.sparse_depth_weight = 0.2f;
  MediumScene scene = MakeMediumScene(o.background);
  for (size_t k = 0; k < scene.views.size(); ++k) {
    scene.views[k].depth_prior = scene.depth[k];
    scene.views[k].sparse_depth = FloatImage(32, 24);
    for (size_t i = 0; i < scene.depth[k].data.size(); i += 7) {
      scene.views[k].sparse_depth.data[i] = scene.depth[k].data[i];
    }
  }
  Trainer with_depth(Initial(), scene.views, o, 1.f);
  const StepStats last = Train(with_depth, iterations);
  Trainer plain(Initial(), scene.views, MediumTinyOptions(TrainBranch::kMedium, iterations), 1.f);
  Train(plain, iterations);
  const double err_depth = DepthError(with_depth, scene), err_plain = DepthError(plain, scene);
  const double psnr_depth = CleanPsnr(with_depth, scene), psnr_plain = CleanPsnr(plain, scene);
  std::printf("medium_depth: depth error %.3f (medium %.3f), clean PSNR %.2f (medium %.2f), depth L1 %.3f\n", err_depth,
              err_plain, psnr_depth, psnr_plain, last.depth_prior_l1);
  EXPECT_GT(last.depth_prior_l1, 0.0);  // the term is on
  EXPECT_LT(err_depth, 0.8 * err_plain);
  EXPECT_GT(psnr_depth, psnr_plain - 1.5);
  // Without its priors the branch refuses to start, naming the option.
  scene.views[0].depth_prior = FloatImage();
  EXPECT_ERROR_CONTAINS(Trainer(Initial(), scene.views, o, 1.f), "depth_prior_path");
}

// --Medium.prior_smoke_power: the pseudo-clean prior's confidence times (1 - T)^p, T the
// medium's own transmission. The first step's statistic, recomputed from the initial state.
TEST(MediumTrainer, ThePseudoCleanPriorIsScaledByTheMediumsSmoke) {
  TrainOptions o = MediumTinyOptions(TrainBranch::kMedium, 10);
  const MediumScene scene = MakeMediumScene(o.background);
  const Trainer initial(Initial(), scene.views, o, 1.f);
  std::vector<double> stat;
  int view = -1;
  for (float power : {0.f, 2.f}) {
    TrainOptions p = o;
    p.medium.prior_smoke_power = power;
    Trainer t(Initial(), scene.views, p, 1.f);
    const StepStats first = t.Step();
    stat.push_back(first.clean_prior);
    view = first.view;
  }
  ASSERT_GE(view, 0);
  const TrainView& v = scene.views[size_t(view)];
  RenderOptions ro = initial.options().render;
  ro.sh_degree = 0;  // the first step renders the base colour only
  RasterContext ctx;
  RenderModel(initial.model(), v.camera, ro, ctx);
  MediumWorkspace ws;
  std::vector<float> composite(ctx.rgb.size()), t(ctx.rgb.size() / 3);
  MediumCompositeForward(ctx.rgb.data(), ctx.depth.data(), v.camera, initial.medium(),
                         initial.medium_views()[size_t(view)], o.medium, ws, composite.data(), t.data());
  double plain = 0, scaled = 0, mean_t = 0;
  for (size_t i = 0; i < ctx.rgb.size(); ++i) {
    const float one_minus = 1.f - std::abs(v.pseudo_clean.data[i] - v.image.data[i]);
    const double conf = std::max(one_minus * one_minus, o.smoke.confidence_floor);
    const double d = std::abs(ctx.rgb[i] - v.pseudo_clean.data[i]);
    plain += conf * d;
    scaled += conf * (1 - t[i / 3]) * (1 - t[i / 3]) * d;
    mean_t += t[i / 3];
  }
  plain /= double(ctx.rgb.size());
  scaled /= double(ctx.rgb.size());
  mean_t /= double(ctx.rgb.size());
  EXPECT_GT(mean_t, 0.2);  // a medium that is there, but not opaque
  EXPECT_LT(mean_t, 0.95);
  EXPECT_NEAR(stat[0], plain, 1e-5 * plain);
  EXPECT_NEAR(stat[1], scaled, 1e-4 * scaled);
  EXPECT_LT(stat[1], 0.9 * stat[0]);

  o.medium.prior_smoke_power = -1;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.prior_smoke_power");
  o.medium.prior_smoke_power = 1;
  o.medium.clean_prior_weight = -0.1f;
  EXPECT_ERROR_CONTAINS(o.Check(), "--Medium.clean_prior_weight");
}

// A run straight through, and one checkpointed at step 30 to `checkpoint` and resumed.
std::pair<std::unique_ptr<Trainer>, std::unique_ptr<Trainer>> StraightAndResumed(
    const TrainOptions& o, const MediumScene& scene, const std::filesystem::path& checkpoint) {
  auto straight = std::make_unique<Trainer>(Initial(), scene.views, o, 1.f);
  Train(*straight, o.iterations);
  {
    Trainer first(Initial(), scene.views, o, 1.f);
    Train(first, 30);
    first.SaveCheckpoint(checkpoint);
  }
  auto resumed = std::make_unique<Trainer>(Initial(), scene.views, o, 1.f);
  resumed->LoadCheckpoint(checkpoint);
  while (resumed->step() < o.iterations) resumed->Step();
  return {std::move(straight), std::move(resumed)};
}

TEST(MediumTrainer, ResumesBitIdenticallyAndRefusesOtherCheckpoints) {
  TrainOptions o = MediumTinyOptions(TrainBranch::kMedium, 50);
  o.smoke.warmup = 15;  // the medium learns before and after the checkpoint
  const MediumScene scene = MakeMediumScene(o.background);
  test::TempDir dir;
  const auto [straight_run, resumed_run] = StraightAndResumed(o, scene, dir / "ckpt.bin");
  const Trainer& straight = *straight_run;
  const Trainer& resumed = *resumed_run;
  EXPECT_EQ(straight.model().means, resumed.model().means);
  EXPECT_EQ(straight.model().sh, resumed.model().sh);
  EXPECT_EQ(straight.medium().raw, resumed.medium().raw);
  EXPECT_NE(straight.medium().raw, std::vector<float>(straight.medium().raw.size(), 0.f)) << "the grid did not learn";
  for (int c = 0; c < 3; ++c) EXPECT_EQ(straight.medium().airlight[c], resumed.medium().airlight[c]);
  for (size_t k = 0; k < scene.views.size(); ++k) {
    EXPECT_EQ(straight.medium_views()[k].drift, resumed.medium_views()[k].drift);
    EXPECT_EQ(straight.medium_views()[k].log_exposure, resumed.medium_views()[k].log_exposure);
  }

  // With an airlight field: resumed bit-identically too; a run without one refuses it.
  TrainOptions with_field = o;
  with_field.medium.airlight_field_size = 3;
  const auto [field_straight, field_resumed] = StraightAndResumed(with_field, scene, dir / "field.bin");
  EXPECT_EQ(field_straight->medium().airlight_field, field_resumed->medium().airlight_field);
  EXPECT_NE(field_straight->medium().airlight_field, std::vector<float>(3 * 3 * 3 * 3, 0.f))
      << "the field did not learn";
  EXPECT_EQ(field_straight->model().means, field_resumed->model().means);
  Trainer no_field(Initial(), scene.views, o, 1.f);
  EXPECT_ERROR_CONTAINS(no_field.LoadCheckpoint(dir / "field.bin"), "field.bin");
  Trainer field_without(Initial(), scene.views, with_field, 1.f);  // a checkpoint written without one
  EXPECT_ERROR_CONTAINS(field_without.LoadCheckpoint(dir / "ckpt.bin"), "ckpt.bin", "airlight field");
  TrainOptions bigger_field = with_field;
  bigger_field.medium.airlight_field_size = 4;
  Trainer wrong_field(Initial(), scene.views, bigger_field, 1.f);
  EXPECT_ERROR_CONTAINS(wrong_field.LoadCheckpoint(dir / "field.bin"), "field.bin", "--Medium.airlight_field_size");

  TrainOptions other = o;
  other.branch = TrainBranch::kEnsembleSpatial;
  Trainer spatial(Initial(), scene.views, other, 1.f);
  EXPECT_ERROR_CONTAINS(spatial.LoadCheckpoint(dir / "ckpt.bin"), "ckpt.bin", "medium");
  TrainOptions bigger = o;
  bigger.medium.grid_size = 12;
  Trainer wrong_grid(Initial(), scene.views, bigger, 1.f);
  EXPECT_ERROR_CONTAINS(wrong_grid.LoadCheckpoint(dir / "ckpt.bin"), "ckpt.bin", "--Medium.grid_size");
}

TEST(MediumCompositeOptions, ReadFromTheModelsOptionsJson) {
  // render re-smokes a model with the composite options it was trained with.
  test::TempDir dir;
  WriteFileAtomic(dir / "options.json", R"({"medium": {"ray_samples": 20, "lattice_stride": 2, "linearize": 2.2}})");
  MediumOptions o = MediumCompositeOptions(dir.path());
  EXPECT_EQ(o.ray_samples, 20);
  EXPECT_EQ(o.lattice_stride, 2);
  EXPECT_FLOAT_EQ(o.linearize, 2.2f);
  EXPECT_FALSE(o.per_gaussian);
  WriteFileAtomic(dir / "options.json", R"({"medium": {"per_gaussian": true}})");
  EXPECT_TRUE(MediumCompositeOptions(dir.path()).per_gaussian);
  // A model written before these were recorded: the defaults.
  WriteFileAtomic(dir / "options.json", R"({"medium": {"file": "medium.bin"}})");
  o = MediumCompositeOptions(dir.path());
  EXPECT_EQ(o.ray_samples, MediumOptions{}.ray_samples);
  EXPECT_FLOAT_EQ(o.linearize, 1.f);
  WriteFileAtomic(dir / "options.json", R"({"medium": {"lattice_stride": 0}})");
  EXPECT_ERROR_CONTAINS(MediumCompositeOptions(dir.path()), "options.json");
  WriteFileAtomic(dir / "options.json", "{not json");
  EXPECT_ERROR_CONTAINS(MediumCompositeOptions(dir.path()), "options.json");
}

}  // namespace
}  // namespace smokegs::splat
