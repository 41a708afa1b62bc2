// Fuzz target: a whole text model (cameras / images / points3D split at two 0xFF bytes
// of the input) parsed and cross-checked with Validate, as ReadReconstruction does.
#include <string>

#include "fuzz_common.h"
#include "smokegs/io/colmap_model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view all = FuzzBytes(data, size);
  const size_t a = all.find('\xff');
  const size_t b = a == std::string_view::npos ? a : all.find('\xff', a + 1);
  if (b == std::string_view::npos) return 0;
  smokegs::Reconstruction model;
  SMOKEGS_FUZZ_EXPECT_ONLY_ERRORS({
    smokegs::ParseCamerasText(all.substr(0, a), "cameras.txt", &model);
    smokegs::ParseImagesText(all.substr(a + 1, b - a - 1), "images.txt", &model);
    smokegs::ParsePoints3DText(all.substr(b + 1), "points3D.txt", &model);
    model.Validate("fuzz");
    for (const auto& [id, img] : model.images) (void)model.ViewOf(id);
    (void)smokegs::ComputeModelStatistics(model);
  });
  return 0;
}
