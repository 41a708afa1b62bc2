#include "test_util.h"

#include <array>
#include <atomic>
#include <cstdio>
#include <random>

#include <sys/wait.h>
#include <unistd.h>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/transforms.h"
#include "smokegs/io/view.h"

namespace smokegs::test {

TempDir::TempDir(const std::string& tag) {
  static std::atomic<int> counter{0};
  std::random_device rd;
  path_ = std::filesystem::temp_directory_path() / (tag + "_" + std::to_string(::getpid()) + "_" +
                                                    std::to_string(counter++) + "_" + std::to_string(rd() % 1000000));
  std::filesystem::remove_all(path_);
  std::filesystem::create_directories(path_);
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::permissions(path_, std::filesystem::perms::owner_all, std::filesystem::perm_options::add, ec);
  std::filesystem::remove_all(path_, ec);
}

std::filesystem::path SharedDir() {
#ifdef SMOKEGS_SHARED_DIR
  std::error_code ec;
  std::filesystem::path p(SMOKEGS_SHARED_DIR);
  if (std::filesystem::is_directory(p, ec)) return std::filesystem::canonical(p);
#endif
  return {};
}

std::string SmokegsBinary() {
#ifdef SMOKEGS_BINARY
  return SMOKEGS_BINARY;
#else
  return "smokegs";
#endif
}

int RunCommand(const std::string& command, std::string* output) {
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buf;
  std::string out;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) out.append(buf.data(), n);
  const int status = ::pclose(pipe);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool HaveProgram(const std::string& program) { return RunCommand("command -v " + program + " >/dev/null") == 0; }

void WriteTinyTransformsScene(const std::filesystem::path& dir) {
  std::vector<View> views;
  EnsureDirectory(dir / "images");
  for (int k = 0; k < 2; ++k) {
    View v;
    v.name = k ? "b.png" : "a.png";
    v.camera = {16, 12, 16, 16, 8, 6};
    v.t = Eigen::Vector3d(0.2 * k, 0, 3);
    RgbImage image(16, 12);
    for (size_t i = 0; i < image.data.size(); ++i) image.data[i] = float((i * 7 + k * 3) % 11) / 10.f;
    WritePng(dir / "images" / v.name, image);
    views.push_back(v);
  }
  WriteTransforms(TransformsFromViews(views, "images/"), dir / "transforms.json");
}

std::string ErrorMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

::testing::AssertionResult ThrowsErrorContaining(const std::function<void()>& f,
                                                 std::initializer_list<std::string_view> needles) {
  bool threw = false;
  std::string what;
  try {
    f();
  } catch (const Error& e) {
    threw = true;
    what = e.what();
  }
  if (!threw) return ::testing::AssertionFailure() << "no smokegs::Error was thrown";
  for (std::string_view needle : needles) {
    if (what.find(needle) == std::string::npos) {
      return ::testing::AssertionFailure() << "the error does not contain '" << needle << "': " << what;
    }
  }
  return ::testing::AssertionSuccess();
}

}  // namespace smokegs::test
