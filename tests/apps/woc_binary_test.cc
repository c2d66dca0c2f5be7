// The installed-style woc binary run as a child process: what a user's shell sees.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "test_support.h"
#include "woc/runtime/base/build_info.h"
#include "woc/runtime/features/onednn_network.h"

namespace woc {
namespace {

TEST(WocBinaryTest, InfoSucceedsAndNamesLibraries) {
  const auto result = testing::RunWoc({"info"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  for (const char* word : {"opencv", "hdf5", "libsvm", "libcurl", "eigen", "parallel_framework",
                           "dnn_backends", "hardware_threads"}) {
    EXPECT_NE(result.out.find(word), std::string::npos) << word << "\n" << result.out;
  }
}

TEST(WocBinaryTest, InfoListsBothInferenceEnginesWithTheirLibraries) {
  const std::string opencv = "OpenCV " + cv::getVersionString();
  const std::string onednn = "oneDNN " + OneDnnVersion();
  const auto text = testing::RunWoc({"info"});
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("engines:\n  onednn: " + onednn + "\n  opencv: " + opencv + "\n"),
            std::string::npos)
      << text.out;
  const auto json = testing::RunWoc({"info", "--json"});
  ASSERT_EQ(json.exit_code, 0) << json.err;
  const auto info = nlohmann::json::parse(json.out);
  EXPECT_EQ(info["engines"], nlohmann::json({{"opencv", opencv}, {"onednn", onednn}}));
  EXPECT_EQ(info["libraries"]["onednn"], OneDnnVersion());
}

// The woc command restarts itself with GOMP_SPINCOUNT=10000 unless the user set that or
// OMP_WAIT_POLICY: `woc info` shows what the process runs with.
TEST(WocBinaryTest, RunsWithAShortOpenMpSpinUnlessTheUserChoseOne) {
  const auto openmp = [](const std::vector<std::string>& settings) {
    std::vector<std::string> args = {
        "/usr/bin/env", "-u", "GOMP_SPINCOUNT", "-u", "OMP_WAIT_POLICY"};
    args.insert(args.end(), settings.begin(), settings.end());
    args.insert(args.end(), {testing::WocBinary().string(), "info", "--json"});
    const auto result = testing::RunProcess(args);
    EXPECT_EQ(result.exit_code, 0) << result.err;
    return nlohmann::json::parse(result.out).at("openmp");
  };
  EXPECT_EQ(openmp({}),
            nlohmann::json({{"GOMP_SPINCOUNT", "10000"}, {"OMP_WAIT_POLICY", "unset"}}));
  EXPECT_EQ(openmp({"GOMP_SPINCOUNT=123"})["GOMP_SPINCOUNT"], "123");
  EXPECT_EQ(openmp({"OMP_WAIT_POLICY=passive"}),
            nlohmann::json({{"GOMP_SPINCOUNT", "unset"}, {"OMP_WAIT_POLICY", "passive"}}));
}

TEST(WocBinaryTest, InfoJsonReportsTheBuild) {
  const auto result = testing::RunWoc({"info", "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto info = nlohmann::json::parse(result.out);
  EXPECT_EQ(info["woc"]["version"], GetBuildInfo().version);
  EXPECT_FALSE(info["woc"]["git_commit"].get<std::string>().empty());
}

TEST(WocBinaryTest, UsageErrorsExitWithTwo) {
  auto result = testing::RunWoc({"badcommand"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
  result = testing::RunWoc({"info", "--threads", "-3"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
  EXPECT_TRUE(result.out.empty());
}

TEST(WocBinaryTest, HelpAndVersionExitWithZero) {
  auto result = testing::RunWoc({"--help"});
  EXPECT_EQ(result.exit_code, 0);
  EXPECT_NE(result.out.find("info"), std::string::npos);
  result = testing::RunWoc({"--version"});
  EXPECT_EQ(result.exit_code, 0);
  EXPECT_NE(result.out.find(GetBuildInfo().version), std::string::npos);
}

}  // namespace
}  // namespace woc
