// `woc demo`, `woc reproduce` and `woc detect --model` as the real binary: the demo's tables
// agree with the same steps run one command at a time.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "test_support.h"

#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

size_t CountFiles(const fs::path& folder) {
  size_t count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(folder)) {
    if (entry.is_regular_file()) ++count;
  }
  return count;
}

TEST(DemoReproduceCommandTest, DemoTablesMatchTheStepsRunByHand) {
  testing::TemporaryDirectory dir;
  const fs::path demo = dir / "demo";
  auto result = testing::RunWoc({"demo",
                     "--out",
                     demo.string(),
                     "--model",
                     "hog",
                     "--train-frames",
                     "30",
                     "--test-frames",
                     "12",
                     "--validation-frames",
                     "10",
                     "--threads",
                     "2",
                     "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_NE(result.out.find("Table 2 (test)"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("Table 3 (validation)"), std::string::npos) << result.out;
  const std::string readme = ReadFile(demo / "reports" / "README.md");
  EXPECT_NE(readme.find("Synthetic data made by woc demo"), std::string::npos);
  EXPECT_NE(readme.find("| total |"), std::string::npos);
  const Json reproduction = Json::parse(ReadFile(demo / "reports" / "reproduction.json"));
  // Every test image of the dataset the demo wrote is a row of Table 2.
  EXPECT_EQ(reproduction["main"]["test"]["result"]["rows"].get<size_t>(),
            CountFiles(demo / "dataset" / "test"));
  const std::string model = reproduction["main"]["model"].get<std::string>();
  ASSERT_TRUE(fs::exists(fs::path(model) / "manifest.json")) << model;

  // The same validation split by hand: detect with the model, features of the labelled crops,
  // eval; the confusion matrix must be the demo's Table 3.
  const fs::path detect = dir / "detect";
  result = testing::RunWoc({"detect",
                (demo / "synth" / "validation" / "recording").string(),
                "--model",
                model,
                "--out",
                detect.string(),
                "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_NE(result.out.find("classified correctly"), std::string::npos) << result.out;
  const Json summary = Json::parse(ReadFile(detect / "summary.json"));
  EXPECT_GT(summary["mean_timings_ms"]["features"].get<double>(), 0.0);
  size_t classified = 0;
  for (const auto& entry : fs::directory_iterator(detect / "frames")) {
    const Json frame = Json::parse(ReadFile(entry.path()));
    for (const Json& obstacle : frame["obstacles"]) {
      if (!obstacle["class"].get<std::string>().empty()) ++classified;
    }
  }
  EXPECT_GT(classified, 0u);
  ASSERT_TRUE(fs::exists(detect / "crops" / "index.jsonl"));
  result = testing::RunWoc({"features",
                (detect / "crops").string(),
                "--model",
                "hog",
                "--out",
                (dir / "validation.h5").string(),
                "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  result = testing::RunWoc({"eval",
                model,
                (dir / "validation.h5").string(),
                "--split",
                "validation",
                "--out",
                (dir / "eval").string(),
                "--bootstrap",
                "0",
                "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const Json by_hand = Json::parse(ReadFile(dir / "eval" / "evaluation.json"));
  EXPECT_EQ(by_hand["result"]["confusion"],
            reproduction["validation"]["evaluation"]["result"]["confusion"]);
}

TEST(DemoReproduceCommandTest, ReproduceRunsFromAConfigFileAndRefusesBadOnes) {
  testing::TemporaryDirectory dir;
  // A small dataset from the demo's synthetic warehouse.
  auto result = testing::RunWoc({"demo",
                     "--out",
                     (dir / "demo").string(),
                     "--model",
                     "hog",
                     "--train-frames",
                     "20",
                     "--test-frames",
                     "8",
                     "--validation-frames",
                     "4",
                     "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;

  const fs::path reports = dir / "reports";
  const Json config = {{"dataset", (dir / "demo" / "dataset").string()},
                       {"model", "hog"},
                       {"out", reports.string()},
                       {"folds", 2},
                       {"c-grid", {0.01, 1.0}},
                       {"bootstrap", 20}};
  testing::WriteTextFile(dir / "reproduce.json", config.dump(2));
  result = testing::RunWoc({"reproduce", "--config", (dir / "reproduce.json").string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_TRUE(fs::exists(reports / "table2_test.md"));
  EXPECT_FALSE(fs::exists(reports / "table3_validation.md"));  // No recording given.
  EXPECT_NE(ReadFile(reports / "README.md").find("Not computed: no validation recording given"),
            std::string::npos);
  const Json reproduction = Json::parse(ReadFile(reports / "reproduction.json"));
  EXPECT_EQ(reproduction["training"]["c_grid"], Json({0.01, 1.0}));

  // A mistake in the file is an input error, named by the file and key.
  testing::WriteTextFile(dir / "bad.json", R"({"datset": "x"})");
  result = testing::RunWoc({"reproduce", "--config", (dir / "bad.json").string()});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("datset"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("bad.json"), std::string::npos) << result.err;

  result = testing::RunWoc({"reproduce", "--dataset", (dir / "none").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
}

// The output-folder rule (README, "What woc refuses") for demo and reproduce.
TEST(DemoReproduceCommandTest, RerunsKeepTheUsersFilesAndRefusalsComeFirst) {
  testing::TemporaryDirectory dir;
  const fs::path demo = dir / "demo";
  const std::vector<std::string> small = {"--model",
                                          "hog",
                                          "--train-frames",
                                          "20",
                                          "--test-frames",
                                          "8",
                                          "--validation-frames",
                                          "4",
                                          "--threads",
                                          "2",
                                          "-q"};
  const auto run_demo = [&](const fs::path& out, std::vector<std::string> more) {
    std::vector<std::string> args = {"demo", "--out", out.string()};
    args.insert(args.end(), more.begin(), more.end());
    return testing::RunWoc(args);
  };
  auto result = run_demo(demo, small);
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  testing::WriteTextFile(demo / "NOTES.md", "mine");
  testing::WriteTextFile(demo / "reports" / "notes.md", "mine");
  const size_t dataset_files = CountFiles(demo / "dataset");

  // Too few training frames for a class (seed 1 renders no forklift in 4 frames): refused
  // naming the flag, and the dataset of the earlier run is still all there.
  result = run_demo(demo,
                    {"--model",
                     "hog",
                     "--train-frames",
                     "4",
                     "--test-frames",
                     "4",
                     "--validation-frames",
                     "4",
                     "--seed",
                     "1",
                     "-q"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--train-frames"), std::string::npos) << result.err;
  EXPECT_EQ(CountFiles(demo / "dataset"), dataset_files);

  // A rerun into its own folder works and keeps the user's files.
  result = run_demo(demo, small);
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_EQ(ReadFile(demo / "NOTES.md"), "mine");
  EXPECT_EQ(ReadFile(demo / "reports" / "notes.md"), "mine");
  EXPECT_EQ(CountFiles(demo / "dataset"), dataset_files);

  // Someone else's folder: refused at once, naming a file and --force.
  testing::WriteTextFile(dir / "home" / "thesis.tex", "precious");
  result = run_demo(dir / "home", small);
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("thesis.tex"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(dir / "home" / "synth"));
  result = testing::RunWoc({"reproduce",
                            "--dataset",
                            (demo / "dataset").string(),
                            "--model",
                            "hog",
                            "--out",
                            (dir / "home").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("thesis.tex"), std::string::npos) << result.err;
  // Reports never go into the dataset they read, and an empty --out is refused.
  result = testing::RunWoc({"reproduce",
                            "--dataset",
                            (demo / "dataset").string(),
                            "--model",
                            "hog",
                            "--out",
                            (demo / "dataset").string(),
                            "--force"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"demo", "--out", ""},
        std::vector<std::string>{
            "reproduce", "--dataset", (demo / "dataset").string(), "--out", ""}}) {
    result = testing::RunWoc(args);
    EXPECT_EQ(result.exit_code, 2) << result.err;
    EXPECT_NE(result.err.find("--out: expected a folder"), std::string::npos) << result.err;
  }
  EXPECT_EQ(ReadFile(dir / "home" / "thesis.tex"), "precious");
}

}  // namespace
}  // namespace woc
