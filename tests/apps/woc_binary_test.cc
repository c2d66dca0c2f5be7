// The installed-style woc binary run as a child process: what a user's shell sees.
#include <filesystem>
#include <fstream>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <sys/stat.h>
#include <unistd.h>

#include "child_process.h"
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

// stdout on a full disk: what the command printed is lost, so it must not report success.
TEST(WocBinaryTest, AFailedWriteToStdoutExitsWithOne) {
  if (!std::filesystem::exists("/dev/full")) GTEST_SKIP() << "no /dev/full on this system";
  testing::ChildOptions options;
  options.stdout_path = "/dev/full";
  options.deadline_seconds = 30;
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"info"}, std::vector<std::string>{"info", "--json"}}) {
    const auto result = testing::RunWocChild(args, options);
    EXPECT_EQ(result.exit_code, 1) << result.err;
    EXPECT_NE(result.err.find("woc info: error: cannot write to standard output"),
              std::string::npos)
        << result.err;
  }
}

// Past `ulimit -f` a write raises SIGXFSZ, which would end woc with status 153 and leave its
// temporary; woc ignores the signal, so the write fails and ends as an I/O error.
TEST(WocBinaryTest, TheFileSizeLimitEndsInAnIoErrorNotASignal) {
  testing::TemporaryDirectory dir;
  testing::ChildOptions options;
  options.max_file_bytes = 20000;  // Below one synthetic frame's PNG.
  options.deadline_seconds = 120;
  const auto result = testing::RunWocChild(
      {"synth", "--out", (dir / "s").string(), "--frames", "3", "-q"}, options);
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("File too large"), std::string::npos) << result.err;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir.path())) {
    EXPECT_EQ(entry.path().filename().string().find(".tmp-"), std::string::npos)
        << "left behind: " << entry.path();
  }
}

// Every option that names an output file refuses a FIFO, a symlink or a device before any
// work, naming the path and what it is, and leaves it as it was.
TEST(WocBinaryTest, OutputFilesThatAreNotRegularFilesAreRefusedBeforeAnyWork) {
  testing::TemporaryDirectory dir;
  const std::filesystem::path fifo = dir / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const std::filesystem::path target = dir / "target.txt";
  testing::WriteTextFile(target, "the user's file\n");
  const std::filesystem::path link = dir / "link.json";
  std::filesystem::create_symlink(target, link);
  const std::string data = (dir / "data").string();
  const std::string cache = (dir / "c.h5").string();
  struct Target {
    std::filesystem::path path;
    std::string kind;
  };
  std::vector<Target> targets = {{fifo, "a FIFO"}, {link, "a symbolic link"}};
  if (std::filesystem::exists("/dev/full")) targets.push_back({"/dev/full", "a character device"});
  for (const Target& bad : targets) {
    const std::string path = bad.path.string();
    const std::vector<std::vector<std::string>> runs = {
        {"features", data, "--out", path, "--model", "hog"},
        {"features", data, "--out", cache, "--model", "hog", "--summary", path},
        {"features", "merge", "--out", path, cache, cache},
        {"model", "check", "caffenet", "--summary", path},
        {"dataset", "import", "--from", "folder", data, "--out", path},
    };
    for (const auto& args : runs) {
      testing::ChildOptions options;
      options.deadline_seconds = 30;
      const auto result = testing::RunWocChild(args, options);
      EXPECT_FALSE(result.timed_out) << args[0] << " " << path;
      EXPECT_EQ(result.exit_code, 2) << args[0] << " " << args[1] << ": " << result.err;
      EXPECT_NE(result.err.find(path), std::string::npos) << result.err;
      EXPECT_NE(result.err.find("found " + bad.kind), std::string::npos) << result.err;
    }
  }
  struct stat info {};
  ASSERT_EQ(::lstat(fifo.c_str(), &info), 0);
  EXPECT_TRUE(S_ISFIFO(info.st_mode));
  EXPECT_TRUE(std::filesystem::is_symlink(link));
  std::ifstream in(target);
  std::string content((std::istreambuf_iterator<char>(in)), {});
  EXPECT_EQ(content, "the user's file\n");
  if (std::filesystem::exists("/dev/full")) {
    EXPECT_TRUE(std::filesystem::is_character_file("/dev/full"));
  }
  EXPECT_FALSE(std::filesystem::exists(cache));
}

}  // namespace
}  // namespace woc
