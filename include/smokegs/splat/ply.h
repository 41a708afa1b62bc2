// The INRIA 3DGS point-cloud PLY: binary little-endian float32 vertices with
//   x y z nx ny nz f_dc_0..2 f_rest_0..(3*((d+1)^2-1)-1) opacity scale_0..2 rot_0..3
// (opacity as a logit, log scales, rotation (w, x, y, z)). f_rest is channel-major: all
// higher-order R coefficients, then G, then B. Readable by the common 3DGS viewers.
#pragma once

#include <filesystem>

#include "smokegs/splat/train_model.h"

namespace smokegs::splat {

// Writes atomically; the f_rest count follows model.max_sh_degree (45 at degree 3).
void WritePly(const std::filesystem::path& path, const GaussianModel& model);

// Reads our PLYs and INRIA's (any property order, SH degree 0..3 from the f_rest count,
// normals ignored). active_sh_degree = max_sh_degree = the file's degree. Throws
// smokegs::Error naming the file on a bad header, a non-float property, a missing
// property or truncated data.
GaussianModel ReadPly(const std::filesystem::path& path);

// A trained model: a model folder (its point_cloud.ply) or a .ply file.
GaussianModel ReadModel(const std::filesystem::path& path);

}  // namespace smokegs::splat
