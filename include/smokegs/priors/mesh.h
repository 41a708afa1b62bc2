// Triangle meshes for depth priors: a small reader of PLY (ascii, binary little/big
// endian) and Wavefront OBJ. Polygons are fan-triangulated; only positions are read.
#pragma once

#include <filesystem>
#include <vector>

#include <Eigen/Core>

namespace smokegs::priors {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> triangles;  // indices into vertices, counter-clockwise
};

// By extension (.ply / .obj, any case). Throws smokegs::Error naming the file on a bad
// header, truncated data, an out-of-range index or a mesh without triangles.
TriangleMesh ReadMesh(const std::filesystem::path& path);
TriangleMesh ReadPlyMesh(const std::filesystem::path& path);
TriangleMesh ReadObjMesh(const std::filesystem::path& path);

}  // namespace smokegs::priors
