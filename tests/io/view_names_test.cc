#include "smokegs/io/view_names.h"

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "smokegs/io/image.h"
#include "test_util.h"

namespace smokegs {
namespace {

TEST(ViewNames, KeysMatchRealX3DAndRenderNames) {
  EXPECT_EQ(ViewKey("0031.JPG"), "31");
  EXPECT_EQ(ViewKey("test_0031.JPG.png"), "31");
  EXPECT_EQ(ViewKey("/a/b/31.png"), "31");
  EXPECT_EQ(ViewKey("render_00031.png"), "31");
  EXPECT_EQ(ViewKey("DSC_0031.JPG"), "dsc_0031");
  EXPECT_EQ(ViewKey("0000.png"), "0");
  EXPECT_NE(ViewKey("0031.JPG"), ViewKey("0032.JPG"));
  EXPECT_EQ(ViewKey("frame.v2.png"), "frame.v2");
  EXPECT_EQ(StripImageExtensions("test_0031.JPG.png"), "test_0031");
  EXPECT_EQ(StripImageExtensions("A.TIFF.Jpeg"), "A");
  EXPECT_EQ(StripImageExtensions(".png"), ".png");  // a dot file keeps its name
  EXPECT_EQ(StripImageExtensions("depth.exr"), "depth.exr");
}

TEST(ViewNames, DuplicateKeysAreAnError) {
  test::TempDir tmp("names");
  WritePng(tmp / "0031.png", RgbImage(2, 2, 0.5f));
  WritePng(tmp / "test_0031.JPG.png", RgbImage(2, 2, 0.5f));
  EXPECT_THROW(IndexImagesByViewKey(tmp.path()), Error);
}

}  // namespace
}  // namespace smokegs
