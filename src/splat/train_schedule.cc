#include "smokegs/splat/train_schedule.h"

#include <algorithm>
#include <cstdio>

#include "smokegs/splat/train_trainer.h"

namespace smokegs::splat {
namespace {

constexpr int kInriaIterations = 30000;

int RoundToMultiple(int value, int multiple) {
  return std::max(multiple, (value + multiple / 2) / multiple * multiple);
}

}  // namespace

TrainSchedule DeriveSchedule(int iterations, TrainBranch /*branch*/) {
  // Longer runs than INRIA's keep its absolute schedule (the extra steps settle).
  const int n = std::clamp(iterations, 1, kInriaIterations);
  TrainSchedule s;
  // INRIA densifies every 100 steps; a short run refines more often (500 steps: every 50),
  // but never below 10 steps of gradient statistics. Rounds fall strictly between from and
  // until (as INRIA), so a short run gets two (500 steps: at 150 and 200). Every N/20 (five
  // rounds) measured +0.9 dB on fox at 500 steps for 3.3x the Gaussians and 1.8x the time
  // per step; two rounds keep the per-step cost near the SfM model's.
  s.densify_every = std::clamp(RoundToMultiple(n / 10, 5), 10, 100);
  // Growth starts once the SfM points have been fitted for a while (INRIA: 500 steps;
  // 1/5 of a short run), and stops at half the run, leaving the second half to settle.
  s.densify_from = std::min(500, n / 5);
  s.densify_until = n / 2;
  // INRIA resets the opacities every 3,000 steps (10 % of the run) to shed floaters; each
  // reset costs a recovery of a few thousand steps, which a short run does not have (a
  // reset at 3,000 of 5,000 steps measured 3.6 dB test PSNR right after and 22.6 dB at
  // 4,000). Runs of 15,000 steps and more reset at 10 % of their length.
  s.opacity_reset_every = n >= 15000 ? n / 10 : 0;
  // SH degree +1 every 1,000 steps (INRIA), or every tenth of a shorter run, so that even
  // a 300-step donor reaches degree 3 by 30 % of its steps.
  s.sh_increase_every = std::clamp(n / 10, 1, 1000);
  // Donors' smoke parameters wait for the model to fit (200 steps of 1,000; a fifth of a
  // shorter run).
  s.smoke_warmup = std::min(200, n / 5);
  // Coarse to fine (issue 18): half the run at 1/4 of the size, up to 90 % at 1/2, the
  // last tenth at full size. On the realx3d preset (1800x1200, 2,000 steps on the clean
  // frames) it took 287 s against 824 s at full size throughout, at +0.26 dB test PSNR
  // (4:0.4,2:0.75: 354 s, +0.57 dB). Stages apply only to images whose short side stays
  // >= 256 px (ResolutionSchedule::min_side): 640x480 and smaller train as before.
  s.resolution_stages = {{4, 0.5f}, {2, 0.9f}};
  return s;
}

void ApplySchedule(const TrainSchedule& s, const std::function<bool(const std::string&)>& explicitly_set,
                   TrainOptions& o) {
  auto apply = [&](const char* option, auto& field, auto value) {
    if (!explicitly_set(option)) field = value;
  };
  apply("Train.densify_from", o.densify_from, s.densify_from);
  apply("Train.densify_until", o.densify_until, s.densify_until);
  apply("Train.densify_every", o.densify_every, s.densify_every);
  apply("Train.opacity_reset_every", o.opacity_reset_every, s.opacity_reset_every);
  apply("Train.sh_increase_every", o.sh_increase_every, s.sh_increase_every);
  apply("Train.lr_means_final", o.lr_means_final, s.lr_means_final);
  apply("Train.densify_grad_threshold", o.densify_grad_threshold, s.densify_grad_threshold);
  apply("Smoke.warmup", o.smoke.warmup, s.smoke_warmup);
  apply("Train.resolution_schedule", o.resolution.stages, s.resolution_stages);
}

std::string DescribeSchedule(const TrainOptions& o) {
  char buf[512];
  const bool grows = o.densify && o.densify_until > o.densify_from;
  char reset[64] = "no opacity reset";
  if (o.opacity_reset_every > 0) std::snprintf(reset, sizeof(reset), "opacity reset every %d", o.opacity_reset_every);
  std::snprintf(buf, sizeof(buf),
                "%d steps: densify %s%d..%d every %d (grad threshold %g), %s, SH +1 every %d, "
                "position lr %g -> %g over the run",
                o.iterations, grows ? "" : "off, would be ", o.densify_from, o.densify_until, o.densify_every,
                o.densify_grad_threshold, reset, o.sh_increase_every, o.lr_means, o.lr_means_final);
  std::string out = buf;
  if (o.densify_reference_side > 0) {
    std::snprintf(buf, sizeof(buf), ", gradients of frames under %g px (sqrt(W H)) scaled down to it",
                  o.densify_reference_side);
    out += buf;
  }
  if (!o.resolution.stages.empty()) out += ", resolution " + FormatResolutionStages(o.resolution.stages);
  if (IsSmokeAware(o.branch)) out += ", smoke warmup " + std::to_string(o.smoke.warmup);
  return out;
}

}  // namespace smokegs::splat
