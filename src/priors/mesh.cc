#include "smokegs/priors/mesh.h"

#include <bit>
#include <cstdint>
#include <cstring>
#include <sstream>
#include <string>

#include "smokegs/io/binary_io.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/ply_header.h"

namespace smokegs::priors {
namespace {

template <typename T>
double Decode(const unsigned char* bytes) {
  T v;
  std::memcpy(&v, bytes, sizeof(T));
  return static_cast<double>(v);
}

// Reads one binary value, byte-swapping when the file's endianness differs from ours.
class PlyValueReader {
 public:
  PlyValueReader(std::string_view bytes, size_t pos, bool big_endian, const std::filesystem::path& path)
      : in_(bytes, path), swap_(big_endian != (std::endian::native == std::endian::big)) {
    in_.ReadBytes(pos, "the PLY header");
  }

  double Read(PlyType t) {
    const size_t n = PlyTypeSize(t);
    unsigned char b[8];
    std::memcpy(b, in_.ReadBytes(n, "binary PLY data").data(), n);
    if (swap_) {
      for (size_t i = 0; i < n / 2; ++i) std::swap(b[i], b[n - 1 - i]);
    }
    switch (t) {
      case PlyType::kInt8: return Decode<int8_t>(b);
      case PlyType::kUint8: return Decode<uint8_t>(b);
      case PlyType::kInt16: return Decode<int16_t>(b);
      case PlyType::kUint16: return Decode<uint16_t>(b);
      case PlyType::kInt32: return Decode<int32_t>(b);
      case PlyType::kUint32: return Decode<uint32_t>(b);
      case PlyType::kFloat32: return Decode<float>(b);
      case PlyType::kFloat64: return Decode<double>(b);
    }
    return 0;
  }

 private:
  BinaryReader in_;
  bool swap_;
};

// Fan triangulation of one polygon, checking indices against the vertex count.
void AddPolygon(const std::vector<int64_t>& poly, size_t num_vertices, const std::filesystem::path& path,
                std::vector<Eigen::Vector3i>* triangles) {
  for (int64_t i : poly) {
    if (i < 0 || static_cast<size_t>(i) >= num_vertices) {
      throw FileError(
          path, "face index " + std::to_string(i) + " out of range (" + std::to_string(num_vertices) + " vertices)");
    }
  }
  for (size_t k = 2; k < poly.size(); ++k) {
    triangles->emplace_back(static_cast<int>(poly[0]), static_cast<int>(poly[k - 1]), static_cast<int>(poly[k]));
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
  const PlyHeader header = ParsePlyHeader(bytes, path);
  const std::vector<PlyElement>& elements = header.elements;
  const size_t pos = header.data_begin;
  const bool ascii = header.format == "ascii";

  TriangleMesh mesh;
  bool have_vertices = false;
  std::istringstream text(ascii ? bytes.substr(pos) : std::string());
  PlyValueReader cursor(bytes, pos, header.format == "binary_big_endian", path);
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
