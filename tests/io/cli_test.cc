// Runs the built smokegs binary: help, option errors, model_converter end to end.
#include <gtest/gtest.h>

#include "model_fixtures.h"
#include "smokegs/io/colmap_model.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

using test::RunCommand;
using test::SmokegsBinary;
using test::TempDir;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built: " << SmokegsBinary();
  }
};

TEST_F(Cli, HelpListsCommandsAndOptions) {
  std::string out;
  EXPECT_EQ(RunCommand(SmokegsBinary() + " help", &out), 0);
  EXPECT_NE(out.find("model_converter"), std::string::npos) << out;
  EXPECT_NE(out.find("model_info"), std::string::npos);
  EXPECT_EQ(RunCommand(SmokegsBinary() + " model_converter -h", &out), 0);
  EXPECT_NE(out.find("--output_type <text> (default: BIN)"), std::string::npos) << out;
}

TEST_F(Cli, BadOptionsAndUnknownCommandsFail) {
  std::string out;
  EXPECT_NE(RunCommand(SmokegsBinary() + " no_such_command", &out), 0);
  EXPECT_NE(out.find("unknown command 'no_such_command'"), std::string::npos) << out;
  EXPECT_NE(RunCommand(SmokegsBinary() + " model_converter --input_path x --bogus 1", &out), 0);
  EXPECT_NE(out.find("unknown option --bogus"), std::string::npos) << out;
  EXPECT_NE(RunCommand(SmokegsBinary() + " model_converter --output_path x", &out), 0);
  EXPECT_NE(out.find("missing required option(s) --input_path"), std::string::npos) << out;
}

TEST_F(Cli, ModelConverterConvertsAndReportsBadInput) {
  TempDir dir;
  const Reconstruction model = test::RandomModel(31);
  WriteReconstructionBinary(model, dir / "in");
  std::string out;
  ASSERT_EQ(RunCommand(SmokegsBinary() + " model_converter --input_path " + (dir / "in").string() + " --output_path " +
                           (dir / "out").string() + " --output_type TXT",
                       &out),
            0)
      << out;
  std::string why;
  EXPECT_TRUE(test::SameModel(model, ReadReconstructionText(dir / "out"), &why)) << why;
  EXPECT_EQ(RunCommand(SmokegsBinary() + " model_info --input_path " + (dir / "out").string(), &out), 0);
  EXPECT_NE(out.find("Registered images:  " + std::to_string(model.images.size())), std::string::npos) << out;
  // Truncated input: non-zero exit, the message names the file, no output written.
  const std::string bytes = ReadFileToString(dir / "in" / "images.bin");
  WriteFileAtomic(dir / "in" / "images.bin", bytes.substr(0, bytes.size() / 2));
  EXPECT_EQ(RunCommand(SmokegsBinary() + " model_converter --input_path " + (dir / "in").string() + " --output_path " +
                           (dir / "out2").string() + " --output_type TXT",
                       &out),
            1);
  EXPECT_NE(out.find("images.bin: truncated"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir / "out2"));
  // Same format into the input folder is refused.
  WriteReconstructionBinary(model, dir / "in");
  EXPECT_NE(RunCommand(SmokegsBinary() + " model_converter --input_path " + (dir / "in").string() + " --output_path " +
                           (dir / "in").string(),
                       &out),
            0);
  EXPECT_NE(out.find("refusing to overwrite"), std::string::npos) << out;
}

}  // namespace
}  // namespace smokegs
