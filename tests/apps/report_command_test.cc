// `woc report A B` as the real binary, on a small `woc demo` run and a `woc eval` of its model
// on the same cache: the figures of comparison.json are those of the two evaluations, the page
// shows them, and folders without an evaluation are refused with exit 1.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "test_support.h"

#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

class ReportCommandTest : public ::testing::Test {
 protected:
  // One demo and one eval for all tests of this suite: the demo is the slow part.
  static void SetUpTestSuite() {
    dir_ = new testing::TemporaryDirectory;
    auto result = testing::RunWoc({"demo",
                                   "--out",
                                   (*dir_ / "demo").string(),
                                   "--model",
                                   "hog",
                                   "--train-frames",
                                   "20",
                                   "--test-frames",
                                   "10",
                                   "--validation-frames",
                                   "8",
                                   "--threads",
                                   "2",
                                   "-q"});
    ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
    const Json reproduction =
        Json::parse(ReadFile(*dir_ / "demo" / "reports" / "reproduction.json"));
    result = testing::RunWoc({"eval",
                              reproduction["main"]["model"].get<std::string>(),
                              reproduction["main"]["cache"].get<std::string>(),
                              "--out",
                              (*dir_ / "eval").string(),
                              "-q"});
    ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static testing::TemporaryDirectory* dir_;
};

testing::TemporaryDirectory* ReportCommandTest::dir_ = nullptr;

TEST_F(ReportCommandTest, SetsAReproduceRunBesideAnEvalRun) {
  const fs::path out = *dir_ / "report";
  const auto result = testing::RunWoc({"report",
                                       (*dir_ / "demo" / "reports").string(),
                                       (*dir_ / "eval").string(),
                                       "--out",
                                       out.string()});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_NE(result.out.find("split 'test'"), std::string::npos) << result.out;
  const Json comparison = Json::parse(ReadFile(out / "comparison.json"));
  ASSERT_EQ(comparison["splits"].size(), 1u);
  // The demo's validation split has no counterpart in a `woc eval` of the test split.
  EXPECT_EQ(comparison["only_in_a"], Json::array({"validation"}));
  const Json& split = comparison["splits"][0];
  const Json eval = Json::parse(ReadFile(*dir_ / "eval" / "evaluation.json"));
  EXPECT_DOUBLE_EQ(split["overall"]["b"].get<double>(), eval["result"]["accuracy"].get<double>());
  // Same model, same cache: the same images, classified the same way.
  EXPECT_TRUE(split["same_data_file"].get<bool>());
  EXPECT_DOUBLE_EQ(split["overall"]["difference"].get<double>(), 0.0);
  EXPECT_EQ(split["overall"]["mcnemar"]["rows"], eval["result"]["rows"]);
  EXPECT_EQ(split["overall"]["mcnemar"]["only_a"], 0);
  EXPECT_EQ(split["overall"]["mcnemar"]["only_b"], 0);
  EXPECT_DOUBLE_EQ(split["overall"]["mcnemar"]["p_value"].get<double>(), 1.0);
  const std::string page = ReadFile(out / "report.html");
  EXPECT_NE(page.find("data-key=\"/splits/0/overall/a\""), std::string::npos);
  EXPECT_NE(page.find("was evaluated by A only"), std::string::npos);
}

TEST_F(ReportCommandTest, RefusesAFolderWithoutEvaluationNamingIt) {
  const fs::path empty = *dir_ / "empty";
  fs::create_directories(empty);
  const auto result = testing::RunWoc(
      {"report", (*dir_ / "eval").string(), empty.string(), "--out", (*dir_ / "r2").string()});
  EXPECT_EQ(result.exit_code, 1) << result.err << result.out;
  EXPECT_NE(result.err.find(empty.string()), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("holds no evaluation"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(*dir_ / "r2"));
}

TEST_F(ReportCommandTest, RefusesOtherClassesNamingTheFile) {
  // A copy of the eval run whose class list names another class.
  const fs::path other = *dir_ / "other-classes";
  fs::create_directories(other);
  Json eval = Json::parse(ReadFile(*dir_ / "eval" / "evaluation.json"));
  eval["result"]["per_class"][0]["class"] = "person";
  testing::WriteTextFile(other / "evaluation.json", eval.dump());
  const auto result = testing::RunWoc(
      {"report", (*dir_ / "eval").string(), other.string(), "--out", (*dir_ / "r3").string()});
  EXPECT_EQ(result.exit_code, 1) << result.err << result.out;
  EXPECT_NE(result.err.find("different classes"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find((other / "evaluation.json").string()), std::string::npos) << result.err;
}

}  // namespace
}  // namespace woc
