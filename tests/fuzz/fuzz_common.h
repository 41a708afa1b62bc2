// Shared by the fuzz targets: a reader may throw smokegs::Error on bad input (that is
// the contract); anything else -- a crash, a sanitizer report, another exception, an
// allocation beyond the input's size -- is a bug.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "smokegs/io/error.h"

#define SMOKEGS_FUZZ_EXPECT_ONLY_ERRORS(body) \
  try {                                       \
    body;                                     \
  } catch (const smokegs::Error&) {           \
  }

inline std::string_view FuzzBytes(const uint8_t* data, size_t size) {
  return std::string_view(reinterpret_cast<const char*>(data), size);
}
