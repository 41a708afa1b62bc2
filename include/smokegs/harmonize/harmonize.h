// Post-render appearance harmonization (the method's last stage):
//   1. reference = geometric mean exp(mean_k log(max(I_k, eps))) over K renders (the
//      sharp source render plus the donors' renders of the same view);
//   2. Reinhard transfer in CIE-LAB: per channel z' = s_ref/s_src (z - m_src) + m_ref,
//      means and population standard deviations over the whole image; back to sRGB,
//      clipped to [0,1]; optional blend with the source and an a/b-only mode;
//      optionally (darkest_lightness, beyond the paper, which takes every channel from
//      the reference; the default until 2026-12-20) L*'s mean and std come from the
//      darkest of the K renders: where smoke left in a donor and the pseudo-clean gamma
//      only add light, each render's L* error is one-sided (+0.83 dB over 10 scenes with
//      the paper's DCP; with the haze-line airlight the mean wins by 0.86 dB, README);
//      optionally (min_donor_contrast > 0, not the paper's recipe) donors whose L*
//      contrast is well below the source's are left out of a view's reference: a veil
//      (I = J t + A (1 - t)) scales contrast by t, so such a donor still carries smoke;
//   3. a light Gaussian blur (sigma 0.35 px) against residual splatting artefacts;
//   4. JPEG quality 95, 4:2:0, baseline (or lossless PNG).
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "smokegs/harmonize/lab.h"
#include "smokegs/io/enum_table.h"
#include "smokegs/io/geometric_mean.h"  // GeometricMean, the reference
#include "smokegs/io/image.h"

namespace smokegs::harmonize {

// ---------------------------------------------------------------------------
// Building blocks
// ---------------------------------------------------------------------------

// Per-channel mean and population standard deviation (accumulated in double).
struct ChannelStats {
  std::array<double, 3> mean{0, 0, 0};
  std::array<double, 3> stddev{0, 0, 0};
};
ChannelStats ComputeChannelStats(const LabImage& image);

struct ReinhardOptions {
  double alpha = 1.0;    // output = alpha * transferred + (1 - alpha) * source, in LAB
  bool ab_only = false;  // transfer a and b only; keep the source's L
  // A source channel whose std is below this is only shifted (its scale is undefined).
  double min_stddev = 1e-6;
  void Check() const;
};

// The transfer in LAB (no clipping): source statistics are measured on `source`.
LabImage ReinhardTransferLab(const LabImage& source, const ChannelStats& reference_stats,
                             const ReinhardOptions& options = {});
// sRGB in, sRGB out (clipped to [0,1]).
RgbImage ReinhardTransfer(const RgbImage& source, const RgbImage& reference, const ReinhardOptions& options = {});

// Separable Gaussian blur, kernel radius ceil(truncate * sigma), edge pixels replicated
// (like PIL's GaussianBlur the method used). sigma <= 0 returns the input unchanged.
RgbImage GaussianBlur(const RgbImage& image, double sigma, double truncate = 4.0);

// ---------------------------------------------------------------------------
// The stage
// ---------------------------------------------------------------------------

enum class OutputFormat { kJpg, kPng };          // the harmonized views' files
const EnumTable<OutputFormat>& OutputFormats();  // "jpg", "png"

struct HarmonizeOptions {
  double epsilon = 1e-7;       // floor before the log of the geometric mean
  bool include_source = true;  // the source render is one of the K averaged renders
  double alpha = 1.0;
  bool ab_only = false;
  double min_stddev = 1e-6;
  // Leave a donor out of a view's reference when std(L*) of its render is below this
  // fraction of the source render's (0 = keep every donor, the paper's recipe).
  double min_donor_contrast = 0.0;
  // L*'s mean and std from the darkest averaged render instead of the reference (a/b
  // still from the reference). false (the default since 2026-12-20) = the paper's recipe:
  // with the haze-line airlight the renders are no longer all too bright, and the mean wins
  // (README, "The smoke's colour from haze lines").
  bool darkest_lightness = false;
  double blur_sigma = 0.35;  // 0 = off
  double blur_truncate = 4.0;
  OutputFormat format = OutputFormat::kJpg;
  int jpeg_quality = 95;
  int chroma_subsampling = 420;
  bool progressive = false;
  int png_bit_depth = 8;

  void Check() const;  // throws Error naming the option
  ReinhardOptions Reinhard() const;
  JpegOptions Jpeg() const;
};

// std(L*) of a donor render over std(L*) of the source render of the same view: the
// veil test behind min_donor_contrast (about t for a donor that still shows smoke of
// transmission t; about 1 for a clean one). Sizes must match.
double DonorContrastRatio(const RgbImage& source, const RgbImage& donor);

// Reference, transfer and blur for one view (no file I/O). Donor images must have the
// source's size. With no donors and include_source the reference is the source itself.
// `kept`, when given, receives per donor whether it entered the reference.
RgbImage HarmonizeView(const RgbImage& source, const std::vector<RgbImage>& donors, const HarmonizeOptions& options,
                       std::vector<bool>* kept = nullptr);

struct HarmonizedView {
  std::string name;  // output file name
  std::filesystem::path source_path;
  std::vector<std::filesystem::path> donor_paths;
};

struct HarmonizeSummary {
  std::vector<HarmonizedView> views;
  std::vector<std::string> notes;  // views skipped and why
};

// Output file name of a source render: its name with every image extension removed
// ("test_0031.JPG.png" -> "test_0031") plus ".jpg" / ".png".
std::string HarmonizedFileName(const std::string& source_name, OutputFormat format);

// Harmonizes every image in `source_dir` against the same-named views (matched with
// ViewKey, see smokegs/io/view_names.h) in each donor folder, writing to `output_dir`.
// A view missing from a donor folder is an error unless `allow_missing` (then that donor
// is left out for the view and a note is added). Refuses to write into an input folder.
HarmonizeSummary HarmonizeFolders(const std::filesystem::path& source_dir,
                                  const std::vector<std::filesystem::path>& donor_dirs,
                                  const std::filesystem::path& output_dir, const HarmonizeOptions& options,
                                  bool allow_missing = false);

}  // namespace smokegs::harmonize
