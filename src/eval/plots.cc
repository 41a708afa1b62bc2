#include "smokegs/eval/plots.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <sstream>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::eval {
namespace {

// Colour per series: series 0 (ours) red, the rest a qualitative palette.
const char* const kPalette[] = {"#d62728", "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd",
                                "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
constexpr int kPaletteSize = sizeof(kPalette) / sizeof(kPalette[0]);

cv::Scalar HexToBgr(const char* hex) {
  unsigned r = 0, g = 0, b = 0;
  std::sscanf(hex + 1, "%02x%02x%02x", &r, &g, &b);
  return cv::Scalar(b, g, r);
}

double NiceStep(double raw) {
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / p;
  return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * p;
}

std::string Fmt(double v, int prec) {
  char b[32];
  std::snprintf(b, sizeof b, "%.*f", prec, v);
  return b;
}

// Legend entries flow left to right and wrap onto new rows before the right edge (nine
// methods do not fit one row of a 900-pixel chart). `text_width` measures a label in the
// renderer's font.
struct LegendLayout {
  static constexpr double kRowHeight = 18, kSwatch = 16, kGap = 12;
  std::vector<double> x;
  std::vector<int> row;
  int rows = 0;
  LegendLayout(const BarChart& c, double left, double right_edge,
               const std::function<double(const std::string&)>& text_width) {
    double lx = left;
    int r = 0;
    for (const std::string& name : c.series) {
      const double w = kSwatch + text_width(name) + kGap;
      if (lx > left && lx + w > right_edge) {
        ++r;
        lx = left;
      }
      x.push_back(lx);
      row.push_back(r);
      lx += w;
    }
    rows = c.series.empty() ? 0 : r + 1;
  }
};

// Geometry shared by the SVG and PNG renderers.
struct Layout {
  double left = 64, right = 16, top = 44, bottom = 96;
  double plot_w = 0, plot_h = 0, axis_max = 1, step = 1;
  double group_w = 0, bar_w = 0;
  int label_prec = 2;
  LegendLayout legend;
  Layout(const BarChart& c, int width, int height, const std::function<double(const std::string&)>& text_width)
      : legend(c, left, width - right, text_width) {  // left/right are initialised first
    // The legend's extra rows come out of the plot's height.
    bottom += LegendLayout::kRowHeight * std::max(0, legend.rows - 1);
    plot_w = width - left - right;
    plot_h = std::max(10.0, height - top - bottom);
    axis_max = BarChartAxisMax(c);
    step = NiceStep(axis_max / 5.0);
    group_w = plot_w / std::max<size_t>(1, c.groups.size());
    bar_w = group_w * 0.8 / std::max<size_t>(1, c.series.size());
    label_prec = axis_max >= 10 ? 1 : (axis_max >= 1 ? 2 : 3);
  }
  double BarX(size_t g, size_t s) const { return left + g * group_w + group_w * 0.1 + s * bar_w; }
  double Y(double v) const { return top + plot_h * (1.0 - std::clamp(v / axis_max, 0.0, 1.0)); }
  double LegendY(size_t s) const { return top + plot_h + 62 + LegendLayout::kRowHeight * legend.row[s]; }
};

}  // namespace

std::string XmlEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

void BarChart::Check() const {
  if (values.size() != series.size())
    throw Error("bar chart: " + std::to_string(series.size()) + " series but " + std::to_string(values.size()) +
                " value rows");
  for (const auto& row : values) {
    if (row.size() != groups.size())
      throw Error("bar chart: a series has " + std::to_string(row.size()) + " values for " +
                  std::to_string(groups.size()) + " groups");
  }
}

double BarChartAxisMax(const BarChart& chart) {
  double m = 0;
  for (const auto& row : chart.values)
    for (double v : row)
      if (std::isfinite(v)) m = std::max(m, v);
  if (!(m > 0)) return 1.0;
  const double step = NiceStep(m * 1.05 / 5.0);
  return std::ceil(m * 1.05 / step) * step;
}

std::string BarChartSvg(const BarChart& c, int width, int height) {
  c.Check();
  // 12-px sans-serif: about 7 px per character (a conservative average).
  const Layout L(c, width, height, [](const std::string& t) { return 7.0 * double(t.size()); });
  std::ostringstream s;
  s << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height << "\" viewBox=\"0 0 "
    << width << " " << height << "\" font-family=\"sans-serif\">\n";
  s << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  s << "<text x=\"" << width / 2 << "\" y=\"24\" text-anchor=\"middle\" font-size=\"16\">" << XmlEscape(c.title)
    << "</text>\n";
  // Grid and y ticks.
  for (double t = 0; t <= L.axis_max + 1e-9; t += L.step) {
    const double y = L.Y(t);
    s << "<line x1=\"" << L.left << "\" y1=\"" << y << "\" x2=\"" << L.left + L.plot_w << "\" y2=\"" << y
      << "\" stroke=\"#dddddd\"/>\n";
    s << "<text x=\"" << L.left - 6 << "\" y=\"" << y + 4 << "\" text-anchor=\"end\" font-size=\"11\">"
      << Fmt(t, L.step < 1 ? 2 : 0) << "</text>\n";
  }
  s << "<text x=\"16\" y=\"" << L.top + L.plot_h / 2
    << "\" font-size=\"12\" text-anchor=\"middle\" transform=\"rotate(-90 16 " << L.top + L.plot_h / 2 << ")\">"
    << XmlEscape(c.y_label) << "</text>\n";
  // Bars.
  for (size_t sidx = 0; sidx < c.series.size(); ++sidx) {
    const char* colour = kPalette[sidx % kPaletteSize];
    for (size_t g = 0; g < c.groups.size(); ++g) {
      const double v = c.values[sidx][g];
      if (!std::isfinite(v)) continue;
      const double x = L.BarX(g, sidx), y = L.Y(v);
      s << "<rect class=\"bar\" x=\"" << x << "\" y=\"" << y << "\" width=\"" << L.bar_w * 0.92 << "\" height=\""
        << L.top + L.plot_h - y << "\" fill=\"" << colour << "\"><title>" << XmlEscape(c.series[sidx]) << " / "
        << XmlEscape(c.groups[g]) << ": " << Fmt(v, 3) << "</title></rect>\n";
      s << "<text x=\"" << x + L.bar_w * 0.46 << "\" y=\"" << y - 3 << "\" text-anchor=\"middle\" font-size=\"9\">"
        << Fmt(v, L.label_prec) << "</text>\n";
    }
  }
  // Axes and group labels.
  s << "<line x1=\"" << L.left << "\" y1=\"" << L.top + L.plot_h << "\" x2=\"" << L.left + L.plot_w << "\" y2=\""
    << L.top + L.plot_h << "\" stroke=\"black\"/>\n";
  s << "<line x1=\"" << L.left << "\" y1=\"" << L.top << "\" x2=\"" << L.left << "\" y2=\"" << L.top + L.plot_h
    << "\" stroke=\"black\"/>\n";
  for (size_t g = 0; g < c.groups.size(); ++g) {
    s << "<text x=\"" << L.left + (g + 0.5) * L.group_w << "\" y=\"" << L.top + L.plot_h + 18
      << "\" text-anchor=\"middle\" font-size=\"12\">" << XmlEscape(c.groups[g]) << "</text>\n";
  }
  // Legend.
  for (size_t sidx = 0; sidx < c.series.size(); ++sidx) {
    const double lx = L.legend.x[sidx], ly = L.LegendY(sidx);
    s << "<rect x=\"" << lx << "\" y=\"" << ly << "\" width=\"12\" height=\"12\" fill=\""
      << kPalette[sidx % kPaletteSize] << "\"/>\n<text x=\"" << lx + 16 << "\" y=\"" << ly + 11
      << "\" font-size=\"12\">" << XmlEscape(c.series[sidx]) << "</text>\n";
  }
  s << "</svg>\n";
  return s.str();
}

RgbImage RenderBarChart(const BarChart& c, int width, int height) {
  c.Check();
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const Layout L(c, width, height, [&](const std::string& t) {
    int base = 0;
    return double(cv::getTextSize(t, font, 0.45, 1, &base).width);
  });
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  auto text = [&](const std::string& t, double x, double y, double scale, bool centre, bool right_align = false) {
    int base = 0;
    const cv::Size sz = cv::getTextSize(t, font, scale, 1, &base);
    double px = centre ? x - sz.width / 2.0 : (right_align ? x - sz.width : x);
    cv::putText(img, t, cv::Point(int(px), int(y)), font, scale, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  };
  text(c.title, width / 2.0, 26, 0.6, true);
  for (double t = 0; t <= L.axis_max + 1e-9; t += L.step) {
    const int y = int(std::lround(L.Y(t)));
    cv::line(img, {int(L.left), y}, {int(L.left + L.plot_w), y}, cv::Scalar(221, 221, 221), 1);
    text(Fmt(t, L.step < 1 ? 2 : 0), L.left - 6, y + 4, 0.4, false, true);
  }
  for (size_t sidx = 0; sidx < c.series.size(); ++sidx) {
    const cv::Scalar colour = HexToBgr(kPalette[sidx % kPaletteSize]);
    for (size_t g = 0; g < c.groups.size(); ++g) {
      const double v = c.values[sidx][g];
      if (!std::isfinite(v)) continue;
      const double x = L.BarX(g, sidx), y = L.Y(v);
      cv::rectangle(img, cv::Point(int(std::lround(x)), int(std::lround(y))),
                    cv::Point(int(std::lround(x + L.bar_w * 0.92)) - 1, int(std::lround(L.top + L.plot_h)) - 1), colour,
                    cv::FILLED);
      text(Fmt(v, L.label_prec), x + L.bar_w * 0.46, y - 3, 0.3, true);
    }
  }
  cv::line(img, {int(L.left), int(L.top + L.plot_h)}, {int(L.left + L.plot_w), int(L.top + L.plot_h)},
           cv::Scalar(0, 0, 0));
  cv::line(img, {int(L.left), int(L.top)}, {int(L.left), int(L.top + L.plot_h)}, cv::Scalar(0, 0, 0));
  for (size_t g = 0; g < c.groups.size(); ++g)
    text(c.groups[g], L.left + (g + 0.5) * L.group_w, L.top + L.plot_h + 20, 0.45, true);
  text(c.y_label, 4, L.top - 10, 0.4, false);
  for (size_t sidx = 0; sidx < c.series.size(); ++sidx) {
    const double lx = L.legend.x[sidx], ly = L.LegendY(sidx);
    cv::rectangle(img, cv::Rect(int(lx), int(ly), 12, 12), HexToBgr(kPalette[sidx % kPaletteSize]), cv::FILLED);
    text(c.series[sidx], lx + 16, ly + 11, 0.45, false);
  }
  cv::Mat rgb, f;
  cv::cvtColor(img, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(f, CV_32FC3, 1.0 / 255.0);
  return RgbFromMat(f);
}

void WriteBarChart(const BarChart& chart, const std::filesystem::path& svg_path, const std::filesystem::path& png_path,
                   int width, int height) {
  if (!svg_path.empty()) WriteFileAtomic(svg_path, BarChartSvg(chart, width, height));
  if (!png_path.empty()) WritePng(png_path, RenderBarChart(chart, width, height));
}

RgbImage ComposeStrip(const std::vector<StripPanel>& panels, const StripOptions& o) {
  if (panels.empty()) throw Error("comparison strip: no panels");
  int height = o.panel_height;
  if (height <= 0) {
    for (const StripPanel& p : panels) height = std::max(height, p.image.height);
  }
  if (height <= 0) throw Error("comparison strip: every panel is empty and no panel height is set");
  // Resize every panel to the common height, keeping its aspect.
  int placeholder_w = 0;
  std::vector<cv::Mat> mats;
  for (const StripPanel& p : panels) {
    if (p.image.empty()) {
      mats.emplace_back();
      continue;
    }
    cv::Mat m = ToMat(p.image);
    if (p.image.height != height) {
      const int w = std::max(1, int(std::lround(double(p.image.width) * height / p.image.height)));
      cv::Mat r;
      cv::resize(m, r, cv::Size(w, height), 0, 0, p.image.height > height ? cv::INTER_AREA : cv::INTER_LINEAR);
      m = r;
    }
    if (placeholder_w == 0) placeholder_w = m.cols;
    mats.push_back(m);
  }
  if (placeholder_w == 0) placeholder_w = height * 4 / 3;
  int total_w = 0;
  for (const cv::Mat& m : mats) total_w += m.empty() ? placeholder_w : m.cols;
  total_w += o.gap * int(panels.size() - 1);
  const int total_h = o.label_height + height;
  cv::Mat canvas(total_h, total_w, CV_32FC3, cv::Scalar::all(o.background));
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const float ink = o.background > 0.5f ? 0.f : 1.f;
  int x = 0;
  for (size_t i = 0; i < panels.size(); ++i) {
    const int w = mats[i].empty() ? placeholder_w : mats[i].cols;
    cv::Mat roi = canvas(cv::Rect(x, o.label_height, w, height));
    if (mats[i].empty()) {
      roi.setTo(cv::Scalar::all(0.5));
      int base = 0;
      const cv::Size sz = cv::getTextSize("n/a", font, o.font_scale, 1, &base);
      cv::putText(roi, "n/a", cv::Point((w - sz.width) / 2, (height + sz.height) / 2), font, o.font_scale,
                  cv::Scalar::all(1.0), 1, cv::LINE_AA);
    } else {
      mats[i].copyTo(roi);
    }
    // Label, shrunk until it fits the panel's width.
    if (o.label_height > 0 && !panels[i].label.empty()) {
      double scale = o.font_scale;
      int base = 0;
      cv::Size sz = cv::getTextSize(panels[i].label, font, scale, 1, &base);
      while (sz.width > w - 4 && scale > 0.2) {
        scale *= 0.9;
        sz = cv::getTextSize(panels[i].label, font, scale, 1, &base);
      }
      cv::Mat band = canvas(cv::Rect(x, 0, w, o.label_height));
      cv::putText(band, panels[i].label, cv::Point(std::max(2, (w - sz.width) / 2), (o.label_height + sz.height) / 2),
                  font, scale, cv::Scalar::all(ink), 1, cv::LINE_AA);
    }
    x += w + o.gap;
  }
  return RgbFromMat(canvas);
}

void WriteComparisonStrip(const std::filesystem::path& png_path, const std::vector<StripPanel>& panels,
                          const StripOptions& options) {
  WritePng(png_path, ComposeStrip(panels, options));
}

}  // namespace smokegs::eval
