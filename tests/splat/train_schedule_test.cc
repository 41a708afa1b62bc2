// The schedule derived from the run length (issue 21): INRIA's values at 30,000 steps,
// growth then settling in short runs, explicit options winning, and the CLI showing and
// recording what it used.
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/splat/train_run.h"
#include "smokegs/splat/train_schedule.h"
#include "smokegs/splat/train_trainer.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs::splat {
namespace {

TEST(TrainSchedule, ThirtyThousandStepsAreInriasValues) {
  for (TrainBranch b : {TrainBranch::kSource, TrainBranch::kDepthPrior}) {
    const TrainSchedule s = DeriveSchedule(30000, b);
    EXPECT_EQ(s.densify_from, 500);
    EXPECT_EQ(s.densify_until, 15000);
    EXPECT_EQ(s.densify_every, 100);
    EXPECT_EQ(s.opacity_reset_every, 3000);
    EXPECT_EQ(s.sh_increase_every, 1000);
    EXPECT_FLOAT_EQ(s.lr_means_final, 1.6e-6f);
    EXPECT_FLOAT_EQ(s.densify_grad_threshold, 2e-4f);
    EXPECT_EQ(s.smoke_warmup, 200);
  }
  // And the trainer's own defaults are the same values.
  const TrainOptions o;
  const TrainSchedule s = DeriveSchedule(30000, TrainBranch::kSource);
  EXPECT_EQ(o.densify_from, s.densify_from);
  EXPECT_EQ(o.densify_until, s.densify_until);
  EXPECT_EQ(o.densify_every, s.densify_every);
  EXPECT_EQ(o.opacity_reset_every, s.opacity_reset_every);
  EXPECT_EQ(o.sh_increase_every, s.sh_increase_every);
  EXPECT_EQ(o.smoke.warmup, s.smoke_warmup);
}

struct Expected {
  int iterations, from, until, every, reset, sh, warmup;
};

TEST(TrainSchedule, ShortRunsGrowEarlyAndSettle) {
  const Expected table[] = {
      {300, 60, 150, 30, 0, 30, 60},       {500, 100, 250, 50, 0, 50, 100},          {1000, 200, 500, 100, 0, 100, 200},
      {5000, 500, 2500, 100, 0, 500, 200}, {15000, 500, 7500, 100, 1500, 1000, 200},
  };
  for (const Expected& e : table) {
    SCOPED_TRACE(e.iterations);
    const TrainSchedule s = DeriveSchedule(e.iterations, TrainBranch::kEnsembleSpatial);
    EXPECT_EQ(s.densify_from, e.from);
    EXPECT_EQ(s.densify_until, e.until);
    EXPECT_EQ(s.densify_every, e.every);
    EXPECT_EQ(s.opacity_reset_every, e.reset);
    EXPECT_EQ(s.sh_increase_every, e.sh);
    EXPECT_EQ(s.smoke_warmup, e.warmup);
    // Several densification rounds, then at least half the run without growth; SH degree
    // 3 reached within the first third.
    EXPECT_GE((s.densify_until - s.densify_from) / s.densify_every, 3);
    EXPECT_LE(s.densify_until, e.iterations / 2);
    EXPECT_LE(3 * s.sh_increase_every, e.iterations * 3 / 10 + 1);
  }
  // Longer than INRIA: its absolute schedule, the extra steps settle.
  const TrainSchedule s = DeriveSchedule(60000, TrainBranch::kSource);
  EXPECT_EQ(s.densify_until, 15000);
  EXPECT_EQ(s.opacity_reset_every, 3000);
}

TEST(TrainSchedule, ExplicitOptionsWin) {
  TrainOptions o;
  o.iterations = 500;
  o.densify_from = 7;
  o.opacity_reset_every = 123;
  ApplySchedule(
      DeriveSchedule(500, TrainBranch::kSource),
      [](const std::string& name) { return name == "Train.densify_from" || name == "Train.opacity_reset_every"; }, o);
  EXPECT_EQ(o.densify_from, 7);
  EXPECT_EQ(o.opacity_reset_every, 123);
  EXPECT_EQ(o.densify_until, 250);
  EXPECT_EQ(o.densify_every, 50);
  EXPECT_EQ(o.sh_increase_every, 50);
  EXPECT_NO_THROW(o.Check());
  // 0 = no reset is a valid setting; negative is not.
  o.opacity_reset_every = 0;
  EXPECT_NO_THROW(o.Check());
  o.opacity_reset_every = -1;
  EXPECT_THROW(o.Check(), Error);
}

TEST(TrainSchedule, CoarseToFineByDefaultAndFullSizeOnRequest) {
  const TrainSchedule s = DeriveSchedule(5000, TrainBranch::kSource);
  EXPECT_EQ(FormatResolutionStages(s.resolution_stages), "4:0.5,2:0.9");
  TrainOptions derived, full;
  derived.iterations = full.iterations = 5000;
  ApplySchedule(
      s, [](const std::string&) { return false; }, derived);
  EXPECT_EQ(DownscaleFactorAt(derived.resolution, 1, 5000, 1800, 1200), 4);
  EXPECT_EQ(DownscaleFactorAt(derived.resolution, 4600, 5000, 1800, 1200), 1);
  EXPECT_EQ(DownscaleFactorAt(derived.resolution, 1, 5000, 640, 480), 1);  // 240 px < 256
  EXPECT_NE(DescribeSchedule(derived).find("resolution 4:0.5,2:0.9"), std::string::npos) << DescribeSchedule(derived);
  // `--Train.resolution_schedule full` (set explicitly): the paper's full-size recipe.
  ApplySchedule(
      s, [](const std::string& name) { return name == "Train.resolution_schedule"; }, full);
  EXPECT_TRUE(full.resolution.stages.empty());
  EXPECT_EQ(DescribeSchedule(full).find("resolution"), std::string::npos);
}

TEST(TrainSchedule, DescriptionNamesEveryPart) {
  TrainOptions o;
  o.iterations = 500;
  ApplySchedule(
      DeriveSchedule(500, TrainBranch::kSource), [](const std::string&) { return false; }, o);
  const std::string text = DescribeSchedule(o);
  EXPECT_NE(text.find("densify 100..250 every 50"), std::string::npos) << text;
  EXPECT_NE(text.find("no opacity reset"), std::string::npos) << text;
  EXPECT_NE(text.find("SH +1 every 50"), std::string::npos) << text;
}

// A train_log.jsonl of steps 1..100: loss `before` at 1/`coarse` size up to step 90, then
// `last` at full size.
std::string SettlingLog(double before, double last, int coarse) {
  std::string log;
  for (int step = 1; step <= 100; ++step) {
    const bool last_tenth = step > 90;
    log += nlohmann::json{{"step", step},
                          {"loss", last_tenth ? last : before},
                          {"num_gaussians", last_tenth ? 120 : 100},
                          {"downscale", last_tenth ? 1 : coarse}}
               .dump() +
           "\n";
  }
  return log;
}

TEST(TrainSchedule, SettlingComparesTheLastTenthAndSaysWhenTheResolutionDiffers) {
  test::TempDir dir;
  const fs::path log = dir / "train_log.jsonl";
  // Coarse to fine: the loss doubles because the target got finer, and the note says so.
  WriteFileAtomic(log, SettlingLog(0.02, 0.04, 2));
  const nlohmann::json coarse = SettlingSummary(log, 100);
  ASSERT_FALSE(coarse.is_null());
  EXPECT_NEAR(coarse["loss_change"].get<double>(), 1.0, 1e-9);
  EXPECT_EQ(coarse["gaussians_previous_tenth"].get<int>(), 100);
  EXPECT_EQ(coarse["gaussians_last_tenth"].get<int>(), 120);
  EXPECT_EQ(coarse["downscale_previous_tenth"].get<int>(), 2);
  EXPECT_EQ(coarse["downscale_last_tenth"].get<int>(), 1);
  const std::string coarse_note = SettlingNote(coarse);
  EXPECT_NE(coarse_note.find("(+100.0 %)"), std::string::npos) << coarse_note;
  EXPECT_NE(coarse_note.find("the tenth before trained at 1/2 size"), std::string::npos) << coarse_note;
  // One resolution throughout: a plain comparison, no caveat.
  WriteFileAtomic(log, SettlingLog(0.04, 0.03, 1));
  const nlohmann::json same = SettlingSummary(log, 100);
  EXPECT_NEAR(same["loss_change"].get<double>(), -0.25, 1e-9);
  const std::string same_note = SettlingNote(same);
  EXPECT_NE(same_note.find("(-25.0 %)"), std::string::npos) << same_note;
  EXPECT_EQ(same_note.find("not comparable"), std::string::npos) << same_note;
  // A log that stops before the last tenth: nothing to say.
  EXPECT_TRUE(SettlingSummary(log, 1000).is_null());
}

TEST(TrainScheduleCli, HelpShowsTheDerivedValuesAndOptionsJsonRecordsThem) {
  if (!fs::exists(test::SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built";
  std::string help;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " train --Train.iterations 500 -h", &help), 0);
  EXPECT_NE(help.find("--Train.densify_from"), std::string::npos);
  // The defaults column shows the values for 500 steps, not INRIA's.
  auto default_of = [&](const std::string& name) {
    const size_t at = help.find("--" + name + " ");
    if (at == std::string::npos) return std::string("?");
    const size_t eol = help.find('\n', at);
    return help.substr(at, eol - at);
  };
  EXPECT_NE(default_of("Train.densify_until").find("(default: 250)"), std::string::npos) << help;
  EXPECT_NE(default_of("Train.densify_every").find("(default: 50)"), std::string::npos) << help;
  EXPECT_NE(default_of("Train.opacity_reset_every").find("(default: 0)"), std::string::npos) << help;
  std::string donor_help;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " train --Train.branch depth_prior -h", &donor_help), 0);
  EXPECT_NE(donor_help.find("--Train.iterations <int> (default: 1000)"), std::string::npos) << donor_help;
  EXPECT_NE(donor_help.find("--Train.densify_until <int> (default: 500)"), std::string::npos) << donor_help;

  test::TempDir dir;
  test::WriteTinyTransformsScene(dir.path());
  std::string log;
  const std::string cmd = test::SmokegsBinary() + " train --image_path " + (dir / "images").string() +
                          " --input_path " + (dir / "transforms.json").string() + " --output_path " +
                          (dir / "m").string() +
                          " --Train.iterations 40 --Train.densify_every 7 --Train.random_points 50"
                          " --Train.checkpoint_every 0";
  ASSERT_EQ(test::RunCommand(cmd, &log), 0) << log;
  EXPECT_NE(log.find("train: schedule: 40 steps: densify 8..20 every 7"), std::string::npos) << log;
  const auto j = nlohmann::json::parse(ReadFileToString(dir / "m" / "options.json"));
  EXPECT_EQ(j["schedule"]["densify_every"].get<int>(), 7);   // explicit
  EXPECT_EQ(j["schedule"]["densify_until"].get<int>(), 20);  // derived
  EXPECT_EQ(j["schedule"]["opacity_reset_every"].get<int>(), 0);
  EXPECT_EQ(j["options"]["Train.sh_increase_every"].get<std::string>(), "4");
}

}  // namespace
}  // namespace smokegs::splat
