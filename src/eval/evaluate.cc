#include "smokegs/eval/evaluate.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "smokegs/eval/lpips.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/view_names.h"

namespace smokegs::eval {

void EvalOptions::Check() const { SsimOptions::FromName(ssim_window).Check(); }

std::vector<ViewPair> MatchViews(const std::filesystem::path& prediction_dir,
                                 const std::filesystem::path& reference_dir, const EvalOptions& options,
                                 std::vector<std::string>* notes) {
  const auto preds = IndexImagesByViewKey(prediction_dir);
  const auto refs = IndexImagesByViewKey(reference_dir);
  if (refs.empty()) throw FileError(reference_dir, "no reference images (jpg/png/tif/bmp)");
  if (preds.empty()) throw FileError(prediction_dir, "no predicted images (jpg/png/tif/bmp)");
  std::vector<ViewPair> pairs;
  std::vector<std::string> missing;
  for (const auto& [key, ref] : refs) {
    auto it = preds.find(key);
    if (it == preds.end()) {
      missing.push_back(ref.filename().string());
      continue;
    }
    pairs.push_back({ref.filename().string(), it->second, ref});
  }
  if (pairs.empty()) {
    if (options.match_by_order && preds.size() == refs.size()) {
      const auto pred_files = ListImageFiles(prediction_dir);
      const auto ref_files = ListImageFiles(reference_dir);
      for (size_t i = 0; i < ref_files.size(); ++i) {
        pairs.push_back({ref_files[i].filename().string(), pred_files[i], ref_files[i]});
      }
      if (notes)
        notes->push_back("no view names matched; paired " + std::to_string(pairs.size()) + " files by sorted order");
      return pairs;
    }
    throw FileError(prediction_dir, "no image matches a reference in " + reference_dir.string() + " by name (e.g. " +
                                        refs.begin()->second.filename().string() + " vs " +
                                        preds.begin()->second.filename().string() +
                                        "); --Eval.match_by_order 1 pairs equally long sorted lists");
  }
  if (!missing.empty()) {
    if (!options.allow_missing) {
      throw FileError(prediction_dir, "has no prediction for " + std::to_string(missing.size()) +
                                          " reference view(s), e.g. " + missing.front() +
                                          " (--Eval.allow_missing 1 evaluates the rest)");
    }
    if (notes)
      notes->push_back(std::to_string(missing.size()) + " reference view(s) without a prediction skipped, e.g. " +
                       missing.front());
  }
  const size_t unused = preds.size() - pairs.size();
  if (unused > 0 && notes)
    notes->push_back(std::to_string(unused) + " predicted image(s) match no reference and were ignored");
  return pairs;
}

ViewMetrics EvaluatePair(const std::string& name, const RgbImage& prediction, const RgbImage& reference,
                         const SsimOptions& ssim, LpipsModel* lpips) {
  CheckSameSize(prediction, reference, name);
  ViewMetrics m;
  m.name = name;
  m.psnr = Psnr(prediction, reference);
  m.psnr_8bit = Psnr8Bit(prediction, reference);
  m.ssim = Ssim(prediction, reference, ssim);
  if (lpips) m.lpips = lpips->Distance(prediction, reference);
  return m;
}

void FinalizeMeans(EvalResult* r) {
  const double n = double(r->views.size());
  r->psnr = r->psnr_8bit = r->ssim = 0;
  double lp = 0;
  bool have_lpips = !r->views.empty();
  for (const ViewMetrics& v : r->views) {
    r->psnr += v.psnr / n;
    r->psnr_8bit += v.psnr_8bit / n;
    r->ssim += v.ssim / n;
    if (v.lpips)
      lp += *v.lpips / n;
    else
      have_lpips = false;
  }
  r->lpips = have_lpips ? std::optional<double>(lp) : std::nullopt;
}

EvalResult EvaluateFolders(const std::filesystem::path& prediction_dir, const std::filesystem::path& reference_dir,
                           const EvalOptions& options, LpipsModel* lpips, const PredictionTransform& transform) {
  options.Check();
  EvalResult result;
  const SsimOptions ssim = SsimOptions::FromName(options.ssim_window);
  result.ssim_description = ssim.Describe();
  result.ssim_convention = SsimOptions::CanonicalName(options.ssim_window);
  if (lpips) result.lpips_model = lpips->path().string();
  result.scene = options.scene_name;
  if (result.scene.empty()) {
    // RealX3D: <Scene>/test/ -> "Scene"; otherwise the folder's own name.
    std::filesystem::path ref = std::filesystem::absolute(reference_dir).lexically_normal();
    if (ref.filename().empty()) ref = ref.parent_path();
    const std::string leaf = ref.filename().string();
    result.scene = (leaf == "test" || leaf == "train" || leaf == "val") ? ref.parent_path().filename().string() : leaf;
  }
  const std::vector<ViewPair> pairs = MatchViews(prediction_dir, reference_dir, options, &result.notes);
  for (const ViewPair& p : pairs) {
    const RgbImage pred = ReadImage(p.prediction);
    const RgbImage ref = ReadImage(p.reference);
    if (pred.width != ref.width || pred.height != ref.height) {
      throw FileError(p.prediction, "is " + std::to_string(pred.width) + "x" + std::to_string(pred.height) +
                                        " but its reference " + p.reference.string() + " is " +
                                        std::to_string(ref.width) + "x" + std::to_string(ref.height));
    }
    result.views.push_back(EvaluatePair(p.name, transform ? transform(pred, ref) : pred, ref, ssim, lpips));
  }
  FinalizeMeans(&result);
  return result;
}

namespace {

nlohmann::json Num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
nlohmann::json Num(const std::optional<double>& v) { return v ? Num(*v) : nlohmann::json(nullptr); }

}  // namespace

nlohmann::json ResultsJson(const EvalResult& r) {
  nlohmann::json j;
  j["PSNR"] = Num(r.psnr);
  j["PSNR_8bit"] = Num(r.psnr_8bit);
  j["SSIM"] = Num(r.ssim);
  j["LPIPS"] = Num(r.lpips);
  j["num_views"] = r.views.size();
  j["ssim_window"] = r.ssim_description;
  j["ssim_convention"] = r.ssim_convention;
  j["lpips_model"] = r.lpips_model.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.lpips_model);
  if (!r.notes.empty()) j["notes"] = r.notes;
  return j;
}

nlohmann::json PerViewJson(const EvalResult& r) {
  nlohmann::json psnr = nlohmann::json::object(), psnr8 = nlohmann::json::object(), ssim = nlohmann::json::object(),
                 lpips = nlohmann::json::object();
  for (const ViewMetrics& v : r.views) {
    psnr[v.name] = Num(v.psnr);
    psnr8[v.name] = Num(v.psnr_8bit);
    ssim[v.name] = Num(v.ssim);
    lpips[v.name] = Num(v.lpips);
  }
  nlohmann::json j;
  j["PSNR"] = psnr;
  j["PSNR_8bit"] = psnr8;
  j["SSIM"] = ssim;
  j["LPIPS"] = r.lpips ? lpips : nlohmann::json(nullptr);
  return j;
}

nlohmann::json RealX3DEvalJson(const EvalResult& r, const std::string& split) {
  nlohmann::json j;
  j["scene"] = r.scene;
  j["split"] = split;
  j["num_views"] = r.views.size();
  j["PSNR"] = Num(r.psnr);
  j["SSIM"] = Num(r.ssim);
  j["LPIPS"] = Num(r.lpips);
  nlohmann::json per = nlohmann::json::object();
  for (const ViewMetrics& v : r.views)
    per[v.name] = {{"PSNR", Num(v.psnr)}, {"SSIM", Num(v.ssim)}, {"LPIPS", Num(v.lpips)}};
  j["per_view"] = per;
  return j;
}

void WriteEvalFiles(const EvalResult& result, const std::filesystem::path& dir) {
  EnsureDirectory(dir);
  WriteFileAtomic(dir / "results.json", ResultsJson(result).dump(2) + "\n");
  WriteFileAtomic(dir / "per_view.json", PerViewJson(result).dump(2) + "\n");
  WriteFileAtomic(dir / "eval_test.json", RealX3DEvalJson(result).dump(2) + "\n");
}

std::string FormatEvalTable(const EvalResult& r) {
  std::ostringstream out;
  size_t w = 4;
  for (const ViewMetrics& v : r.views) w = std::max(w, v.name.size());
  char line[512];
  auto fmt = [](double v, int prec) {
    char b[32];
    if (!std::isfinite(v)) return std::string("inf");
    std::snprintf(b, sizeof b, "%.*f", prec, v);
    return std::string(b);
  };
  auto lp = [&](const std::optional<double>& v) { return v ? fmt(*v, 4) : std::string("n/a"); };
  std::snprintf(line, sizeof line, "%-*s  %8s  %9s  %7s  %7s\n", int(w), "view", "PSNR", "PSNR(8b)", "SSIM", "LPIPS");
  out << line;
  for (const ViewMetrics& v : r.views) {
    std::snprintf(line, sizeof line, "%-*s  %8s  %9s  %7s  %7s\n", int(w), v.name.c_str(), fmt(v.psnr, 3).c_str(),
                  fmt(v.psnr_8bit, 3).c_str(), fmt(v.ssim, 4).c_str(), lp(v.lpips).c_str());
    out << line;
  }
  std::snprintf(line, sizeof line, "%-*s  %8s  %9s  %7s  %7s\n", int(w), "mean", fmt(r.psnr, 3).c_str(),
                fmt(r.psnr_8bit, 3).c_str(), fmt(r.ssim, 4).c_str(), lp(r.lpips).c_str());
  out << line;
  return out.str();
}

}  // namespace smokegs::eval
