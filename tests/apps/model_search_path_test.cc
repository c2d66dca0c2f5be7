// The model descriptions woc ships are found from any working directory (a batch job starts in
// its own folder), and a miss names every folder searched.
#include <cstdlib>
#include <filesystem>
#include <gtest/gtest.h>
#include <string>

#include "test_support.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// Runs the test from `folder` and without WOC_MODEL_PATH; puts both back.
class InFolderWithoutModelPath {
 public:
  explicit InFolderWithoutModelPath(const fs::path& folder) : previous_(fs::current_path()) {
    if (const char* value = std::getenv("WOC_MODEL_PATH")) model_path_ = value;
    ::unsetenv("WOC_MODEL_PATH");
    fs::current_path(folder);
  }
  ~InFolderWithoutModelPath() {
    fs::current_path(previous_);
    if (!model_path_.empty()) ::setenv("WOC_MODEL_PATH", model_path_.c_str(), 1);
  }

 private:
  fs::path previous_;
  std::string model_path_;
};

TEST(ModelSearchPathTest, WocFindsTinyDarknetJsonOutsideTheRepository) {
  testing::TemporaryDirectory job;
  const InFolderWithoutModelPath in_job(job.path());
  ASSERT_FALSE(fs::exists(job / "models"));
  // Without the network's files the description is found and its files are what is missing.
  auto result = testing::RunWoc({"model", "check", "tiny-darknet"});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_EQ(result.err.find("no model description"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("no complete set of files for model tiny-darknet"), std::string::npos)
      << result.err;

  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  result = testing::RunWoc({"model",
                            "check",
                            "tiny-darknet",
                            "--model-dir",
                            (*real / "models" / "tiny-darknet").string()});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("leaky_18"), std::string::npos) << result.out;
}

TEST(ModelSearchPathTest, AMissNamesEveryFolderSearched) {
  testing::TemporaryDirectory job;
  const InFolderWithoutModelPath in_job(job.path());
  const fs::path given = job / "mine";
  fs::create_directories(given);
  ::setenv("WOC_MODEL_PATH", (job / "site").c_str(), 1);
  const auto result =
      testing::RunWoc({"model", "check", "nonesuch", "--model-dir", given.string()});
  ::unsetenv("WOC_MODEL_PATH");
  EXPECT_EQ(result.exit_code, 1) << result.err;
  const fs::path here = fs::current_path();
  for (const std::string& folder : {given.string(),
                                    (job / "site").string(),
                                    "models (" + (here / "models").string() + ")",
                                    (testing::SourceDir() / "models").string()}) {
    EXPECT_NE(result.err.find(folder), std::string::npos) << folder << " in " << result.err;
  }
}

}  // namespace
}  // namespace woc
