// Fuzz target: the 3DGS PLY reader (INRIA layout and ours). ReadPly takes a path, so the
// input goes through a file in /dev/shm (tmpfs: no disk I/O).
#include <cstdio>
#include <string>

#include <unistd.h>

#include "fuzz_common.h"
#include "smokegs/splat/ply.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/dev/shm/smokegs_ply_fuzz_" + std::to_string(::getpid()) + ".ply";
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return 0;
  if (size) std::fwrite(data, 1, size, f);
  std::fclose(f);
  SMOKEGS_FUZZ_EXPECT_ONLY_ERRORS((void)smokegs::splat::ReadPly(path));
  return 0;
}
