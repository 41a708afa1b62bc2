// Matching image files of one view across folders whose naming differs: RealX3D test
// views ("0031.JPG"), renders named after them ("test_0031.JPG.png", "0031.png"),
// zero-padded or not ("31.png"). Header-only so that modules that depend only on io
// (harmonize, eval) can share it.
#pragma once

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs {

inline bool IsImageExtension(const std::string& lower_ext) {
  return lower_ext == ".jpg" || lower_ext == ".jpeg" || lower_ext == ".png" ||
         lower_ext == ".tif" || lower_ext == ".tiff" || lower_ext == ".bmp";
}

// The file name with every trailing image extension removed, case kept:
// "test_0031.JPG.png" -> "test_0031".
inline std::string StripImageExtensions(std::string name) {
  while (true) {
    const auto dot = name.rfind('.');
    if (dot == std::string::npos || dot == 0) return name;
    std::string ext = name.substr(dot);
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (!IsImageExtension(ext)) return name;
    name.resize(dot);
  }
}

// The key two names of the same view share: folder and image extensions dropped,
// lower-cased, a split prefix ("test_", "train_", "val_", "render_", "pred_", "gt_")
// dropped, and leading zeros of an all-digit key dropped ("0031" -> "31").
inline std::string ViewKey(const std::string& file_name) {
  std::string key = StripImageExtensions(std::filesystem::path(file_name).filename().string());
  std::transform(key.begin(), key.end(), key.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const char* prefix : {"test_", "train_", "val_", "render_", "pred_", "gt_"}) {
    const std::string p(prefix);
    if (key.size() > p.size() && key.compare(0, p.size(), p) == 0) {
      key = key.substr(p.size());
      break;
    }
  }
  if (!key.empty() && std::all_of(key.begin(), key.end(), [](unsigned char c) { return std::isdigit(c); })) {
    const auto nz = key.find_first_not_of('0');
    key = nz == std::string::npos ? "0" : key.substr(nz);
  }
  return key;
}

// key -> file for the images directly inside `dir`; throws Error naming both files when
// two images share a key (e.g. "0031.png" and "0031.jpg").
inline std::map<std::string, std::filesystem::path> IndexImagesByViewKey(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) throw FileError(dir, "not a folder");
  std::map<std::string, std::filesystem::path> index;
  for (const std::filesystem::path& file : ListImageFiles(dir)) {
    const std::string key = ViewKey(file.filename().string());
    auto [it, inserted] = index.emplace(key, file);
    if (!inserted) {
      throw FileError(dir, "two images name the same view '" + key + "': " +
                               it->second.filename().string() + " and " + file.filename().string());
    }
  }
  return index;
}

}  // namespace smokegs
