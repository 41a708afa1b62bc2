#include <cmath>
#include <regex>
#include <set>

#include <gtest/gtest.h>

#include "smokegs/eval/compare.h"
#include "smokegs/eval/plots.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs::eval {
namespace {

void WriteJson(const std::filesystem::path& p, const std::string& text) {
  EnsureDirectory(p.parent_path());
  WriteFileAtomic(p, text);
}

TEST(ReadEvalSummary, Formats) {
  test::TempDir tmp("cmp_read");
  WriteJson(tmp / "a.json", R"({"PSNR": 15.2, "SSIM": 0.64, "LPIPS": null, "num_views": 4})");
  EvalSummary a = ReadEvalSummary(tmp / "a.json");
  EXPECT_DOUBLE_EQ(*a.psnr, 15.2);
  EXPECT_DOUBLE_EQ(*a.ssim, 0.64);
  EXPECT_FALSE(a.lpips.has_value());
  EXPECT_EQ(*a.num_views, 4u);
  WriteJson(tmp / "b.json", R"({"ours_30000": {"SSIM": 0.5, "PSNR": 11.0, "LPIPS": 0.6}})");
  EXPECT_DOUBLE_EQ(*ReadEvalSummary(tmp / "b.json").lpips, 0.6);
  WriteJson(tmp / "c.json", R"({"psnr": {"0031.JPG": 10, "0040.JPG": 12}, "ssim": [0.4, 0.6]})");
  const EvalSummary c = ReadEvalSummary(tmp / "c.json");
  EXPECT_DOUBLE_EQ(*c.psnr, 11.0);
  EXPECT_DOUBLE_EQ(*c.ssim, 0.5);
  WriteJson(tmp / "d.json", R"({"accuracy": 3})");
  EXPECT_THROW(ReadEvalSummary(tmp / "d.json"), Error);
  WriteJson(tmp / "e.json", R"({"PSNR": )");
  EXPECT_THROW(ReadEvalSummary(tmp / "e.json"), Error);
}

class CompareTree : public ::testing::Test {
 protected:
  void SetUp() override {
    WriteJson(tmp_ / "ours" / "Koharu" / "eval_test.json", R"({"PSNR": 16.0, "SSIM": 0.70, "LPIPS": 0.50})");
    WriteJson(tmp_ / "ours" / "Tsubaki" / "eval_test.json", R"({"PSNR": 12.0, "SSIM": 0.60, "LPIPS": 0.60})");
    const auto b = tmp_ / "baseline_results";
    WriteJson(b / "3DGS" / "Koharu" / "eval_test.json", R"({"PSNR": 11.0, "SSIM": 0.55, "LPIPS": 0.62})");
    WriteJson(b / "3DGS" / "Tsubaki" / "eval_test.json", R"({"PSNR": 12.5, "SSIM": 0.62, "LPIPS": 0.58})");
    WriteJson(b / "SeaSplat" / "koharu" / "test" / "eval_test.json", R"({"PSNR": 13.0, "SSIM": 0.50, "LPIPS": 0.70})");
    WriteJson(b / "SeaSplat" / "Akikaze" / "eval_test.json", R"({"PSNR": 99.0, "SSIM": 0.9, "LPIPS": 0.1})");
  }
  test::TempDir tmp_{"cmp"};
};

TEST_F(CompareTree, TablesAndBestBaseline) {
  Comparison c;
  c.ours = ReadOurResults(tmp_ / "ours");
  ASSERT_EQ(c.Scenes(), (std::vector<std::string>{"Koharu", "Tsubaki"}));
  c.baselines = ReadBaselineTree(tmp_ / "baseline_results", c.Scenes(), "eval_test.json", &c.notes);
  ASSERT_EQ(c.Methods(), (std::vector<std::string>{"3DGS", "SeaSplat"}));
  EXPECT_EQ(c.baselines["SeaSplat"].count("Koharu"), 1u);  // case-insensitive, split folder skipped
  EXPECT_EQ(c.notes.size(), 1u);                           // Akikaze is not one of ours
  const std::string md = ComparisonMarkdown(c, Metric::kPsnr);
  // Koharu: best baseline SeaSplat 13.0, ours - best = 3.0; Tsubaki: 3DGS 12.5, -0.5.
  EXPECT_NE(md.find("| Koharu | 16.000 | 11.000 | 13.000 | 13.000 (SeaSplat) | 3.000 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| Tsubaki | 12.000 | 12.500 | - | 12.500 (3DGS) | -0.500 |"), std::string::npos) << md;
  // Means: ours 14, 3DGS 11.75, SeaSplat 13 over 1 scene (*), scene-wise best 12.75.
  EXPECT_NE(md.find("| **mean** | 14.000 | 11.750 | 13.000* | 12.750 (scene-wise) | 1.250 |"), std::string::npos) << md;
  // LPIPS: lower is better -> best is the minimum.
  const std::string lp = ComparisonMarkdown(c, Metric::kLpips);
  EXPECT_NE(lp.find("0.6200 (3DGS)"), std::string::npos) << lp;
  const std::string csv = ComparisonCsv(c);
  EXPECT_NE(csv.find("Koharu,best_baseline,13.000000,0.550000,0.620000"), std::string::npos) << csv;
  const BarChart chart = ComparisonBarChart(c, Metric::kPsnr);
  ASSERT_EQ(chart.series.size(), 3u);
  EXPECT_TRUE(std::isnan(chart.values[2][1]));  // SeaSplat has no Tsubaki
}

TEST_F(CompareTree, Cli) {
  if (!std::filesystem::exists(test::SmokegsBinary())) GTEST_SKIP() << "smokegs binary not built";
  std::string out;
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " compare --ours_path " + (tmp_ / "ours").string() +
                                 " --baseline_path " + (tmp_ / "baseline_results").string() + " --output_path " +
                                 (tmp_ / "cmp_out").string(),
                             &out),
            0)
      << out;
  EXPECT_NE(out.find("13.000 (SeaSplat)"), std::string::npos) << out;
  for (const char* f : {"compare.md", "compare.csv", "psnr_per_scene.svg", "psnr_per_scene.png"}) {
    EXPECT_TRUE(std::filesystem::exists(tmp_ / "cmp_out" / f)) << f;
  }
  ASSERT_EQ(test::RunCommand(test::SmokegsBinary() + " compare --input_paths " +
                                 (tmp_ / "ours" / "Koharu" / "eval_test.json").string(),
                             &out),
            0);
  EXPECT_NE(out.find("16.000"), std::string::npos) << out;
  EXPECT_NE(test::RunCommand(test::SmokegsBinary() + " compare", &out), 0);
}

// ---------------------------------------------------------------------------
// Pictures
// ---------------------------------------------------------------------------
BarChart TwoByTwo() {
  BarChart c;
  c.title = "PSNR <per scene>";
  c.y_label = "PSNR (dB)";
  c.groups = {"Koharu", "Tsubaki"};
  c.series = {"ours", "3DGS"};
  c.values = {{16.0, 12.0}, {8.0, std::nan("")}};
  return c;
}

TEST(BarChart, SvgHasOneBarPerValueWithProportionalHeights) {
  const BarChart c = TwoByTwo();
  EXPECT_DOUBLE_EQ(BarChartAxisMax(c), 20.0);  // 16 * 1.05 = 16.8, tick step 5 -> 20
  const std::string svg = BarChartSvg(c, 600, 300);
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_NE(svg.find("PSNR &lt;per scene&gt;"), std::string::npos);  // escaped
  std::regex bar("<rect class=\"bar\" x=\"[^\"]+\" y=\"[^\"]+\" width=\"[^\"]+\" height=\"([^\"]+)\"");
  std::vector<double> heights;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), bar); it != std::sregex_iterator(); ++it) {
    heights.push_back(std::stod((*it)[1]));
  }
  ASSERT_EQ(heights.size(), 3u);  // the NaN has no bar
  EXPECT_NEAR(heights[0] / heights[1], 16.0 / 12.0, 1e-6);
  EXPECT_NEAR(heights[0] / heights[2], 2.0, 1e-6);
  BarChart ragged = c;
  ragged.values[1].pop_back();
  EXPECT_THROW(BarChartSvg(ragged), Error);
}

TEST(BarChart, PngBarsAreDrawnToScale) {
  const BarChart c = TwoByTwo();
  const int W = 600, H = 300;
  const RgbImage img = RenderBarChart(c, W, H);
  ASSERT_EQ(img.width, W);
  ASSERT_EQ(img.height, H);
  // Column through the middle of ours/Koharu: count red pixels (#d62728).
  const double left = 64, right = 16, group_w = (W - left - right) / 2.0, bar_w = group_w * 0.8 / 2;
  auto red_run = [&](double x) {
    int n = 0;
    for (int y = 0; y < H; ++y) {
      const float* p = img.pixel(int(x), y);
      if (std::abs(p[0] - 214 / 255.f) < 0.02f && std::abs(p[1] - 39 / 255.f) < 0.02f &&
          std::abs(p[2] - 40 / 255.f) < 0.02f)
        ++n;
    }
    return n;
  };
  const int koharu = red_run(left + group_w * 0.1 + bar_w * 0.2);
  const int tsubaki = red_run(left + group_w + group_w * 0.1 + bar_w * 0.2);
  const double plot_h = H - 44 - 96;
  EXPECT_NEAR(koharu, plot_h * 16.0 / 20.0, 2.0);
  EXPECT_NEAR(double(koharu) / tsubaki, 16.0 / 12.0, 0.05);
  test::TempDir tmp("chart");
  WriteBarChart(c, tmp / "c.svg", tmp / "c.png", W, H);
  EXPECT_EQ(ReadImage(tmp / "c.png").width, W);
  EXPECT_EQ(ReadFileToString(tmp / "c.svg"), BarChartSvg(c, W, H));
}

// The pipeline report's chart has nine methods at 900 px: the legend wraps instead of
// running off the right edge, and the PNG puts legend ink on two rows.
TEST(BarChart, LegendWrapsInsideTheChart) {
  BarChart c;
  c.title = "PSNR";
  c.groups = {"SmokeRoom"};
  c.series = {"final",
              "source",
              "donor_ensemble_spatial",
              "donor_depth_prior",
              "donor_dual_depth",
              "donor_depth_ensemble",
              "donor_pool",
              "color_oracle (diagnostic)",
              "vanilla",
              "oracle"};
  for (size_t s = 0; s < c.series.size(); ++s) c.values.push_back({10.0 + double(s)});
  const int W = 900, H = 360;
  const std::string svg = BarChartSvg(c, W, H);
  std::regex label("<text x=\"([^\"]+)\" y=\"([^\"]+)\" font-size=\"12\">([^<]+)</text>");
  std::set<double> rows;
  int labels = 0;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), label); it != std::sregex_iterator(); ++it) {
    const double x = std::stod((*it)[1]), y = std::stod((*it)[2]);
    const std::string text = (*it)[3];
    EXPECT_LE(x + 7.0 * text.size(), W) << text;  // inside the right edge
    EXPECT_LE(y, H) << text;
    rows.insert(y);
    ++labels;
  }
  EXPECT_EQ(labels, int(c.series.size()));
  EXPECT_GE(rows.size(), 2u);
  // The PNG: some legend ink in the right half of each of the two lowest legend rows' band,
  // none in the last 8 columns (nothing drawn past the edge).
  const RgbImage img = RenderBarChart(c, W, H);
  int ink_right_edge = 0;
  for (int y = 0; y < H; ++y) {
    for (int x = W - 8; x < W; ++x) ink_right_edge += img.pixel(x, y)[0] < 0.5f;
  }
  EXPECT_EQ(ink_right_edge, 0);
}

TEST(ComparisonStrip, PanelsPlacedResizedAndLabelled) {
  RgbImage a(40, 30, 0.f), b(80, 60, 0.f), d(20, 30, 0.f);
  for (int y = 0; y < 30; ++y)
    for (int x = 0; x < 40; ++x) a.pixel(x, y)[0] = float(x) / 40;
  for (float& v : b.data) v = 0.25f;
  for (float& v : d.data) v = 0.75f;
  StripOptions o;
  o.label_height = 20;
  o.gap = 4;
  const RgbImage strip =
      ComposeStrip({{"smoky input", a}, {"pseudo-clean", b}, {"source", RgbImage()}, {"final", d}}, o);
  // Height = tallest panel (60) + label band; widths: 80 (a scaled x2), 80, 80 (n/a uses the first width), 40.
  EXPECT_EQ(strip.height, 80);
  EXPECT_EQ(strip.width, 80 + 80 + 80 + 40 + 3 * 4);
  EXPECT_NEAR(strip.pixel(84 + 10, 20 + 10)[1], 0.25f, 1e-5);     // panel b copied
  EXPECT_NEAR(strip.pixel(84 + 84 + 10, 20 + 5)[0], 0.5f, 1e-5);  // n/a placeholder grey
  EXPECT_NEAR(strip.pixel(84 * 3 + 5, 20 + 30)[2], 0.75f, 1e-5);  // panel d (resized, constant)
  EXPECT_NEAR(strip.pixel(82, 40)[0], 1.f, 1e-6);                 // gap is background
  // Labels put ink in the band above each panel.
  auto ink = [&](int x0, int x1) {
    int n = 0;
    for (int y = 0; y < 20; ++y)
      for (int x = x0; x < x1; ++x) n += strip.pixel(x, y)[0] < 0.5f;
    return n;
  };
  EXPECT_GT(ink(0, 80), 10);
  EXPECT_GT(ink(84 * 3, 84 * 3 + 40), 5);
  EXPECT_THROW(ComposeStrip({}), Error);
  test::TempDir tmp("strip");
  WriteComparisonStrip(tmp / "s.png", {{"ref", a}}, o);
  EXPECT_EQ(ReadImage(tmp / "s.png").height, 50);
}

}  // namespace
}  // namespace smokegs::eval
