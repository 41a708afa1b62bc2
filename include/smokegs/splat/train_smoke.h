// The smoke model of the smoke-aware donor branches (issue 7): donors train on the raw
// smoky frames through a per-view composite of the model's clean render,
//
//   smoky = clean * T + A * (1 - T),   T = clamp(exp(-beta * (depth + b)) * G(u, v), t_min, 1)
//
// where depth is the rasterizer's expected depth, beta, b and the airlight A (RGB) are
// learned per view and G is an optional learned per-view grid x grid multiplicative
// transmission field, bilinearly upsampled ("spatial" donors; G = 1 otherwise).
// Pixels where nothing was hit have depth 0, so T = exp(-beta b) there (an empty background
// is hardly attenuated: real scenes need geometry behind everything, as the synthetic and
// benchmark scenes have). Where T is clamped its gradient is zero, hence the beta floor.
// Forward and analytic backward are free functions so the tests can check them against
// finite differences independently of the trainer.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "smokegs/io/enum_table.h"
#include "smokegs/io/image.h"

namespace smokegs::splat {

// Which donor recipe the one trainer runs (`smokegs train --Train.branch ...`).
enum class TrainBranch {
  kSource,           // the sharp source model: plain 3DGS on the given targets
  kEnsembleSpatial,  // smoke-aware + spatial transmission grid
  kDepthPrior,       // smoke-aware + L1 to a ray-cast depth prior
  kDualDepth,        // smoke-aware + ray-cast and sparse (COLMAP) depth
  kDepthEnsemble,    // smoke-aware + depth prior, clean prior from a DCP ensemble
  kMedium,           // one 3D smoke medium shared by all views (medium.h), not a per-view model
  kMediumDepth,      // the medium + ray-cast and sparse (COLMAP) depth
};
// The one table of branches and their traits: the trainer, the pipeline and the help
// texts all read it, so a new donor is one row here (plus its loss terms).
struct TrainBranchTraits {
  TrainBranch branch;
  const char* name;
  bool smoke_aware;            // trains on the smoky frames through a learned smoke composite
  bool spatial_grid;           // per-view transmission grid
  bool depth_prior;            // L1 to the ray-cast depth prior (the pipeline's priors stage)
  bool sparse_depth;           // L1 to sparse COLMAP depth
  bool ensemble_prior;         // clean prior: geometric mean of DCP variants (patch 7 / 15 / 31)
  uint64_t default_seed;       // a second seed keeps dual_depth from repeating depth_prior
  const char* summary;         // for help texts and the report
  bool medium = false;         // the smoke composite is the 3D medium's (medium.h)
  bool default_donor = false;  // in the pipeline's default donor list
};
const std::vector<TrainBranchTraits>& TrainBranches();  // source first, then the donors
const TrainBranchTraits& Traits(TrainBranch branch);
std::vector<std::string> DonorBranchNames();         // every smoke-aware branch, in table order
std::vector<std::string> DefaultDonorBranchNames();  // those of them the pipeline trains by default

const EnumTable<TrainBranch>& TrainBranchTable();       // the branches' names, from the table above
TrainBranch ParseTrainBranch(const std::string& name);  // throws smokegs::Error
std::string TrainBranchName(TrainBranch branch);
bool IsSmokeAware(TrainBranch branch);       // every branch but source
bool UsesSpatialGrid(TrainBranch branch);    // ensemble_spatial
bool UsesDepthPrior(TrainBranch branch);     // depth_prior, dual_depth, depth_ensemble, medium_depth
bool UsesSparseDepth(TrainBranch branch);    // dual_depth, medium_depth
int DefaultIterations(TrainBranch branch);   // 30000 source, 1000 donors
uint64_t DefaultSeed(TrainBranch branch);    // 0, except dual_depth: 1 (a second seed)
bool UsesEnsemblePrior(TrainBranch branch);  // depth_ensemble
bool UsesMedium(TrainBranch branch);         // medium, medium_depth

// `--Smoke.*` options (weights are of mean-per-element terms).
struct SmokeOptions {
  float init_beta = 0.18f;
  float init_offset = 0.05f;    // b
  float init_airlight = 0.85f;  // A, all channels
  float min_transmission = 0.05f;
  int grid_size = 16;  // spatial grid cells per side
  float lr_beta = 1e-2f;
  float lr_offset = 1e-2f;
  float lr_airlight = 1e-2f;
  float lr_grid = 1e-2f;
  // The smoke parameters stay at their initial values for the first `warmup` steps: the
  // random initial model renders near-background colours, and the gradient it gives the
  // smoke (make T -> 1) would otherwise drive beta to its floor before the model is fit.
  int warmup = 200;
  float min_beta = 1e-3f;             // floor: beta = 0 would clamp T at 1 and kill its gradient
  float clean_prior_weight = 0.15f;   // confidence-weighted L1(clean render, pseudo-clean)
  float confidence_floor = 0.2f;      // w = max((1 - |pseudo_clean - smoky|)^2, floor)
  float transmission_reg = 1e-3f;     // * mean(1 - T)
  float airlight_reg = 1e-3f;         // * sum_c (A_c - 1)^2
  float depth_prior_weight = 0.05f;   // * mean over valid pixels |depth - prior|
  float sparse_depth_weight = 0.05f;  // * mean over valid pixels |depth - sparse|
  void Check() const;
};

// Learned smoke parameters of one view.
struct SmokeViewParams {
  float beta = 0.18f;
  float offset = 0.05f;
  float airlight[3] = {0.85f, 0.85f, 0.85f};
  std::vector<float> grid;  // [grid_size][grid_size] multipliers (row-major, y then x); empty = off
  int grid_size = 0;
  static SmokeViewParams Initial(const SmokeOptions& options, bool spatial);
};

struct SmokeViewGrads {
  double beta = 0, offset = 0, airlight[3] = {0, 0, 0};
  std::vector<double> grid;  // same layout as SmokeViewParams::grid
};

// Bilinear grid sample at pixel (px, py) of a width x height image (cell centres at
// ((i + 0.5) * W / G, ...), clamped at the border). Returns the value; the four corner
// indices/weights are written when non-null.
float SampleGrid(const SmokeViewParams& p, int width, int height, int px, int py, int idx[4] = nullptr,
                 float w[4] = nullptr);

// clean: [H][W][3], depth: [H][W]. Writes composite [H][W][3] and transmission [H][W].
void SmokeCompositeForward(const float* clean, const float* depth, int width, int height, const SmokeViewParams& params,
                           float min_transmission, float* composite, float* transmission);

// Backward of SmokeCompositeForward given dL/dcomposite (and optionally dL/dT, for
// regularisers on T). d_clean / d_depth receive their gradients ADDED (may be null);
// grads is overwritten.
void SmokeCompositeBackward(const float* clean, const float* depth, int width, int height,
                            const SmokeViewParams& params, float min_transmission, const float* d_composite,
                            const float* d_transmission, float* d_clean, float* d_depth, SmokeViewGrads& grads);

}  // namespace smokegs::splat
