#include "smokegs/io/colmap_model.h"

#include <algorithm>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "model_fixtures.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

using test::RandomModel;
using test::SameModel;
using test::TempDir;

std::vector<std::string> DataLines(const fs::path& file) {
  std::ifstream in(file);
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') continue;
    lines.push_back(line);
  }
  return lines;
}

// images.txt has two lines per record: sort records, not lines.
std::vector<std::string> ImageRecords(const fs::path& file) {
  const auto lines = DataLines(file);
  std::vector<std::string> records;
  for (size_t i = 0; i + 1 < lines.size(); i += 2) records.push_back(lines[i] + "\n" + lines[i + 1]);
  std::sort(records.begin(), records.end());
  return records;
}

std::vector<std::string> SortedDataLines(const fs::path& file) {
  auto lines = DataLines(file);
  std::sort(lines.begin(), lines.end());
  return lines;
}

void ExpectSameTextModels(const fs::path& a, const fs::path& b) {
  EXPECT_EQ(SortedDataLines(a / "cameras.txt"), SortedDataLines(b / "cameras.txt"));
  EXPECT_EQ(ImageRecords(a / "images.txt"), ImageRecords(b / "images.txt"));
  EXPECT_EQ(SortedDataLines(a / "points3D.txt"), SortedDataLines(b / "points3D.txt"));
}

TEST(CameraModels, AllElevenWithCOLMAPParameterCounts) {
  const int expected[11] = {3, 4, 4, 5, 8, 8, 12, 5, 4, 5, 12};
  ASSERT_EQ(CameraModels().size(), 11u);
  for (int id = 0; id < 11; ++id) {
    ASSERT_NE(FindCameraModel(id), nullptr);
    EXPECT_EQ(FindCameraModel(id)->num_params, expected[id]) << FindCameraModel(id)->name;
    EXPECT_EQ(FindCameraModel(FindCameraModel(id)->name)->id, id);
  }
  EXPECT_EQ(FindCameraModel(11), nullptr);
  EXPECT_EQ(FindCameraModel("PINHOLE_X"), nullptr);
}

TEST(CameraModels, ZeroDistortionCountsAsPinhole) {
  Camera cam;
  cam.model_id = 4;  // OPENCV
  cam.width = 10;
  cam.height = 10;
  cam.params = {100, 101, 5, 5, 0, 0, 0, 0};
  EXPECT_TRUE(cam.IsPinholeEquivalent());
  cam.params[5] = 1e-9;
  EXPECT_FALSE(cam.IsPinholeEquivalent());
  cam.model_id = 2;  // SIMPLE_RADIAL f cx cy k
  cam.params = {100, 5, 5, 0};
  EXPECT_TRUE(cam.IsPinholeEquivalent());
  const PinholeCamera p = cam.Pinhole();
  EXPECT_EQ(p.fx, 100);
  EXPECT_EQ(p.fy, 100);
  EXPECT_EQ(p.cx, 5);
  cam.model_id = 8;  // SIMPLE_RADIAL_FISHEYE is never pinhole
  EXPECT_FALSE(cam.IsPinholeEquivalent());
}

TEST(ColmapModel, BinaryTextRoundTripsAreLosslessAndStable) {
  TempDir dir;
  const Reconstruction model = RandomModel(7);
  model.Validate("fixture");
  WriteReconstructionBinary(model, dir / "bin1");
  const Reconstruction b1 = ReadReconstructionBinary(dir / "bin1");
  std::string why;
  ASSERT_TRUE(SameModel(model, b1, &why)) << why;
  WriteReconstructionText(b1, dir / "txt1");
  const Reconstruction t1 = ReadReconstructionText(dir / "txt1");
  ASSERT_TRUE(SameModel(model, t1, &why)) << "bit-identical doubles through text: " << why;
  WriteReconstructionBinary(t1, dir / "bin2");
  WriteReconstructionText(ReadReconstructionBinary(dir / "bin2"), dir / "txt2");
  for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"}) {
    EXPECT_EQ(ReadFileToString(dir / "bin1" / f), ReadFileToString(dir / "bin2" / f)) << f;
  }
  for (const char* f : {"cameras.txt", "images.txt", "points3D.txt"}) {
    EXPECT_EQ(ReadFileToString(dir / "txt1" / f), ReadFileToString(dir / "txt2" / f)) << f;
  }
  // No temp files left behind by the atomic writers.
  for (const auto& e : fs::directory_iterator(dir / "txt2")) {
    EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
  }
}

TEST(ColmapModel, CanonicalQuaternionIsAFixedPoint) {
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 100000; ++i) {
    const auto q = ColmapCanonicalQuaternion({u(rng), u(rng), u(rng), u(rng)});
    ASSERT_EQ(ColmapCanonicalQuaternion(q), q) << i;
  }
}

TEST(ColmapModel, DetectsFormatAndReadsEither) {
  TempDir dir;
  const Reconstruction model = RandomModel(3);
  WriteReconstructionText(model, dir / "t");
  WriteReconstructionBinary(model, dir / "b");
  EXPECT_EQ(DetectModelFormat(dir / "t"), ModelFormat::kText);
  EXPECT_EQ(DetectModelFormat(dir / "b"), ModelFormat::kBinary);
  std::string why;
  EXPECT_TRUE(SameModel(ReadReconstruction(dir / "t"), ReadReconstruction(dir / "b"), &why)) << why;
  fs::create_directories(dir / "empty");
  EXPECT_THROW(DetectModelFormat(dir / "empty"), Error);
}

TEST(ColmapModel, PicksTheModelWithMostImages) {
  TempDir dir;
  WriteReconstructionBinary(RandomModel(1, 3, 5), dir / "sparse" / "0");
  WriteReconstructionBinary(RandomModel(2, 8, 5), dir / "sparse" / "1");
  WriteReconstructionText(RandomModel(3, 5, 5), dir / "sparse" / "2");
  std::string note;
  const fs::path chosen = ResolveModelPath(dir / "sparse", &note);
  EXPECT_EQ(chosen.filename(), "1");
  EXPECT_NE(note.find("using"), std::string::npos) << note;
  EXPECT_EQ(ResolveModelPath(dir / "sparse" / "0"), dir / "sparse" / "0");
}

TEST(ColmapModel, StatisticsMatchDefinitions) {
  const Reconstruction model = RandomModel(5);
  const ModelStatistics s = ComputeModelStatistics(model);
  size_t obs = 0;
  for (const auto& [id, p] : model.points3D) obs += p.track.size();
  EXPECT_EQ(s.num_observations, obs);
  EXPECT_DOUBLE_EQ(s.mean_track_length, double(obs) / model.points3D.size());
  EXPECT_DOUBLE_EQ(s.mean_observations_per_image, double(obs) / model.images.size());
  EXPECT_EQ(s.num_cameras, 11u);
}

// --- bad input -------------------------------------------------------------

TEST(ColmapModelErrors, TruncatedBinaryAtEveryCutNamesTheFile) {
  TempDir dir;
  WriteReconstructionBinary(RandomModel(11, 3, 6), dir / "m");
  for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const std::string full = ReadFileToString(dir / "m" / f);
    // Every cut of a small file, plus the empty file, must be a clean error.
    for (size_t cut = 0; cut < full.size(); cut += std::max<size_t>(1, full.size() / 97)) {
      TempDir d2;
      fs::copy(dir / "m", d2.path(), fs::copy_options::recursive);
      WriteFileAtomic(d2 / f, full.substr(0, cut));
      EXPECT_ERROR_CONTAINS(ReadReconstructionBinary(d2.path()), f);
    }
  }
}

TEST(ColmapModelErrors, OversizedCountIsRejectedBeforeAllocating) {
  TempDir dir;
  WriteReconstructionBinary(RandomModel(12, 2, 2), dir.path());
  std::string bytes = ReadFileToString(dir / "points3D.bin");
  const uint64_t huge = uint64_t(1) << 60;
  std::memcpy(bytes.data(), &huge, 8);
  WriteFileAtomic(dir / "points3D.bin", bytes);
  EXPECT_ERROR_CONTAINS(ReadReconstructionBinary(dir.path()), "points3D.bin: corrupt");
}

TEST(ColmapModelErrors, UnknownModelIdInBinary) {
  TempDir dir;
  WriteReconstructionBinary(RandomModel(13, 2, 2), dir.path());
  std::string bytes = ReadFileToString(dir / "cameras.bin");
  const int32_t bad = 42;
  std::memcpy(bytes.data() + 8 + 4, &bad, 4);  // first camera's model id
  WriteFileAtomic(dir / "cameras.bin", bytes);
  EXPECT_ERROR_CONTAINS(ReadReconstructionBinary(dir.path()), "unknown model id 42");
}

TEST(ColmapModelErrors, TextProblemsNameFileAndLine) {
  TempDir dir;
  WriteReconstructionText(RandomModel(14, 2, 2), dir.path());
  const std::string cameras = ReadFileToString(dir / "cameras.txt");
  WriteFileAtomic(dir / "cameras.txt", cameras + "77 PINHOLE 640 480 1 2 3\n");
  EXPECT_ERROR_CONTAINS(ReadReconstructionText(dir.path()), "PINHOLE needs 4 parameters");
  WriteFileAtomic(dir / "cameras.txt", cameras + "77 FISHEYE_X 640 480 1 2 3\n");
  EXPECT_ERROR_CONTAINS(ReadReconstructionText(dir.path()), "unknown camera model 'FISHEYE_X'");
  WriteFileAtomic(dir / "cameras.txt", cameras + "77 PINHOLE 640 480 1 nan 3 4\n");
  EXPECT_ERROR_CONTAINS(ReadReconstructionText(dir.path()), "non-finite");
  WriteFileAtomic(dir / "cameras.txt", cameras + "77 PINHOLE 640 480 1 2x 3 4\n");
  EXPECT_ERROR_CONTAINS(ReadReconstructionText(dir.path()), "cameras.txt: line");
}

TEST(ColmapModelErrors, BrokenCrossReferences) {
  TempDir dir;
  {
    Reconstruction m = RandomModel(15, 3, 4);
    m.points3D.begin()->second.track.push_back({12345, 0});
    WriteReconstructionText(m, dir / "a");
    EXPECT_ERROR_CONTAINS(ReadReconstruction(dir / "a"), "track names missing image 12345");
  }
  {
    Reconstruction m = RandomModel(16, 3, 4);
    m.points3D.begin()->second.track.push_back({m.images.begin()->first, 9999});
    WriteReconstructionBinary(m, dir / "b");
    EXPECT_ERROR_CONTAINS(ReadReconstruction(dir / "b"), "point2D 9999");
  }
  {
    Reconstruction m = RandomModel(17, 3, 4);
    m.images.begin()->second.camera_id = 500;
    WriteReconstructionBinary(m, dir / "c");
    EXPECT_ERROR_CONTAINS(ReadReconstruction(dir / "c"), "missing camera 500");
  }
  {
    Reconstruction m = RandomModel(18, 3, 4);
    m.images.begin()->second.tvec[1] = std::numeric_limits<double>::infinity();
    WriteReconstructionBinary(m, dir / "d");
    EXPECT_ERROR_CONTAINS(ReadReconstruction(dir / "d"), "non-finite translation");
  }
  {
    Reconstruction m = RandomModel(19, 3, 4);
    m.points3D.begin()->second.xyz[0] = std::nan("");
    WriteReconstructionBinary(m, dir / "e");
    EXPECT_ERROR_CONTAINS(ReadReconstruction(dir / "e"), "non-finite position");
  }
}

// --- agreement with the real colmap binary -------------------------------------

TEST(ColmapBinaryAgreement, ModelWithEveryCameraModelAndTracks) {
  if (!test::HaveProgram("colmap")) GTEST_SKIP() << "colmap is not on PATH";
  TempDir dir;
  const Reconstruction model = RandomModel(21, 12, 80);
  WriteReconstructionText(model, dir / "ours_txt");
  WriteReconstructionBinary(model, dir / "ours_bin");
  fs::create_directories(dir / "colmap_txt");
  fs::create_directories(dir / "colmap_bin");
  fs::create_directories(dir / "colmap_txt_from_bin");
  std::string log;
  ASSERT_EQ(test::RunCommand("colmap model_converter --input_path " + (dir / "ours_txt").string() + " --output_path " +
                                 (dir / "colmap_txt").string() + " --output_type TXT",
                             &log),
            0)
      << log;
  ASSERT_EQ(test::RunCommand("colmap model_converter --input_path " + (dir / "ours_bin").string() + " --output_path " +
                                 (dir / "colmap_bin").string() + " --output_type BIN",
                             &log),
            0)
      << log;
  ASSERT_EQ(test::RunCommand("colmap model_converter --input_path " + (dir / "ours_bin").string() + " --output_path " +
                                 (dir / "colmap_txt_from_bin").string() + " --output_type TXT",
                             &log),
            0)
      << log;
  // Text: the same data lines once both are sorted by record.
  ExpectSameTextModels(dir / "ours_txt", dir / "colmap_txt");
  ExpectSameTextModels(dir / "ours_txt", dir / "colmap_txt_from_bin");
  // Binary written by colmap from ours reads back as the same records.
  std::string why;
  EXPECT_TRUE(SameModel(model, ReadReconstructionBinary(dir / "colmap_bin"), &why)) << why;
}

class SharedModels : public ::testing::TestWithParam<const char*> {};

TEST_P(SharedModels, LoadAndAgreeWithColmapModelConverter) {
  SMOKEGS_REQUIRE_SHARED(std::string("datasets/") + GetParam());
  const fs::path input = test::SharedDir() / "datasets" / GetParam();
  const Reconstruction model = ReadReconstruction(input);
  EXPECT_GT(model.images.size(), 0u);
  EXPECT_GT(model.points3D.size(), 0u);
  TempDir dir;
  WriteReconstructionText(model, dir / "ours");
  WriteReconstructionBinary(model, dir / "ours_bin");
  // Our binary re-read holds the same records, quaternions in COLMAP's canonical form.
  Reconstruction canonical = model;
  for (auto& [id, img] : canonical.images) img.qvec = ColmapCanonicalQuaternion(img.qvec);
  std::string why;
  EXPECT_TRUE(SameModel(canonical, ReadReconstructionBinary(dir / "ours_bin"), &why)) << why;
  if (!test::HaveProgram("colmap")) GTEST_SKIP() << "colmap is not on PATH";
  fs::create_directories(dir / "colmap");
  std::string log;
  ASSERT_EQ(test::RunCommand("colmap model_converter --input_path " + input.string() + " --output_path " +
                                 (dir / "colmap").string() + " --output_type TXT",
                             &log),
            0)
      << log;
  ExpectSameTextModels(dir / "ours", dir / "colmap");
}

INSTANTIATE_TEST_SUITE_P(Shared, SharedModels,
                         ::testing::Values("templeRing/sparse/0", "workshop_colmap/sparse/0",
                                           "workshop_colmap/dense/0/sparse", "fox_colmap/sparse/0"));

}  // namespace
}  // namespace smokegs
