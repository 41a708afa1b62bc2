// Helpers shared by the test executables.
#pragma once

#include <filesystem>
#include <functional>
#include <initializer_list>
#include <string>
#include <string_view>

#include <gtest/gtest.h>

namespace smokegs::test {

// A fresh, empty folder under the system temp dir, removed when the object dies.
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "smokegs_test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// ../shared/ beside the project root; empty path when absent (tests then GTEST_SKIP).
std::filesystem::path SharedDir();

// Path of the built smokegs binary.
std::string SmokegsBinary();

// Runs a shell command, returns its exit status; stdout+stderr go to *output if given.
int RunCommand(const std::string& command, std::string* output = nullptr);

// True when `program` is on PATH.
bool HaveProgram(const std::string& program);

// A transforms scene of two 16x12 PNG views in front of the origin (a tiny training set):
// dir/images/{a,b}.png + dir/transforms.json.
void WriteTinyTransformsScene(const std::filesystem::path& dir);

// The message of the smokegs::Error that `f` throws, or "" when it throws none (any
// other exception propagates and fails the test).
std::string ErrorMessage(const std::function<void()>& f);

// Success when `f` throws a smokegs::Error whose message contains every needle; the
// failure message shows what was thrown. Use through EXPECT_ERROR_CONTAINS.
::testing::AssertionResult ThrowsErrorContaining(const std::function<void()>& f,
                                                 std::initializer_list<std::string_view> needles);

}  // namespace smokegs::test

// EXPECT_ERROR_CONTAINS(statement, "needle", ...): the statement throws smokegs::Error
// and its message names every needle (a file, an option, the problem).
#define EXPECT_ERROR_CONTAINS(statement, ...) \
  EXPECT_TRUE(::smokegs::test::ThrowsErrorContaining([&] { statement; }, {__VA_ARGS__}))

#define SMOKEGS_REQUIRE_SHARED(sub)                                                                               \
  do {                                                                                                            \
    if (::smokegs::test::SharedDir().empty() || !std::filesystem::exists(::smokegs::test::SharedDir() / (sub))) { \
      GTEST_SKIP() << "../shared/" << (sub) << " is absent (a user's clone has none)";                            \
    }                                                                                                             \
  } while (0)
