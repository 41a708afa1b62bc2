// The header of a PLY file (Turk's format: "ply", "format ...", "element <name> <count>",
// "property <type> <name>" / "property list <count type> <item type> <name>", comments,
// "end_header"), parsed once for every PLY reader: Gaussian splats (splat/ply.h) and
// meshes (priors/mesh.h).
#pragma once

#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace smokegs::inline io {

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParsePlyType(const std::string& name, PlyType* type);  // "uchar", "float32", ...; false if unknown
size_t PlyTypeSize(PlyType type);                           // bytes
std::string PlyTypeName(PlyType type);                      // "uchar", "float", "double", ...

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // a list's item type
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  size_t count = 0;
  std::vector<PlyProperty> properties;
};

struct PlyHeader {
  std::string format;  // ascii | binary_little_endian | binary_big_endian (checked)
  std::vector<PlyElement> elements;
  size_t data_begin = 0;  // byte offset of the first element's data
};

// Throws FileError naming `path` on a missing magic or end_header, a bad element or
// property line, an unknown type or format.
PlyHeader ParsePlyHeader(std::string_view bytes, const std::filesystem::path& path);

}  // namespace smokegs::inline io
