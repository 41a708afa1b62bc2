// The medium fuzz target's composite, shared with its regression test: a small camera at
// the parsed medium's box centre looking down +z, every pixel at depth 1.
#pragma once

#include <vector>

#include "smokegs/splat/medium.h"

namespace smokegs::splat::fuzz {

struct ParsedMediumComposite {
  std::vector<float> composite, transmission;  // [6][6][3], [6][6]
};
// Composites a grey clean image through `m` (its first view's part).
inline ParsedMediumComposite CompositeParsedMedium(const MediumFile& m) {
  Camera camera;
  camera.width = camera.height = 6;
  camera.fx = camera.fy = 5.f;
  camera.cx = camera.cy = 3.f;
  for (int a = 0; a < 3; ++a) camera.t[a] = -(m.grid.origin[a] + 0.5f * m.grid.extent[a]);
  MediumOptions options;
  options.ray_samples = 8;
  options.lattice_stride = 2;
  std::vector<float> clean(36 * 3, 0.5f), depth(36, 1.f);
  ParsedMediumComposite out{std::vector<float>(36 * 3), std::vector<float>(36)};
  MediumWorkspace ws;
  const MediumView view = m.views.empty() ? MediumView{} : m.views[0];
  MediumCompositeForward(clean.data(), depth.data(), camera, m.grid, view, options, ws, out.composite.data(),
                         out.transmission.data());
  return out;
}

}  // namespace smokegs::splat::fuzz
