// smokegs harmonize: geometric-mean reference over the source + donor renders, LAB
// Reinhard transfer of the source, light blur, JPEG q95 4:2:0 (or PNG).
#include <iostream>

#include "../command.h"
#include "smokegs/harmonize/harmonize.h"
#include "smokegs/io/error.h"
#include "smokegs/io/options.h"

namespace smokegs {
namespace {

int RunHarmonize(int argc, char** argv) {
  std::string source_path, reference_paths, output_path;
  harmonize::HarmonizeOptions o;
  bool allow_missing = false;
  OptionManager options("harmonize",
                        "Harmonize sharp source renders against donor renders of the same views:\n"
                        "geometric-mean reference, CIE-LAB Reinhard transfer, Gaussian blur, JPEG.\n"
                        "Images are matched by view name (0031.JPG ~ test_0031.JPG.png ~ 31.png).");
  options.AddRequired("source_path", &source_path, "folder of the sharp source renders");
  options.AddDefault("reference_paths", &reference_paths,
                     "donor render folders, comma separated (may be empty with include_source)");
  options.AddRequired("output_path", &output_path, "output folder (must not be an input folder)");
  options.AddDefault("Harmonize.epsilon", &o.epsilon, "floor before the log of the geometric mean");
  options.AddDefault("Harmonize.include_source", &o.include_source,
                     "average the source render into the reference (the method's K = source + donors)");
  options.AddDefault("Harmonize.alpha", &o.alpha, "blend: alpha * transferred + (1 - alpha) * source, in LAB");
  options.AddDefault("Harmonize.ab_only", &o.ab_only, "transfer only a*/b*, keep the source's L*");
  options.AddDefault("Harmonize.min_donor_contrast", &o.min_donor_contrast,
                     "leave a donor out of a view's reference when its std(L*) is below this fraction\n"
                     "of the source render's: a donor that keeps the veil has less contrast (0 = keep\n"
                     "every donor, the paper's recipe)");
  options.AddDefault("Harmonize.darkest_lightness", &o.darkest_lightness,
                     "L* mean and std from the darkest of the averaged renders (for renders that all keep\n"
                     "some veil), a*/b* from the geometric mean; 0 = the paper's recipe (all from the mean)");
  options.AddDefault("Harmonize.min_stddev", &o.min_stddev,
                     "source channels flatter than this are only shifted, not scaled");
  options.AddDefault("Harmonize.blur_sigma", &o.blur_sigma, "Gaussian blur sigma in pixels (0 = off)");
  options.AddDefault("Harmonize.blur_truncate", &o.blur_truncate, "blur kernel radius = ceil(truncate * sigma)");
  options.AddDefault("Harmonize.format", &o.format, harmonize::OutputFormats(), "jpg or png");
  options.AddDefault("Harmonize.jpeg_quality", &o.jpeg_quality, "JPEG quality 1..100");
  options.AddDefault("Harmonize.chroma_subsampling", &o.chroma_subsampling, "JPEG chroma subsampling: 444, 422, 420");
  options.AddDefault("Harmonize.progressive", &o.progressive, "progressive JPEG (baseline by default)");
  options.AddDefault("Harmonize.png_bit_depth", &o.png_bit_depth, "PNG bit depth: 8 or 16");
  options.AddDefault("Harmonize.allow_missing", &allow_missing,
                     "a view missing from a donor folder leaves that donor out instead of failing");
  if (HandleHelp(options, argc, argv)) return 0;
  o.Check();

  std::vector<std::filesystem::path> donors;
  for (const std::string& p : SplitList(reference_paths)) donors.emplace_back(p);
  const harmonize::HarmonizeSummary summary =
      harmonize::HarmonizeFolders(source_path, donors, output_path, o, allow_missing);
  for (const std::string& note : summary.notes) std::cout << "note: " << note << "\n";
  std::cout << "harmonized " << summary.views.size() << " view(s) against "
            << donors.size() + (o.include_source ? 1 : 0) << " render(s) each -> " << output_path << "\n";
  return 0;
}

SMOKEGS_REGISTER_COMMAND("harmonize", "LAB Reinhard harmonization of source renders against donor renders",
                         RunHarmonize);

}  // namespace
}  // namespace smokegs
