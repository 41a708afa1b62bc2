#include "smokegs/pipeline/holdout.h"

#include <limits>
#include <map>
#include <set>

#include "smokegs/eval/metrics.h"
#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/image.h"
#include "smokegs/io/layout.h"
#include "smokegs/io/scene.h"
#include "smokegs/io/view_names.h"
#include "smokegs/splat/medium.h"
#include "smokegs/splat/train_smoke.h"

namespace smokegs::pipeline {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path Find(const std::map<std::string, fs::path>& index, const std::string& view, const fs::path& dir) {
  const auto it = index.find(ViewKey(view));
  if (it == index.end()) throw FileError(dir, "no image for view " + view);
  return it->second;
}

json EvaluateDonor(const HoldoutDonor& donor, const std::map<std::string, View>& cameras,
                   const std::map<std::string, fs::path>& smoky, const fs::path& smoky_dir, const fs::path& out_dir) {
  const fs::path options_path = donor.model_dir / "options.json";
  const json options = ReadJsonFile(options_path);
  // A medium model predicts the held-out frame's smoke itself: its render of the frame's
  // camera (smoky/) is the re-smoked frame (the 3D medium, no drift, exposure 1).
  const bool medium = fs::exists(donor.model_dir / splat::kMediumFileName);
  if (!medium && !options.contains("smoke")) {
    throw FileError(options_path, "has no learned smoke (not a smoke-aware donor)");
  }
  // Held out: the trainer's test views that are training cameras (a scene's own test
  // views are test views too, but have no smoky frame).
  std::vector<std::string> held_out;
  for (const json& name : options.value("test_view_names", json::array())) {
    if (cameras.count(name.get<std::string>())) held_out.push_back(name.get<std::string>());
  }
  if (held_out.empty()) throw FileError(options_path, "holds no training frame out (--Train.test_every)");
  const auto rgb_index = IndexImagesByViewKey(donor.render_dir / layout::kRgb);
  const splat::SmokeOptions smoke_options;
  EnsureDirectory(out_dir);
  json views = json::array();
  double sum = 0;
  for (const std::string& name : held_out) {
    if (medium) {
      const fs::path file = layout::SmokyFile(donor.render_dir, fs::path(name).stem().string());
      if (!fs::exists(file)) throw FileError(file, "missing: the medium model's re-smoked render of " + name);
      const RgbImage resmoked = ReadImage(file);
      const RgbImage real = ReadImage(Find(smoky, name, smoky_dir));
      if (real.width != resmoked.width || real.height != resmoked.height) {
        throw FileError(file, "does not match the smoky frame's size");
      }
      WritePng(out_dir / (fs::path(name).stem().string() + ".png"), resmoked);
      const double psnr = eval::Psnr(resmoked, real);
      sum += psnr;
      views.push_back({{"name", name}, {"nearest_train_view", "(3D medium)"}, {"smoky_psnr", psnr}});
      continue;
    }
    const Eigen::Vector3d centre = cameras.at(name).Center();
    const json* nearest = nullptr;
    double best = std::numeric_limits<double>::infinity();
    for (const json& s : options["smoke"]) {
      const auto it = cameras.find(s.value("name", ""));
      if (it == cameras.end()) continue;
      const double d = (it->second.Center() - centre).squaredNorm();
      if (d < best) best = d, nearest = &s;
    }
    if (!nearest) throw FileError(options_path, "no training view with learned smoke among the cameras");
    splat::SmokeViewParams p;
    p.beta = nearest->value("beta", p.beta);
    p.offset = nearest->value("offset", p.offset);
    for (int c = 0; c < 3; ++c) p.airlight[c] = (*nearest)["airlight"][c].get<float>();
    const RgbImage clean = ReadImage(Find(rgb_index, name, donor.render_dir / layout::kRgb));
    const FloatImage depth = ReadFloatTiff(layout::DepthFile(donor.render_dir, fs::path(name).stem().string()));
    const RgbImage real = ReadImage(Find(smoky, name, smoky_dir));
    if (real.width != clean.width || real.height != clean.height || depth.width != clean.width) {
      throw FileError(donor.render_dir, "render of " + name + " does not match the smoky frame's size");
    }
    RgbImage resmoked(clean.width, clean.height);
    std::vector<float> transmission(clean.num_pixels());
    splat::SmokeCompositeForward(clean.data.data(), depth.data.data(), clean.width, clean.height, p,
                                 smoke_options.min_transmission, resmoked.data.data(), transmission.data());
    WritePng(out_dir / (fs::path(name).stem().string() + ".png"), resmoked);
    const double psnr = eval::Psnr(resmoked, real);
    sum += psnr;
    views.push_back({{"name", name}, {"nearest_train_view", nearest->value("name", "")}, {"smoky_psnr", psnr}});
  }
  return {{"name", donor.name}, {"smoky_psnr", sum / double(held_out.size())}, {"views", views}};
}

}  // namespace

json EvaluateHoldout(const std::vector<HoldoutDonor>& donors, const fs::path& cameras_path,
                     const std::string& camera_split, const fs::path& smoky_dir, const fs::path& output_dir) {
  if (donors.empty()) throw Error("--Pipeline.holdout_every needs at least one donor (their learned smoke)");
  std::map<std::string, View> cameras;
  for (const View& v : LoadCameraSet(cameras_path, camera_split)) cameras[v.name] = v;
  const auto smoky = IndexImagesByViewKey(smoky_dir);
  json result = {{"donors", json::array()}};
  double sum = 0;
  for (const HoldoutDonor& d : donors) {
    json row = EvaluateDonor(d, cameras, smoky, smoky_dir, output_dir / d.name);
    sum += row["smoky_psnr"].get<double>();
    result["donors"].push_back(std::move(row));
  }
  result["smoky_psnr"] = sum / double(donors.size());
  result["note"] =
      "held-out smoky frames vs donors' clean renders re-smoked with the nearest training frame's learned smoke; "
      "no clean reference read";
  WriteFileAtomic(output_dir / "results.json", result.dump(2) + "\n");
  return result;
}

}  // namespace smokegs::pipeline
