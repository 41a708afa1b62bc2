// The process runner (io/process.h): no shell, exit codes and signals, exec failures as
// errors, output to a descriptor or captured.
#include "smokegs/io/process.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs {
namespace {

TEST(Process, RunsWithoutAShellAndReportsStatus) {
  std::string out;
  ProcessStatus s = RunProcessCapture({"/bin/echo", "a b", "$HOME", "'q'"}, &out);
  EXPECT_TRUE(s.Succeeded());
  EXPECT_EQ(out, "a b $HOME 'q'\n");  // no shell expansion or word splitting
  s = RunProcessCapture({"/bin/sh", "-c", "echo to-stderr >&2; exit 3"}, &out);
  EXPECT_EQ(s.exit_code, 3);
  EXPECT_EQ(out, "to-stderr\n");
  EXPECT_EQ(s.Describe(), "exit code 3");
  s = RunProcessCapture({"/bin/sh", "-c", "kill -ABRT $$"}, &out);
  EXPECT_FALSE(s.Succeeded());
  EXPECT_EQ(s.signal, 6);
  EXPECT_NE(s.Describe().find("signal 6"), std::string::npos);
  EXPECT_ERROR_CONTAINS(RunProcessCapture({"/nonexistent/colmap", "help"}, &out), "/nonexistent/colmap");

  // Output into a file descriptor, appended.
  test::TempDir dir("smokegs_subprocess");
  const auto path = dir / "log.txt";
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
  ASSERT_GE(fd, 0);
  EXPECT_TRUE(RunProcess({"/bin/sh", "-c", "echo one; echo two >&2"}, fd).Succeeded());
  EXPECT_TRUE(RunProcess({"/bin/echo", "three"}, fd).Succeeded());
  ::close(fd);
  EXPECT_EQ(ReadFileToString(path), "one\ntwo\nthree\n");
  EXPECT_EQ(QuoteCommandLine({"colmap", "--image_path", "/a b/c", "it's"}), "colmap --image_path '/a b/c' 'it'\\''s'");
}

// (That a child dies with its parent is checked end to end by the pipeline_kill_resume
// ctest: a trainer surviving a SIGKILLed pipeline would hold its model folder's lock.)
TEST(Process, ReportsTimeMemoryAndSelf) {
  std::string out;
  const ProcessStatus s = RunProcessCapture({"/bin/sh", "-c", "sleep 0.2"}, &out);
  EXPECT_GE(s.seconds, 0.15);
  EXPECT_GT(s.peak_rss_bytes, 0);
  EXPECT_EQ(SelfExecutable().filename().string().rfind("smokegs_io_tests", 0), 0u) << SelfExecutable();
}

}  // namespace
}  // namespace smokegs
