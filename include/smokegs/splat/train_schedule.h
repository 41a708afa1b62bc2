// The training schedule derived from the run length (issue 21). INRIA's recipe was written
// for 30,000 steps; a shorter run that keeps its absolute step numbers never densifies
// (densify_from 500 > a 300-step donor's end) or densifies to its last step and never
// settles. Every branch gets its schedule from here, so a user sets `--Train.iterations`
// and nothing else; an explicit `--Train.*` value still wins (ApplySchedule).
//
//   30,000 steps give INRIA's values exactly; shorter runs keep its proportions where they
//   make sense (densify during the first half, then settle) and keep floors where a
//   proportion would be meaningless (statistics over at least ~one pass of the views).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "smokegs/splat/train_resolution.h"
#include "smokegs/splat/train_smoke.h"

namespace smokegs::splat {

struct TrainOptions;

struct TrainSchedule {
  int densify_from = 500;
  int densify_until = 15000;
  int densify_every = 100;
  int opacity_reset_every = 3000;  // 0: no reset (short runs cannot recover from one)
  int sh_increase_every = 1000;
  float lr_means_final = 1.6e-6f;  // reached at the last step (the decay spans the run)
  float densify_grad_threshold = 2e-4f;
  int smoke_warmup = 200;                          // donors: steps before the smoke parameters learn
  std::vector<ResolutionStage> resolution_stages;  // coarse-to-fine (train_resolution.h)
};

// The schedule for `iterations` steps of `branch` (the same rule for every branch: all
// start from SfM points and must grow early and settle at the end).
TrainSchedule DeriveSchedule(int iterations, TrainBranch branch);

// Writes the schedule into `options`, except the fields named in `explicitly_set`
// (returns true for the `--Train.*` / `--Smoke.*` option name of a field the user gave).
void ApplySchedule(const TrainSchedule& schedule, const std::function<bool(const std::string& option)>& explicitly_set,
                   TrainOptions& options);

// One line for logs: "densify 100..250 every 50, no opacity reset, SH +1 every 50, ...".
std::string DescribeSchedule(const TrainOptions& options);

}  // namespace smokegs::splat
