// smokegs medium_info: the fitted 3D smoke medium of a --Train.branch medium model
// (MODEL/medium.bin): its box, airlight, density statistics and each view's exposure and
// mean optical depth.
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "../command.h"
#include "smokegs/io/error.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/options.h"
#include "smokegs/splat/medium.h"
#include "smokegs/splat/train_run.h"

namespace smokegs {
namespace {

int RunMediumInfo(int argc, char** argv) {
  std::string model_path;
  bool per_view = false;
  OptionManager options("medium_info",
                        "Print the fitted smoke medium of a --Train.branch medium model: airlight, density (sigma, "
                        "1 / scene units) statistics, the box, and the views' exposure and mean optical depth.");
  options.AddRequired("model_path", &model_path, "model folder with medium.bin, or the medium.bin file");
  options.AddDefault("MediumInfo.per_view", &per_view, "print every training view's line");
  std::string render_path, reference_path;
  options.AddDefault("MediumInfo.render_path", &render_path,
                     "with reference_path: a `render` output of this model (its transmission/ maps) ...");
  options.AddDefault("MediumInfo.reference_path", &reference_path,
                     "... compared with these transmission maps (same stems; e.g. SCENE/transmission/train of a "
                     "synthetic scene)");
  std::string extinction_path;
  options.AddDefault("MediumInfo.extinction_path", &extinction_path,
                     "a synthetic scene (or its scene.json): compare the density with its true extinction "
                     "(smoke/extinction.tiff, the mean over the train captures)");
  if (HandleHelp(options, argc, argv)) return 0;

  std::filesystem::path path(model_path);
  if (std::filesystem::is_directory(path)) path /= splat::kMediumFileName;
  const splat::MediumFile m = splat::ReadMediumFile(path);
  const splat::MediumGrid& g = m.grid;
  const splat::MediumStats s = splat::ComputeMediumStats(g);
  std::printf("Medium:             %s\n", path.c_str());
  std::printf("Grid:               %d^3 nodes\n", g.size);
  std::printf("Box:                origin (%.4f, %.4f, %.4f), size (%.4f, %.4f, %.4f)\n", g.origin[0], g.origin[1],
              g.origin[2], g.extent[0], g.extent[1], g.extent[2]);
  std::printf("Airlight:           %.4f %.4f %.4f\n", g.airlight[0], g.airlight[1], g.airlight[2]);
  // A model fitted in radiance (--Medium.linearize g) has a radiance airlight; show it encoded too.
  const std::filesystem::path model_dir = path.parent_path();
  if (std::filesystem::exists(model_dir / "options.json")) {
    const float g_lin = splat::MediumCompositeOptions(model_dir).linearize;
    if (g_lin != 1.f) {
      std::printf("Airlight (encoded): %.4f %.4f %.4f (the fit is in radiance, linearize %.2f)\n",
                  std::pow(g.airlight[0], 1 / g_lin), std::pow(g.airlight[1], 1 / g_lin),
                  std::pow(g.airlight[2], 1 / g_lin), g_lin);
    }
  }
  if (!g.airlight_field.empty()) {
    const splat::AirlightFieldStats f = splat::ComputeAirlightFieldStats(g);
    std::printf("Airlight field:     %d^3 nodes, multipliers R %.3f-%.3f, G %.3f-%.3f, B %.3f-%.3f\n",
                g.airlight_field_size, f.min[0], f.max[0], f.min[1], f.max[1], f.min[2], f.max[2]);
    std::printf("Airlight by height: ");
    for (double x : f.layer_mean) std::printf(" %.3f", x);
    std::printf("  (mean multiplier per node layer, world z upward)\n");
  }
  std::printf("Sigma:              mean %.5f, median %.5f, p95 %.5f, min %.5f, max %.5f\n", s.mean_sigma, s.p50_sigma,
              s.p95_sigma, s.min_sigma, s.max_sigma);
  std::printf("Box optical depth:  %.4f (mean sigma x the box diagonal)\n", s.box_optical_depth);
  double od = 0, exposure = 0, lo = INFINITY, hi = -INFINITY;
  for (const splat::MediumView& v : m.views) {
    od += v.mean_optical_depth;
    exposure += std::exp(v.log_exposure);
    lo = std::min(lo, double(std::exp(v.log_exposure)));
    hi = std::max(hi, double(std::exp(v.log_exposure)));
  }
  const double n = std::max<double>(m.views.size(), 1);
  std::printf("Views:              %zu\n", m.views.size());
  std::printf("Mean optical depth: %.4f (mean transmission ~ %.3f), over the views' last training steps\n", od / n,
              std::exp(-od / n));
  std::printf("Exposure:           mean %.4f, min %.4f, max %.4f\n", exposure / n, m.views.empty() ? 0.0 : lo,
              m.views.empty() ? 0.0 : hi);
  if (per_view) {
    for (size_t i = 0; i < m.views.size(); ++i) {
      const splat::MediumView& v = m.views[i];
      double drift = 0;
      for (float d : v.drift) drift += double(d) * d;
      std::printf("  %-28s exposure %.4f  optical depth %.4f  drift rms %.4f\n", m.view_names[i].c_str(),
                  std::exp(v.log_exposure), v.mean_optical_depth,
                  v.drift.empty() ? 0.0 : std::sqrt(drift / double(v.drift.size())));
    }
  }
  if (!render_path.empty() || !reference_path.empty()) {
    if (render_path.empty() || reference_path.empty()) {
      throw Error("--MediumInfo.render_path and --MediumInfo.reference_path go together");
    }
    const splat::TransmissionAgreement t =
        splat::CompareTransmissionMaps(std::filesystem::path(render_path) / layout::kTransmission, reference_path);
    std::printf(
        "Transmission vs reference: %zu views, correlation %.4f, mean |T - T_ref| %.4f (mean T %.4f, "
        "reference %.4f)\n",
        t.views, t.correlation, t.mean_abs_error, t.mean_fitted, t.mean_reference);
  }
  if (!extinction_path.empty()) {
    const splat::DensityAgreement d = splat::CompareMediumDensity(g, splat::ReadSceneExtinction(extinction_path));
    std::printf(
        "Density vs reference: %zu nodes, correlation %.4f, of log sigma %.4f, height profile %.4f (%d layers); "
        "mean sigma %.5f, reference %.5f\n",
        d.nodes, d.correlation, d.log_correlation, d.profile_correlation, d.profile_layers, d.mean_fitted,
        d.mean_reference);
  }
  return 0;
}

}  // namespace
SMOKEGS_REGISTER_COMMAND("medium_info", "the fitted smoke medium of a --Train.branch medium model", RunMediumInfo);
}  // namespace smokegs
