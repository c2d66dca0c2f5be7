// The woc front end run in-process: parsing, config precedence, error reports and exit codes.
#include "cli.h"

#include <filesystem>
#include <gtest/gtest.h>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <sstream>

#include "option_checks.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"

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
    app.add_option("--count", count_, "An integer option")->check(AtLeast(1, "a count"));
  }
  int Run(Console& console) override {
    console.out() << "layer=" << layer_ << " count=" << count_
                  << " threads=" << console.common().threads << '\n';
    if (mode_ == "input") throw InputError("expected 3 channels, found 1", {"crop.png", 0, ""});
    if (mode_ == "usage") throw UsageError("--split must be train or test");
    if (mode_ == "partial") return kExitPartialFailure;
    if (mode_ == "opencv") CV_Error(cv::Error::StsBadArg, "bad blob");
    if (mode_ == "std") throw std::out_of_range("vector index");
    if (mode_ == "cancel") throw CancelledError("interrupted; 3 rows are kept");
    // As a library's check words a value it refuses, naming no field.
    if (mode_ == "quote") {
      throw UsageError("no recipe " + ExpectedFound("fc7", "'" + layer_ + "'"));
    }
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

// Integer options of each width, to see how values outside their type are refused.
class IntegerProbeCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("--count", count_, "int");
    app.add_option("--bytes", bytes_, "int64_t");
    app.add_option("--seed", seed_, "uint64_t");
    app.add_option("--size", size_, "unsigned");
  }
  int Run(Console& console) override {
    console.out() << count_ << ' ' << bytes_ << ' ' << seed_ << ' ' << size_ << '\n';
    return kExitSuccess;
  }

 private:
  int count_ = 0;
  int64_t bytes_ = 0;
  uint64_t seed_ = 0;
  unsigned size_ = 0;
};

// A command whose options Check() fails on a field, as a library stage's does.
class CheckedCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("--max-depth", max_depth_m_, "A field with a unit");
    app.add_option("--noise", sigma_per_m2_, "A field whose flag is named otherwise");
    app.add_option("--record", record_, "The record of an error that is no field");
  }
  std::map<std::string, std::string> FlagsOfFields() const override {
    return {{"sigma_per_m2", "--noise"}};
  }
  int Run(Console&) override {
    RequireOption(max_depth_m_ > 0, "stage.max_depth_m", "a depth > 0 m", max_depth_m_);
    RequireOption(sigma_per_m2_ < 0.1, "sigma_per_m2", "a sigma below 0.1", sigma_per_m2_);
    if (!record_.empty()) throw UsageError("expected more", {"", 0, record_});
    return kExitSuccess;
  }

 private:
  double max_depth_m_ = 6;
  double sigma_per_m2_ = 0;
  std::string record_;
};

std::vector<CommandSpec> OptionTable() {
  return {{"ints", "Integer options", [] { return std::make_unique<IntegerProbeCommand>(); }, {}},
          {"checked", "Check() fails", [] { return std::make_unique<CheckedCommand>(); }, {}}};
}

TEST(CliTest, HelpListsExistingCommandsAndExitStatuses) {
  const Outcome outcome = RunCli({"--help"});
  EXPECT_EQ(outcome.code, 0);
  EXPECT_NE(outcome.out.find("info"), std::string::npos) << outcome.out;
  for (const CommandSpec& spec : CommandTable()) {
    EXPECT_NE(outcome.out.find(spec.name), std::string::npos) << spec.name;
  }
  for (const char* status : {"0 success", "1 input or I/O error", "2 usage error",
                             "3 finished", "130 interrupted by Ctrl-C",
                             "143 by SIGTERM"}) {
    EXPECT_NE(outcome.out.find(status), std::string::npos) << status << "\n" << outcome.out;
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

// A config file is input like any other file: what is wrong in it exits 1, naming the file and
// the key; only a --config that names no file is a bad command-line value.
TEST(CliTest, BadConfigFilesAreInputErrorsNamingTheFileAndKey) {
  testing::TemporaryDirectory dir;
  struct Case {
    std::string content;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {R"({"no_such_option": 1})",
       "unknown key 'no_such_option': keys are the long option names of the command"},
      {R"({"layer": {"nested": 1}})",
       "key 'layer': expected a string, number or boolean, found object"},
      {R"({"count": -4})", "key 'count': expected a count >= 1, found -4"},
      {R"({"count": 2.5})", "key 'count': expected a decimal integer from"},
      {R"({"verbose": "maybe"})", "key 'verbose': expected true or false, found maybe"},
      {R"({"config": "other.json"})", "key 'config': not an option a config file can set"},
      {R"([1, 2])", "expected a JSON object"},
      {R"({"layer": )", "not valid JSON"},
      {R"({"count": 1e999})", "not valid JSON"},
  };
  const auto config = dir / "bad.json";
  for (const Case& c : cases) {
    testing::WriteTextFile(config, c.content);
    const Outcome outcome = RunCli(ProbeTable(), {"probe", "--config", config.string()});
    EXPECT_EQ(outcome.code, kExitFailure) << c.content << "\n" << outcome.err;
    EXPECT_EQ(LineCount(outcome.err), 1u) << outcome.err;
    EXPECT_EQ(outcome.err.rfind("woc probe: error: --config " + config.string() + ": ", 0), 0u)
        << c.content << "\n" << outcome.err;
    EXPECT_NE(outcome.err.find(c.expected), std::string::npos) << c.content << "\n" << outcome.err;
  }
  // A value the command line gives instead is never read from the file.
  testing::WriteTextFile(config, R"({"count": -4})");
  const Outcome overridden =
      RunCli(ProbeTable(), {"probe", "--config", config.string(), "--count", "2"});
  EXPECT_EQ(overridden.code, kExitSuccess) << overridden.err;
  const Outcome both = RunCli(ProbeTable(), {"probe", "--config", config.string(), "--count", "0"});
  EXPECT_EQ(both.code, kExitUsage) << both.err;
  EXPECT_EQ(both.err,
            "woc probe: error: --count: expected a count >= 1, found 0 (see 'woc probe --help')\n");

  const std::string absent = (dir / "absent.json").string();
  const Outcome missing = RunCli(ProbeTable(), {"probe", "--config", absent});
  EXPECT_EQ(missing.code, kExitUsage) << missing.err;
  EXPECT_EQ(missing.err,
            "woc probe: error: --config " + absent + ": no such file (see 'woc probe --help')\n");
  const Outcome folder = RunCli(ProbeTable(), {"probe", "--config", dir.path().string()});
  EXPECT_EQ(folder.code, kExitUsage) << folder.err;
  EXPECT_EQ(folder.err,
            "woc probe: error: --config " + dir.path().string() +
                ": a folder, not a JSON file (see 'woc probe --help')\n");
}

// CLI11 alone clamps 99999999999999999999 to 2^64 - 1 and wraps -1 around for an unsigned
// option; every integer option refuses a value outside its type, naming the flag and the range.
TEST(CliTest, IntegerOutsideItsTypeIsAUsageErrorNamingTheRange) {
  struct Case {
    std::string flag;
    std::string value;
    std::string range;
  };
  const std::string int32 = "-2147483648 to 2147483647";
  const std::string int64 = "-9223372036854775808 to 9223372036854775807";
  const std::string uint64 = "0 to 18446744073709551615";
  const std::string uint32 = "0 to 4294967295";
  const std::vector<Case> cases = {
      {"--count", "3000000000", int32},         {"--count", "-2147483649", int32},
      {"--count", "1e3", int32},                {"--count", "0x10", int32},
      {"--count", "2.5", int32},                {"--bytes", "99999999999999999999", int64},
      {"--bytes", "1e20", int64},               {"--bytes", "-9223372036854775809", int64},
      {"--seed", "99999999999999999999", uint64}, {"--seed", "18446744073709551616", uint64},
      {"--seed", "-1", uint64},                 {"--size", "4294967296", uint32},
      {"--size", "-1", uint32},
  };
  for (const Case& c : cases) {
    const Outcome outcome = RunCli(OptionTable(), {"ints", c.flag, c.value});
    EXPECT_EQ(outcome.code, kExitUsage) << c.flag << " " << c.value;
    EXPECT_EQ(outcome.err,
              "woc ints: error: " + c.flag + ": expected a decimal integer from " + c.range +
                  ", found " + c.value + " (see 'woc ints --help')\n");
  }
}

TEST(CliTest, IntegerBoundsAreAcceptedAndDigitsAreDecimal) {
  Outcome outcome = RunCli(OptionTable(),
                           {"ints", "--count", "-2147483648", "--bytes", "9223372036854775807",
                            "--seed", "18446744073709551615", "--size", "4294967295"});
  ASSERT_EQ(outcome.code, 0) << outcome.err;
  EXPECT_EQ(outcome.out, "-2147483648 9223372036854775807 18446744073709551615 4294967295\n");
  // CLI11 alone reads "010" as octal 8.
  outcome = RunCli(OptionTable(), {"ints", "--count", "010", "--seed", "+7", "--bytes", "-0"});
  ASSERT_EQ(outcome.code, 0) << outcome.err;
  EXPECT_EQ(outcome.out, "10 0 7 0\n");
}

TEST(CliTest, IntegerFromConfigOutsideItsTypeNamesTheFileAndKey) {
  testing::TemporaryDirectory dir;
  const auto config = dir / "ints.json";
  testing::WriteTextFile(config, R"({"seed": 99999999999999999999})");
  const Outcome outcome = RunCli(OptionTable(), {"ints", "--config", config.string()});
  EXPECT_EQ(outcome.code, kExitFailure) << outcome.err;
  // JSON reads a number beyond 64 bits as a double.
  EXPECT_EQ(outcome.err,
            "woc ints: error: --config " + config.string() +
                ": key 'seed': expected a decimal integer from 0 to 18446744073709551615, "
                "found 1e+20\n");
}

// One mechanism covers every integer option of every command.
void ExpectIntegerOptionsRefuseHugeValues(const CommandSpec& spec, std::vector<std::string> path) {
  path.push_back(spec.name);
  for (const CommandSpec& child : spec.children) ExpectIntegerOptionsRefuseHugeValues(child, path);
  if (!spec.make) return;
  CLI::App scratch;
  spec.make()->Configure(scratch);
  for (const CLI::Option* option : scratch.get_options()) {
    const std::string type = option->get_type_name();
    const std::string base = type.substr(0, type.find(':'));
    if (option->get_lnames().empty() || (base != "INT" && base != "UINT")) continue;
    std::vector<std::string> args = path;
    args.push_back("--" + option->get_lnames().front());
    args.push_back("99999999999999999999");
    // CLI11 checks values before it acts on --help, which keeps the command from running (and
    // writing into the working folder) should the check ever go missing.
    args.push_back("--help");
    const Outcome outcome = RunCli(args);
    EXPECT_EQ(outcome.code, kExitUsage) << args[0] << " " << args[args.size() - 3];
    EXPECT_NE(outcome.err.find(args[args.size() - 3] + ": expected a decimal integer from "),
              std::string::npos)
        << outcome.err;
  }
}

TEST(CliTest, EveryIntegerOptionOfEveryCommandRefusesValuesBeyondItsType) {
  for (const CommandSpec& spec : CommandTable()) ExpectIntegerOptionsRefuseHugeValues(spec, {});
  const Outcome outcome = RunCli({"info", "--threads", "99999999999999999999"});
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_NE(outcome.err.find("--threads: expected a decimal integer from -2147483648 to "
                             "2147483647, found 99999999999999999999"),
            std::string::npos)
      << outcome.err;
}

// A Check() names the field it refuses (with InputError, as RequireOption throws); the front
// end names the flag that set it, and it is a usage error like any bad command-line value.
TEST(CliTest, CheckFailureNamesTheFlagAndIsAUsageError) {
  Outcome outcome = RunCli(OptionTable(), {"checked", "--max-depth", "-1"});
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_EQ(outcome.err,
            "woc checked: error: --max-depth: expected a depth > 0 m, found -1 (see 'woc checked "
            "--help')\n");

  outcome = RunCli(OptionTable(), {"checked", "--noise", "1e308"});
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_EQ(outcome.err,
            "woc checked: error: --noise: expected a sigma below 0.1, found 1e+308 (see 'woc "
            "checked --help')\n");

  // A record that no flag sets is left as it is.
  outcome = RunCli(OptionTable(), {"checked", "--record", "row 3"});
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_EQ(outcome.err, "woc checked: error: row 3: expected more (see 'woc checked --help')\n");

  testing::TemporaryDirectory dir;
  const auto config = dir / "checked.json";
  testing::WriteTextFile(config, R"({"noise": 5})");
  outcome = RunCli(OptionTable(), {"checked", "--config", config.string()});
  EXPECT_EQ(outcome.code, kExitFailure);
  EXPECT_EQ(outcome.err,
            "woc checked: error: --config " + config.string() +
                ": key 'noise': expected a sigma below 0.1, found 5\n");
}

// std::to_string(1e308) is 309 digits and six decimals; a value is quoted as it was typed.
TEST(CliTest, NumbersInOptionErrorsAreCompact) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "m.jsonl", "{}\n");
  const std::vector<std::string> fetch = {
      "dataset", "fetch", (dir / "m.jsonl").string(), "--out", (dir / "out").string()};
  std::vector<std::string> args = fetch;
  args.insert(args.end(), {"--margin", "1e308"});
  Outcome outcome = RunCli(args);
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_NE(outcome.err.find("--margin: expected a crop margin from 0 to 1 (a fraction of the "
                             "box), found 1e308 (see"),
            std::string::npos)
      << outcome.err;
  // Checked against another option by the library, which words the numbers.
  args = fetch;
  args.insert(args.end(), {"--backoff", "1e308"});
  outcome = RunCli(args);
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_NE(outcome.err.find("found 1e+308 and 60 (see"), std::string::npos) << outcome.err;
  args = fetch;
  args.insert(args.end(), {"--margin", std::string(5000, '9') + "\x01"});
  outcome = RunCli(args);
  EXPECT_EQ(outcome.code, kExitUsage);
  EXPECT_LT(outcome.err.size(), 300u) << outcome.err;
  EXPECT_EQ(outcome.err.find('\x01'), std::string::npos) << outcome.err;
}

// CLI11 opens the --config file itself: what is not a regular file, or larger than a settings
// file can be, is refused from its kind and size before it is opened, before or after the
// command, naming the flag and the file.
TEST(CliTest, ConfigFileIsCheckedForKindAndSizeBeforeItIsRead) {
  testing::TemporaryDirectory dir;
  const std::filesystem::path big = dir / "big.json";
  testing::WriteTextFile(big, "{}");
  std::filesystem::resize_file(big, kMaxSettingsFileBytes + 1);
  const std::string size_problem = "expected a file of at most " +
                                   std::to_string(kMaxSettingsFileBytes) + " bytes, found " +
                                   std::to_string(kMaxSettingsFileBytes + 1) + " bytes";
  struct Case {
    std::string file;
    std::string problem;
  };
  for (const Case& c : {Case{big.string(), size_problem},
                        Case{"/dev/null", "is a character device; expected a regular file"}}) {
    for (const bool before_command : {false, true}) {
      const std::vector<std::string> args =
          before_command ? std::vector<std::string>{"--config", c.file, "probe"}
                         : std::vector<std::string>{"probe", "--config", c.file};
      const Outcome outcome = RunCli(ProbeTable(), args);
      EXPECT_EQ(outcome.code, kExitUsage) << outcome.err;
      EXPECT_EQ(outcome.err,
                "woc probe: error: --config " + c.file + ": " + c.problem +
                    " (see 'woc probe --help')\n");
      EXPECT_TRUE(outcome.out.empty()) << "the command ran: " << outcome.out;
    }
  }
}

// A value the command refuses only once it runs (a layer the model lacks) was set by the
// --config file: an input error naming the file and the key, not a usage error naming nothing.
TEST(CliTest, ValueRefusedWhileRunningNamesTheConfigFileAndKey) {
  testing::TemporaryDirectory dir;
  const auto config = dir / "probe.json";
  testing::WriteTextFile(config, R"({"layer": "fc9", "mode": "quote"})");
  Outcome outcome = RunCli(ProbeTable(), {"probe", "--config", config.string()});
  EXPECT_EQ(outcome.code, kExitFailure) << outcome.err;
  EXPECT_EQ(outcome.err,
            "woc probe: error: --config " + config.string() +
                ": key 'layer': no recipe expected fc7, found 'fc9'\n");
  // A number in the file is matched as its text.
  testing::WriteTextFile(config, R"({"layer": 5, "mode": "quote"})");
  outcome = RunCli(ProbeTable(), {"probe", "--config", config.string()});
  EXPECT_EQ(outcome.code, kExitFailure) << outcome.err;
  EXPECT_NE(outcome.err.find("key 'layer': no recipe expected fc7, found '5'"), std::string::npos)
      << outcome.err;
  // The same value from the command line stays a usage error.
  testing::WriteTextFile(config, R"({"mode": "quote"})");
  outcome = RunCli(ProbeTable(), {"probe", "--config", config.string(), "--layer", "fc9"});
  EXPECT_EQ(outcome.code, kExitUsage) << outcome.err;
  EXPECT_EQ(outcome.err.find("--config"), std::string::npos) << outcome.err;
}

// Every value echoed in an error, from the command line or the file, is a short printable
// excerpt: no raw control byte reaches the terminal, no 100 KB value is echoed in full.
TEST(CliTest, EchoedValuesAreShortAndPrintable) {
  testing::TemporaryDirectory dir;
  const std::string escape = "a\x1b[2Jb";
  const std::string huge(100000, '7');
  const auto config = dir / "probe.json";
  const std::vector<std::vector<std::string>> runs = {
      {"probe", "--count", escape},
      {"probe", "--count", huge},
      {"probe", "--no-such-flag", escape},
      {"probe", huge},
      {escape},
      {"probe", "--mode", "quote", "--layer", escape},
      {"probe", "--mode", "quote", "--layer", huge},
  };
  for (const auto& args : runs) {
    const Outcome outcome = RunCli(ProbeTable(), args);
    EXPECT_NE(outcome.code, kExitSuccess);
    EXPECT_LT(outcome.err.size(), 400u) << outcome.err.substr(0, 400);
    EXPECT_EQ(outcome.err.find('\x1b'), std::string::npos) << outcome.err.substr(0, 400);
  }
  for (const std::string& value : {escape, huge}) {
    testing::WriteTextFile(config, nlohmann::json({{"count", value}}).dump());
    Outcome outcome = RunCli(ProbeTable(), {"probe", "--config", config.string()});
    EXPECT_EQ(outcome.code, kExitFailure) << outcome.err.substr(0, 400);
    EXPECT_LT(outcome.err.size(), 400u) << outcome.err.substr(0, 400);
    EXPECT_EQ(outcome.err.find('\x1b'), std::string::npos) << outcome.err;
    testing::WriteTextFile(config, nlohmann::json({{"layer", value}, {"mode", "quote"}}).dump());
    outcome = RunCli(ProbeTable(), {"probe", "--config", config.string()});
    EXPECT_EQ(outcome.code, kExitFailure) << outcome.err.substr(0, 400);
    EXPECT_LT(outcome.err.size(), 400u) << outcome.err.substr(0, 400);
    EXPECT_EQ(outcome.err.find('\x1b'), std::string::npos) << outcome.err;
  }
}

// strtod reads "0x10" as 16 and accepts "inf": numbers are decimal only, on the command line
// and in the file.
TEST(CliTest, NumbersAreDecimalOnly) {
  for (const char* text : {"2", "-0.5", "+1e-3", "10.", ".5", "1E5"}) {
    EXPECT_TRUE(IsDecimalNumber(text)) << text;
  }
  for (const char* text :
       {"0x10", "0X1p3", "inf", "nan", "", " 2", "2 ", "1e", ".", "--1", "1,5"}) {
    EXPECT_FALSE(IsDecimalNumber(text)) << text;
  }
  Outcome outcome = RunCli(OptionTable(), {"checked", "--max-depth", "0x10"});
  EXPECT_EQ(outcome.code, kExitUsage) << outcome.err;
  EXPECT_EQ(outcome.err,
            "woc checked: error: --max-depth: expected a decimal number, found 0x10 "
            "(see 'woc checked --help')\n");
  outcome = RunCli({"synth", "--out", "unused", "--fps", "0x10"});
  EXPECT_EQ(outcome.code, kExitUsage) << outcome.err;
  EXPECT_NE(outcome.err.find("--fps: expected a rate in [1, 1000] Hz, found 0x10"),
            std::string::npos)
      << outcome.err;
  EXPECT_EQ(RunCli(OptionTable(), {"checked", "--max-depth", "1e1"}).code, kExitSuccess);
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "c.json", R"({"max-depth": "0x10"})");
  outcome = RunCli(OptionTable(), {"checked", "--config", (dir / "c.json").string()});
  EXPECT_EQ(outcome.code, kExitFailure) << outcome.err;
  EXPECT_NE(outcome.err.find("key 'max-depth': expected a decimal number, found 0x10"),
            std::string::npos)
      << outcome.err;
}

// A stream whose every write fails, as stdout on a full disk.
class FailingBuffer : public std::streambuf {
 protected:
  int_type overflow(int_type) override { return traits_type::eof(); }
  std::streamsize xsputn(const char*, std::streamsize) override { return 0; }
};

TEST(CliTest, AFailedWriteToStdoutIsAnError) {
  FailingBuffer buffer;
  std::ostream out(&buffer);
  std::ostringstream err;
  const int code = RunWoc(ProbeTable(), {"woc", "probe"}, out, err, false);
  EXPECT_EQ(code, kExitFailure);
  EXPECT_NE(err.str().find("woc probe: error: cannot write to standard output"), std::string::npos)
      << err.str();
  // A partial success becomes a failure; an error status the command had stays.
  std::ostream again(&buffer);
  std::ostringstream err_again;
  EXPECT_EQ(RunWoc(ProbeTable(), {"woc", "probe", "--mode", "partial"}, again, err_again, false),
            kExitFailure);
  EXPECT_EQ(RunWoc(ProbeTable(), {"woc", "probe", "--mode", "usage"}, again, err_again, false),
            kExitUsage);
}

TEST(CliTest, SynthErrorsNameTheFlags) {
  testing::TemporaryDirectory dir;
  const std::string out = (dir / "synth").string();
  struct Case {
    std::string flag;
    std::string value;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"--max-objects", "0", "expected an object count from 1 to 20, found 0"},
      {"--noise", "5", "expected a sigma in [0, 0.1) m per squared metre of depth, found 5"},
      {"--pitch", "70", "expected an angle in [0, 60) degrees, found 70"},
      {"--camera-height", "1e308", "expected a height in (0.2, 5) m, found 1e308"},
      {"--frames", "0", "expected a frame count from 1 to 100000, found 0"},
      // Against --frames: SynthOptions::Check() refuses it, the front end names the flag.
      {"--empty-frames", "21", "expected 0 to the number of frames (20), found 21"},
  };
  for (const Case& c : cases) {
    const Outcome outcome = RunCli({"synth", "--out", out, c.flag, c.value, "-q"});
    EXPECT_EQ(outcome.code, kExitUsage) << c.flag;
    EXPECT_EQ(outcome.err,
              "woc synth: error: " + c.flag + ": " + c.expected + " (see 'woc synth --help')\n");
  }
  EXPECT_FALSE(std::filesystem::exists(out));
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

  // No signal in this process: a cancelled run exits as Ctrl-C's would.
  outcome = RunCli(ProbeTable(), {"probe", "--mode", "cancel"});
  EXPECT_EQ(outcome.code, kExitInterrupted);
  EXPECT_EQ(outcome.err, "woc probe: interrupted; 3 rows are kept\n");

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
