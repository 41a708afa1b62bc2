// Fuzz target: the COLMAP Cameras parser (.txt).
#include "fuzz_common.h"
#include "smokegs/io/colmap_model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  smokegs::Reconstruction model;
  SMOKEGS_FUZZ_EXPECT_ONLY_ERRORS(smokegs::ParseCamerasText(FuzzBytes(data, size), "fuzz_input", &model));
  return 0;
}
