// Matching image files of one view across folders whose naming differs: RealX3D test
// views ("0031.JPG"), renders named after them ("test_0031.JPG.png", "0031.png"),
// zero-padded or not ("31.png").
#pragma once

#include <filesystem>
#include <map>
#include <string>

namespace smokegs::inline io {

// The file name with every trailing image extension removed, case kept:
// "test_0031.JPG.png" -> "test_0031".
std::string StripImageExtensions(std::string name);

// The key two names of the same view share: folder and image extensions dropped,
// lower-cased, a split prefix ("test_", "train_", "val_", "render_", "pred_", "gt_")
// dropped, and leading zeros of an all-digit key dropped ("0031" -> "31").
std::string ViewKey(const std::string& file_name);

// key -> file for the images directly inside `dir`; throws Error naming both files when
// two images share a key (e.g. "0031.png" and "0031.jpg").
std::map<std::string, std::filesystem::path> IndexImagesByViewKey(const std::filesystem::path& dir);

}  // namespace smokegs::inline io
