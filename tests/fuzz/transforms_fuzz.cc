// Fuzz target: transforms.json parser and its conversion to OpenCV views.
#include "fuzz_common.h"
#include "smokegs/io/transforms.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  SMOKEGS_FUZZ_EXPECT_ONLY_ERRORS({
    const smokegs::Transforms t = smokegs::ParseTransforms(FuzzBytes(data, size), "/nonexistent/transforms.json");
    smokegs::TransformsReadOptions options;
    options.resolve_images = false;
    (void)smokegs::ViewsFromTransforms(t, "/nonexistent/transforms.json", options);
    (void)smokegs::ReconstructionFromViews(smokegs::ViewsFromTransforms(t, "/nonexistent/transforms.json", options));
  });
  return 0;
}
