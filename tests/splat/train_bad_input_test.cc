// Bad-input matrix rows of `smokegs train` that need a training run (README
// "Troubleshooting"; the other rows are tests/io/bad_input_matrix_test.cc): a run that
// diverges (NaN / Inf loss or parameters) stops with one error line naming the step, exit
// 1, the last good checkpoint kept byte for byte, no point_cloud.ply, inputs untouched.
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/transforms.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

// $SMOKEGS_TEST_BINARY (scripts/test_asan.sh: an ASan + UBSan build), else the one built here.
std::string Binary() {
  const char* env = std::getenv("SMOKEGS_TEST_BINARY");
  return env && *env ? env : test::SmokegsBinary();
}

std::map<std::string, std::string> Snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = ReadFileToString(e.path());
  }
  return files;
}

TEST(TrainBadInput, DivergedRunStopsNamingTheStepAndKeepsTheLastGoodCheckpoint) {
  if (!fs::exists(Binary())) GTEST_SKIP() << "smokegs binary not built: " << Binary();
  test::TempDir dir;
  const fs::path in = dir / "in", model = dir / "model";
  test::WriteTinyTransformsScene(in);
  const std::string train = Binary() + " train --input_path '" + (in / "transforms.json").string() +
                            "' --output_path '" + model.string() +
                            "' --Train.iterations 30 --Train.random_points 40 --Train.checkpoint_every 5";
  std::string log;
  ASSERT_EQ(test::RunCommand(train + " --Train.stop_at 10", &log), 0) << log;
  const std::string good = ReadFileToString(model / "checkpoint.bin");
  const auto inputs = Snapshot(in);

  // Resumed with a scale learning rate near FLT_MAX: the first step's Adam update
  // overflows the log-scales (step 11), long before the next checkpoint (15) is due. The
  // rasterizer culls non-finite Gaussians, so the trainer checks the parameters as well as
  // the loss.
  const int rc = test::RunCommand(train + " --resume 1 --Train.lr_scales 3e38", &log);
  EXPECT_EQ(rc, 1) << log;
  EXPECT_EQ(log.find("Sanitizer"), std::string::npos) << log;
  size_t error_lines = 0;
  for (size_t p = log.find("error:"); p != std::string::npos; p = log.find("error:", p + 1)) ++error_lines;
  EXPECT_EQ(error_lines, 1u) << log;
  const size_t at = log.find("smokegs train: error: training diverged at step ");
  ASSERT_NE(at, std::string::npos) << log;
  const std::string line = log.substr(at, log.find('\n', at) - at);
  EXPECT_EQ(line.rfind("smokegs train: error: training diverged at step 11: a Gaussian parameter is no longer "
                       "finite (learning rates too high?); ",
                       0),
            0u)
      << line;
  EXPECT_NE(line.find((model / "point_cloud.ply").string() + " not written"), std::string::npos) << line;
  EXPECT_NE(line.find("the last checkpoint " + (model / "checkpoint.bin").string() + " (step 10) is kept"),
            std::string::npos)
      << line;
  EXPECT_TRUE(ReadFileToString(model / "checkpoint.bin") == good) << "the last good checkpoint changed";
  EXPECT_FALSE(fs::exists(model / "point_cloud.ply"));
  EXPECT_FALSE(fs::exists(model / "options.json"));
  EXPECT_EQ(Snapshot(in), inputs);
  for (const auto& e : fs::directory_iterator(model)) {
    EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << "temp file left: " << e.path();
  }
  // The good checkpoint still resumes.
  ASSERT_EQ(test::RunCommand(train + " --resume 1", &log), 0) << log;
  EXPECT_NE(log.find("resumed at step 10"), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(model / "point_cloud.ply"));
}

}  // namespace
}  // namespace smokegs
