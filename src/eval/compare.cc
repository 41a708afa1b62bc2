#include "smokegs/eval/compare.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"

namespace smokegs::eval {
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// A metric value: a number, or a map/array of per-view numbers (averaged).
std::optional<double> MetricValue(const nlohmann::json& v) {
  if (v.is_number()) return v.get<double>();
  if (v.is_object() || v.is_array()) {
    double sum = 0;
    size_t n = 0;
    for (const auto& item : v) {
      if (!item.is_number()) return std::nullopt;
      sum += item.get<double>();
      ++n;
    }
    if (n > 0) return sum / double(n);
  }
  return std::nullopt;
}

bool FindMetrics(const nlohmann::json& j, EvalSummary* s, int depth) {
  if (!j.is_object()) return false;
  std::optional<double> psnr;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string k = Lower(it.key());
    if (k == "psnr") psnr = MetricValue(it.value());
  }
  if (psnr) {
    s->psnr = psnr;
    for (auto it = j.begin(); it != j.end(); ++it) {
      const std::string k = Lower(it.key());
      if (k == "ssim")
        s->ssim = MetricValue(it.value());
      else if (k == "lpips")
        s->lpips = MetricValue(it.value());
      else if ((k == "num_views" || k == "num_images") && it.value().is_number_integer())
        s->num_views = it.value().get<size_t>();
    }
    return true;
  }
  if (depth >= 3) return false;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string k = Lower(it.key());
    if (k == "per_view" || k == "per_image") continue;  // means are preferred to per-view records
    if (FindMetrics(it.value(), s, depth + 1)) return true;
  }
  return false;
}

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string Fmt(std::optional<double> v, Metric m) {
  if (!v || !std::isfinite(*v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, m == Metric::kPsnr ? "%.3f" : "%.4f", *v);
  return b;
}

bool Better(double a, double b, Metric m) { return HigherIsBetter(m) ? a > b : a < b; }

}  // namespace

EvalSummary ReadEvalSummary(const std::filesystem::path& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFileToString(path));
  } catch (const nlohmann::json::exception& e) {
    throw FileError(path, std::string("not valid JSON: ") + e.what());
  }
  EvalSummary s;
  s.source = path;
  if (!FindMetrics(j, &s, 0)) throw FileError(path, "no PSNR entry found (expected {\"PSNR\": ..., \"SSIM\": ...})");
  return s;
}

const char* MetricName(Metric m) { return m == Metric::kPsnr ? "PSNR" : m == Metric::kSsim ? "SSIM" : "LPIPS"; }
bool HigherIsBetter(Metric m) { return m != Metric::kLpips; }
std::optional<double> Get(const EvalSummary& s, Metric m) {
  return m == Metric::kPsnr ? s.psnr : m == Metric::kSsim ? s.ssim : s.lpips;
}

std::vector<std::string> Comparison::Scenes() const {
  std::vector<std::string> v;
  for (const auto& [k, _] : ours) v.push_back(k);
  return v;
}

std::vector<std::string> Comparison::Methods() const {
  std::vector<std::string> v;
  for (const auto& [k, _] : baselines) v.push_back(k);
  return v;
}

std::map<std::string, EvalSummary> ReadOurResults(const std::filesystem::path& path, const std::string& scene) {
  std::error_code ec;
  std::map<std::string, EvalSummary> out;
  if (std::filesystem::is_regular_file(path, ec)) {
    std::filesystem::path abs = std::filesystem::absolute(path).lexically_normal();
    out[scene.empty() ? abs.parent_path().filename().string() : scene] = ReadEvalSummary(path);
    return out;
  }
  if (!std::filesystem::is_directory(path, ec)) throw FileError(path, "neither an evaluation file nor a folder");
  for (const auto& entry : std::filesystem::directory_iterator(path)) {
    if (!entry.is_directory()) continue;
    for (const char* name : {"eval_test.json", "results.json"}) {
      if (std::filesystem::is_regular_file(entry.path() / name, ec)) {
        out[entry.path().filename().string()] = ReadEvalSummary(entry.path() / name);
        break;
      }
    }
  }
  if (out.empty()) throw FileError(path, "no <scene>/eval_test.json or <scene>/results.json underneath");
  return out;
}

std::map<std::string, std::map<std::string, EvalSummary>> ReadBaselineTree(const std::filesystem::path& root,
                                                                           const std::vector<std::string>& scenes,
                                                                           const std::string& file_name,
                                                                           std::vector<std::string>* notes) {
  std::error_code ec;
  if (!std::filesystem::is_directory(root, ec)) throw FileError(root, "baseline results folder does not exist");
  std::map<std::string, std::string> scene_by_lower;
  for (const auto& s : scenes) scene_by_lower[Lower(s)] = s;
  std::map<std::string, std::map<std::string, EvalSummary>> out;
  size_t unmatched = 0;
  std::vector<std::filesystem::path> files;
  for (auto it = std::filesystem::recursive_directory_iterator(root);
       it != std::filesystem::recursive_directory_iterator(); ++it) {
    if (it->is_regular_file() && it->path().filename() == file_name) files.push_back(it->path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& file : files) {
    const std::filesystem::path rel = std::filesystem::relative(file.parent_path(), root);
    std::string scene, method;
    for (const auto& part : rel) {
      const std::string p = part.string();
      if (p == "." || p.empty()) continue;
      auto it = scene_by_lower.find(Lower(p));
      if (it != scene_by_lower.end() && scene.empty()) {
        scene = it->second;
        continue;
      }
      const std::string lp = Lower(p);
      if (lp == "train" || lp == "test" || lp == "val") continue;
      method += (method.empty() ? "" : "/") + p;
    }
    if (scene.empty() || method.empty()) {
      ++unmatched;
      continue;
    }
    out[method][scene] = ReadEvalSummary(file);
  }
  if (notes && unmatched > 0) {
    notes->push_back(std::to_string(unmatched) + " " + file_name + " file(s) under " + root.string() +
                     " name none of our scenes (or no method) and were left out");
  }
  if (out.empty()) throw FileError(root, "no " + file_name + " of our scenes found underneath");
  return out;
}

std::string ComparisonMarkdown(const Comparison& c, Metric m) {
  const auto scenes = c.Scenes();
  const auto methods = c.Methods();
  std::ostringstream s;
  s << "| " << MetricName(m) << (HigherIsBetter(m) ? " ↑" : " ↓") << " | ours";
  for (const auto& meth : methods) s << " | " << meth;
  s << " | best baseline | ours − best |\n|---|---:";
  for (size_t i = 0; i < methods.size(); ++i) s << "|---:";
  s << "|---|---:|\n";
  std::vector<double> meth_sum(methods.size(), 0);
  std::vector<size_t> meth_n(methods.size(), 0);
  size_t ours_n = 0, best_n = 0;
  double ours_total = 0, best_total = 0;
  for (const auto& scene : scenes) {
    const auto ours = Get(c.ours.at(scene), m);
    s << "| " << scene << " | " << Fmt(ours, m);
    if (ours) ours_total += *ours, ++ours_n;
    std::optional<double> best;
    std::string best_name;
    for (size_t i = 0; i < methods.size(); ++i) {
      const auto& per_scene = c.baselines.at(methods[i]);
      auto it = per_scene.find(scene);
      std::optional<double> v;
      if (it != per_scene.end()) v = Get(it->second, m);
      s << " | " << Fmt(v, m);
      if (v) {
        meth_sum[i] += *v;
        ++meth_n[i];
        if (!best || Better(*v, *best, m)) best = v, best_name = methods[i];
      }
    }
    s << " | " << Fmt(best, m) << (best ? " (" + best_name + ")" : "");
    if (best) best_total += *best, ++best_n;
    s << " | " << (ours && best ? Fmt(*ours - *best, m) : "-") << " |\n";
  }
  s << "| **mean** | " << (ours_n ? Fmt(ours_total / ours_n, m) : "-");
  for (size_t i = 0; i < methods.size(); ++i) {
    s << " | " << (meth_n[i] ? Fmt(meth_sum[i] / meth_n[i], m) + (meth_n[i] < scenes.size() ? "*" : "") : "-");
  }
  const double om = ours_n ? ours_total / ours_n : kNaN;
  const double bm = best_n ? best_total / best_n : kNaN;
  s << " | " << Fmt(bm, m) << " (scene-wise)"
    << " | " << Fmt(om - bm, m) << " |\n";
  return s.str();
}

std::string ComparisonCsv(const Comparison& c) {
  std::ostringstream s;
  s << "scene,method,PSNR,SSIM,LPIPS\n";
  auto cell = [](std::optional<double> v) {
    if (!v || !std::isfinite(*v)) return std::string();
    char b[32];
    std::snprintf(b, sizeof b, "%.6f", *v);
    return std::string(b);
  };
  for (const auto& scene : c.Scenes()) {
    const EvalSummary& o = c.ours.at(scene);
    s << scene << ",ours," << cell(o.psnr) << "," << cell(o.ssim) << "," << cell(o.lpips) << "\n";
    std::optional<double> best[3];
    for (const auto& meth : c.Methods()) {
      const auto& per_scene = c.baselines.at(meth);
      auto it = per_scene.find(scene);
      if (it == per_scene.end()) continue;
      const EvalSummary& b = it->second;
      s << scene << "," << meth << "," << cell(b.psnr) << "," << cell(b.ssim) << "," << cell(b.lpips) << "\n";
      const Metric ms[3] = {Metric::kPsnr, Metric::kSsim, Metric::kLpips};
      for (int k = 0; k < 3; ++k) {
        const auto v = Get(b, ms[k]);
        if (v && (!best[k] || Better(*v, *best[k], ms[k]))) best[k] = v;
      }
    }
    s << scene << ",best_baseline," << cell(best[0]) << "," << cell(best[1]) << "," << cell(best[2]) << "\n";
  }
  return s.str();
}

BarChart ComparisonBarChart(const Comparison& c, Metric m) {
  BarChart chart;
  chart.title = std::string("Per-scene ") + MetricName(m) + ": ours vs official baselines";
  chart.y_label = std::string(MetricName(m)) + (m == Metric::kPsnr ? " (dB)" : "");
  chart.groups = c.Scenes();
  chart.series.push_back("ours");
  std::vector<double> ours;
  for (const auto& scene : chart.groups) ours.push_back(Get(c.ours.at(scene), m).value_or(kNaN));
  chart.values.push_back(ours);
  for (const auto& meth : c.Methods()) {
    chart.series.push_back(meth);
    std::vector<double> row;
    const auto& per_scene = c.baselines.at(meth);
    for (const auto& scene : chart.groups) {
      auto it = per_scene.find(scene);
      row.push_back(it == per_scene.end() ? kNaN : Get(it->second, m).value_or(kNaN));
    }
    chart.values.push_back(row);
  }
  return chart;
}

}  // namespace smokegs::eval
