// Small filesystem helpers: atomic writes, whole-file reads, folder listings.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace smokegs::inline io {

// Reads a whole file; throws Error naming the file when it cannot be read.
std::string ReadFileToString(const std::filesystem::path& path);

// Reads and parses a JSON file; throws Error naming the file when it cannot be read or parsed.
nlohmann::json ReadJsonFile(const std::filesystem::path& path);

// Writes `bytes` to `path` atomically: a temp file in the same folder is written,
// flushed and renamed over `path`, so readers never see a half-written file.
void WriteFileAtomic(const std::filesystem::path& path, std::string_view bytes);

// Same, with the content produced by `write` into the temp file at the given path
// (for writers of third-party libraries that want a file name). The temp file keeps
// the extension of `path` so format-by-extension writers work.
void WriteFileAtomicVia(const std::filesystem::path& path,
                        const std::function<void(const std::filesystem::path& temp_path)>& write);

// Creates `dir` (and parents) if missing; throws when it cannot or is not a folder.
void EnsureDirectory(const std::filesystem::path& dir);

// True when `path` is `dir` or lies inside it (after resolving . and ..).
bool IsSameOrInside(const std::filesystem::path& path, const std::filesystem::path& dir);

// Throws when writing to `output` could overwrite or mix with `input` (same folder or
// output inside input), naming both.
void CheckOutputNotInsideInput(const std::filesystem::path& output, const std::filesystem::path& input);

// CheckOutputNotInsideInput for each input that names an existing folder; empty paths and
// files (a transforms .json, a .ply) are skipped.
void CheckOutputNotInsideInputFolders(const std::filesystem::path& output,
                                      std::initializer_list<std::filesystem::path> inputs);

// Throws when `input` is `written_dir` (a folder an output step fills) or lies inside it,
// so that the step would replace the input's files, naming both.
void CheckInputNotWrittenOver(const std::filesystem::path& input, const std::filesystem::path& written_dir);

// Image files (jpg/jpeg/png/tif/tiff/bmp, any case) directly inside `dir`, sorted by name.
std::vector<std::filesystem::path> ListImageFiles(const std::filesystem::path& dir);

// ASCII lower case.
std::string ToLowerAscii(std::string text);

// Lower-cased extension with the dot (".jpg").
std::string LowerExtension(const std::filesystem::path& path);

// True for the image extensions we read, given lower-cased with the dot (".jpg").
bool IsImageExtension(const std::string& lower_ext);

// Exclusive lock on a workspace folder for the lifetime of the object: a second smokegs
// process on the same folder is refused with an Error naming the owner's pid, instead of
// silently interleaving writes. The lock is an flock on <dir>/.smokegs.lock, so it is
// released by the kernel when the owner dies (kill -9 leaves no stale lock).
class WorkspaceLock {
 public:
  explicit WorkspaceLock(const std::filesystem::path& dir);
  ~WorkspaceLock();
  WorkspaceLock(const WorkspaceLock&) = delete;
  WorkspaceLock& operator=(const WorkspaceLock&) = delete;

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

}  // namespace smokegs::inline io
