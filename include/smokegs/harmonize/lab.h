// CIE-L*a*b* conversion with scikit-image's constants (skimage.color.rgb2lab / lab2rgb,
// illuminant D65, 2° observer), so harmonized colours match the method's Python code:
//   sRGB -> linear:  c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055)^2.4
//   linear -> XYZ:   the sRGB/D65 matrix [0.412453 0.357580 0.180423; 0.212671 0.715160
//                    0.072169; 0.019334 0.119193 0.950227] (skimage's xyz_from_rgb)
//   XYZ -> Lab:      white (0.95047, 1, 1.08883); f(t) = t > 0.008856 ? cbrt(t)
//                    : 7.787 t + 16/116; L = 116 f(y) - 16, a = 500 (f(x) - f(y)),
//                    b = 200 (f(y) - f(z))
// and the exact inverses (lab2xyz clamps a negative z to 0 as skimage does; XYZ -> RGB
// uses the inverse matrix computed in double). Arithmetic is float per pixel.
#pragma once

#include <vector>

#include "smokegs/io/image.h"

namespace smokegs::harmonize {

// Three float channels per pixel, L in [0,100], a/b roughly [-128,127]. Same layout as
// RgbImage (interleaved, row-major) but a different meaning, hence a different type.
struct LabImage {
  int width = 0;
  int height = 0;
  std::vector<float> data;  // width * height * 3: L, a, b

  LabImage() = default;
  LabImage(int w, int h) : width(w), height(h), data(size_t(w) * h * 3, 0.f) {}
  size_t num_pixels() const { return size_t(width) * height; }
};

// One colour. RGB is sRGB-encoded in [0,1] (values outside are extrapolated with the
// same formulas, as numpy does).
void SrgbToLab(const float rgb[3], float lab[3]);
// No clipping: the caller decides (LabToRgb clips when asked).
void LabToSrgb(const float lab[3], float rgb[3]);

LabImage RgbToLab(const RgbImage& image);
// `clip` clamps the sRGB result to [0,1] (skimage's lab2rgb always clips).
RgbImage LabToRgb(const LabImage& image, bool clip = true);

}  // namespace smokegs::harmonize
