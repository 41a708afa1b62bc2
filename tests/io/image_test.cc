#include "smokegs/io/image.h"

#include <random>

#include <unistd.h>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace fs = std::filesystem;

namespace smokegs {
namespace {

using test::TempDir;

RgbImage Gradient(int w, int h) {
  RgbImage img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float* p = img.pixel(x, y);
      p[0] = float(x) / (w - 1);
      p[1] = float(y) / (h - 1);
      p[2] = float((x * 7 + y * 3) % 256) / 255.f;
    }
  return img;
}

TEST(Image, Png8RoundTripIsExactOn8BitValues) {
  TempDir dir;
  RgbImage img(17, 9);
  std::mt19937 rng(1);
  for (float& v : img.data) v = float(rng() % 256) / 255.f;
  WritePng(dir / "a.png", img);
  ImageFileInfo info;
  const RgbImage back = ReadImage(dir / "a.png", &info);
  EXPECT_EQ(info.bit_depth, 8);
  EXPECT_EQ(info.channels, 3);
  ASSERT_EQ(back.width, 17);
  ASSERT_EQ(back.height, 9);
  for (size_t i = 0; i < img.data.size(); ++i) ASSERT_NEAR(back.data[i], img.data[i], 1e-6) << i;
  // Channel order is RGB in memory: the first pixel's red is what OpenCV sees as [2].
  const cv::Mat bgr = cv::imread((dir / "a.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 0)[2], QuantizeTo8Bit(img.data[0]));
}

TEST(Image, Png16KeepsSixteenBits) {
  TempDir dir;
  const RgbImage img = Gradient(300, 4);
  WritePng(dir / "b.png", img, 16);
  ImageFileInfo info;
  const RgbImage back = ReadImage(dir / "b.png", &info);
  EXPECT_EQ(info.bit_depth, 16);
  for (size_t i = 0; i < img.data.size(); ++i) ASSERT_NEAR(back.data[i], img.data[i], 0.5 / 65535 + 1e-7);
}

TEST(Image, GreyScaleIsReplicatedToRgb) {
  TempDir dir;
  cv::Mat grey(5, 6, CV_8UC1, cv::Scalar(128));
  cv::imwrite((dir / "g.png").string(), grey);
  ImageFileInfo info;
  const RgbImage img = ReadImage(dir / "g.png", &info);
  EXPECT_EQ(info.channels, 1);
  for (float v : img.data) EXPECT_NEAR(v, 128.f / 255.f, 1e-6);
}

// Walks the JPEG markers: returns the SOF marker and the luma sampling factors.
void ParseJpeg(const std::string& bytes, int* sof, int* h, int* v, int* comps) {
  size_t i = 2;
  *sof = 0;
  while (i + 4 < bytes.size()) {
    ASSERT_EQ(uint8_t(bytes[i]), 0xFF);
    const int marker = uint8_t(bytes[i + 1]);
    const int len = (uint8_t(bytes[i + 2]) << 8) | uint8_t(bytes[i + 3]);
    if (marker >= 0xC0 && marker <= 0xC2) {
      *sof = marker;
      *comps = uint8_t(bytes[i + 9]);
      *h = uint8_t(bytes[i + 11]) >> 4;
      *v = uint8_t(bytes[i + 11]) & 15;
      return;
    }
    i += 2 + len;
  }
}

TEST(Image, JpegIsBaselineWithTheChosenSubsampling) {
  TempDir dir;
  const RgbImage img = Gradient(64, 48);
  for (int sub : {420, 422, 444}) {
    JpegOptions o;
    o.chroma_subsampling = sub;
    WriteJpeg(dir / "c.jpg", img, o);
    int sof, h, v, comps;
    ParseJpeg(ReadFileToString(dir / "c.jpg"), &sof, &h, &v, &comps);
    EXPECT_EQ(sof, 0xC0) << "baseline SOF0";
    EXPECT_EQ(comps, 3);
    EXPECT_EQ(h, sub == 444 ? 1 : 2) << sub;
    EXPECT_EQ(v, sub == 420 ? 2 : 1) << sub;
  }
  JpegOptions progressive;
  progressive.progressive = true;
  WriteJpeg(dir / "p.jpg", img, progressive);
  int sof, h, v, comps;
  ParseJpeg(ReadFileToString(dir / "p.jpg"), &sof, &h, &v, &comps);
  EXPECT_EQ(sof, 0xC2);
  const RgbImage back = ReadImage(dir / "c.jpg");
  double err = 0;
  for (size_t i = 0; i < img.data.size(); ++i) err += std::abs(back.data[i] - img.data[i]);
  EXPECT_LT(err / img.data.size(), 0.02) << "q95 JPEG should be close to the input";
}

TEST(Image, FloatTiffRoundTripIsLossless) {
  TempDir dir;
  FloatImage d(31, 7);
  std::mt19937 rng(3);
  for (float& v : d.data) v = std::uniform_real_distribution<float>(0, 50)(rng);
  d.data[5] = 0.f;
  WriteFloatTiff(dir / "d.tiff", d);
  const FloatImage back = ReadFloatTiff(dir / "d.tiff");
  ASSERT_EQ(back.width, 31);
  EXPECT_EQ(back.data, d.data);
}

TEST(Image, ErrorsNameTheFile) {
  TempDir dir;
  EXPECT_ERROR_CONTAINS(ReadImage(dir / "missing.png"), "missing.png: image file does not exist");
  WriteFileAtomic(dir / "junk.jpg", "not a jpeg at all");
  EXPECT_THROW(ReadImage(dir / "junk.jpg"), Error);
  EXPECT_THROW(WritePng(dir / "nofolder" / "x.png", Gradient(4, 4)), Error);
  EXPECT_THROW(WriteImage(dir / "x.gif", Gradient(4, 4)), Error);
  EXPECT_THROW(WritePng(dir / "e.png", RgbImage()), Error);
}

TEST(FileUtil, AtomicWriteLeavesNoTempOnFailureAndReplacesWhole) {
  TempDir dir;
  WriteFileAtomic(dir / "f.txt", "first");
  EXPECT_THROW(WriteFileAtomicVia(dir / "f.txt",
                                  [](const fs::path& tmp) {
                                    WriteFileAtomic(tmp, "partial");
                                    throw Error("simulated failure");
                                  }),
               Error);
  EXPECT_EQ(ReadFileToString(dir / "f.txt"), "first");
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1u) << "temp file removed";
}

TEST(FileUtil, DiskFullIsAnErrorAndKeepsTheOldFile) {
  if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
  // A writer whose flush fails like a full disk: the error propagates, the previous
  // file is kept whole and no temp file is left.
  TempDir dir;
  WriteFileAtomic(dir / "keep.txt", "old");
  EXPECT_THROW(WriteFileAtomicVia(dir / "keep.txt",
                                  [](const fs::path& tmp) {
                                    FILE* f = std::fopen("/dev/full", "wb");
                                    ASSERT_NE(f, nullptr);
                                    std::fputs("data", f);
                                    const bool ok = std::fflush(f) == 0;
                                    std::fclose(f);
                                    if (!ok) throw Error(tmp.string() + ": write failed (disk full?)");
                                  }),
               Error);
  EXPECT_EQ(ReadFileToString(dir / "keep.txt"), "old");
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1u);
}

TEST(FileUtil, OutputInsideInputIsRefused) {
  TempDir dir;
  fs::create_directories(dir / "in" / "sub");
  EXPECT_THROW(CheckOutputNotInsideInput(dir / "in", dir / "in"), Error);
  EXPECT_THROW(CheckOutputNotInsideInput(dir / "in" / "sub", dir / "in"), Error);
  EXPECT_THROW(CheckOutputNotInsideInput(dir / "in" / "sub" / ".." / "new", dir / "in"), Error);
  EXPECT_NO_THROW(CheckOutputNotInsideInput(dir / "out", dir / "in"));
  EXPECT_NO_THROW(CheckOutputNotInsideInput(dir / "input2", dir / "in"));
}

TEST(FileUtil, ListsImagesSortedSkippingHiddenAndOthers) {
  TempDir dir;
  for (const char* n : {"b.JPG", "a.png", ".tmp-a.png", "notes.txt", "c.jpeg"}) WriteFileAtomic(dir / n, "x");
  const auto files = ListImageFiles(dir.path());
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(files[0].filename(), "a.png");
  EXPECT_EQ(files[1].filename(), "b.JPG");
  EXPECT_EQ(files[2].filename(), "c.jpeg");
}

}  // namespace
}  // namespace smokegs

namespace smokegs {
namespace {

TEST(WorkspaceLock, SecondOwnerIsRefusedWithThePid) {
  test::TempDir dir;
  {
    WorkspaceLock lock(dir.path());
    // Another process trying the same workspace (flock locks are per open file, so a
    // child process shows the real behaviour).
    std::string out;
    const std::string probe = "python3 -c \"import fcntl,sys; f=open('" + (dir / ".smokegs.lock").string() +
                              "','r+'); fcntl.flock(f, fcntl.LOCK_EX|fcntl.LOCK_NB)\"";
    EXPECT_NE(test::RunCommand(probe, &out), 0) << "lock must be held: " << out;
    try {
      WorkspaceLock second(dir.path());
      FAIL() << "second lock in the same process must be refused too";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("in use by another smokegs process (pid " + std::to_string(::getpid())),
                std::string::npos)
          << e.what();
    }
  }
  EXPECT_FALSE(fs::exists(dir / ".smokegs.lock"));
  WorkspaceLock again(dir.path());  // released: can be taken again
}

}  // namespace
}  // namespace smokegs
