#include "smokegs/priors/mesh.h"

#include <bit>
#include <cstdint>
#include <cstring>
#include <sstream>
#include <string>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::priors {
namespace {

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParsePlyType(const std::string& name, PlyType* type) {
  static const std::pair<const char*, PlyType> kTypes[] = {
      {"char", PlyType::kInt8},     {"int8", PlyType::kInt8},     {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},   {"short", PlyType::kInt16},   {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16}, {"uint16", PlyType::kUint16}, {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},   {"uint", PlyType::kUint32},   {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32}, {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [n, t] : kTypes) {
    if (name == n) {
      *type = t;
      return true;
    }
  }
  return false;
}

size_t PlyTypeSize(PlyType t) {
  switch (t) {
    case PlyType::kInt8: case PlyType::kUint8: return 1;
    case PlyType::kInt16: case PlyType::kUint16: return 2;
    case PlyType::kInt32: case PlyType::kUint32: case PlyType::kFloat32: return 4;
    case PlyType::kFloat64: return 8;
  }
  return 0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  size_t count = 0;
  std::vector<PlyProperty> properties;
};

// Reads one binary value, byte-swapping when the file's endianness differs from ours.
class BinaryCursor {
 public:
  BinaryCursor(const std::string& bytes, size_t pos, bool big_endian, const std::filesystem::path& path)
      : bytes_(bytes), pos_(pos), swap_(big_endian != (std::endian::native == std::endian::big)), path_(path) {}

  double Read(PlyType t) {
    const size_t n = PlyTypeSize(t);
    if (pos_ + n > bytes_.size()) throw FileError(path_, "truncated binary PLY data");
    unsigned char b[8];
    std::memcpy(b, bytes_.data() + pos_, n);
    pos_ += n;
    if (swap_) {
      for (size_t i = 0; i < n / 2; ++i) std::swap(b[i], b[n - 1 - i]);
    }
    switch (t) {
      case PlyType::kInt8: { int8_t v; std::memcpy(&v, b, 1); return v; }
      case PlyType::kUint8: { uint8_t v; std::memcpy(&v, b, 1); return v; }
      case PlyType::kInt16: { int16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::kUint16: { uint16_t v; std::memcpy(&v, b, 2); return v; }
      case PlyType::kInt32: { int32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::kUint32: { uint32_t v; std::memcpy(&v, b, 4); return v; }
      case PlyType::kFloat32: { float v; std::memcpy(&v, b, 4); return v; }
      case PlyType::kFloat64: { double v; std::memcpy(&v, b, 8); return v; }
    }
    return 0;
  }

 private:
  const std::string& bytes_;
  size_t pos_;
  bool swap_;
  const std::filesystem::path& path_;
};

// Fan triangulation of one polygon, checking indices against the vertex count.
void AddPolygon(const std::vector<int64_t>& poly, size_t num_vertices, const std::filesystem::path& path,
                std::vector<Eigen::Vector3i>* triangles) {
  for (int64_t i : poly) {
    if (i < 0 || static_cast<size_t>(i) >= num_vertices) {
      throw FileError(path, "face index " + std::to_string(i) + " out of range (" +
                                std::to_string(num_vertices) + " vertices)");
    }
  }
  for (size_t k = 2; k < poly.size(); ++k) {
    triangles->emplace_back(static_cast<int>(poly[0]), static_cast<int>(poly[k - 1]),
                            static_cast<int>(poly[k]));
  }
}

void CheckMesh(const TriangleMesh& mesh, const std::filesystem::path& path) {
  if (mesh.triangles.empty()) throw FileError(path, "mesh has no triangles");
  for (const auto& v : mesh.vertices) {
    if (!v.allFinite()) throw FileError(path, "mesh has a non-finite vertex");
  }
}

}  // namespace

TriangleMesh ReadPlyMesh(const std::filesystem::path& path) {
  const std::string bytes = ReadFileToString(path);
  // Header: lines up to "end_header".
  size_t pos = 0;
  auto next_line = [&](std::string* line) {
    if (pos >= bytes.size()) return false;
    size_t end = bytes.find('\n', pos);
    if (end == std::string::npos) end = bytes.size();
    *line = bytes.substr(pos, end - pos);
    if (!line->empty() && line->back() == '\r') line->pop_back();
    pos = end + 1;
    return true;
  };
  std::string line;
  if (!next_line(&line) || line != "ply") throw FileError(path, "not a PLY file (no 'ply' magic)");
  std::string format;
  std::vector<PlyElement> elements;
  bool ended = false;
  while (next_line(&line)) {
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "format") {
      in >> format;
    } else if (key == "element") {
      PlyElement e;
      long long count = -1;
      in >> e.name >> count;
      if (!in || count < 0) throw FileError(path, "bad PLY element line '" + line + "'");
      e.count = static_cast<size_t>(count);
      elements.push_back(e);
    } else if (key == "property") {
      if (elements.empty()) throw FileError(path, "PLY property before any element");
      PlyProperty p;
      std::string type;
      in >> type;
      if (type == "list") {
        std::string count_type, item_type;
        in >> count_type >> item_type >> p.name;
        p.is_list = true;
        if (!ParsePlyType(count_type, &p.count_type) || !ParsePlyType(item_type, &p.type)) {
          throw FileError(path, "bad PLY list property '" + line + "'");
        }
      } else {
        in >> p.name;
        if (!ParsePlyType(type, &p.type)) throw FileError(path, "unknown PLY type in '" + line + "'");
      }
      elements.back().properties.push_back(p);
    } else if (key == "end_header") {
      ended = true;
      break;
    }  // comment / obj_info: ignored
  }
  if (!ended) throw FileError(path, "PLY header has no end_header");
  const bool ascii = format == "ascii";
  if (!ascii && format != "binary_little_endian" && format != "binary_big_endian") {
    throw FileError(path, "unsupported PLY format '" + format + "'");
  }

  TriangleMesh mesh;
  bool have_vertices = false;
  std::istringstream text(ascii ? bytes.substr(pos) : std::string());
  BinaryCursor cursor(bytes, pos, format == "binary_big_endian", path);
  auto read_value = [&](PlyType t) -> double {
    if (!ascii) return cursor.Read(t);
    double v;
    if (!(text >> v)) throw FileError(path, "truncated or malformed ascii PLY data");
    return v;
  };
  std::vector<int64_t> poly;
  for (const PlyElement& e : elements) {
    const bool is_vertex = e.name == "vertex";
    const bool is_face = e.name == "face";
    int ix = -1, iy = -1, iz = -1, iface = -1;
    for (size_t k = 0; k < e.properties.size(); ++k) {
      const std::string& n = e.properties[k].name;
      if (n == "x") ix = int(k);
      if (n == "y") iy = int(k);
      if (n == "z") iz = int(k);
      if (e.properties[k].is_list && (n == "vertex_indices" || n == "vertex_index")) iface = int(k);
    }
    if (is_vertex) {
      if (ix < 0 || iy < 0 || iz < 0) throw FileError(path, "PLY vertex element lacks x, y or z");
      // Bounded by the bytes left before allocating (a corrupt count must not OOM).
      // Every vertex takes at least one byte in either format.
      if (e.count > bytes.size() - pos) throw FileError(path, "PLY vertex count exceeds the file size");
      mesh.vertices.resize(e.count);
      have_vertices = true;
    }
    if (is_face && iface < 0) throw FileError(path, "PLY face element lacks vertex_indices");
    for (size_t r = 0; r < e.count; ++r) {
      for (size_t k = 0; k < e.properties.size(); ++k) {
        const PlyProperty& p = e.properties[k];
        if (p.is_list) {
          const double n = read_value(p.count_type);
          if (n < 0 || n > 1e6) throw FileError(path, "bad PLY list length");
          poly.resize(static_cast<size_t>(n));
          for (auto& idx : poly) idx = static_cast<int64_t>(read_value(p.type));
          if (is_face && int(k) == iface) {
            if (!have_vertices) throw FileError(path, "PLY faces before vertices");
            AddPolygon(poly, mesh.vertices.size(), path, &mesh.triangles);
          }
        } else {
          const double v = read_value(p.type);
          if (is_vertex) {
            if (int(k) == ix) mesh.vertices[r].x() = float(v);
            if (int(k) == iy) mesh.vertices[r].y() = float(v);
            if (int(k) == iz) mesh.vertices[r].z() = float(v);
          }
        }
      }
    }
  }
  if (!have_vertices) throw FileError(path, "PLY has no vertex element");
  CheckMesh(mesh, path);
  return mesh;
}

TriangleMesh ReadObjMesh(const std::filesystem::path& path) {
  const std::string bytes = ReadFileToString(path);
  std::istringstream in(bytes);
  TriangleMesh mesh;
  std::string line;
  size_t line_no = 0;
  std::vector<int64_t> poly;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "v") {
      Eigen::Vector3f v;
      if (!(ls >> v.x() >> v.y() >> v.z())) {
        throw FileError(path, "line " + std::to_string(line_no) + ": bad vertex");
      }
      mesh.vertices.push_back(v);
    } else if (key == "f") {
      poly.clear();
      std::string token;
      while (ls >> token) {
        // "i", "i/t", "i//n", "i/t/n"; negative = relative to the end.
        long long idx = 0;
        try {
          idx = std::stoll(token.substr(0, token.find('/')));
        } catch (...) {
          throw FileError(path, "line " + std::to_string(line_no) + ": bad face index '" + token + "'");
        }
        if (idx == 0) throw FileError(path, "line " + std::to_string(line_no) + ": face index 0");
        poly.push_back(idx > 0 ? idx - 1 : static_cast<int64_t>(mesh.vertices.size()) + idx);
      }
      if (poly.size() < 3) throw FileError(path, "line " + std::to_string(line_no) + ": face with < 3 vertices");
      AddPolygon(poly, mesh.vertices.size(), path, &mesh.triangles);
    }
  }
  CheckMesh(mesh, path);
  return mesh;
}

TriangleMesh ReadMesh(const std::filesystem::path& path) {
  const std::string ext = LowerExtension(path);
  if (ext == ".ply") return ReadPlyMesh(path);
  if (ext == ".obj") return ReadObjMesh(path);
  throw FileError(path, "unsupported mesh format '" + ext + "' (PLY or OBJ)");
}

}  // namespace smokegs::priors
