// One rule for bad options, seen from a shell: every bad command-line value exits with status 2
// and names its flag, the value and what was expected; Ctrl-C and SIGTERM exit with 130 and 143
// and leave no half-written file.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <signal.h>
#include <string>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <vector>

#include "command.h"
#include "test_support.h"

#include "woc/runtime/base/file_reading.h"

namespace woc::cli {
namespace {

namespace fs = std::filesystem;

std::string Joined(const std::vector<std::string>& words) {
  std::string text;
  for (const std::string& word : words) text += (text.empty() ? "" : " ") + word;
  return text;
}

// One option of one command, and a value it must refuse.
struct BadValue {
  std::vector<std::string> command;  // e.g. {"dataset", "fetch"}
  std::string flag;
  std::string value;
};

// A value that no numeric option of woc accepts, except a seed (any number is a seed, and an
// unsigned seed refuses it for its type).
constexpr char kBadNumber[] = "-1000000000";

// Every numeric option and every option with a list of choices of every command, read from the
// commands themselves, so an option added later is covered without touching this test.
void CollectBadValues(const CommandSpec& spec,
                      std::vector<std::string> path,
                      std::vector<BadValue>& found) {
  path.push_back(spec.name);
  for (const CommandSpec& child : spec.children) CollectBadValues(child, path, found);
  if (!spec.make) return;
  CLI::App scratch;
  spec.make()->Configure(scratch);
  for (const CLI::Option* option : scratch.get_options()) {
    if (option->get_lnames().empty()) continue;
    const std::string name = option->get_lnames().front();
    const std::string type = option->get_type_name();
    const std::string base = type.substr(0, type.find(':'));
    if (type.find(":{") != std::string::npos) {
      found.push_back({path, "--" + name, "nonesuch"});
    } else if ((base == "INT" || base == "UINT" || base == "FLOAT") && name != "seed") {
      found.push_back({path, "--" + name, kBadNumber});
    }
  }
}

TEST(OptionErrorsTest, EveryNumericAndChoiceOptionRefusesABadValueNamingItsFlag) {
  std::vector<BadValue> cases = {{{"info"}, "--threads", kBadNumber}};  // Common to all commands.
  for (const CommandSpec& spec : CommandTable()) CollectBadValues(spec, {}, cases);
  // The options issue 12 named, so that the list cannot silently shrink.
  for (const char* flag :
       {"--batch", "--max-range", "--frames", "--engine", "--threads", "--folds", "--trainer"}) {
    EXPECT_TRUE(std::any_of(cases.begin(), cases.end(), [&](const BadValue& c) {
      return c.flag == flag;
    })) << flag;
  }
  EXPECT_GE(cases.size(), 60u);
  for (const BadValue& c : cases) {
    std::vector<std::string> args = c.command;
    // CLI11 checks values before it acts on --help, so an accepted value prints the help
    // instead of running the command.
    args.insert(args.end(), {c.flag, c.value, "--help"});
    const auto result = testing::RunWoc(args);
    const std::string where = Joined(args);
    EXPECT_EQ(result.exit_code, 2) << where << "\n" << result.err;
    const std::string prefix = "woc " + Joined(c.command) + ": error: " + c.flag + ": expected ";
    EXPECT_EQ(result.err.rfind(prefix, 0), 0u) << where << "\n" << result.err;
    EXPECT_NE(
        result.err.find(", found " + c.value + " (see 'woc " + Joined(c.command) + " --help')\n"),
        std::string::npos)
        << where << "\n"
        << result.err;
    EXPECT_TRUE(result.out.empty()) << where << "\n" << result.out;
  }
}

// Values in range for their type but not for their option, refused whether the option or the
// library's check of the stage knows the rule.
TEST(OptionErrorsTest, BadValuesExitWithTwoAndSayWhatWasExpected) {
  testing::TemporaryDirectory dir;
  const std::string out = (dir / "out").string();
  auto result = testing::RunWoc({"synth", "--out", (dir / "synth").string(), "--frames", "3", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const std::string recording = (dir / "synth" / "recording").string();
  testing::WriteTextFile(dir / "m.jsonl", "");
  const std::string manifest = (dir / "m.jsonl").string();
  struct Case {
    std::vector<std::string> command;
    std::vector<std::string> args;  // After the command.
    std::string message;            // After "woc COMMAND: error: ".
  };
  const std::vector<Case> cases = {
      {{"detect"},
       {recording, "--out", out, "--max-range", "-1"},
       "--max-range: expected a distance in metres > 0, found -1"},
      {{"detect"},
       {recording, "--out", out, "--match-iou", "0"},
       "--match-iou: expected an IoU in (0, 1], found 0"},
      // Above --ground-threshold: SegmentationOptions::Check() knows, the flag is named.
      {{"detect"},
       {recording, "--out", out, "--max-height", "0.01"},
       "--max-height: expected a height above ground_threshold_m, found 0.01"},
      {{"features"},
       {recording, "--out", out, "--batch", "0"},
       "--batch: expected a batch size from 1 to 4096, found 0"},
      {{"features"},
       {recording, "--out", out, "--engine", "foo"},
       "--engine: expected auto, opencv or onednn, found foo"},
      {{"features"},
       {recording, "--out", out, "--shard", "4/4"},
       "--shard: expected a shard K/N with 0 <= K < N, e.g. 0/4, found 4/4"},
      {{"synth"},
       {"--out", out, "--frames", "0"},
       "--frames: expected a frame count from 1 to 100000, found 0"},
      {{"synth"},
       {"--out", out, "--empty-frames", "21"},
       "--empty-frames: expected 0 to the number of frames (20), found 21"},
      {{"info"},
       {"--threads", "-3"},
       "--threads: expected a thread count from 0 to 4096 (0 = all cores), found -3"},
      {{"train"},
       {manifest, "--out", out, "--folds", "1"},
       "--folds: expected a fold count of 0 (no cross-validation) or 2 to 1000, found 1"},
      {{"dataset", "fetch"},
       {manifest, "--out", out, "--margin", "nan"},
       "--margin: expected a crop margin from 0 to 1 (a fraction of the box), found nan"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = c.command;
    args.insert(args.end(), c.args.begin(), c.args.end());
    result = testing::RunWoc(args);
    EXPECT_EQ(result.exit_code, 2) << Joined(args) << "\n" << result.err;
    const std::string command = "woc " + Joined(c.command);
    EXPECT_EQ(result.err, command + ": error: " + c.message + " (see '" + command + " --help')\n");
  }
  EXPECT_FALSE(fs::exists(out)) << "a refused command wrote its output";
}

TEST(OptionErrorsTest, ConfigFileValuesAreInputErrorsNamingTheFileAndKey) {
  testing::TemporaryDirectory dir;
  const fs::path config = dir / "synth.json";
  testing::WriteTextFile(config, R"({"frames": 0})");
  const auto result = testing::RunWoc({"synth", "--out", (dir / "out").string(), "--config", config.string()});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_EQ(result.err,
            "woc synth: error: --config " + config.string() +
                ": key 'frames': expected a frame count from 1 to 100000, found 0\n");
  EXPECT_FALSE(fs::exists(dir / "out"));
}

// A child process whose stderr goes to a file, for tests that signal it while it runs.
class Child {
 public:
  Child(const std::vector<std::string>& args, const fs::path& err_path) {
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork failed");
    if (pid_ == 0) {
      if (std::freopen(err_path.c_str(), "w", stderr) == nullptr ||
          std::freopen("/dev/null", "w", stdout) == nullptr) {
        ::_exit(127);
      }
      std::vector<char*> argv;
      for (const std::string& arg : args) argv.push_back(const_cast<char*>(arg.c_str()));
      argv.push_back(nullptr);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
  }
  ~Child() {
    if (pid_ > 0 && !waited_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  void Signal(int signal_number) const { ::kill(pid_, signal_number); }

  // The wait status once the child has ended, or nullopt after `limit` (the child is killed).
  std::optional<int> Wait(std::chrono::seconds limit) {
    const auto deadline = std::chrono::steady_clock::now() + limit;
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        waited_ = true;
        return status;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return std::nullopt;
  }

 private:
  pid_t pid_ = -1;
  bool waited_ = false;
};

size_t FileCount(const fs::path& folder) {
  std::error_code error;
  if (!fs::is_directory(folder, error)) return 0;
  return static_cast<size_t>(std::distance(fs::directory_iterator(folder), {}));
}

// woc synth writes frame after frame for minutes; the signal arrives once some are written. It
// stops before the next frame, keeps the finished ones whole and exits with 128 + the signal.
void ExpectSignalStopsSynthCleanly(int signal_number) {
  testing::TemporaryDirectory dir;
  const fs::path out = dir / "synth";
  Child child(
      {testing::WocBinary().string(), "synth", "--out", out.string(), "--frames", "5000", "-q"},
      dir / "stderr");
  const fs::path rgb = out / "recording" / "rgb";
  const auto started = std::chrono::steady_clock::now();
  while (FileCount(rgb) < 2 &&
         std::chrono::steady_clock::now() - started < std::chrono::minutes(2)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_GE(FileCount(rgb), 2u) << "woc synth wrote no frames";
  child.Signal(signal_number);
  const std::optional<int> status = child.Wait(std::chrono::seconds(60));
  ASSERT_TRUE(status.has_value()) << "woc synth did not stop within a minute of the signal";
  ASSERT_TRUE(WIFEXITED(*status)) << "ended by signal " << WTERMSIG(*status);
  EXPECT_EQ(WEXITSTATUS(*status), 128 + signal_number);
  const std::string err = ReadFile(dir / "stderr");
  EXPECT_NE(err.find("woc synth: interrupted; the frames written so far are kept\n"),
            std::string::npos)
      << err;

  size_t images = 0;
  for (const fs::directory_entry& entry : fs::recursive_directory_iterator(out)) {
    const std::string name = entry.path().filename().string();
    EXPECT_EQ(name.find(".tmp-"), std::string::npos) << "left behind: " << entry.path();
    if (entry.path().extension() != ".png") continue;
    EXPECT_FALSE(cv::imread(entry.path().string(), cv::IMREAD_UNCHANGED).empty())
        << "half-written: " << entry.path();
    ++images;
  }
  EXPECT_GE(images, 2u);
  EXPECT_LT(FileCount(rgb), 5000u) << "the signal did not stop the run";
}

TEST(OptionErrorsTest, CtrlCStopsAtASafePointAndExitsWith130) {
  ExpectSignalStopsSynthCleanly(SIGINT);
}

TEST(OptionErrorsTest, SigtermStopsAtASafePointAndExitsWith143) {
  ExpectSignalStopsSynthCleanly(SIGTERM);
}

}  // namespace
}  // namespace woc::cli
