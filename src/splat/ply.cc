#include "smokegs/splat/ply.h"

#include <bit>
#include <cstring>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/ply_header.h"

namespace smokegs::splat {

static_assert(std::endian::native == std::endian::little, "PLY I/O assumes a little-endian host");

namespace {

std::vector<std::string> PropertyNames(int sh_degree) {
  std::vector<std::string> names = {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"};
  const int rest = 3 * ((sh_degree + 1) * (sh_degree + 1) - 1);
  for (int i = 0; i < rest; ++i) names.push_back("f_rest_" + std::to_string(i));
  names.push_back("opacity");
  for (int i = 0; i < 3; ++i) names.push_back("scale_" + std::to_string(i));
  for (int i = 0; i < 4; ++i) names.push_back("rot_" + std::to_string(i));
  return names;
}

}  // namespace

void WritePly(const std::filesystem::path& path, const GaussianModel& model) {
  model.Check();
  const size_t n = model.size();
  const int degree = model.max_sh_degree;
  const size_t stride = model.sh_stride();
  const size_t rest = stride - 1;
  const std::vector<std::string> names = PropertyNames(degree);
  std::ostringstream header;
  header << "ply\nformat binary_little_endian 1.0\nelement vertex " << n << "\n";
  for (const std::string& name : names) header << "property float " << name << "\n";
  header << "end_header\n";
  std::string bytes = header.str();
  const size_t header_size = bytes.size();
  const size_t row = names.size();
  bytes.resize(header_size + n * row * sizeof(float));
  std::vector<float> values(row);
  for (size_t i = 0; i < n; ++i) {
    size_t k = 0;
    for (int c = 0; c < 3; ++c) values[k++] = model.means[i * 3 + c];
    for (int c = 0; c < 3; ++c) values[k++] = 0.f;  // normals (unused by 3DGS)
    const float* sh = model.sh.data() + i * stride * 3;
    for (int c = 0; c < 3; ++c) values[k++] = sh[c];
    for (int c = 0; c < 3; ++c) {
      for (size_t j = 1; j <= rest; ++j) values[k++] = sh[j * 3 + c];
    }
    values[k++] = model.opacity_logits[i];
    for (int c = 0; c < 3; ++c) values[k++] = model.log_scales[i * 3 + c];
    for (int c = 0; c < 4; ++c) values[k++] = model.quats[i * 4 + c];
    std::memcpy(bytes.data() + header_size + i * row * sizeof(float), values.data(), row * sizeof(float));
  }
  WriteFileAtomic(path, bytes);
}

GaussianModel ReadPly(const std::filesystem::path& path) {
  const std::string bytes = ReadFileToString(path);
  const PlyHeader header = ParsePlyHeader(bytes, path);
  if (header.format != "binary_little_endian") {
    throw FileError(path, "unsupported PLY format '" + header.format + "' (need binary_little_endian)");
  }
  if (header.elements.size() != 1 || header.elements[0].name != "vertex") {
    throw FileError(path,
                    "expected one 'element vertex <count>' (a Gaussian splat PLY), got " +
                        std::to_string(header.elements.size()) + " element(s)" +
                        (header.elements.empty() ? std::string() : ", the first '" + header.elements[0].name + "'"));
  }
  const size_t count = header.elements[0].count;
  std::vector<std::string> props;
  for (const PlyProperty& p : header.elements[0].properties) {
    if (p.is_list || p.type != PlyType::kFloat32) {
      throw FileError(path, "PLY property '" + p.name + "' has type '" + (p.is_list ? "list" : PlyTypeName(p.type)) +
                                "' (need float)");
    }
    props.push_back(p.name);
  }
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < props.size(); ++i) index[props[i]] = i;
  auto find = [&](const std::string& name) {
    auto it = index.find(name);
    if (it == index.end()) throw FileError(path, "PLY lacks the Gaussian property '" + name + "'");
    return it->second;
  };
  size_t rest = 0;
  while (index.count("f_rest_" + std::to_string(rest))) ++rest;
  int degree = -1;
  for (int d = 0; d <= 3; ++d) {
    if (size_t(3 * ((d + 1) * (d + 1) - 1)) == rest) degree = d;
  }
  if (degree < 0) throw FileError(path, "PLY has " + std::to_string(rest) + " f_rest properties (need 0, 9, 24 or 45)");
  const size_t row = props.size();
  if (row == 0) throw FileError(path, "PLY vertex element has no properties");
  const size_t data_begin = header.data_begin;
  // Bounded by the bytes there before allocating (count * row would wrap for a huge count).
  if (count > (bytes.size() - data_begin) / (row * sizeof(float))) {
    throw FileError(path, "PLY data truncated: header says " + std::to_string(count) + " vertices of " +
                              std::to_string(row * 4) + " bytes, file has " +
                              std::to_string(bytes.size() - data_begin) + " data bytes");
  }
  size_t ix[3], dc[3], sc[3], rot[4];
  for (int c = 0; c < 3; ++c) {
    ix[c] = find(std::string(1, char('x' + c)));
    dc[c] = find("f_dc_" + std::to_string(c));
    sc[c] = find("scale_" + std::to_string(c));
  }
  for (int c = 0; c < 4; ++c) rot[c] = find("rot_" + std::to_string(c));
  const size_t op = find("opacity");
  std::vector<size_t> rest_ix(rest);
  for (size_t j = 0; j < rest; ++j) rest_ix[j] = find("f_rest_" + std::to_string(j));

  GaussianModel m;
  m.max_sh_degree = m.active_sh_degree = degree;
  m.Resize(count);
  const size_t stride = m.sh_stride();
  const size_t per_channel = stride - 1;
  std::vector<float> v(row);
  for (size_t i = 0; i < count; ++i) {
    std::memcpy(v.data(), bytes.data() + data_begin + i * row * sizeof(float), row * sizeof(float));
    float* sh = m.sh.data() + i * stride * 3;
    for (int c = 0; c < 3; ++c) {
      m.means[i * 3 + c] = v[ix[c]];
      m.log_scales[i * 3 + c] = v[sc[c]];
      sh[c] = v[dc[c]];
      for (size_t j = 1; j <= per_channel; ++j) sh[j * 3 + c] = v[rest_ix[c * per_channel + j - 1]];
    }
    for (int c = 0; c < 4; ++c) m.quats[i * 4 + c] = v[rot[c]];
    m.opacity_logits[i] = v[op];
  }
  try {
    m.Check();
  } catch (const Error& e) {
    throw FileError(path, e.what());
  }
  return m;
}

GaussianModel ReadModel(const std::filesystem::path& path) {
  std::filesystem::path ply = path;
  if (std::filesystem::is_directory(ply)) ply /= "point_cloud.ply";
  return ReadPly(ply);
}

}  // namespace smokegs::splat
