// The COLMAP adapter's pure parts on canned COLMAP output: version parsing, the flag
// spelling per version, command lines, model choice and log reading.
#include "third_party_glue/colmap/colmap_sfm.h"

#include <fcntl.h>
#include <unistd.h>
#include <algorithm>

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "smokegs/io/file_util.h"
#include "test_util.h"

namespace smokegs::glue {
namespace {

bool Contains(const std::vector<std::string>& args, const std::string& a) {
  return std::find(args.begin(), args.end(), a) != args.end();
}

// The value after flag `name`, or "" when absent.
std::string ValueOf(const std::vector<std::string>& args, const std::string& name) {
  auto it = std::find(args.begin(), args.end(), name);
  return it == args.end() || it + 1 == args.end() ? std::string() : *(it + 1);
}

TEST(ColmapVersion, ParsesHelpBanners) {
  const auto v38 = ParseColmapVersion(
      "COLMAP 3.8 -- Structure-from-Motion and Multi-View Stereo\n"
      "              (Commit Unknown on Unknown without CUDA)\n\nUsage:\n  colmap [command] [options]\n");
  ASSERT_TRUE(v38.has_value());
  EXPECT_EQ(v38->major, 3);
  EXPECT_EQ(v38->minor, 8);
  EXPECT_EQ(v38->patch, 0);
  EXPECT_EQ(v38->text, "3.8");

  const auto v312 = ParseColmapVersion("COLMAP 3.12.4 -- Structure-from-Motion and Multi-View Stereo\n");
  ASSERT_TRUE(v312.has_value());
  EXPECT_EQ(v312->minor, 12);
  EXPECT_EQ(v312->patch, 4);
  EXPECT_EQ(v312->text, "3.12.4");

  const auto dev = ParseColmapVersion(
      "COLMAP 3.14.0.dev0 -- Structure-from-Motion and Multi-View Stereo\n(Commit afe04f56 on 2025-11-07 with CUDA)\n");
  ASSERT_TRUE(dev.has_value());
  EXPECT_EQ(dev->major, 3);
  EXPECT_EQ(dev->minor, 14);
  EXPECT_EQ(dev->text, "3.14.0.dev0");

  // Some text before the banner (a warning) and a 4.x release.
  const auto v4 = ParseColmapVersion("WARNING: something\nCOLMAP 4.0.1 -- Structure-from-Motion\n");
  ASSERT_TRUE(v4.has_value());
  EXPECT_EQ(v4->major, 4);
  EXPECT_EQ(v4->minor, 0);
  EXPECT_EQ(v4->patch, 1);

  // The image_undistorter -h banner has no "--" after the version.
  const auto sub = ParseColmapVersion("COLMAP 3.8 (Commit Unknown on Unknown without CUDA)\n");
  ASSERT_TRUE(sub.has_value());
  EXPECT_EQ(sub->minor, 8);
}

TEST(ColmapVersion, RejectsTextWithoutAVersion) {
  EXPECT_FALSE(ParseColmapVersion(""));
  EXPECT_FALSE(ParseColmapVersion("bash: colmap: command not found\n"));
  EXPECT_FALSE(ParseColmapVersion("COLMAP -- Structure-from-Motion\n"));
  EXPECT_FALSE(ParseColmapVersion("COLMAP 3 -- Structure-from-Motion\n"));  // no minor
  EXPECT_FALSE(ParseColmapVersion("COLMAPX 3.8\n"));
  EXPECT_FALSE(ParseColmapVersion("Usage: cat [OPTION]... [FILE]...\n"));
}

TEST(ColmapVersion, FlagSpellingSwitchesAt313) {
  auto names = [](const std::string& banner) { return OptionNamesFor(*ParseColmapVersion(banner)); };
  for (const char* old_banner : {"COLMAP 3.6 --", "COLMAP 3.8 --", "COLMAP 3.9.1 --", "COLMAP 3.12.6 --"}) {
    const ColmapOptionNames n = names(old_banner);
    EXPECT_EQ(n.extraction, "SiftExtraction") << old_banner;
    EXPECT_EQ(n.matching, "SiftMatching") << old_banner;
  }
  for (const char* new_banner : {"COLMAP 3.13.0 --", "COLMAP 3.14.0.dev0 --", "COLMAP 4.0 --"}) {
    const ColmapOptionNames n = names(new_banner);
    EXPECT_EQ(n.extraction, "FeatureExtraction") << new_banner;
    EXPECT_EQ(n.matching, "FeatureMatching") << new_banner;
  }
  EXPECT_FALSE(names("COLMAP 3.6 --").log_to_stderr);
  EXPECT_TRUE(names("COLMAP 3.8 --").log_to_stderr);
  EXPECT_TRUE(names("COLMAP 3.13.0 --").log_to_stderr);
}

TEST(ColmapCommandLines, UseTheVersionsSpellingAndCpuFlags) {
  SfmOptions options;
  options.camera_model = "OPENCV";
  options.single_camera = false;
  options.num_threads = 2;
  const ColmapOptionNames old_names = OptionNamesFor(*ParseColmapVersion("COLMAP 3.8"));
  const ColmapOptionNames new_names = OptionNamesFor(*ParseColmapVersion("COLMAP 3.13.0"));

  const auto fe_old = FeatureExtractorArgs(old_names, options, "/ws/db.db", "/img dir", "/ws/list.txt");
  EXPECT_EQ(fe_old[0], "feature_extractor");
  EXPECT_EQ(ValueOf(fe_old, "--database_path"), "/ws/db.db");
  EXPECT_EQ(ValueOf(fe_old, "--image_path"), "/img dir");  // no shell: no quoting
  EXPECT_EQ(ValueOf(fe_old, "--image_list_path"), "/ws/list.txt");
  EXPECT_EQ(ValueOf(fe_old, "--ImageReader.camera_model"), "OPENCV");
  EXPECT_EQ(ValueOf(fe_old, "--ImageReader.single_camera"), "0");
  EXPECT_EQ(ValueOf(fe_old, "--SiftExtraction.use_gpu"), "0");
  EXPECT_EQ(ValueOf(fe_old, "--SiftExtraction.num_threads"), "2");
  EXPECT_EQ(ValueOf(fe_old, "--log_to_stderr"), "1");
  EXPECT_FALSE(Contains(fe_old, "--FeatureExtraction.use_gpu"));

  const auto fe_new = FeatureExtractorArgs(new_names, options, "/ws/db.db", "/img", "/ws/list.txt");
  EXPECT_EQ(ValueOf(fe_new, "--FeatureExtraction.use_gpu"), "0");
  EXPECT_EQ(ValueOf(fe_new, "--FeatureExtraction.num_threads"), "2");
  EXPECT_FALSE(Contains(fe_new, "--SiftExtraction.use_gpu"));

  const auto ex_old = MatcherArgs(old_names, options, "exhaustive", "/ws/db.db");
  EXPECT_EQ(ex_old[0], "exhaustive_matcher");
  EXPECT_EQ(ValueOf(ex_old, "--SiftMatching.use_gpu"), "0");
  EXPECT_FALSE(Contains(ex_old, "--SequentialMatching.overlap"));
  const auto seq_new = MatcherArgs(new_names, options, "sequential", "/ws/db.db");
  EXPECT_EQ(seq_new[0], "sequential_matcher");
  EXPECT_EQ(ValueOf(seq_new, "--FeatureMatching.use_gpu"), "0");
  EXPECT_EQ(ValueOf(seq_new, "--FeatureMatching.num_threads"), "2");
  EXPECT_EQ(ValueOf(seq_new, "--SequentialMatching.overlap"), "10");
  EXPECT_FALSE(Contains(seq_new, "--SiftMatching.use_gpu"));
  EXPECT_THROW(MatcherArgs(old_names, options, "vocab_tree", "/ws/db.db"), Error);

  const auto mapper = MapperArgs(old_names, options, "/ws/db.db", "/img", "/ws/sparse");
  EXPECT_EQ(mapper[0], "mapper");
  EXPECT_EQ(ValueOf(mapper, "--output_path"), "/ws/sparse");
  EXPECT_EQ(ValueOf(mapper, "--Mapper.num_threads"), "2");
  EXPECT_EQ(ValueOf(mapper, "--Mapper.min_model_size"), "3");  // = --SfM.min_registered
  const auto und = UndistorterArgs(old_names, "/img", "/ws/sparse/0", "/ws/out");
  EXPECT_EQ(und[0], "image_undistorter");
  EXPECT_EQ(ValueOf(und, "--input_path"), "/ws/sparse/0");
  EXPECT_EQ(ValueOf(und, "--output_type"), "COLMAP");
}

TEST(ColmapCommandLines, AutoMatcherGoesSequentialAboveTheThreshold) {
  EXPECT_EQ(ChooseMatcher("auto", 24, 50), "exhaustive");
  EXPECT_EQ(ChooseMatcher("auto", 50, 50), "exhaustive");
  EXPECT_EQ(ChooseMatcher("auto", 51, 50), "sequential");
  EXPECT_EQ(ChooseMatcher("exhaustive", 500, 50), "exhaustive");
  EXPECT_EQ(ChooseMatcher("sequential", 5, 50), "sequential");
}

TEST(ColmapOptions, CheckNamesTheBadOption) {
  SfmOptions ok;
  EXPECT_NO_THROW(ok.Check());
  auto message = [](SfmOptions o) { return test::ErrorMessage([&] { o.Check(); }); };
  SfmOptions o = ok;
  o.matcher = "vocab";
  EXPECT_NE(message(o).find("--SfM.matcher"), std::string::npos);
  o = ok;
  o.camera_model = "PINHOLEX";
  EXPECT_NE(message(o).find("--SfM.camera_model"), std::string::npos);
  o = ok;
  o.min_registered = 0;
  EXPECT_NE(message(o).find("--SfM.min_registered"), std::string::npos);
  o = ok;
  o.min_registered_fraction = 1.5;
  EXPECT_NE(message(o).find("--SfM.min_registered_fraction"), std::string::npos);
  o = ok;
  o.num_threads = 0;
  EXPECT_NE(message(o).find("--SfM.num_threads"), std::string::npos);
  o = ok;
  o.colmap_path.clear();
  EXPECT_NE(message(o).find("--SfM.colmap_path"), std::string::npos);
  o = ok;
  o.trials = 0;
  EXPECT_NE(message(o).find("--SfM.trials"), std::string::npos);
  o = ok;
  o.retry_below = -0.1;
  EXPECT_NE(message(o).find("--SfM.retry_below"), std::string::npos);
}

TEST(ColmapModels, LargestByImagesThenPoints) {
  EXPECT_EQ(ChooseLargestModel({}), -1);
  EXPECT_EQ(ChooseLargestModel({{0, 5, 100}}), 0);
  EXPECT_EQ(ChooseLargestModel({{0, 5, 900}, {1, 12, 300}, {2, 7, 800}}), 1);
  EXPECT_EQ(ChooseLargestModel({{0, 8, 100}, {1, 8, 250}}), 1);  // tie: more points
  EXPECT_EQ(ChooseLargestModel({{3, 8, 100}, {1, 8, 100}}), 1);  // tie: lower index
}

TEST(ColmapLogs, CountsUnreadableImages) {
  const std::string out =
      "==============================================================================\n"
      "Feature extraction\n"
      "==============================================================================\n\n"
      "Processed file [1/3]\n  Name:            1.jpg\n  ERROR: Failed to read image file format.\n"
      "Processed file [2/3]\n  Name:            2.jpg\n  Dimensions:      256 x 176\n"
      "  Camera:          #1 - PINHOLE\n  Features:        410\n"
      "Processed file [3/3]\n  Name:            3.jpg\n  ERROR: Failed to read image file format.\n"
      "Elapsed time: 0.000 [minutes]\n";
  const ExtractionLog log = ParseFeatureExtractionLog(out);
  EXPECT_EQ(log.num_processed, 3u);
  EXPECT_EQ(log.num_failed, 2u);
  EXPECT_EQ(log.first_failure, "1.jpg: Failed to read image file format.");

  const ExtractionLog clean =
      ParseFeatureExtractionLog("Processed file [1/1]\n  Name: a.png\n  Features: 12\nElapsed time: 0.001 [minutes]\n");
  EXPECT_EQ(clean.num_processed, 1u);
  EXPECT_EQ(clean.num_failed, 0u);
  EXPECT_TRUE(clean.first_failure.empty());
  EXPECT_EQ(ParseFeatureExtractionLog("").num_processed, 0u);
}

TEST(ColmapLogs, LastErrorLinePrefersErrorsAndChecks) {
  EXPECT_EQ(LastErrorLine("Loading images... 6\n\nWARNING: No images with matches found.\n\n"
                          "ERROR: failed to create sparse model\n"),
            "ERROR: failed to create sparse model");
  EXPECT_EQ(LastErrorLine("=====\nExhaustive feature matching\n=====\n"
                          "F20261214 19:39:05.163251   344 cache.h:132] Check failed: max_num_elems > 0 (0 vs. 0)\n"
                          "*** Check failure stack trace: ***\n    @     0x7f3379cb71ed  google::LogMessage::Fail()\n"),
            "F20261214 19:39:05.163251   344 cache.h:132] Check failed: max_num_elems > 0 (0 vs. 0)");
  EXPECT_EQ(LastErrorLine("just some text\nlast line  \n\n"), "last line");
  EXPECT_EQ(LastErrorLine(""), "");
  EXPECT_EQ(LastErrorLine(std::string(1000, 'x')).size(), 300u);
}

}  // namespace
}  // namespace smokegs::glue
