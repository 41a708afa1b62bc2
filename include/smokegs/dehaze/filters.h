// Separable O(1)-per-pixel image filters used by the dehaze stage: a min filter
// (van Herk / Gil-Werman), a box mean and the grey-guide guided filter (He et al. 2013).
//
// Windows are described by how far they reach before and after the centre pixel, so odd
// radius-based windows and OpenCV's even, anchored windows (cv::boxFilter with ksize 60 and
// the default anchor covers x-30 .. x+29) are both expressed exactly.
#pragma once

#include <vector>

#include "smokegs/io/image.h"

namespace smokegs::dehaze {

// The 1-D extent of a square window: pixels x-before .. x+after (same in x and y).
struct FilterWindow {
  int before = 0;
  int after = 0;
  int size() const { return before + after + 1; }
};

// [x-r, x+r]: the (2r+1)-wide window of radius-based filters (ximgproc, He's MATLAB code).
FilterWindow CenteredWindow(int radius);
// OpenCV's default anchor for a ksize-wide kernel (anchor = ksize/2): [x-k/2, x+(k-1-k/2)].
// Equal to CenteredWindow((k-1)/2) for odd k; for k = 60 it is [x-30, x+29].
FilterWindow AnchoredWindow(int ksize);

// Minimum over the square window, taken only over the pixels inside the image (the same
// as padding with +inf, or cv::erode's default border). O(1) comparisons per pixel,
// independent of the window size (van Herk / Gil-Werman, separable).
FloatImage MinFilter(const FloatImage& image, const FilterWindow& window);
// The same, overwriting *image (no full-size temporary).
void MinFilterInPlace(FloatImage* image, const FilterWindow& window);

// Index of pixel p (possibly outside [0, len)) under OpenCV's BORDER_REFLECT_101
// (gfedcb|abcdefgh|gfedcba), reflecting as often as needed; len == 1 maps to 0.
int Reflect101(int p, int len);

// Box mean over the square window with BORDER_REFLECT_101 (cv::boxFilter's default
// border, normalize=true). Accumulates in double, so long rows do not drift.
FloatImage BoxMean(const FloatImage& image, const FilterWindow& window);

// Guided filter with a single-channel guide (He, Sun, Tang, "Guided Image Filtering",
// TPAMI 2013, Alg. 1), using BoxMean (reflect-101 borders) for every mean:
//   a = cov(I,p) / (var(I) + eps),  b = mean(p) - a mean(I),  q = mean(a) I + mean(b).
// Fused: the four first-stage means are computed in one sweep and a, b are formed per row
// without storing the means; the second sweep forms q directly.
FloatImage GuidedFilter(const FloatImage& guide, const FloatImage& input, const FilterWindow& window, double eps);
// The same into *output, with the a/b planes in caller-owned scratch: buffers of the
// right size are reused, so repeated calls on same-size frames allocate nothing.
// `output` must not alias guide or input.
void GuidedFilterInto(const FloatImage& guide, const FloatImage& input, const FilterWindow& window, double eps,
                      FloatImage* output, std::vector<float>* scratch_a, std::vector<float>* scratch_b);

// Sets the size of *image, keeping its buffer when it already has that many pixels.
void Reshape(FloatImage* image, int width, int height);

// The same filter through OpenCV contrib's cv::ximgproc::guidedFilter (window 2r+1,
// BORDER_REFLECT, float). Kept for the speed comparison in tests/bench/dehaze_bench.cc
// and as a cross-check in the tests; the pipeline uses GuidedFilter above.
FloatImage GuidedFilterOpenCv(const FloatImage& guide, const FloatImage& input, int radius, double eps);

}  // namespace smokegs::dehaze
