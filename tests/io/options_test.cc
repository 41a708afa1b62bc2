#include "smokegs/io/options.h"

#include <gtest/gtest.h>

#include "smokegs/io/error.h"
#include "test_util.h"

namespace smokegs {
namespace {

struct Fixture {
  std::string input;
  int iterations = 5000;
  double lambda = 0.2;
  float gamma = 0.5f;
  bool white = true;
  OptionManager options{"train", "Train a model."};
  Fixture() {
    options.AddRequired("input_path", &input, "model folder");
    options.AddDefault("Train.iterations", &iterations, "steps");
    options.AddDefault("Train.lambda_dssim", &lambda);
    options.AddDefault("Dehaze.gamma", &gamma);
    options.AddDefault("Train.white_background", &white);
  }
};

TEST(Options, ParsesDottedSectionsAndTypes) {
  Fixture f;
  ASSERT_TRUE(f.options.Parse({"--input_path", "/x", "--Train.iterations", "12", "--Train.lambda_dssim=0.5",
                               "--Dehaze.gamma", "1", "--Train.white_background", "false"}));
  EXPECT_EQ(f.input, "/x");
  EXPECT_EQ(f.iterations, 12);
  EXPECT_EQ(f.lambda, 0.5);
  EXPECT_EQ(f.gamma, 1.0f);
  EXPECT_FALSE(f.white);
  EXPECT_TRUE(f.options.WasSet("Train.iterations"));
}

TEST(Options, DefaultsStayWhenNotGiven) {
  Fixture f;
  ASSERT_TRUE(f.options.Parse({"--input_path", "a"}));
  EXPECT_EQ(f.iterations, 5000);
  EXPECT_FALSE(f.options.WasSet("Train.iterations"));
  EXPECT_EQ(f.options.Values().at("Train.lambda_dssim"), "0.2");
}

TEST(Options, ErrorsSayWhatIsWrong) {
  auto message = [](std::vector<std::string> args) {
    Fixture f;
    return test::ErrorMessage([&] { f.options.Parse(args); });
  };
  EXPECT_NE(message({"--input_path", "a", "--Train.iters", "3"}).find("unknown option --Train.iters"),
            std::string::npos);
  EXPECT_NE(message({}).find("missing required option(s) --input_path"), std::string::npos);
  EXPECT_NE(message({"--input_path", "a", "--Train.iterations", "1.5"}).find("expected an integer"), std::string::npos);
  EXPECT_NE(message({"--input_path", "a", "--Train.lambda_dssim", "nan"}).find("finite number"), std::string::npos);
  EXPECT_NE(message({"--input_path"}).find("needs a value"), std::string::npos);
  EXPECT_NE(message({"input"}).find("unexpected argument"), std::string::npos);
  EXPECT_NE(message({"--input_path", "a", "--Train.white_background", "maybe"}).find("0/1"), std::string::npos);
}

TEST(Options, HelpListsEveryOptionWithDefaultsBySection) {
  Fixture f;
  EXPECT_FALSE(f.options.Parse({"-h"}));
  const std::string help = f.options.Help();
  EXPECT_NE(help.find("--input_path <text> (required)"), std::string::npos) << help;
  EXPECT_NE(help.find("--Train.iterations <int> (default: 5000)"), std::string::npos) << help;
  EXPECT_NE(help.find("[Dehaze]"), std::string::npos);
  EXPECT_NE(help.find("--Dehaze.gamma <float> (default: 0.5)"), std::string::npos);
}

TEST(Options, MultiLineHelpIsIndentedUnderItsOption) {
  Fixture f;
  int k = 0;
  f.options.AddDefault("Train.k", &k, "first line\nsecond line\nthird");
  EXPECT_NE(f.options.Help().find("      first line\n      second line\n      third\n"), std::string::npos)
      << f.options.Help();
}

enum class Look { kClassic, kRealistic, kFoggy };
const EnumTable<Look>& Looks() {
  static const EnumTable<Look> table = {
      {Look::kClassic, "classic"}, {Look::kRealistic, "realistic"}, {Look::kFoggy, "foggy"}};
  return table;
}

TEST(Options, EnumOptionsParseShowAndRefuseByTheirNames) {
  Fixture f;
  Look look = Look::kRealistic;
  f.options.AddDefault("Synth.look", &look, Looks(), "scene look");
  EXPECT_NE(f.options.Help().find("--Synth.look <classic|realistic|foggy> (default: realistic)"), std::string::npos)
      << f.options.Help();
  ASSERT_TRUE(f.options.Parse({"--input_path", "a", "--Synth.look", "foggy"}));
  EXPECT_EQ(look, Look::kFoggy);
  EXPECT_EQ(f.options.Values().at("Synth.look"), "foggy");
  EXPECT_EQ(test::ErrorMessage([&] {
              f.options.Parse({"--input_path", "a", "--Synth.look", "Classic"});
            }),
            "--Synth.look must be classic, realistic or foggy, not 'Classic'");
  EXPECT_EQ(look, Look::kFoggy);  // a refused value leaves the option as it was
  EXPECT_EQ(EnumName(Looks(), Look::kClassic), "classic");
  EXPECT_EQ(EnumChoices(EnumTable<Look>{{Look::kClassic, "a"}}), "a");
  EXPECT_EQ(EnumChoices(EnumTable<Look>{{Look::kClassic, "a"}, {Look::kFoggy, "b"}}), "a or b");
}

TEST(Options, JoinNamesIsSplitListsReverse) {
  EXPECT_EQ(JoinNames({"a", "b"}, ","), "a,b");
  EXPECT_EQ(JoinNames({"a", "b", "c"}), "a, b, c");
  EXPECT_EQ(JoinNames({}), "");
  EXPECT_EQ(SplitList(JoinNames({"x.jpg", "y.jpg"}, ",")), (std::vector<std::string>{"x.jpg", "y.jpg"}));
}

TEST(Options, SplitList) {
  EXPECT_EQ(SplitList(" a.jpg, b.jpg,,c "), (std::vector<std::string>{"a.jpg", "b.jpg", "c"}));
  EXPECT_TRUE(SplitList("").empty());
}

}  // namespace
}  // namespace smokegs
