#include "smokegs/io/view_names.h"

#include <algorithm>
#include <cctype>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace fs = std::filesystem;

namespace smokegs::inline io {

std::string StripImageExtensions(std::string name) {
  while (true) {
    const auto dot = name.rfind('.');
    if (dot == std::string::npos || dot == 0) return name;
    // Not LowerExtension: fs::path(".png").extension() is empty (a dot file's stem).
    if (!IsImageExtension(ToLowerAscii(name.substr(dot)))) return name;
    name.resize(dot);
  }
}

std::string ViewKey(const std::string& file_name) {
  std::string key = ToLowerAscii(StripImageExtensions(std::filesystem::path(file_name).filename().string()));
  for (const std::string prefix : {"test_", "train_", "val_", "render_", "pred_", "gt_"}) {
    if (key.size() > prefix.size() && key.compare(0, prefix.size(), prefix) == 0) {
      key = key.substr(prefix.size());
      break;
    }
  }
  if (!key.empty() && std::all_of(key.begin(), key.end(), [](unsigned char c) { return std::isdigit(c); })) {
    const auto nz = key.find_first_not_of('0');
    key = nz == std::string::npos ? "0" : key.substr(nz);
  }
  return key;
}

std::map<std::string, std::filesystem::path> IndexImagesByViewKey(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) throw FileError(dir, "not a folder");
  std::map<std::string, std::filesystem::path> index;
  for (const std::filesystem::path& file : ListImageFiles(dir)) {
    const std::string key = ViewKey(file.filename().string());
    auto [it, inserted] = index.emplace(key, file);
    if (!inserted) {
      throw FileError(dir, "two images name the same view '" + key + "': " + it->second.filename().string() + " and " +
                               file.filename().string());
    }
  }
  return index;
}

}  // namespace smokegs::inline io
