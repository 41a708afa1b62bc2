#include "smokegs/harmonize/harmonize.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include <opencv2/imgproc.hpp>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "smokegs/io/view_names.h"

namespace smokegs::harmonize {

ChannelStats ComputeChannelStats(const LabImage& image) {
  ChannelStats stats;
  const size_t n = image.num_pixels();
  if (n == 0) throw Error("ComputeChannelStats: empty image");
  // Two passes (mean, then squared deviations) in double: exact enough for the
  // 1e-4 guarantees even on megapixel images, where E[x^2] - E[x]^2 would cancel.
  std::array<double, 3> sum{0, 0, 0};
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) sum[c] += image.data[3 * i + c];
  }
  for (int c = 0; c < 3; ++c) stats.mean[c] = sum[c] / double(n);
  std::array<double, 3> sq{0, 0, 0};
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      const double d = image.data[3 * i + c] - stats.mean[c];
      sq[c] += d * d;
    }
  }
  for (int c = 0; c < 3; ++c) stats.stddev[c] = std::sqrt(sq[c] / double(n));
  return stats;
}

void ReinhardOptions::Check() const {
  if (!(alpha >= 0.0 && alpha <= 1.0)) throw Error("--Harmonize.alpha must be in [0,1]");
  if (!(min_stddev >= 0.0)) throw Error("--Harmonize.min_stddev must be >= 0");
}

LabImage ReinhardTransferLab(const LabImage& source, const ChannelStats& reference_stats,
                             const ReinhardOptions& options) {
  options.Check();
  const ChannelStats src = ComputeChannelStats(source);
  // z' = scale * z + offset per channel, then blended with z.
  float scale[3], offset[3];
  for (int c = 0; c < 3; ++c) {
    const bool transfer = !(options.ab_only && c == 0);
    double s = 1.0, o = 0.0;
    if (transfer) {
      s = src.stddev[c] > options.min_stddev ? reference_stats.stddev[c] / src.stddev[c] : 1.0;
      o = reference_stats.mean[c] - s * src.mean[c];
    }
    // Blend folded into the affine map: alpha (s z + o) + (1 - alpha) z.
    scale[c] = static_cast<float>(options.alpha * s + (1.0 - options.alpha));
    offset[c] = static_cast<float>(options.alpha * o);
  }
  LabImage out(source.width, source.height);
  const size_t n = source.num_pixels();
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) out.data[3 * i + c] = scale[c] * source.data[3 * i + c] + offset[c];
  }
  return out;
}

RgbImage ReinhardTransfer(const RgbImage& source, const RgbImage& reference, const ReinhardOptions& options) {
  const LabImage src_lab = RgbToLab(source);
  const ChannelStats ref_stats = ComputeChannelStats(RgbToLab(reference));
  return LabToRgb(ReinhardTransferLab(src_lab, ref_stats, options), /*clip=*/true);
}

RgbImage GaussianBlur(const RgbImage& image, double sigma, double truncate) {
  if (!(sigma > 0.0)) return image;
  if (!(truncate > 0.0)) throw Error("GaussianBlur: truncate must be > 0");
  const int radius = std::max(1, static_cast<int>(std::ceil(truncate * sigma)));
  const cv::Mat kernel = cv::getGaussianKernel(2 * radius + 1, sigma, CV_32F);
  cv::Mat out;
  cv::sepFilter2D(ToMat(image), out, CV_32F, kernel, kernel, cv::Point(-1, -1), 0.0, cv::BORDER_REPLICATE);
  return RgbFromMat(out);
}

void HarmonizeOptions::Check() const {
  if (!(epsilon > 0.0)) throw Error("--Harmonize.epsilon must be > 0");
  if (!(min_donor_contrast >= 0.0 && min_donor_contrast <= 1.0)) {
    throw Error("--Harmonize.min_donor_contrast must be in [0,1] (0 = keep every donor)");
  }
  if (!(blur_sigma >= 0.0)) throw Error("--Harmonize.blur_sigma must be >= 0 (0 = off)");
  if (!(blur_truncate > 0.0)) throw Error("--Harmonize.blur_truncate must be > 0");
  if (jpeg_quality < 1 || jpeg_quality > 100) throw Error("--Harmonize.jpeg_quality must be 1..100");
  if (chroma_subsampling != 444 && chroma_subsampling != 422 && chroma_subsampling != 420) {
    throw Error("--Harmonize.chroma_subsampling must be 444, 422 or 420");
  }
  if (png_bit_depth != 8 && png_bit_depth != 16) throw Error("--Harmonize.png_bit_depth must be 8 or 16");
  Reinhard().Check();
}

ReinhardOptions HarmonizeOptions::Reinhard() const {
  ReinhardOptions r;
  r.alpha = alpha;
  r.ab_only = ab_only;
  r.min_stddev = min_stddev;
  return r;
}

JpegOptions HarmonizeOptions::Jpeg() const {
  JpegOptions j;
  j.quality = jpeg_quality;
  j.chroma_subsampling = chroma_subsampling;
  j.progressive = progressive;
  return j;
}

namespace {

void CheckSameSize(const RgbImage& source, const RgbImage& donor) {
  if (donor.width != source.width || donor.height != source.height) {
    throw Error("donor render is " + std::to_string(donor.width) + "x" + std::to_string(donor.height) +
                " but the source is " + std::to_string(source.width) + "x" + std::to_string(source.height));
  }
}

double LightnessContrastRatio(const ChannelStats& source, const ChannelStats& donor) {
  return source.stddev[0] > 0.0 ? donor.stddev[0] / source.stddev[0] : 1.0;
}

}  // namespace

double DonorContrastRatio(const RgbImage& source, const RgbImage& donor) {
  CheckSameSize(source, donor);
  return LightnessContrastRatio(ComputeChannelStats(RgbToLab(source)), ComputeChannelStats(RgbToLab(donor)));
}

RgbImage HarmonizeView(const RgbImage& source, const std::vector<RgbImage>& donors, const HarmonizeOptions& options,
                       std::vector<bool>* kept) {
  options.Check();
  const LabImage source_lab = RgbToLab(source);
  const ChannelStats source_stats = ComputeChannelStats(source_lab);
  // Each render's LAB statistics once: the veil test and the darkest lightness read them.
  const bool need_stats = options.min_donor_contrast > 0.0 || options.darkest_lightness;
  std::vector<const RgbImage*> renders;
  std::vector<ChannelStats> render_stats;
  if (options.include_source) {
    renders.push_back(&source);
    render_stats.push_back(source_stats);
  }
  if (kept) kept->assign(donors.size(), true);
  for (size_t i = 0; i < donors.size(); ++i) {
    CheckSameSize(source, donors[i]);
    const ChannelStats stats = need_stats ? ComputeChannelStats(RgbToLab(donors[i])) : ChannelStats{};
    if (options.min_donor_contrast > 0.0 && LightnessContrastRatio(source_stats, stats) < options.min_donor_contrast) {
      if (kept) (*kept)[i] = false;
      continue;
    }
    renders.push_back(&donors[i]);
    render_stats.push_back(stats);
  }
  // Every donor veiled and the source not averaged in: fall back to the source alone
  // (an identity transfer) rather than to nothing.
  if (renders.empty() && !donors.empty()) {
    renders.push_back(&source);
    render_stats.push_back(source_stats);
  }
  if (renders.empty()) throw Error("harmonize: no donors and --Harmonize.include_source 0: nothing to average");
  const RgbImage reference = GeometricMean(renders, static_cast<float>(options.epsilon));
  ChannelStats reference_stats = ComputeChannelStats(RgbToLab(reference));
  if (options.darkest_lightness) {
    // Smoke and the pseudo-clean gamma only add light, so every render's error in L* is
    // one-sided: take L*'s mean and std from the darkest of the averaged renders.
    const ChannelStats& darkest =
        *std::min_element(render_stats.begin(), render_stats.end(),
                          [](const ChannelStats& a, const ChannelStats& b) { return a.mean[0] < b.mean[0]; });
    reference_stats.mean[0] = darkest.mean[0];
    reference_stats.stddev[0] = darkest.stddev[0];
  }
  const RgbImage transferred =
      LabToRgb(ReinhardTransferLab(source_lab, reference_stats, options.Reinhard()), /*clip=*/true);
  return GaussianBlur(transferred, options.blur_sigma, options.blur_truncate);
}

const EnumTable<OutputFormat>& OutputFormats() {
  static const EnumTable<OutputFormat> table = {{OutputFormat::kJpg, "jpg"}, {OutputFormat::kPng, "png"}};
  return table;
}

std::string HarmonizedFileName(const std::string& source_name, OutputFormat format) {
  return StripImageExtensions(std::filesystem::path(source_name).filename().string()) + "." +
         EnumName(OutputFormats(), format);
}

HarmonizeSummary HarmonizeFolders(const std::filesystem::path& source_dir,
                                  const std::vector<std::filesystem::path>& donor_dirs,
                                  const std::filesystem::path& output_dir, const HarmonizeOptions& options,
                                  bool allow_missing) {
  options.Check();
  CheckOutputNotInsideInput(output_dir, source_dir);
  for (const auto& d : donor_dirs) CheckOutputNotInsideInput(output_dir, d);
  const auto sources = IndexImagesByViewKey(source_dir);
  if (sources.empty()) throw FileError(source_dir, "no images (jpg/png/tif/bmp) in the source folder");
  std::vector<std::map<std::string, std::filesystem::path>> donors;
  for (const auto& d : donor_dirs) donors.push_back(IndexImagesByViewKey(d));

  HarmonizeSummary summary;
  // Plan first so a missing donor view fails before anything is written.
  std::set<std::string> output_names;
  for (const auto& [key, source_path] : sources) {
    HarmonizedView view;
    view.name = HarmonizedFileName(source_path.filename().string(), options.format);
    if (!output_names.insert(view.name).second) {
      throw FileError(source_dir, "two source images map to the output name " + view.name);
    }
    view.source_path = source_path;
    for (size_t d = 0; d < donors.size(); ++d) {
      auto it = donors[d].find(key);
      if (it == donors[d].end()) {
        if (!allow_missing) {
          throw FileError(donor_dirs[d], "has no render of view " + source_path.filename().string() +
                                             " (use --Harmonize.allow_missing 1 to leave it out)");
        }
        summary.notes.push_back(view.name + ": no render in " + donor_dirs[d].string() + ", donor left out");
        continue;
      }
      view.donor_paths.push_back(it->second);
    }
    summary.views.push_back(std::move(view));
  }

  EnsureDirectory(output_dir);
  for (const HarmonizedView& view : summary.views) {
    const RgbImage source = ReadImage(view.source_path);
    std::vector<RgbImage> donor_images;
    for (const auto& p : view.donor_paths) {
      donor_images.push_back(ReadImage(p));
      if (donor_images.back().width != source.width || donor_images.back().height != source.height) {
        throw FileError(p, "is " + std::to_string(donor_images.back().width) + "x" +
                               std::to_string(donor_images.back().height) + " but the source render " +
                               view.source_path.filename().string() + " is " + std::to_string(source.width) + "x" +
                               std::to_string(source.height));
      }
    }
    std::vector<bool> kept;
    const RgbImage result = HarmonizeView(source, donor_images, options, &kept);
    for (size_t d = 0; d < kept.size(); ++d) {
      if (!kept[d]) {
        char ratio[64];
        std::snprintf(ratio, sizeof ratio, "%.2f < %.2f", DonorContrastRatio(source, donor_images[d]),
                      options.min_donor_contrast);
        summary.notes.push_back(view.name + ": " + view.donor_paths[d].string() +
                                " left out of the reference (L* contrast vs the source " + ratio + ": still veiled)");
      }
    }
    const auto out_path = output_dir / view.name;
    if (options.format == OutputFormat::kPng)
      WritePng(out_path, result, options.png_bit_depth);
    else
      WriteJpeg(out_path, result, options.Jpeg());
  }
  return summary;
}

}  // namespace smokegs::harmonize
