// Pictures for people: grouped bar charts (SVG written by hand, PNG drawn with OpenCV)
// and labelled comparison strips (smoky input | pseudo-clean | source | final | reference).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "smokegs/io/image.h"

namespace smokegs::eval {

struct BarChart {
  std::string title;
  std::string y_label;
  std::vector<std::string> groups;          // x axis (scenes)
  std::vector<std::string> series;          // legend (methods); series 0 is highlighted
  std::vector<std::vector<double>> values;  // [series][group]; NaN = missing (no bar)
  void Check() const;                       // throws Error on ragged data
};

// Shared layout so the SVG and the PNG agree: y axis from 0 to a rounded maximum.
double BarChartAxisMax(const BarChart& chart);

std::string BarChartSvg(const BarChart& chart, int width = 960, int height = 440);
// &, <, >, " escaped (for SVG and HTML text and attribute values).
std::string XmlEscape(const std::string& text);
RgbImage RenderBarChart(const BarChart& chart, int width = 960, int height = 440);
// Either path may be empty (skipped).
void WriteBarChart(const BarChart& chart, const std::filesystem::path& svg_path, const std::filesystem::path& png_path,
                   int width = 960, int height = 440);

struct StripPanel {
  std::string label;
  RgbImage image;  // empty: a grey "n/a" placeholder
};

struct StripOptions {
  int panel_height = 0;    // every panel is resized to this height (0: the tallest panel's)
  int label_height = 26;   // band above each panel for its label
  int gap = 4;             // pixels between panels
  float background = 1.f;  // grey level of bands and gaps
  double font_scale = 0.5;
};

// Panels side by side, each resized (aspect kept) to a common height, labelled above.
RgbImage ComposeStrip(const std::vector<StripPanel>& panels, const StripOptions& options = {});
void WriteComparisonStrip(const std::filesystem::path& png_path, const std::vector<StripPanel>& panels,
                          const StripOptions& options = {});

}  // namespace smokegs::eval
