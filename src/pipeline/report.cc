#include "smokegs/pipeline/report.h"

#include <algorithm>
#include <cmath>
#include <ctime>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "smokegs/eval/plots.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/view_names.h"

namespace smokegs::pipeline {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string Number(const json& v, int decimals) {
  if (!v.is_number()) return "–";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v.get<double>());
  return buf;
}

double NumberOr(const json& v, double fallback) { return v.is_number() ? v.get<double>() : fallback; }

std::string JpegDataUri(const cv::Mat& bgr, int quality = 88) {
  std::vector<uchar> bytes;
  cv::imencode(".jpg", bgr, bytes, {cv::IMWRITE_JPEG_QUALITY, quality});
  return "data:image/jpeg;base64," + Base64(std::string(bytes.begin(), bytes.end()));
}

std::string JpegDataUri(const RgbImage& image) {
  cv::Mat bgr;
  cv::Mat rgb8;
  ToMat(image).convertTo(rgb8, CV_8UC3, 255.0);
  cv::cvtColor(rgb8, bgr, cv::COLOR_RGB2BGR);
  return JpegDataUri(bgr);
}

// An image file read and shrunk to at most `max_width` (area filter), 8-bit BGR.
cv::Mat ReadShrunk(const fs::path& path, int max_width) {
  cv::Mat m = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (m.empty()) throw FileError(path, "cannot read the image for the report");
  if (m.cols > max_width) {
    cv::resize(m, m, cv::Size(max_width, std::max(1, m.rows * max_width / m.cols)), 0, 0, cv::INTER_AREA);
  }
  return m;
}

// Before/after sliders: the restored view over its smoky input, a range input moving the
// split. Plain HTML + a few lines of JS; "#slider=P" in the URL sets the split to P %.
const char* kSliderScript = R"JS(<script>
function smokegsSlide(range){range.parentElement.querySelector('.ba-before').style.width=range.value+'%';}
(function(){var m=/slider=(\d+)/.exec(location.hash);document.querySelectorAll('.ba-range').forEach(function(r){
if(m)r.value=m[1];smokegsSlide(r);r.addEventListener('input',function(){smokegsSlide(r);});});})();
</script>)JS";

std::string SlidersHtml(const fs::path& final_dir, const fs::path& smoky_dir) {
  const auto smoky = IndexImagesByViewKey(smoky_dir);
  std::ostringstream h;
  int shown = 0;
  for (const auto& [key, restored] : IndexImagesByViewKey(final_dir)) {
    const auto it = smoky.find(key);
    if (it == smoky.end() || shown >= 4) continue;
    const cv::Mat after = ReadShrunk(restored, 640);
    cv::Mat before = ReadShrunk(it->second, 640);
    if (before.size() != after.size()) cv::resize(before, before, after.size(), 0, 0, cv::INTER_AREA);
    if (shown++ == 0)
      h << "<h2>Before / after</h2><p class=\"note\">smoky input (left of the handle) and restored view; drag the "
           "slider</p>";
    h << "<h3>" << eval::XmlEscape(key) << "</h3><div class=\"ba\" style=\"width:" << after.cols
      << "px\"><div class=\"ba-pair\"><img alt=\"restored\" src=\"" << JpegDataUri(after)
      << "\"><div class=\"ba-before\"><img alt=\"smoky\" style=\"width:" << after.cols << "px\" src=\""
      << JpegDataUri(before)
      << "\"></div></div><input class=\"ba-range\" type=\"range\" min=\"0\" max=\"100\" value=\"50\" "
         "aria-label=\"before/after split\"></div>";
  }
  if (shown > 0) h << kSliderScript;
  return h.str();
}

// The fly-through's frames (at most 48, evenly picked, at most 960 px wide) played by a
// timer ("#still" in the URL keeps the first frame, for screenshots).
std::string FlythroughHtml(const fs::path& dir) {
  const std::vector<fs::path> frames = ListImageFiles(dir / "frames");
  if (frames.empty()) return "";
  const size_t shown = std::min<size_t>(48, frames.size());
  std::ostringstream h;
  h << "<h2>Fly-through</h2><p class=\"note\">" << frames.size()
    << " frames along the capture (smoky input | restored); the full-resolution video is "
    << eval::XmlEscape((dir / "path.mp4").string())
    << "</p><img id=\"flythrough\" alt=\"fly-through\"><script>var smokegsFly=[";
  for (size_t k = 0; k < shown; ++k) {
    const size_t f = shown == 1 ? 0 : k * (frames.size() - 1) / (shown - 1);
    h << (k ? "," : "") << "\"" << JpegDataUri(ReadShrunk(frames[f], 960), 80) << "\"";
  }
  h << "];(function(){var i=0,img=document.getElementById('flythrough');img.src=smokegsFly[0];"
       "if(location.hash.indexOf('still')<0)setInterval(function(){i=(i+1)%smokegsFly.length;img.src=smokegsFly[i];},"
       "125);})();</script>";
  return h.str();
}

std::string HoldoutHtml(const fs::path& results_path) {
  const json r = ReadJsonFile(results_path);
  std::ostringstream h;
  h << "<h2>Hold-out check (no reference)</h2><p class=\"note\">" << eval::XmlEscape(r.value("note", ""))
    << "</p><table><tr><th>donor</th><th>smoky PSNR (dB)</th><th>held-out frames</th></tr>";
  for (const json& d : r.value("donors", json::array())) {
    h << "<tr><td>" << eval::XmlEscape(d.value("name", "")) << "</td><td>" << Number(d.value("smoky_psnr", json()), 2)
      << "</td><td>" << d.value("views", json::array()).size() << "</td></tr>";
  }
  h << "<tr class=\"best\"><td>mean</td><td>" << Number(r.value("smoky_psnr", json()), 2)
    << "</td><td></td></tr></table>";
  return h.str();
}

std::string SfmHtml(const fs::path& summary_path) {
  const json s = ReadJsonFile(summary_path);
  std::ostringstream h;
  h << "<h2>Structure from motion</h2><table><tr><th>registered frames</th><th>points</th><th>mean reprojection "
       "error (px)</th><th>camera model</th><th>matcher</th><th>COLMAP</th></tr><tr><td>"
    << s.value("images_registered", 0) << " of " << s.value("images_total", 0) << "</td><td>" << s.value("points3D", 0)
    << "</td><td>" << Number(s.value("mean_reprojection_error", json()), 3) << "</td><td>"
    << eval::XmlEscape(s.value("camera_model", "")) << "</td><td>" << eval::XmlEscape(s.value("matcher", ""))
    << "</td><td>" << eval::XmlEscape(s.value("colmap_version", "")) << "</td></tr></table>";
  const std::vector<std::string> left_out = s.value("unregistered", std::vector<std::string>{});
  if (!left_out.empty()) {
    h << "<p>Not registered, so not restored: ";
    for (size_t k = 0; k < left_out.size(); ++k) h << (k ? ", " : "") << eval::XmlEscape(left_out[k]);
    h << "</p>";
  }
  return h.str();
}

const char* kStyle =
    "<style>body{font-family:sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse;margin:1em 0}"
    "td,th{border:1px solid #ccc;padding:4px 10px;text-align:right}th{background:#f0f0f0}"
    "td:first-child,th:first-child{text-align:left}tr.best td{font-weight:bold}img{max-width:100%}"
    "h2{margin-top:1.6em}.note{color:#666}.ba{position:relative;display:block}.ba img{display:block;max-width:none}"
    ".ba-pair{position:relative}.ba-before{position:absolute;top:0;left:0;height:100%;overflow:hidden;border-right:2px "
    "solid #fff;pointer-events:none}"
    ".ba-range{display:block;width:100%;margin:4px 0 0}</style>";

std::string StageTableHtml(const json& stages) {
  std::ostringstream h;
  h << "<table><tr><th>stage</th><th>status</th><th>seconds</th><th>peak memory (MB)</th><th>what</th></tr>";
  double total = 0;
  for (const json& s : stages) {
    total += NumberOr(s.value("seconds", json()), 0);
    h << "<tr><td>" << eval::XmlEscape(s.value("stage", "")) << "</td><td>" << eval::XmlEscape(s.value("status", ""))
      << "</td><td>" << Number(s.value("seconds", json()), 1) << "</td><td>"
      << (s.contains("peak_rss_bytes") ? Number(json(s["peak_rss_bytes"].get<double>() / 1e6), 0) : "–") << "</td><td>"
      << eval::XmlEscape(s.value("summary", "")) << "</td></tr>";
  }
  h << "<tr><td>total</td><td></td><td>" << Number(json(total), 1) << "</td><td></td><td></td></tr></table>";
  return h.str();
}

}  // namespace

std::string Base64(const std::string& bytes) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const uint32_t v = (uint8_t(bytes[i]) << 16) | (uint8_t(bytes[i + 1]) << 8) | uint8_t(bytes[i + 2]);
    for (int k = 3; k >= 0; --k) out += table[(v >> (6 * k)) & 63];
  }
  if (i < bytes.size()) {
    uint32_t v = uint8_t(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= uint8_t(bytes[i + 1]) << 8;
    out += table[(v >> 18) & 63];
    out += table[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? table[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

const char* const kReferenceDiagnosticNote =
    "color_oracle (diagnostic) reads the clean references: the source render given each reference's own LAB "
    "statistics. It shows how much of the error is global colour; it is not a result.";

bool IsReferenceDiagnostic(const std::string& method) { return method == "color_oracle"; }

std::string MethodLabel(const std::string& method) {
  return IsReferenceDiagnostic(method) ? method + " (diagnostic)" : method;
}

namespace {
bool HasReferenceDiagnostic(const json& methods) {
  for (const json& m : methods) {
    if (IsReferenceDiagnostic(m.is_string() ? m.get<std::string>() : m.value("name", ""))) return true;
  }
  return false;
}
}  // namespace

json WriteEvalSummary(const fs::path& workspace, const std::vector<std::string>& methods,
                      const fs::path& holdout_results) {
  json summary = {{"methods", json::array()}};
  for (const std::string& m : methods) {
    const fs::path file = workspace / "eval" / m / "results.json";
    if (!fs::exists(file)) continue;
    const json r = json::parse(ReadFileToString(file));
    json row = {{"name", m},
                {"PSNR", r.value("PSNR", json())},
                {"SSIM", r.value("SSIM", json())},
                {"LPIPS", r.value("LPIPS", json())},
                {"num_views", r.value("num_views", 0)}};
    if (IsReferenceDiagnostic(m)) row["diagnostic"] = kReferenceDiagnosticNote;
    summary["methods"].push_back(row);
    if (r.contains("ssim_window") && !summary.contains("ssim_window")) {
      summary["ssim_window"] = r["ssim_window"];
      if (r.contains("ssim_convention")) summary["ssim_convention"] = r["ssim_convention"];
    }
  }
  // The method's headline: ours (final) against the plain 3DGS baseline.
  double ours = NAN, vanilla = NAN;
  for (const json& m : summary["methods"]) {
    if (m["name"] == "final") ours = NumberOr(m["PSNR"], NAN);
    if (m["name"] == "vanilla") vanilla = NumberOr(m["PSNR"], NAN);
  }
  if (std::isfinite(ours) && std::isfinite(vanilla)) summary["psnr_gain_over_vanilla"] = ours - vanilla;
  // The no-reference hold-out check (--Pipeline.holdout_every), when it ran.
  if (!holdout_results.empty()) summary["smoky_psnr"] = ReadJsonFile(holdout_results).value("smoky_psnr", json());
  WriteFileAtomic(workspace / "eval" / "summary.json", summary.dump(2) + "\n");
  WriteFileAtomic(workspace / "eval" / "summary.md", FormatSummaryTable(summary));
  return summary;
}

std::string FormatSummaryTable(const json& summary) {
  std::ostringstream s;
  s << "| method | PSNR | SSIM | LPIPS | views |\n|---|---:|---:|---:|---:|\n";
  for (const json& m : summary.value("methods", json::array())) {
    s << "| " << MethodLabel(m.value("name", "")) << " | " << Number(m.value("PSNR", json()), 2) << " | "
      << Number(m.value("SSIM", json()), 4) << " | " << Number(m.value("LPIPS", json()), 4) << " | "
      << m.value("num_views", 0) << " |\n";
  }
  if (summary.contains("psnr_gain_over_vanilla")) {
    s << "\nfinal - vanilla PSNR: " << Number(summary["psnr_gain_over_vanilla"], 2) << " dB\n";
  }
  if (summary.contains("smoky_psnr")) {
    s << "\nhold-out smoky_psnr (re-smoked donor renders vs held-out smoky frames, no reference): "
      << Number(summary["smoky_psnr"], 2) << " dB\n";
  }
  if (summary.contains("ssim_convention")) {
    s << "\nSSIM: " << summary["ssim_convention"].get<std::string>() << " convention ("
      << summary.value("ssim_window", "") << ")\n";
  }
  if (HasReferenceDiagnostic(summary.value("methods", json::array()))) s << "\n" << kReferenceDiagnosticNote << "\n";
  return s.str();
}

json CollectStageManifests(const fs::path& workspace) {
  std::vector<json> stages;
  if (!fs::exists(workspace)) return json::array();
  for (auto it = fs::recursive_directory_iterator(workspace); it != fs::recursive_directory_iterator(); ++it) {
    if (it->path().filename() != "manifest.json") continue;
    try {
      json m = json::parse(ReadFileToString(it->path()));
      if (m.is_object() && m.contains("stage")) stages.push_back(m);
    } catch (const json::exception&) {
    }
    if (it.depth() >= 2) it.disable_recursion_pending();
  }
  std::sort(stages.begin(), stages.end(),
            [](const json& a, const json& b) { return a.value("started", "") < b.value("started", ""); });
  return json(stages);
}

void WriteSceneReport(const fs::path& workspace, const std::string& scene_name,
                      const std::vector<std::pair<std::string, fs::path>>& panels, const fs::path& reference_dir,
                      const fs::path& html_path, const SceneReportMedia& media) {
  std::ostringstream h;
  h << "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>SmokeGS report: " << eval::XmlEscape(scene_name)
    << "</title>" << kStyle << "</head><body><h1>SmokeGS: " << eval::XmlEscape(scene_name) << "</h1>";
  h << "<p class=\"note\">workspace " << eval::XmlEscape(fs::absolute(workspace).string()) << "</p>";
  const fs::path summary_path = workspace / "eval" / "summary.json";
  if (fs::exists(summary_path)) {
    const json summary = json::parse(ReadFileToString(summary_path));
    h << "<h2>Test views</h2><table><tr><th>method</th><th>PSNR</th><th>SSIM</th><th>LPIPS</th><th>views</th></tr>";
    eval::BarChart chart;
    chart.title = scene_name + ": test PSNR";
    chart.y_label = "PSNR (dB)";
    chart.groups = {scene_name};
    for (const json& m : summary["methods"]) {
      h << "<tr" << (m["name"] == "final" ? " class=\"best\"" : "") << "><td>"
        << eval::XmlEscape(MethodLabel(m.value("name", ""))) << "</td><td>" << Number(m["PSNR"], 2) << "</td><td>"
        << Number(m["SSIM"], 4) << "</td><td>" << Number(m["LPIPS"], 4) << "</td><td>" << m.value("num_views", 0)
        << "</td></tr>";
      chart.series.push_back(MethodLabel(m.value("name", "")));
      chart.values.push_back({NumberOr(m["PSNR"], NAN)});
    }
    h << "</table>";
    if (HasReferenceDiagnostic(summary["methods"]))
      h << "<p class=\"note\">" << eval::XmlEscape(kReferenceDiagnosticNote) << "</p>";
    if (summary.contains("psnr_gain_over_vanilla")) {
      h << "<p>final − vanilla 3DGS: <b>" << Number(summary["psnr_gain_over_vanilla"], 2) << " dB</b></p>";
    }
    if (!chart.series.empty()) h << eval::BarChartSvg(chart, 900, 360);
  } else {
    h << "<p class=\"note\">No clean references: nothing evaluated.</p>";
  }
  // Comparison strips: a few views, the headline methods side by side.
  std::vector<std::pair<std::string, std::map<std::string, fs::path>>> indexed;
  for (const auto& [name, dir] : panels) {
    if (name.rfind("donor_", 0) == 0 && name != "donor_pool") continue;  // donors individually: table only
    if (IsReferenceDiagnostic(name)) continue;                           // diagnostics: table only
    if (fs::exists(dir)) indexed.push_back({name, IndexImagesByViewKey(dir)});
  }
  if (!reference_dir.empty() && fs::exists(reference_dir))
    indexed.push_back({"reference", IndexImagesByViewKey(reference_dir)});
  if (!indexed.empty()) {
    h << "<h2>Comparison strips</h2>";
    int shown = 0;
    for (const auto& [key, path] : indexed.front().second) {
      if (shown++ >= 4) break;
      std::vector<eval::StripPanel> strip;
      for (const auto& [name, files] : indexed) {
        const auto it = files.find(key);
        strip.push_back({name, it == files.end() ? RgbImage() : ReadImage(it->second)});
      }
      eval::StripOptions so;
      so.panel_height = 240;
      h << "<h3>" << eval::XmlEscape(key) << "</h3><img src=\"" << JpegDataUri(eval::ComposeStrip(strip, so)) << "\">";
    }
  }
  if (!media.sfm_summary.empty() && fs::exists(media.sfm_summary)) h << SfmHtml(media.sfm_summary);
  if (!media.holdout_results.empty() && fs::exists(media.holdout_results)) h << HoldoutHtml(media.holdout_results);
  const auto final_panel = std::find_if(panels.begin(), panels.end(), [](const auto& p) { return p.first == "final"; });
  if (!media.smoky_dir.empty() && final_panel != panels.end() && fs::exists(final_panel->second) &&
      fs::exists(media.smoky_dir)) {
    h << SlidersHtml(final_panel->second, media.smoky_dir);
  }
  if (!media.flythrough_dir.empty() && fs::exists(media.flythrough_dir)) h << FlythroughHtml(media.flythrough_dir);
  h << "<h2>Stages</h2>" << StageTableHtml(CollectStageManifests(workspace));
  h << "</body></html>\n";
  WriteFileAtomic(html_path, h.str());
}

json WriteBatchSummary(const std::vector<std::pair<std::string, fs::path>>& scene_workspaces,
                       const fs::path& output_dir) {
  EnsureDirectory(output_dir);
  std::vector<std::string> methods;
  std::map<std::string, std::map<std::string, json>> rows;  // scene -> method -> entry
  json missing = json::array();
  for (const auto& [scene, ws] : scene_workspaces) {
    const fs::path file = ws / "eval" / "summary.json";
    if (!fs::exists(file)) {
      missing.push_back(scene);
      continue;
    }
    const json summary = json::parse(ReadFileToString(file));
    for (const json& m : summary["methods"]) {
      const std::string name = m.value("name", "");
      if (std::find(methods.begin(), methods.end(), name) == methods.end()) methods.push_back(name);
      rows[scene][name] = m;
    }
  }
  json table = {{"methods", methods}, {"scenes", json::array()}, {"missing", missing}};
  std::ostringstream md, csv;
  md << "| scene |";
  csv << "scene";
  for (const std::string& m : methods) {
    md << " " << MethodLabel(m) << " PSNR | " << MethodLabel(m) << " SSIM |";
    csv << "," << m << "_PSNR," << m << "_SSIM";
  }
  md << "\n|---|";
  for (size_t i = 0; i < methods.size(); ++i) md << "---:|---:|";
  md << "\n";
  csv << "\n";
  std::map<std::string, std::pair<double, int>> psnr_sum, ssim_sum;
  eval::BarChart chart;
  chart.title = "test PSNR per scene";
  chart.y_label = "PSNR (dB)";
  for (const std::string& m : methods) chart.series.push_back(MethodLabel(m));
  chart.values.assign(methods.size(), {});
  for (const auto& [scene, by_method] : rows) {
    json entry = {{"scene", scene}};
    md << "| " << scene << " |";
    csv << scene;
    chart.groups.push_back(scene);
    for (size_t i = 0; i < methods.size(); ++i) {
      const auto it = by_method.find(methods[i]);
      const json p = it == by_method.end() ? json() : it->second.value("PSNR", json());
      const json s = it == by_method.end() ? json() : it->second.value("SSIM", json());
      entry[methods[i]] = {{"PSNR", p}, {"SSIM", s}};
      md << " " << Number(p, 2) << " | " << Number(s, 4) << " |";
      csv << "," << (p.is_number() ? Number(p, 4) : "") << "," << (s.is_number() ? Number(s, 5) : "");
      if (p.is_number()) psnr_sum[methods[i]].first += p.get<double>(), psnr_sum[methods[i]].second++;
      if (s.is_number()) ssim_sum[methods[i]].first += s.get<double>(), ssim_sum[methods[i]].second++;
      chart.values[i].push_back(NumberOr(p, NAN));
    }
    md << "\n";
    csv << "\n";
    table["scenes"].push_back(entry);
  }
  json mean = {{"scene", "mean"}};
  md << "| **mean** |";
  csv << "mean";
  for (const std::string& m : methods) {
    const auto [ps, pn] = psnr_sum[m];
    const auto [ss, sn] = ssim_sum[m];
    const json p = pn ? json(ps / pn) : json();
    const json s = sn ? json(ss / sn) : json();
    mean[m] = {{"PSNR", p}, {"SSIM", s}};
    md << " " << Number(p, 2) << " | " << Number(s, 4) << " |";
    csv << "," << (pn ? Number(p, 4) : "") << "," << (sn ? Number(s, 5) : "");
  }
  md << "\n";
  csv << "\n";
  table["mean"] = mean;
  if (!missing.empty()) md << "\nnot evaluated (no eval/summary.json): " << missing.dump() << "\n";
  WriteFileAtomic(output_dir / "summary.json", table.dump(2) + "\n");
  if (HasReferenceDiagnostic(json(methods))) md << "\n" << kReferenceDiagnosticNote << "\n";
  WriteFileAtomic(output_dir / "summary.md", md.str());
  WriteFileAtomic(output_dir / "summary.csv", csv.str());
  if (!chart.groups.empty() && !methods.empty()) {
    eval::WriteBarChart(chart, output_dir / "psnr_per_scene.svg", output_dir / "psnr_per_scene.png");
  }
  std::ostringstream h;
  h << "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>SmokeGS batch report</title>" << kStyle
    << "</head><body><h1>SmokeGS batch: " << rows.size() << " scenes</h1><table><tr><th>scene</th>";
  for (const std::string& m : methods) h << "<th>" << eval::XmlEscape(MethodLabel(m)) << " PSNR</th><th>SSIM</th>";
  h << "</tr>";
  for (const json& e : table["scenes"]) {
    const std::string scene = e["scene"];
    h << "<tr><td>" << eval::XmlEscape(scene) << "</td>";
    for (const std::string& m : methods)
      h << "<td>" << Number(e[m]["PSNR"], 2) << "</td><td>" << Number(e[m]["SSIM"], 4) << "</td>";
    h << "</tr>";
  }
  h << "<tr class=\"best\"><td>mean</td>";
  for (const std::string& m : methods)
    h << "<td>" << Number(mean[m]["PSNR"], 2) << "</td><td>" << Number(mean[m]["SSIM"], 4) << "</td>";
  h << "</tr></table>";
  if (HasReferenceDiagnostic(json(methods)))
    h << "<p class=\"note\">" << eval::XmlEscape(kReferenceDiagnosticNote) << "</p>";
  if (!chart.groups.empty() && !methods.empty()) h << eval::BarChartSvg(chart, 960, 400);
  for (const auto& [scene, ws] : scene_workspaces) {
    const fs::path report = ws / "report" / "report.html";
    if (fs::exists(report)) {
      h << "<p><a href=\"" << eval::XmlEscape(fs::relative(report, output_dir).string()) << "\">"
        << eval::XmlEscape(scene) << " report</a></p>";
    }
  }
  h << "</body></html>\n";
  WriteFileAtomic(output_dir / "report.html", h.str());
  return table;
}

}  // namespace smokegs::pipeline
