// The folder layout the stages write and read, named once: a model stage's renders are
// STAGE/render/rgb/<stem>.png and STAGE/render/depth/<stem>.tiff; the depth_prior command
// writes OUT/depth/<stem>.tiff (ray-cast camera z) and OUT/sparse_depth/<stem>.tiff
// (COLMAP points). Depth maps are float32 TIFF, 0 = no depth.
#pragma once

#include <filesystem>
#include <string>

namespace smokegs::inline io::layout {

inline constexpr const char* kModel = "model";                // WS/<stage>/model/
inline constexpr const char* kRender = "render";              // WS/<stage>/render/
inline constexpr const char* kRgb = "rgb";                    // <render>/rgb/<stem>.png
inline constexpr const char* kDepth = "depth";                // <dir>/depth/<stem>.tiff
inline constexpr const char* kSparseDepth = "sparse_depth";   // <dir>/sparse_depth/<stem>.tiff
inline constexpr const char* kSmoky = "smoky";                // <render>/smoky/<stem>.png (a model with a medium)
inline constexpr const char* kTransmission = "transmission";  // <render>/transmission/<stem>.tiff (same)

inline std::filesystem::path RgbFile(const std::filesystem::path& dir, const std::string& stem) {
  return dir / kRgb / (stem + ".png");
}
inline std::filesystem::path DepthFile(const std::filesystem::path& dir, const std::string& stem) {
  return dir / kDepth / (stem + ".tiff");
}
inline std::filesystem::path SparseDepthFile(const std::filesystem::path& dir, const std::string& stem) {
  return dir / kSparseDepth / (stem + ".tiff");
}
inline std::filesystem::path SmokyFile(const std::filesystem::path& dir, const std::string& stem) {
  return dir / kSmoky / (stem + ".png");
}
inline std::filesystem::path TransmissionFile(const std::filesystem::path& dir, const std::string& stem) {
  return dir / kTransmission / (stem + ".tiff");
}
// A model stage's RGB renders: STAGE/render/rgb.
inline std::filesystem::path RenderRgbDir(const std::filesystem::path& stage) { return stage / kRender / kRgb; }

}  // namespace smokegs::inline io::layout
