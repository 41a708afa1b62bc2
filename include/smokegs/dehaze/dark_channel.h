// Physics-guided pseudo-clean images: dark channel prior (He, Sun, Tang, CVPR 2009 /
// TPAMI 2011) with guided-filter refinement (He et al., TPAMI 2013). Float pipeline.
//
// Model: I = J t + A (1 - t), per RGB channel, I in [0,1].
//
//  1. Dark channel  dark(x) = min_{y in patch(x)} min_c I^c(y), patch_size x patch_size
//     (15). Min filter: van Herk / Gil-Werman, O(1) comparisons per pixel. Border: the
//     minimum is taken over the part of the patch inside the image only (same as
//     cv::erode's default border), so there is no border artefact and no padding value
//     leaks in. Even patch sizes use OpenCV's anchor (patch/2 before, the rest after).
//  2. Airlight A (airlight_method):
//     "brightest" (default, as described by He et al. 2009): the candidate set is the
//        n = max(1, floor(N * airlight_fraction)) pixels of highest dark channel
//        (airlight_fraction 0.001 = 0.1 %; ties broken by the lower pixel index, so it is
//        deterministic); A is the RGB of the ONE candidate with the highest intensity
//        R+G+B (ties: lower index).
//     "mean": A = mean RGB over the same n candidates. This is the estimator of the
//        widely used He-Zhang dehaze.py. (That script's loop `for ind in range(1,numpx)`
//        sums n-1 candidates and divides by n, i.e. its A is (n-1)/n of a mean — 0.35 %
//        low on 620x460 frames; we compute the true mean and do not copy the off-by-one.)
//     A is clamped to >= 1/1024 per channel before dividing by it (only matters for
//     all-black or single-channel-black frames; see "Bad input").
//     Scope (DehazeFolder): per frame (the method), the scene's median, or "haze_lines":
//     the median's brightest channel with the hue where the multi-view haze lines of a
//     COLMAP model's tracks meet (haze_lines.h; the brightest pixels are often lamps and
//     white walls, whose hue is not the smoke's).
//  3. Raw transmission t^(x) = 1 - omega * min_{patch} min_c I^c / A^c, omega = 0.95.
//     Not clamped (it can be < 0 where I > A), exactly as in He et al.
//  4. Refinement: guided filter of t^ with the grey input 0.299 R + 0.587 G + 0.114 B
//     (float, not quantised) as guide, eps guided_eps (1e-3). Window: guided_window == 0
//     (default) means the (2 r + 1)-wide window of radius guided_radius (61), as
//     cv::ximgproc::guidedFilter; guided_window = k > 0 gives a k-wide box anchored like
//     cv::boxFilter(ksize = (k, k)), i.e. x - k/2 .. x + k - 1 - k/2; the He-Zhang
//     reference uses k = 60 (x-30 .. x+29). All box means use BORDER_REFLECT_101
//     (cv::boxFilter's default; ximgproc uses BORDER_REFLECT, which differs only within
//     a window of the image border). Our own fused box-filter implementation is used:
//     on one core it was ~14x faster than ximgproc's at r = 61 on 1800x1200 (see
//     tests/bench/dehaze_bench.cc, scripts/bench_dehaze.sh), and it supports the
//     reference's even 60-wide window, which a radius cannot express.
//  5. Recovery J = (I - A) / max(t, t_min) + A, t_min = 0.1, clipped to [0, 1]. The
//     refined t is not clamped above (the filter may overshoot 1 by a little, as in the
//     reference); the returned t is max(t, t_min), the map actually used.
//  6. Gamma enhancement J <- J^gamma, gamma = 0.5 (gamma = 1: off; 0.5 uses sqrt).
//
// Reproducing the He-Zhang reference (../shared/datasets/sots_indoor/reference_he_zhang):
//   --Dehaze.airlight_method mean --Dehaze.guided_window 60 --Dehaze.guided_eps 1e-4
//   --Dehaze.gamma 1   (patch 15, omega 0.95, t_min 0.1 are the defaults). Remaining
//   differences: its grey guide is 8-bit cvtColor output, its A has the off-by-one above,
//   and numpy's argsort breaks dark-channel ties differently.
//
// Bad input (documented and tested in tests/dehaze/dehaze_test.cc):
//   * empty / malformed image: Error.
//   * 1-pixel (or any tiny) image: processed; windows larger than the image reflect.
//     For 1 pixel, A = that pixel and J = A (then gamma).
//   * all-black frame: A = (1/1024, 1/1024, 1/1024) (the clamp), t = 1, J = 0 (black);
//     no NaN.
//   * grey-scale file: ReadImage replicates it to RGB; processed like any image (the
//     output has three equal channels).
//   * non-finite input values: Error (ReadImage already refuses them).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "smokegs/dehaze/filters.h"
#include "smokegs/io/enum_table.h"
#include "smokegs/io/image.h"

namespace smokegs::dehaze {

enum class AirlightMethod { kBrightest, kMean };  // He et al.'s brightest candidate | He-Zhang's mean
// an A per image | one A for a folder | one A, its hue from multi-view haze lines (haze_lines.h)
// | haze lines where the frames have a COLMAP model, else an A per image
enum class AirlightScope { kFrame, kScene, kHazeLines, kAuto };
const EnumTable<AirlightMethod>& AirlightMethods();  // "brightest", "mean"
const EnumTable<AirlightScope>& AirlightScopes();    // "frame", "scene", "haze_lines", "auto"

using Airlight = std::array<float, 3>;  // RGB

struct DehazeOptions {
  int patch_size = 15;                                          // dark-channel patch (pixels, square)
  double omega = 0.95;                                          // fraction of haze removed, (0, 1]
  double airlight_fraction = 0.001;                             // top fraction of dark-channel pixels (0.1 %)
  AirlightMethod airlight_method = AirlightMethod::kBrightest;  // He et al. (or He-Zhang's mean)
  // Pixels whose dark channel or own darkest channel is at or above this are not airlight
  // candidates: clipped windows and lamps (near white in every channel) are brighter than
  // any smoke. 1 = keep every pixel (the method). When every pixel is excluded, all are
  // used again.
  double airlight_clip = 1.0;
  // "frame": A per image (the method). "scene": one smoke, one A for a folder: the per-channel
  // median of the frames' own estimates (DehazeFolder; a single image is its own scene).
  // "haze_lines": one A with the scene median's brightest channel and the hue of the point
  // where the multi-view haze lines of a COLMAP model's tracks meet (DehazeFolderOptions::
  // sparse_path; haze_lines.h). "auto" (the default): "haze_lines" where a model is found and
  // its lines meet, "frame" otherwise (airlight.json's "haze_lines" says which and why).
  AirlightScope airlight_scope = AirlightScope::kAuto;
  // A given airlight (RGB, the frames' encoding) used for every frame instead of any
  // estimate: the user's own measurement of the smoke, or another estimator's output.
  std::optional<Airlight> airlight;
  int guided_radius = 61;    // guided-filter radius r: window 2r+1
  int guided_window = 0;     // > 0: explicit OpenCV-anchored box width (reference: 60)
  double guided_eps = 1e-3;  // guided-filter regulariser (guide in [0,1])
  double t_min = 0.1;        // lower bound of t in the recovery
  double gamma = 1.0;        // J^gamma after recovery; 1 = off (the method: 0.5)
  // The frames' encoding exponent: I = I_encoded^linearize before the airlight, the dark
  // channel and the recovery (smoke adds light linearly in radiance, not in encoded values),
  // and J is encoded back (J^(1/linearize)) before the gamma. 1 = the encoded values as they
  // are (the method); 2.2 = an sRGB-like camera encoding (the default).
  double linearize = 2.2;

  // Throws Error naming the option ("Dehaze.omega ...") when a value is out of range.
  void Check() const;
  FilterWindow PatchWindow() const { return AnchoredWindow(patch_size); }
  FilterWindow GuidedWindow() const {
    return guided_window > 0 ? AnchoredWindow(guided_window) : CenteredWindow(guided_radius);
  }
};

// "R,G,B" -> Airlight; "" -> none. Throws Error naming `option` unless three finite
// numbers in (0, 2] (an encoded veil can exceed 1 where it clips).
std::optional<Airlight> ParseAirlight(const std::string& text, const std::string& option = "Dehaze.airlight");

struct DehazeResult {
  RgbImage J;    // recovered (and gamma-enhanced) image, [0,1]
  FloatImage t;  // transmission used for the recovery: max(refined t, t_min)
  Airlight A{};  // estimated airlight, RGB
};

// min_c image^c / scale^c per pixel (scale = {1,1,1} for the plain dark channel).
FloatImage MinOverChannels(const RgbImage& image, const Airlight& scale = {1.f, 1.f, 1.f});

// Dark channel: MinFilter(MinOverChannels(image)) over the patch window.
FloatImage DarkChannel(const RgbImage& image, int patch_size);

// Airlight from the dark channel, per options.airlight_method / airlight_fraction.
Airlight EstimateAirlight(const RgbImage& image, const FloatImage& dark, const DehazeOptions& options);

// Raw transmission 1 - omega * dark(I / A) (before refinement).
FloatImage EstimateTransmission(const RgbImage& image, const Airlight& airlight, const DehazeOptions& options);

// Grey guide 0.299 R + 0.587 G + 0.114 B.
FloatImage GreyFromRgb(const RgbImage& image);

// Guided-filter refinement of the raw transmission with the grey image as guide.
FloatImage RefineTransmission(const RgbImage& image, const FloatImage& raw_transmission, const DehazeOptions& options);

// J = (I - A) / max(t, t_min) + A clipped to [0,1], then J^gamma (in the same pass; the
// default gamma 1 leaves it linear). `t` is overwritten with max(t, t_min).
RgbImage RecoverRadiance(const RgbImage& image, FloatImage* t, const Airlight& airlight, double t_min,
                         double gamma = 1.0);

// image <- image^gamma (values are expected in [0,1]).
void ApplyGamma(RgbImage* image, double gamma);

// The whole pipeline. Throws Error on an empty/malformed image or invalid options.
DehazeResult Dehaze(const RgbImage& image, const DehazeOptions& options = {});

// Intermediate planes of one Dehaze call, kept between calls.
struct DehazeWorkspace {
  FloatImage dark, raw_transmission, grey;
  std::vector<float> a, b;  // guided-filter coefficients
  RgbImage linear;          // the linearised frame (linearize != 1)
};

// Dehaze() writing into *result and reusing its buffers and the workspace's: on a run of
// same-size frames nothing is allocated after the first (fresh pages are expensive:
// see tests/bench/dehaze_bench.cc). Same output as Dehaze().
// With `given_airlight`, A is not estimated (result->A = *given_airlight). A (given and
// returned) is in the frames' encoding whatever `linearize` is.
void DehazeInto(const RgbImage& image, const DehazeOptions& options, DehazeResult* result, DehazeWorkspace* workspace,
                const Airlight* given_airlight = nullptr);

// Per-channel median of per-frame airlights (the "scene" scope). Throws on an empty list.
Airlight MedianAirlight(const std::vector<Airlight>& frames);

}  // namespace smokegs::dehaze
