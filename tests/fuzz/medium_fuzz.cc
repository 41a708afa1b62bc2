// Fuzz target: the medium file reader (MODEL/medium.bin of a --Train.branch medium model,
// formats 1 and 2), then a composite through what it accepted, so that a medium the reader
// lets through is one the renderer survives.
#include "fuzz_common.h"
#include "medium_fuzz_composite.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace sp = smokegs::splat;
  SMOKEGS_FUZZ_EXPECT_ONLY_ERRORS(
      (void)sp::fuzz::CompositeParsedMedium(sp::ParseMediumFile(FuzzBytes(data, size), "medium.bin")));
  return 0;
}
