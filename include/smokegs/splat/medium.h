// The 3D smoke medium of the `medium` branch (issue 17): one density field shared by every
// view instead of a smoke model per image.
//
//   sigma_v(x) = trilinear over the nodes of  scale * softplus(raw + up(drift_v))
//   T(pixel)   = exp(-OD),  OD = integral_0^{z} sigma_v(C + s d) |d| ds  along the pixel's ray
//   smoky      = clean * T + A * m(x_mid) * exp(log_exposure_v) * (1 - T)
//                (with linearize = g: (clean^g T + A e_v (1 - T))^(1/g), the sum in radiance)
//
// raw is a G^3 grid over an axis-aligned box around the cameras and the scene; drift_v is a
// coarse D^3 per-view correction (smoke that moves between captures), upsampled to the G^3
// nodes; A is the scene's one airlight (RGB); z is the rasterizer's expected depth (camera
// z; d has unit z component). Outside the box sigma is 0. Pixels where nothing was hit
// have z = 0, so T = 1 there. m is 1, or with --Medium.airlight_field_size F the airlight's
// spatial variation: exp of a per-channel F^3 trilinear field over the same box, read at
// the midpoint x_mid = C + (z / 2) d of the pixel's ray (smoke lit by the room's lights is
// brighter near them; the midpoint stands for where the veil is in-scattered).
//
// This is the single-scattering model at the surface: the attenuation and the in-scattered
// airlight are taken to the pixel's expected depth, not to each Gaussian's (the two agree
// where a pixel sees one opaque surface, which the opacity of trained models approaches);
// MediumGaussianForward below is the per-Gaussian form (--Medium.per_gaussian 1).
//
// Cost: the optical depth is marched once per ray of a coarse pixel lattice (every
// `lattice_stride` pixels), as a cumulative table at `ray_samples` depths up to the box's
// far side, and each pixel interpolates it bilinearly across the lattice and linearly in
// depth. Forward and backward are exact for that discrete function (the tests check it
// against finite differences) and bit-identical for any number of threads.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "smokegs/splat/rasterizer.h"

namespace smokegs::splat {

// `--Medium.*` options.
struct MediumOptions {
  int grid_size = 32;               // G: nodes per side of the density grid
  int drift_size = 4;               // D: nodes per side of each view's drift grid (0: no drift)
  int ray_samples = 48;             // depth nodes of each lattice ray's optical-depth table
  int lattice_stride = 4;           // pixels between marched rays
  float init_optical_depth = 0.5f;  // initial optical depth to the median surface distance
  float init_airlight = 0.85f;      // A, all channels, in the frames' encoding
  float box_padding = 0.05f;        // the box: cameras + scene points (1st-99th percentile) + this * its size
  float lr_density = 2e-2f;         // Adam on raw (softplus domain: scale-free)
  float lr_drift = 1e-2f;
  float lr_airlight = 1e-2f;
  float lr_exposure = 1e-2f;
  float smoothness_weight = 1e-2f;  // * mean over grid edges of (raw_i - raw_j)^2
  float drift_weight = 1e-2f;       // * mean of drift^2 (drift regularised toward zero)
  // * log_exposure^2: A and the exposures only appear as products, this fixes the gauge
  // (exposures near 1, A the scene's airlight).
  float exposure_weight = 1e-2f;
  // The dark channel prior on the clean render, jointly with the medium: weight * mean over
  // tile x tile blocks of the block's darkest channel value (clean scenes have a dark pixel
  // in most blocks; a veil left in the clean render lifts it). 0: off.
  float dark_channel_weight = 0.f;
  int dark_channel_tile = 8;
  // weight * mean binary entropy of the Gaussians' opacities: surfaces opaque, so that
  // semi-transparent Gaussians do not stand in for the smoke. 0: off.
  float opacity_entropy_weight = 0.f;
  // The frames' encoding exponent g: the smoke is added to the clean render in radiance,
  // smoky = (clean^g T + A e (1 - T))^(1/g), A then a radiance. 1 = in the encoded values.
  float linearize = 1.f;
  // The per-Gaussian form (MediumGaussianForward): each Gaussian attenuated to its own depth
  // and the airlight in-scattered in front of each, instead of the surface form at the
  // pixel's expected depth. Needs linearize 1.
  bool per_gaussian = false;
  // The medium branch's pseudo-clean prior (in place of --Smoke.clean_prior_weight): weight *
  // confidence * (1 - T)^prior_smoke_power, T the medium's transmission at the pixel (held
  // constant). Where the medium sees thin smoke the smoky frame is itself nearly clean and
  // the dark channel prior's bias outweighs what it adds: the frames decide there. 0.2 keeps
  // about the old 0.15 where the smoke is dense (T ~ 0.2); measured in README ("The prior
  // where the medium sees thin smoke").
  float clean_prior_weight = 0.2f;
  float prior_smoke_power = 1.f;
  // The airlight's spatial variation: F nodes per side of a per-channel log-multiplier field
  // (0: one airlight for the whole scene), regularised by airlight_field_weight * mean(f^2)
  // toward the scene's airlight. Surface form only (per_gaussian 0).
  int airlight_field_size = 0;
  float airlight_field_weight = 1e-2f;
  float lr_airlight_field = 1e-2f;
  void Check() const;  // throws smokegs::Error naming the option
};

// The scene's medium: density grid, its box and the airlight.
struct MediumGrid {
  int size = 0;                 // G
  float origin[3] = {0, 0, 0};  // the box's minimum corner (world)
  float extent[3] = {1, 1, 1};  // the box's size (world)
  float scale = 1;              // sigma = scale * softplus(...), 1 / world units
  float airlight[3] = {0.85f, 0.85f, 0.85f};
  std::vector<float> raw;  // [G][G][G], z-major then y then x
  // log multipliers of the airlight, [F][F][F][3] over the same box; empty: none (F = 0).
  int airlight_field_size = 0;
  std::vector<float> airlight_field;
  size_t num_nodes() const { return size_t(size) * size * size; }
  size_t num_field_values() const {
    return size_t(airlight_field_size) * airlight_field_size * airlight_field_size * 3;
  }
  void Check() const;  // throws smokegs::Error on a malformed grid
};

// One view's part of the medium.
struct MediumView {
  float log_exposure = 0;    // airlight multiplier exp(log_exposure)
  std::vector<float> drift;  // [D][D][D] raw offsets over the same box; empty: none
  int drift_size = 0;
  float mean_optical_depth = 0;  // bookkeeping: the mean OD of this view's last training step
};

struct MediumGrads {
  std::vector<double> raw;    // same layout as MediumGrid::raw
  std::vector<double> drift;  // same layout as MediumView::drift
  double airlight[3] = {0, 0, 0};
  std::vector<double> airlight_field;  // same layout as MediumGrid::airlight_field
  double log_exposure = 0;
};

// A box around the camera centres and the points (per axis the 1st-99th percentile of the
// points), padded by `padding` of its size on every side.
void MediumBox(const std::vector<Camera>& cameras, const std::vector<float>& points_xyz, float padding, float origin[3],
               float extent[3]);

// The initial medium: raw = 0 and scale chosen so that sigma * median camera-to-point
// distance = init_optical_depth (a homogeneous start).
MediumGrid InitialMedium(const std::vector<Camera>& cameras, const std::vector<float>& points_xyz,
                         const MediumOptions& options);
MediumView InitialMediumView(const MediumOptions& options);

// Node densities sigma_v = scale * softplus(raw + up(drift_v)) ([G][G][G]); `pre` (optional)
// receives the softplus arguments.
void MediumNodeDensities(const MediumGrid& grid, const MediumView& view, std::vector<float>& sigma,
                         std::vector<float>* pre = nullptr);

// Scratch of one view's composite, reused across steps (forward fills it, backward reads it).
struct MediumWorkspace {
  std::vector<float> sigma, pre;           // node densities and their softplus arguments
  std::vector<float> table;                // [lattice rays][ray_samples + 1] cumulative optical depth
  std::vector<float> d_table;              // backward: dL/d table
  std::vector<double> d_sigma_bands;       // backward: per-band dL/d sigma nodes
  std::vector<float> optical_depth;        // [H][W]
  std::vector<float> airlight_multiplier;  // [H][W][3] exp(field) at each pixel (with a field)
  std::vector<float> d_optical_depth;      // backward: [H][W]
  std::vector<double> d_field_bands;       // backward: per-band dL/d airlight field
  std::vector<int> pixel_needed;           // [H][W] table entries each pixel's depth reads (0: no hit)
  std::vector<int> ray_needed;             // [lattice rays] samples marched: the most its pixels read
  struct PixelSegment {
    int k;
    float f;
  };
  std::vector<PixelSegment> pixel_segment;  // backward: [H][W] each pixel's depth segment
  // The per-Gaussian form:
  std::vector<float> tau;                 // [N] each drawn Gaussian's transmission (1: not drawn)
  std::vector<float> clean_colours;       // [N][3] the splats' own colours
  std::vector<float> smoky_rgb;           // [H][W][3] the blend of the attenuated colours
  std::vector<float> far_transmission;    // [H][W] to the box's far side
  std::vector<float> smoky_screen_grads;  // backward: the smoky blend's [N][kScreenGrads]
  std::vector<float> d_alpha, d_far_optical_depth, d_gaussian_od;  // backward scratch
};

// clean: [H][W][3], depth: [H][W] camera z. Writes composite [H][W][3] and transmission [H][W].
void MediumCompositeForward(const float* clean, const float* depth, const Camera& camera, const MediumGrid& grid,
                            const MediumView& view, const MediumOptions& options, MediumWorkspace& ws, float* composite,
                            float* transmission);

// Backward of the last MediumCompositeForward on `ws` given dL/dcomposite (and optionally
// dL/dT). d_clean / d_depth receive their gradients ADDED (may be null); grads is overwritten.
void MediumCompositeBackward(const float* clean, const float* depth, const Camera& camera, const MediumGrid& grid,
                             const MediumView& view, const MediumOptions& options, MediumWorkspace& ws,
                             const float* transmission, const float* d_composite, const float* d_transmission,
                             float* d_clean, float* d_depth, MediumGrads& grads);

// The per-Gaussian form of the single-scattering model. Summed over the Gaussians of a ray
// (front to back, blend weights w_i = alpha_i T_i), the attenuated radiance and the airlight
// in-scattered over each segment between them telescope to
//   smoky = sum_i w_i [c_i tau_i + A e (1 - tau_i)] + T_N [A e (1 - tau_far) + bg tau_far]
// with tau_i = exp(-OD) along the ray through Gaussian i's projected centre to its view depth
// (the lattice tables, read bilinearly at the centre and linearly in depth), tau_far to the
// box's far side at each pixel. So the smoky image is a second blend of the same splats with
// colours c tau + A e (1 - tau).
//
// Call after Render (ctx holds the clean render and the projection): writes the smoky image
// [H][W][3] and the transmission map [H][W] (at the expected depth, as the surface form's;
// needs a depth map), ctx.rgb stays the clean render. Needs options.linearize 1.
void MediumGaussianForward(const Camera& camera, const MediumGrid& grid, const MediumView& view,
                           const MediumOptions& options, MediumWorkspace& ws, RasterContext& ctx, float* smoky,
                           float* transmission);
// Backward of the last MediumGaussianForward on (ws, ctx) given dL/dsmoky (and optionally
// dL/dT): grads (overwritten), d_depth (ADDED, may be null: the transmission map's), and
// extra_screen_grads ([N][kScreenGrads], overwritten): the smoky image's gradient w.r.t. the
// clean projection's screen-space quantities, to pass to splat::Backward as
// BackwardOptions::extra_screen_grads with the clean render's own output gradients.
void MediumGaussianBackward(const Camera& camera, const MediumGrid& grid, const MediumView& view,
                            const MediumOptions& options, MediumWorkspace& ws, RasterContext& ctx,
                            const float* transmission, const float* d_smoky, const float* d_transmission,
                            float* d_depth, std::vector<float>& extra_screen_grads, MediumGrads& grads);

// weight * mean over tile x tile blocks (the last ones clipped) of min over the block's
// pixels and channels of rgb ([H][W][3]); adds its (sub)gradient to d_rgb (the block's
// argmin element, first in row-major order on ties). Returns the weighted value.
double DarkChannelLoss(const float* rgb, int width, int height, int tile, float weight, float* d_rgb);

// weight * mean over Gaussians of H(sigmoid(logit)), H(o) = -o ln o - (1 - o) ln(1 - o);
// adds its gradient to d_logits. Returns the weighted value.
double OpacityEntropy(const std::vector<float>& logits, float weight, std::vector<float>& d_logits);

// smoothness_weight * mean over grid edges of (raw_i - raw_j)^2; adds its gradient to d_raw.
double MediumSmoothness(const MediumGrid& grid, float weight, std::vector<double>& d_raw);
// weight * mean over the airlight field's values of f^2; adds its gradient to d_field.
double MediumAirlightFieldPenalty(const MediumGrid& grid, float weight, std::vector<double>& d_field);
// drift_weight * mean(drift^2); adds its gradient to d_drift.
double MediumDriftPenalty(const MediumView& view, float weight, std::vector<double>& d_drift);

// The fitted medium of a model folder (medium.bin): the grid and every training view's part,
// by image name. Written atomically; the reader names the file and what is wrong.
struct MediumFile {
  MediumGrid grid;
  std::vector<std::string> view_names;
  std::vector<MediumView> views;
  // The part of `name`, or a view with no drift and exposure 1 (a view the medium was not
  // fitted to: a test camera).
  MediumView ViewFor(const std::string& name) const;
};
inline constexpr const char* kMediumFileName = "medium.bin";
void WriteMediumFile(const std::filesystem::path& path, const MediumFile& medium);
MediumFile ReadMediumFile(const std::filesystem::path& path);
MediumFile ParseMediumFile(std::string_view bytes, const std::filesystem::path& path);

// Statistics of the node densities (1 / world units).
struct MediumStats {
  double mean_sigma = 0, min_sigma = 0, max_sigma = 0, p50_sigma = 0, p95_sigma = 0;
  double box_optical_depth = 0;  // mean sigma * the box diagonal
};
MediumStats ComputeMediumStats(const MediumGrid& grid);

// The airlight field's multipliers exp(f): per channel the smallest and largest, and the
// mean over channels and nodes of each node layer along world z (bottom first). Empty
// layers: no field.
struct AirlightFieldStats {
  double min[3] = {1, 1, 1}, max[3] = {1, 1, 1};
  std::vector<double> layer_mean;
};
AirlightFieldStats ComputeAirlightFieldStats(const MediumGrid& grid);

// Agreement of fitted transmission maps (render's transmission/<stem>.tiff) with reference
// ones of the same stems (e.g. a synthetic scene's ground truth, transmission/train/):
// Pearson correlation over all pixels, mean |T - T_ref|, and the means. Throws
// smokegs::Error naming the folder when no stem matches or sizes differ.
struct TransmissionAgreement {
  size_t views = 0, pixels = 0;
  double correlation = 0, mean_abs_error = 0, mean_fitted = 0, mean_reference = 0;
};
TransmissionAgreement CompareTransmissionMaps(const std::filesystem::path& fitted_dir,
                                              const std::filesystem::path& reference_dir);

// A reference extinction field on a regular grid: a synthetic scene's smoke/extinction.tiff,
// described by the "extinction" entry of its scene.json. Value (ix, iy, iz) lies at
// origin + spacing * (ix, iy, iz); values are [z][y][x].
struct ExtinctionVolume {
  float origin[3] = {0, 0, 0};
  float spacing = 1;
  int nx = 0, ny = 0, nz = 0;
  std::vector<float> values;
  // Trilinear value at world point x; false outside the grid.
  bool Sample(const float x[3], float* value) const;
};
// `scene_path`: a synthetic scene folder or its scene.json. Throws smokegs::Error naming the
// file when there is no "extinction" entry (a smoke-free scene, or one written before it) or
// the volume does not match it.
ExtinctionVolume ReadSceneExtinction(const std::filesystem::path& scene_path);

// Agreement of the medium's static density (drift excluded) with a reference extinction,
// at the medium's nodes inside the reference grid: Pearson correlation of sigma and of
// log sigma, the means, and the correlation of the height profiles (mean sigma per node
// layer along world z, the axis of a floor layer). Both in 1 / world units, so the means
// compare only when the model is in the reference's units (a synthetic scene's metres).
struct DensityAgreement {
  size_t nodes = 0;
  double correlation = 0, log_correlation = 0, mean_fitted = 0, mean_reference = 0;
  int profile_layers = 0;
  double profile_correlation = 0;
};
DensityAgreement CompareMediumDensity(const MediumGrid& grid, const ExtinctionVolume& reference);

}  // namespace smokegs::splat
