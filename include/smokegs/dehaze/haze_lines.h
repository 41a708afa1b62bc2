// The smoke's colour from multi-view haze lines (issue 16).
//
// A surface point seen through smoke in several frames has the colour
//   I_k = J t_k + A (1 - t_k)          (radiance, single scattering)
// in frame k, whatever its transmission t_k there: so its colours lie on one line through
// its clean colour J and the airlight A. Different points have different J, and all their
// lines pass through A, however heterogeneous the smoke (only A must be the same smoke,
// lit the same way, in every frame). A COLMAP model says which pixels of which frames see
// the same point (its tracks); the least-squares point nearest to every line is A.
//
// Measured on the synthetic bench scenes (datasets/README.md): the lines give A's colour
// (its direction in RGB) closely, but its length too short (0.58-0.97 of the truth), so
// AirlightFromHazeLines takes the length from the brightest-pixel estimate: it keeps that
// estimate's brightest channel and the lines' hue.
#pragma once

#include <array>
#include <cstddef>
#include <filesystem>
#include <vector>

#include "smokegs/dehaze/dark_channel.h"
#include "smokegs/io/colmap_model.h"

namespace smokegs::dehaze {

struct HazeLinesOptions {
  double linearize = 2.2;    // the frames' encoding exponent: lines are straight in radiance
  double clip = 0.98;        // a point with any sample channel at or above this (encoded) is skipped
  int min_views = 3;         // samples a point needs
  double min_spread = 0.03;  // rms extent of a point's samples along its line (radiance); below: skipped
  // The lines must meet: the median over lines of |cos| of the angle between a line and the
  // direction from its samples' mean to the intersection. Smoky synthetic scenes give
  // 0.994-1.000; real smoke-free captures (../shared fox 0.911, templeRing 0.979) less:
  // their colour changes between views are shading and exposure, not a veil.
  double min_alignment = 0.99;
  void Check() const;  // throws Error naming the option
};

// The colours of every 3D point (of a track with >= 1 sample) in the frames that see it,
// in the frames' encoding: for each image of `model` whose name matches one of `frames`
// (by file name), the pixel under each of its observations. Frames are read one at a time.
std::vector<std::vector<Airlight>> SampleTrackColours(const Reconstruction& model,
                                                      const std::vector<std::filesystem::path>& frames);

struct HazeLinesFit {
  Airlight point{};      // the least-squares intersection, radiance
  size_t lines = 0;      // points that contributed a line
  double condition = 0;  // smallest / largest eigenvalue of the normal matrix (0: degenerate)
  double alignment = 0;  // median |cos| between the lines and the directions to the point
};

// Least-squares intersection of the points' lines (each the principal axis of its samples,
// decoded to radiance, weighted by its spread). Throws Error when fewer than 3 lines remain,
// they are (nearly) parallel, or they do not meet (alignment < min_alignment).
HazeLinesFit IntersectHazeLines(const std::vector<std::vector<Airlight>>& colours, const HazeLinesOptions& options);

// The airlight in the frames' encoding: the fit's hue, scaled so that its brightest channel
// equals `estimate`'s (the brightest-pixel estimate, encoded).
Airlight AirlightFromHazeLines(const HazeLinesFit& fit, const Airlight& estimate, double linearize);

}  // namespace smokegs::dehaze
