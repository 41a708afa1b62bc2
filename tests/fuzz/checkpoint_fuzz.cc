// Fuzz target: the training checkpoint reader (splat::Trainer::ParseCheckpoint). Each
// input is restored into copies of the fixed tiny runs of checkpoint_fuzz_trainer.h (one
// per checkpoint layout); an accepted checkpoint then trains two steps, so a state the
// reader lets through but the trainer cannot use (moments of the wrong length, a broken
// grid) shows up as a sanitizer report rather than hiding until a user resumes.
#include <cstdlib>
#include <filesystem>

#include <tbb/global_control.h>

#include "checkpoint_fuzz_trainer.h"
#include "fuzz_common.h"

// With SMOKEGS_CHECKPOINT_FUZZ_SEEDS=DIR (scripts/fuzz.sh sets it) the seeds are written
// first: each run's checkpoint after 8 steps (densified, opacity reset, every Adam state
// filled), so the corpus always starts from the current format.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const char* dir = std::getenv("SMOKEGS_CHECKPOINT_FUZZ_SEEDS");
  if (!dir) return 0;
  std::filesystem::create_directories(dir);
  for (auto branch : smokegs::fuzz::CheckpointFuzzBranches()) {
    smokegs::splat::Trainer trainer = smokegs::fuzz::CheckpointFuzzTrainer(branch);
    for (int i = 0; i < 8; ++i) trainer.Step();
    trainer.SaveCheckpoint(std::filesystem::path(dir) / (smokegs::splat::TrainBranchName(branch) + ".ckpt"));
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // One thread: deterministic coverage, and the machine is shared.
  static tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);
  static const std::vector<smokegs::splat::Trainer> pristine = [] {
    std::vector<smokegs::splat::Trainer> t;
    for (auto branch : smokegs::fuzz::CheckpointFuzzBranches())
      t.push_back(smokegs::fuzz::CheckpointFuzzTrainer(branch));
    return t;
  }();
  const std::string_view bytes = FuzzBytes(data, size);
  for (const smokegs::splat::Trainer& p : pristine) {
    smokegs::splat::Trainer trainer = p;
    SMOKEGS_FUZZ_EXPECT_ONLY_ERRORS({
      trainer.ParseCheckpoint(bytes, "checkpoint.bin");
      for (int i = 0; i < 2; ++i) trainer.Step();
    });
  }
  return 0;
}
