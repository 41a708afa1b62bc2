// The checkpoint reader against bad bytes (its fuzz target is tests/fuzz/checkpoint_fuzz.cc),
// the inputs the splat fuzz targets crashed on (tests/fuzz/regressions/{checkpoint,ply}_fuzz/),
// and the trainer's stop on a diverged (non-finite) run.
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>

#include <gtest/gtest.h>

#include "fuzz/checkpoint_fuzz_trainer.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/splat/ply.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs::splat {
namespace {

const fs::path kFuzzDir = fs::path(SMOKEGS_SOURCE_DIR) / "tests" / "fuzz";

// A checkpoint of the source fuzz run after 8 steps (the committed seed's recipe).
std::string SourceCheckpoint(const fs::path& dir) {
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  for (int i = 0; i < 8; ++i) t.Step();
  t.SaveCheckpoint(dir / "c.bin");
  return ReadFileToString(dir / "c.bin");
}

bool SameState(const Trainer& a, const Trainer& b) {
  return a.step() == b.step() && a.model().means == b.model().means && a.model().sh == b.model().sh &&
         a.scene_extent() == b.scene_extent();
}

TEST(CheckpointFuzz, CommittedSeedsRestoreIntoExactlyOneFuzzRun) {
  // The seeds must stay checkpoints of the fuzz target's runs, or the fuzzer starts from
  // inputs rejected at the first check (regenerate: SMOKEGS_CHECKPOINT_FUZZ_SEEDS=DIR
  // build-fuzz/tests/fuzz/checkpoint_fuzz -runs=0).
  size_t seeds = 0;
  for (const auto& f : fs::directory_iterator(kFuzzDir / "corpus" / "checkpoint_fuzz")) {
    const std::string bytes = ReadFileToString(f.path());
    int accepted = 0;
    for (TrainBranch branch : fuzz::CheckpointFuzzBranches()) {
      Trainer t = fuzz::CheckpointFuzzTrainer(branch);
      if (!test::ErrorMessage([&] { t.ParseCheckpoint(bytes, f.path()); }).empty()) continue;
      ++accepted;
      EXPECT_EQ(t.step(), 8) << f.path();
      t.Step();
    }
    EXPECT_EQ(accepted, 1) << f.path();
    ++seeds;
  }
  EXPECT_EQ(seeds, fuzz::CheckpointFuzzBranches().size());
}

TEST(FuzzRegressions, EveryCommittedSplatCrashInputIsACleanError) {
  size_t cases = 0;
  for (const char* target : {"checkpoint_fuzz", "ply_fuzz"}) {
    const fs::path dir = kFuzzDir / "regressions" / target;
    if (!fs::is_directory(dir)) continue;
    for (const auto& f : fs::directory_iterator(dir)) {
      ++cases;
      if (std::string(target) == "ply_fuzz") {
        EXPECT_NE(test::ErrorMessage([&] { (void)ReadPly(f.path()); }), "") << f.path();
        continue;
      }
      const std::string bytes = ReadFileToString(f.path());
      for (TrainBranch branch : fuzz::CheckpointFuzzBranches()) {
        Trainer t = fuzz::CheckpointFuzzTrainer(branch);
        const std::string error = test::ErrorMessage([&] {
          t.ParseCheckpoint(bytes, f.path());
          for (int i = 0; i < 2; ++i) t.Step();
        });
        EXPECT_NE(error, "") << f.path() << " restored into branch " << TrainBranchName(branch);
      }
    }
  }
  EXPECT_GT(cases, 0u);
}

TEST(CheckpointReader, AnotherFormatVersionIsNamed) {
  test::TempDir dir;
  std::string bytes = SourceCheckpoint(dir.path());
  bytes[7] = '2';
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(bytes, "m/checkpoint.bin"); }),
            "m/checkpoint.bin: checkpoint format version 2, this smokegs reads version 1 "
            "(written by another SmokeGS version; train afresh without --resume)");
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint("PNG\r\n....", "x.bin"); }),
            "x.bin: not a SmokeGS training checkpoint");
}

TEST(CheckpointReader, EveryTruncationIsAnErrorAndLeavesTheTrainerAsItWas) {
  test::TempDir dir;
  const std::string bytes = SourceCheckpoint(dir.path());
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  const Trainer before = t;
  for (size_t n = 0; n < bytes.size(); n += (n < 64 || n + 2048 > bytes.size()) ? 1 : 97) {
    const std::string error =
        test::ErrorMessage([&] { t.ParseCheckpoint(std::string_view(bytes).substr(0, n), "c.bin"); });
    ASSERT_NE(error, "") << "prefix of " << n << " bytes accepted";
    ASSERT_TRUE(SameState(t, before)) << "prefix of " << n << " bytes changed the trainer";
  }
  t.ParseCheckpoint(bytes, "c.bin");
  EXPECT_EQ(t.step(), 8);
}

// Offset of the first length-prefixed array after the RNG state: the means.
size_t MeansOffset(const std::string& b) {
  uint64_t rng_len;
  std::memcpy(&rng_len, b.data() + 32, 8);  // magic 8, step 4, views 8, extent 4, SH degrees 2 * 4
  return 40 + rng_len;
}

TEST(CheckpointReader, CountsAreBoundedByTheBytesLeft) {
  test::TempDir dir;
  std::string bytes = SourceCheckpoint(dir.path());
  const uint64_t huge = uint64_t(1) << 61;  // floats: 8 EiB from a 7 KB file
  std::memcpy(bytes.data() + MeansOffset(bytes), &huge, 8);
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(bytes, "c.bin"); }),
            "c.bin: corrupt: a Gaussian parameter array is 2305843009213693952 but only " +
                std::to_string(bytes.size() - MeansOffset(bytes) - 8) + " bytes remain");
}

TEST(CheckpointReader, AdamMomentsOfTheWrongLengthAreRefused) {
  // The old reader took any lengths; AdamStep then indexed v by the parameter count.
  test::TempDir dir;
  const std::string bytes = SourceCheckpoint(dir.path());
  size_t pos = MeansOffset(bytes);
  uint64_t k;
  for (int a = 0; a < 5; ++a) {  // skip the five parameter arrays
    std::memcpy(&k, bytes.data() + pos, 8);
    pos += 8 + k * 4;
  }
  // The means' first moment: drop its last value (and fix the length).
  std::memcpy(&k, bytes.data() + pos, 8);
  ASSERT_GT(k, 0u);
  std::string broken = bytes.substr(0, pos);
  const uint64_t shorter = k - 1;
  broken.append(reinterpret_cast<const char*>(&shorter), 8);
  broken += bytes.substr(pos + 8, (k - 1) * 4);
  broken += bytes.substr(pos + 8 + k * 4);
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(broken, "c.bin"); }),
            "c.bin: checkpoint Adam state of the means disagrees with the model size");
}

TEST(CheckpointReader, ANonFiniteParameterIsRefused) {
  test::TempDir dir;
  std::string bytes = SourceCheckpoint(dir.path());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(bytes.data() + MeansOffset(bytes) + 8, &nan, 4);
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(bytes, "c.bin"); }),
            "c.bin: checkpoint Gaussian model: a parameter is not finite");
}

TEST(CheckpointReader, DensificationCountsBeyondTheStepAndStepsNearOverflowAreRefused) {
  // The fuzzer's find: a count of INT32_MAX overflowed at the next visible step.
  test::TempDir dir;
  const std::string bytes = SourceCheckpoint(dir.path());
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  t.ParseCheckpoint(bytes, "c.bin");
  const size_t n = t.model().size();
  ASSERT_GT(n, 0u);
  const size_t counts = bytes.size() - 4 * n;                           // the source layout ends with the counts
  for (int32_t count : {9, -1, std::numeric_limits<int32_t>::max()}) {  // 8 steps were taken
    std::string broken = bytes;
    std::memcpy(broken.data() + counts, &count, 4);
    EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(broken, "c.bin"); }),
              "c.bin: checkpoint densification statistics are out of range")
        << count;
  }
  std::string broken = bytes;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(broken.data() + counts - 2 * (8 + 4 * n), &nan, 4);  // grad_accum[0]
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(broken, "c.bin"); }),
            "c.bin: checkpoint densification statistics are out of range");
  broken = bytes;
  const int32_t step = std::numeric_limits<int32_t>::max() - 1;
  std::memcpy(broken.data() + 8, &step, 4);
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(broken, "c.bin"); }),
            "c.bin: checkpoint step 2147483646 is out of range");
  t.ParseCheckpoint(bytes, "c.bin");  // the untouched bytes still restore
  EXPECT_EQ(t.step(), 8);
}

TEST(CheckpointReader, AnotherShDegreeIsNamed) {
  test::TempDir dir;
  std::string bytes = SourceCheckpoint(dir.path());
  const int32_t degree = 3;
  std::memcpy(bytes.data() + 24, &degree, 4);
  Trainer t = fuzz::CheckpointFuzzTrainer(TrainBranch::kSource);
  EXPECT_EQ(test::ErrorMessage([&] { t.ParseCheckpoint(bytes, "c.bin"); }),
            "c.bin: checkpoint has SH degree 3, this run --Train.sh_degree 1");
}

TEST(Trainer, ANonFiniteLossStopsTrainingNamingTheStepBeforeTheUpdate) {
  // (The CLI's image readers refuse NaN pixels; a library caller's target can hold one.)
  std::vector<TrainView> views = fuzz::CheckpointFuzzViews();
  for (TrainView& v : views) v.image.data[17] = std::numeric_limits<float>::quiet_NaN();
  Trainer t(fuzz::CheckpointFuzzModel(), views, fuzz::CheckpointFuzzOptions(TrainBranch::kSource), 1.f);
  const GaussianModel before = t.model();
  const std::string error = test::ErrorMessage([&] { t.Step(); });
  EXPECT_EQ(error.rfind("training diverged at step 1: the loss is NaN (view ", 0), 0u) << error;
  EXPECT_EQ(t.model().means, before.means);  // stopped before the NaN gradient was applied
  EXPECT_EQ(t.model().sh, before.sh);
  EXPECT_EQ(t.step(), 0);
}

TEST(Trainer, AParameterOverflowStopsTrainingAndNoCheckpointIsWritten) {
  // A far too high scale learning rate: log-scales overflow within a few steps. The
  // rasterizer culls such Gaussians, so the loss alone would not show it.
  TrainOptions o = fuzz::CheckpointFuzzOptions(TrainBranch::kSource);
  o.lr_scales = 1e38f;
  Trainer t(fuzz::CheckpointFuzzModel(), fuzz::CheckpointFuzzViews(), o, 1.f);
  std::string error;
  for (int i = 0; i < 20 && error.empty(); ++i) error = test::ErrorMessage([&] { t.Step(); });
  ASSERT_NE(error, "") << "the run did not diverge";
  EXPECT_EQ(error, "training diverged at step " + std::to_string(t.step() + 1) +
                       ": a Gaussian parameter is no longer finite (learning rates too high?)");
  test::TempDir dir;
  EXPECT_NE(test::ErrorMessage([&] { t.SaveCheckpoint(dir / "c.bin"); }).find("not writing"), std::string::npos);
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

TEST(Trainer, LearningRatesMustBeFinite) {
  TrainOptions o;
  o.lr_opacity = std::numeric_limits<float>::infinity();
  EXPECT_THROW(o.Check(), Error);
  o = TrainOptions();
  o.lr_means_final = 0;  // log-linear decay: log(0)
  EXPECT_THROW(o.Check(), Error);
}

}  // namespace
}  // namespace smokegs::splat
