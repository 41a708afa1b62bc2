#include "smokegs/io/ply_header.h"

#include <algorithm>
#include <sstream>
#include <utility>

#include "smokegs/io/error.h"

namespace smokegs::inline io {

bool ParsePlyType(const std::string& name, PlyType* type) {
  static const std::pair<const char*, PlyType> kTypes[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},  {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [n, t] : kTypes) {
    if (name == n) {
      *type = t;
      return true;
    }
  }
  return false;
}

std::string PlyTypeName(PlyType t) {
  switch (t) {
    case PlyType::kInt8: return "char";
    case PlyType::kUint8: return "uchar";
    case PlyType::kInt16: return "short";
    case PlyType::kUint16: return "ushort";
    case PlyType::kInt32: return "int";
    case PlyType::kUint32: return "uint";
    case PlyType::kFloat32: return "float";
    case PlyType::kFloat64: return "double";
  }
  return "?";
}

size_t PlyTypeSize(PlyType t) {
  switch (t) {
    case PlyType::kInt8:
    case PlyType::kUint8: return 1;
    case PlyType::kInt16:
    case PlyType::kUint16: return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32: return 4;
    case PlyType::kFloat64: return 8;
  }
  return 0;
}

namespace {

PlyProperty ParseProperty(std::istringstream& in, const std::string& line, const std::filesystem::path& path) {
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
  return p;
}

}  // namespace

PlyHeader ParsePlyHeader(std::string_view bytes, const std::filesystem::path& path) {
  size_t pos = 0;
  auto next_line = [&](std::string* line) {
    if (pos >= bytes.size()) return false;
    size_t end = bytes.find('\n', pos);
    if (end == std::string_view::npos) end = bytes.size();
    *line = std::string(bytes.substr(pos, end - pos));
    if (!line->empty() && line->back() == '\r') line->pop_back();
    pos = end + 1;
    return true;
  };
  std::string line;
  if (!next_line(&line) || line != "ply") throw FileError(path, "not a PLY file (no 'ply' magic)");
  PlyHeader header;
  bool ended = false;
  while (next_line(&line)) {
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "format") {
      in >> header.format;
    } else if (key == "element") {
      PlyElement e;
      long long count = -1;
      in >> e.name >> count;
      if (!in || count < 0) throw FileError(path, "bad PLY element line '" + line + "'");
      e.count = static_cast<size_t>(count);
      header.elements.push_back(e);
    } else if (key == "property") {
      if (header.elements.empty()) throw FileError(path, "PLY property before any element");
      header.elements.back().properties.push_back(ParseProperty(in, line, path));
    } else if (key == "end_header") {
      ended = true;
      break;
    }  // comment / obj_info: ignored
  }
  if (!ended) throw FileError(path, "PLY header has no end_header");
  if (header.format != "ascii" && header.format != "binary_little_endian" && header.format != "binary_big_endian") {
    throw FileError(path, "unsupported PLY format '" + header.format + "'");
  }
  header.data_begin = std::min(pos, bytes.size());
  return header;
}

}  // namespace smokegs::inline io
