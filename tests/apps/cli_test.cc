// The woc front end run in-process: parsing, config precedence, error reports and exit codes.
#include "cli.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <sstream>

#include "test_support.h"
#include "woc/runtime/error.h"

namespace woc::cli {
namespace {

struct Outcome {
  int code;
  std::string out;
  std::string err;
};

Outcome RunCli(const std::vector<CommandSpec>& table, std::vector<std::string> args) {
  args.insert(args.begin(), "woc");
  std::ostringstream out, err;
  const int code = RunWoc(table, args, out, err, false);
  return {code, out.str(), err.str()};
}

Outcome RunCli(std::vector<std::string> args) { return RunCli(CommandTable(), std::move(args)); }

size_t LineCount(const std::string& text) {
  return static_cast<size_t>(std::count(text.begin(), text.end(), '\n'));
}

// A command whose behaviour the test chooses, to see how the front end reports each outcome.
class ProbeCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("--mode", mode_, "What to do")->capture_default_str();
    app.add_option("--layer", layer_, "A string option")->capture_default_str();
    app.add_option("--count", count_, "An integer option")->check(CLI::PositiveNumber);
  }
  int Run(Console& console) override {
    console.out() << "layer=" << layer_ << " count=" << count_
                  << " threads=" << console.common().threads << '\n';
    if (mode_ == "input") throw InputError("expected 3 channels, found 1", {"crop.png", 0, ""});
    if (mode_ == "usage") throw UsageError("--split must be train or test");
    if (mode_ == "partial") return kExitPartialFailure;
    if (mode_ == "opencv") CV_Error(cv::Error::StsBadArg, "bad blob");
    if (mode_ == "std") throw std::out_of_range("vector index");
    return kExitSuccess;
  }

 private:
  std::string mode_ = "ok";
  std::string layer_ = "fc7";
  int count_ = 1;
};

std::vector<CommandSpec> ProbeTable() {
  return {{"probe", "Test command", [] { return std::make_unique<ProbeCommand>(); }, {}},
          {"group", "Only children", nullptr,
           {{"child", "Nested", [] { return std::make_unique<ProbeCommand>(); }, {}}}}};
}

TEST(CliTest, HelpListsExistingCommands) {
  const Outcome outcome = RunCli({"--help"});
  EXPECT_EQ(outcome.code, 0);
  EXPECT_NE(outcome.out.find("info"), std::string::npos) << outcome.out;
  for (const CommandSpec& spec : CommandTable()) {
    EXPECT_NE(outcome.out.find(spec.name), std::string::npos) << spec.name;
  }
}

TEST(CliTest, CommandHelpShowsDefaults) {
  const Outcome outcome = RunCli(ProbeTable(), {"probe", "--help"});
  EXPECT_EQ(outcome.code, 0);
  EXPECT_NE(outcome.out.find("fc7"), std::string::npos) << outcome.out;
  EXPECT_NE(outcome.out.find("--threads"), std::string::npos) << outcome.out;
  EXPECT_NE(outcome.out.find("--config"), std::string::npos) << outcome.out;
}

TEST(CliTest, VersionPrintsVersion) {
  const Outcome outcome = RunCli({"--version"});
  EXPECT_EQ(outcome.code, 0);
  EXPECT_EQ(outcome.out.rfind("woc 0.", 0), 0u) << outcome.out;
}

TEST(CliTest, UnknownCommandIsAUsageErrorOnOneLine) {
  const Outcome outcome = RunCli({"badcommand"});
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_EQ(LineCount(outcome.err), 1u) << outcome.err;
  EXPECT_NE(outcome.err.find("unknown command 'badcommand'"), std::string::npos) << outcome.err;
}

TEST(CliTest, NoCommandIsAUsageError) {
  EXPECT_EQ(RunCli({}).code, kExitUsage);
}

TEST(CliTest, NegativeThreadsIsAUsageErrorOnOneLine) {
  const Outcome outcome = RunCli({"info", "--threads", "-3"});
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_EQ(LineCount(outcome.err), 1u) << outcome.err;
  EXPECT_NE(outcome.err.find("--threads"), std::string::npos) << outcome.err;
}

TEST(CliTest, InfoJsonIsValidAndHonoursThreads) {
  const Outcome outcome = RunCli({"info", "--json", "--threads", "1"});
  ASSERT_EQ(outcome.code, 0) << outcome.err;
  const auto info = nlohmann::json::parse(outcome.out);
  EXPECT_EQ(info["opencv"]["threads"], 1);
  EXPECT_TRUE(info["libraries"].contains("cli11"));
}

TEST(CliTest, ConfigFileFillsOptionsAndCommandLineWins) {
  testing::TemporaryDirectory dir;
  const auto config = dir / "probe.json";
  testing::WriteTextFile(config, R"({"layer": "fc6", "count": 4, "threads": 2, "verbose": true})");
  Outcome outcome = RunCli(ProbeTable(), {"probe", "--config", config.string()});
  ASSERT_EQ(outcome.code, 0) << outcome.err;
  EXPECT_EQ(outcome.out, "layer=fc6 count=4 threads=2\n");

  outcome = RunCli(ProbeTable(), {"probe", "--layer", "pool5", "--config", config.string()});
  ASSERT_EQ(outcome.code, 0) << outcome.err;
  EXPECT_EQ(outcome.out, "layer=pool5 count=4 threads=2\n");

  outcome = RunCli(ProbeTable(), {"probe", "--config", config.string(), "--threads", "1"});
  ASSERT_EQ(outcome.code, 0) << outcome.err;
  EXPECT_EQ(outcome.out, "layer=fc6 count=4 threads=1\n");
}

TEST(CliTest, ConfigFileWorksForNestedCommands) {
  testing::TemporaryDirectory dir;
  const auto config = dir / "child.json";
  testing::WriteTextFile(config, R"({"layer": "relu7"})");
  const Outcome outcome = RunCli(ProbeTable(), {"group", "child", "--config", config.string()});
  ASSERT_EQ(outcome.code, 0) << outcome.err;
  EXPECT_EQ(outcome.out, "layer=relu7 count=1 threads=0\n");
}

TEST(CliTest, BadConfigFilesAreUsageErrorsNamingTheFile) {
  testing::TemporaryDirectory dir;
  struct Case {
    std::string content;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {R"({"no_such_option": 1})", "unknown key 'no_such_option'"},
      {R"({"layer": {"nested": 1}})", "layer"},
      {R"({"count": -4})", "count"},
      {R"([1, 2])", "expected a JSON object"},
      {R"({"layer": )", "not valid JSON"},
      {R"({"count": 1e999})", "not valid JSON"},
  };
  for (const Case& c : cases) {
    const auto config = dir / "bad.json";
    testing::WriteTextFile(config, c.content);
    const Outcome outcome = RunCli(ProbeTable(), {"probe", "--config", config.string()});
    EXPECT_EQ(outcome.code, kExitUsage) << c.content << "\n" << outcome.err;
    EXPECT_EQ(LineCount(outcome.err), 1u) << outcome.err;
    EXPECT_NE(outcome.err.find(c.expected), std::string::npos) << c.content << "\n" << outcome.err;
    EXPECT_NE(outcome.err.find("bad.json"), std::string::npos) << c.content << "\n" << outcome.err;
  }
  const Outcome missing = RunCli(ProbeTable(), {"probe", "--config", (dir / "absent.json").string()});
  EXPECT_EQ(missing.code, kExitUsage) << missing.err;
  EXPECT_NE(missing.err.find("absent.json"), std::string::npos) << missing.err;
}

TEST(CliTest, OutcomesMapToExitCodes) {
  Outcome outcome = RunCli(ProbeTable(), {"probe", "--mode", "input"});
  EXPECT_EQ(outcome.code, kExitFailure);
  EXPECT_EQ(outcome.err, "woc probe: error: crop.png: expected 3 channels, found 1\n");

  outcome = RunCli(ProbeTable(), {"probe", "--mode", "usage"});
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_NE(outcome.err.find("--split must be train or test"), std::string::npos);

  EXPECT_EQ(RunCli(ProbeTable(), {"probe", "--mode", "partial"}).code, kExitPartialFailure);

  outcome = RunCli(ProbeTable(), {"probe", "--mode", "opencv"});
  EXPECT_EQ(outcome.code, kExitFailure);
  EXPECT_NE(outcome.err.find("OpenCV"), std::string::npos) << outcome.err;

  outcome = RunCli(ProbeTable(), {"probe", "--mode", "std"});
  EXPECT_EQ(outcome.code, kExitFailure);
  EXPECT_NE(outcome.err.find("vector index"), std::string::npos) << outcome.err;

  EXPECT_EQ(RunCli(ProbeTable(), {"probe"}).code, kExitSuccess);
}

TEST(CliTest, StackTraceOnlyWithVerbose) {
  Outcome outcome = RunCli(ProbeTable(), {"probe", "--mode", "input"});
  EXPECT_EQ(outcome.err.find("stack"), std::string::npos) << outcome.err;
  outcome = RunCli(ProbeTable(), {"probe", "--mode", "input", "--verbose"});
  EXPECT_NE(outcome.err.find("stack where the error was raised"), std::string::npos) << outcome.err;
  EXPECT_NE(outcome.err.find("#1 "), std::string::npos) << outcome.err;
}

TEST(CliTest, GroupWithoutChildIsAUsageError) {
  const Outcome outcome = RunCli(ProbeTable(), {"group"});
  EXPECT_EQ(outcome.code, kExitUsage) << outcome.err;
}

}  // namespace
}  // namespace woc::cli
