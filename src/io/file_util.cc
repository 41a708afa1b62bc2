#include "smokegs/io/file_util.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include "smokegs/io/error.h"

namespace fs = std::filesystem;

namespace smokegs::inline io {
namespace {

fs::path TempPathFor(const fs::path& path) {
  static std::atomic<uint64_t> counter{0};
  const std::string stem = path.stem().string();
  const std::string unique = ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter.fetch_add(1));
  return path.parent_path() / ("." + stem + unique + path.extension().string());
}

void SyncFile(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

void RenameOver(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::rename(from, to, ec);
  if (ec) {
    fs::remove(from, ec);
    throw FileError(to, "cannot move the finished file into place: " + ec.message());
  }
}

}  // namespace

std::string ReadFileToString(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw FileError(path, "file does not exist");
  if (fs::is_directory(path, ec)) throw FileError(path, "is a folder, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw FileError(path, std::string("cannot open for reading: ") + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw FileError(path, "read error");
  return std::move(ss).str();
}

nlohmann::json ReadJsonFile(const std::filesystem::path& path) {
  try {
    return nlohmann::json::parse(ReadFileToString(path));
  } catch (const nlohmann::json::exception& e) {
    throw FileError(path, std::string("not valid JSON: ") + e.what());
  }
}

void WriteFileAtomic(const fs::path& path, std::string_view bytes) {
  WriteFileAtomicVia(path, [&](const fs::path& temp) {
    FILE* f = std::fopen(temp.c_str(), "wb");
    if (!f) throw FileError(temp, std::string("cannot create: ") + std::strerror(errno));
    const size_t written = bytes.empty() ? 0 : std::fwrite(bytes.data(), 1, bytes.size(), f);
    const bool flushed = std::fflush(f) == 0;
    const int err = errno;
    std::fclose(f);
    if (written != bytes.size() || !flushed) {
      throw FileError(path, std::string("write failed (disk full?): ") + std::strerror(err));
    }
  });
}

void WriteFileAtomicVia(const fs::path& path, const std::function<void(const fs::path& temp_path)>& write) {
  const fs::path parent = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) {
    throw FileError(path, "output folder " + parent.string() + " does not exist");
  }
  const fs::path temp = TempPathFor(path);
  try {
    write(temp);
  } catch (...) {
    fs::remove(temp, ec);
    throw;
  }
  if (!fs::exists(temp, ec)) throw FileError(path, "writer produced no file");
  SyncFile(temp);
  RenameOver(temp, path);
}

void EnsureDirectory(const fs::path& dir) {
  std::error_code ec;
  if (fs::is_directory(dir, ec)) return;
  if (fs::exists(dir, ec)) throw FileError(dir, "exists and is not a folder");
  fs::create_directories(dir, ec);
  if (ec) throw FileError(dir, "cannot create folder: " + ec.message());
}

bool IsSameOrInside(const fs::path& path, const fs::path& dir) {
  const fs::path p = fs::weakly_canonical(fs::absolute(path));
  const fs::path d = fs::weakly_canonical(fs::absolute(dir));
  auto pit = p.begin();
  for (auto dit = d.begin(); dit != d.end(); ++dit, ++pit) {
    if (dit->empty()) continue;  // trailing separator
    if (pit == p.end() || *pit != *dit) return false;
  }
  return true;
}

void CheckOutputNotInsideInput(const fs::path& output, const fs::path& input) {
  if (IsSameOrInside(output, input)) {
    throw Error("output path " + output.string() + " is the input folder " + input.string() +
                " or inside it; choose another output folder (inputs are never overwritten)");
  }
}

void CheckOutputNotInsideInputFolders(const fs::path& output, std::initializer_list<fs::path> inputs) {
  for (const fs::path& input : inputs) {
    std::error_code ec;
    if (!input.empty() && fs::is_directory(input, ec)) CheckOutputNotInsideInput(output, input);
  }
}

void CheckInputNotWrittenOver(const fs::path& input, const fs::path& written_dir) {
  if (IsSameOrInside(input, written_dir)) {
    throw Error("output folder " + written_dir.string() + " would replace the input " + input.string() +
                "; choose another output folder (inputs are never overwritten)");
  }
}

std::string ToLowerAscii(std::string text) {
  std::transform(text.begin(), text.end(), text.begin(), [](unsigned char c) { return std::tolower(c); });
  return text;
}

std::string LowerExtension(const fs::path& path) { return ToLowerAscii(path.extension().string()); }

bool IsImageExtension(const std::string& lower_ext) {
  return lower_ext == ".jpg" || lower_ext == ".jpeg" || lower_ext == ".png" || lower_ext == ".tif" ||
         lower_ext == ".tiff" || lower_ext == ".bmp";
}

std::vector<fs::path> ListImageFiles(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw FileError(dir, "is not a folder");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    const std::string name = entry.path().filename().string();
    if (!name.empty() && name[0] == '.') continue;  // our temp files, hidden files
    if (IsImageExtension(LowerExtension(entry.path()))) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

WorkspaceLock::WorkspaceLock(const fs::path& dir) : path_(dir / ".smokegs.lock") {
  EnsureDirectory(dir);
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw FileError(path_, std::string("cannot create lock file: ") + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    char buf[32] = {0};
    const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
    ::close(fd_);
    fd_ = -1;
    const std::string owner = n > 0 ? std::string(buf, size_t(n)) : "unknown";
    throw Error(dir.string() + ": workspace is in use by another smokegs process (pid " + owner +
                "); wait for it or stop it (lock file " + path_.string() + ")");
  }
  const std::string pid = std::to_string(::getpid());
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != ssize_t(pid.size())) {
    // The lock holds even if the pid could not be recorded.
  }
}

WorkspaceLock::~WorkspaceLock() {
  if (fd_ >= 0) {
    std::error_code ec;
    fs::remove(path_, ec);
    ::flock(fd_, LOCK_UN);
    ::close(fd_);
  }
}

}  // namespace smokegs::inline io
