#include "smokegs/splat/ply.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs::splat {
namespace {

GaussianModel RandomGaussians(size_t n, int degree, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> d;
  GaussianModel m;
  m.max_sh_degree = m.active_sh_degree = degree;
  m.Resize(n);
  for (auto* v : {&m.means, &m.log_scales, &m.quats, &m.opacity_logits, &m.sh})
    for (float& x : *v) x = d(rng);
  return m;
}

void ExpectSame(const GaussianModel& a, const GaussianModel& b) {
  EXPECT_EQ(a.max_sh_degree, b.max_sh_degree);
  EXPECT_EQ(a.means, b.means);
  EXPECT_EQ(a.log_scales, b.log_scales);
  EXPECT_EQ(a.quats, b.quats);
  EXPECT_EQ(a.opacity_logits, b.opacity_logits);
  EXPECT_EQ(a.sh, b.sh);
}

TEST(Ply, RoundTripIsExactForEveryShDegree) {
  test::TempDir dir;
  for (int degree = 0; degree <= 3; ++degree) {
    const GaussianModel m = RandomGaussians(37, degree, 10 + degree);
    const auto path = dir / ("m" + std::to_string(degree) + ".ply");
    WritePly(path, m);
    const GaussianModel r = ReadPly(path);
    ExpectSame(m, r);
    EXPECT_EQ(r.active_sh_degree, degree);
  }
}

TEST(Ply, HeaderIsTheInriaLayoutWithChannelMajorRest) {
  test::TempDir dir;
  GaussianModel m = RandomGaussians(1, 3, 3);
  // sh[k][c] = 100 c + k makes the order visible.
  for (int k = 0; k < 16; ++k)
    for (int c = 0; c < 3; ++c) m.sh[k * 3 + c] = 100.f * c + k;
  WritePly(dir / "a.ply", m);
  const std::string bytes = ReadFileToString(dir / "a.ply");
  const size_t end = bytes.find("end_header\n");
  ASSERT_NE(end, std::string::npos);
  const std::string header = bytes.substr(0, end);
  EXPECT_NE(header.find("format binary_little_endian 1.0\nelement vertex 1\nproperty float x\n"
                        "property float y\nproperty float z\nproperty float nx\n"),
            std::string::npos);
  EXPECT_NE(header.find("property float f_rest_44\nproperty float opacity\n"), std::string::npos);
  EXPECT_NE(header.find("property float rot_3\n"), std::string::npos);
  const float* v = reinterpret_cast<const float*>(bytes.data() + end + 11);
  ASSERT_EQ(bytes.size() - end - 11, 62 * sizeof(float));
  EXPECT_EQ(v[6], 0.f);         // f_dc_0 = R DC
  EXPECT_EQ(v[7], 100.f);       // f_dc_1 = G DC
  EXPECT_EQ(v[9], 1.f);         // f_rest_0 = R coefficient 1
  EXPECT_EQ(v[9 + 14], 15.f);   // f_rest_14 = R coefficient 15
  EXPECT_EQ(v[9 + 15], 101.f);  // f_rest_15 = G coefficient 1
  EXPECT_EQ(v[9 + 44], 215.f);  // f_rest_44 = B coefficient 15
}

TEST(Ply, ReadsPropertiesInAnyOrderWithExtraOnes) {
  test::TempDir dir;
  // A hand-made degree-0 PLY with the properties shuffled and an extra one.
  const std::string header =
      "ply\nformat binary_little_endian 1.0\ncomment made by hand\nelement vertex 1\n"
      "property float opacity\nproperty float rot_0\nproperty float rot_1\nproperty float rot_2\n"
      "property float rot_3\nproperty float extra\nproperty float x\nproperty float y\n"
      "property float z\nproperty float f_dc_0\nproperty float f_dc_1\nproperty float f_dc_2\n"
      "property float scale_0\nproperty float scale_1\nproperty float scale_2\nend_header\n";
  const float v[15] = {0.5f, 1, 0, 0, 0, 42, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  WriteFileAtomic(dir / "h.ply", header + std::string(reinterpret_cast<const char*>(v), sizeof(v)));
  const GaussianModel m = ReadPly(dir / "h.ply");
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m.max_sh_degree, 0);
  EXPECT_EQ(m.means, (std::vector<float>{1, 2, 3}));
  EXPECT_EQ(m.sh, (std::vector<float>{4, 5, 6}));
  EXPECT_EQ(m.log_scales, (std::vector<float>{7, 8, 9}));
  EXPECT_EQ(m.quats, (std::vector<float>{1, 0, 0, 0}));
  EXPECT_EQ(m.opacity_logits, (std::vector<float>{0.5f}));
}

TEST(Ply, CorruptFilesAreClearErrors) {
  test::TempDir dir;
  WritePly(dir / "ok.ply", RandomGaussians(5, 1, 1));
  const std::string ok = ReadFileToString(dir / "ok.ply");
  auto expect_error = [&](const std::string& name, const std::string& bytes, const std::string& what) {
    WriteFileAtomic(dir / name, bytes);
    EXPECT_ERROR_CONTAINS(ReadPly(dir / name), name, what);
  };
  expect_error("truncated.ply", ok.substr(0, ok.size() - 7), "truncated");
  expect_error("text.ply", "hello world\n", "not a PLY");
  std::string ascii = ok;
  ascii.replace(ascii.find("binary_little_endian"), 20, "ascii");
  expect_error("ascii.ply", ascii, "unsupported PLY format");
  std::string no_opacity = ok;
  no_opacity.replace(no_opacity.find("property float opacity"), 22, "property float opacitx");
  expect_error("noopacity.ply", no_opacity, "'opacity'");
  std::string dbl = ok;
  dbl.replace(dbl.find("property float x"), 16, "property double x");
  expect_error("double.ply", dbl, "type 'double'");
  std::string nan = ok;
  const float bad = std::nanf("");
  std::memcpy(nan.data() + nan.size() - 4, &bad, 4);
  expect_error("nan.ply", nan, "not finite");
  EXPECT_THROW(ReadPly(dir / "missing.ply"), Error);
}

}  // namespace
}  // namespace smokegs::splat
