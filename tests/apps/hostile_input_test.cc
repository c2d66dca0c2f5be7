// Hostile inputs of issue 10 through the real binary: deeply nested JSON in every file a user
// can hand to woc, implausible intrinsics, and label classes that try to leave the output
// folder. Each must end in exit status 1 or 2 with a message naming the file, never in a crash,
// and nothing may be written outside the output folder.
#include <algorithm>
#include <filesystem>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "child_process.h"
#include "test_support.h"

#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr int kDepth = 100000;

const std::string& Deep() {
  static const std::string text = std::string(kDepth, '[') + std::string(kDepth, ']');
  return text;
}

// Replaces the JSON string "@" in `json`'s text by `value`.
std::string WithValue(const nlohmann::json& json, const std::string& value) {
  std::string text = json.dump();
  const size_t at = text.find("\"@\"");
  EXPECT_NE(at, std::string::npos) << text;
  return text.replace(at, 3, value);
}

void ExpectRefused(const testing::ProcessResult& result,
                   int exit_code,
                   const std::vector<std::string>& needles) {
  EXPECT_EQ(result.exit_code, exit_code) << result.err;
  for (const std::string& needle : needles) {
    EXPECT_NE(result.err.find(needle), std::string::npos) << "'" << needle << "' in " << result.err;
  }
}

// One synthetic recording for all tests; each test works on its own copy.
class HostileInputTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    source_ = new testing::TemporaryDirectory();
    const auto result = testing::RunWoc(
        {"synth", "--out", (*source_ / "synth").string(), "--frames", "3", "--seed", "5", "-q"});
    ASSERT_EQ(result.exit_code, 0) << result.err;
  }
  static void TearDownTestSuite() {
    delete source_;
    source_ = nullptr;
  }

  // A copy of the recording in this test's folder.
  fs::path Recording() {
    const fs::path copy = dir_ / "recording";
    fs::copy(*source_ / "synth" / "recording", copy, fs::copy_options::recursive);
    return copy;
  }
  nlohmann::json ReadJson(const fs::path& path) { return nlohmann::json::parse(ReadFile(path)); }

  static testing::TemporaryDirectory* source_;
  testing::TemporaryDirectory dir_;
};

testing::TemporaryDirectory* HostileInputTest::source_ = nullptr;

TEST_F(HostileInputTest, DeeplyNestedCalibrationIsRefusedByDetectAndCalibrate) {
  const fs::path recording = Recording();
  nlohmann::json calibration = ReadJson(recording / "calibration.json");
  calibration["depth"]["fx"] = "@";
  WriteFileAtomically(recording / "calibration.json", WithValue(calibration, Deep()));
  for (const std::string command : {"detect", "calibrate"}) {
    std::vector<std::string> args = {command, recording.string(), "-q"};
    if (command == "detect") args.insert(args.end(), {"--out", (dir_ / "out").string()});
    ExpectRefused(testing::RunWoc(args), 1, {"calibration.json", "nested deeper than 64 levels"});
  }
}

TEST_F(HostileInputTest, DeeplyNestedLabelsAndSizeTableAreRefused) {
  const fs::path recording = Recording();
  const fs::path out = dir_ / "out";
  WriteFileAtomically(recording / "labels.json",
                      WithValue(nlohmann::json{{"frames", {{{"rgb", "@"}}}}}, Deep()));
  ExpectRefused(testing::RunWoc({"detect", recording.string(), "--out", out.string(), "-q"}),
                1,
                {"labels.json", "nested deeper than 64 levels"});

  fs::remove(recording / "labels.json");
  const fs::path table = dir_ / "sizes.json";
  WriteFileAtomically(table, WithValue(nlohmann::json{{"human", "@"}}, Deep()));
  ExpectRefused(
      testing::RunWoc({"detect", recording.string(), "--out", out.string(), "--size-table", table.string()}),
      1,
      {"sizes.json", "nested deeper than 64 levels"});
}

TEST_F(HostileInputTest, DeeplyNestedBundleManifestAndConfigAreRefused) {
  const fs::path bundle = dir_ / "bundle";
  fs::create_directories(bundle);
  WriteFileAtomically(bundle / "manifest.json", Deep());
  WriteFileAtomically(bundle / "weights.bin", "WOCLINW");
  ExpectRefused(testing::RunWoc({"export", "--check", bundle.string()}),
                1,
                {"manifest.json", "nested deeper than 64 levels"});
  const fs::path recording = Recording();
  ExpectRefused(testing::RunWoc({"detect",
                     recording.string(),
                     "--out",
                     (dir_ / "out").string(),
                     "--model",
                     bundle.string(),
                     "-q"}),
                1,
                {"manifest.json", "nested deeper than 64 levels"});

  const fs::path config = dir_ / "config.json";
  WriteFileAtomically(config, WithValue(nlohmann::json{{"frames", "@"}}, Deep()));
  ExpectRefused(testing::RunWoc({"synth", "--config", config.string(), "--out", (dir_ / "s").string()}),
                1,
                {"config.json", "nested deeper than 64 levels"});
}

TEST_F(HostileInputTest, DeeplyNestedManifestRecordIsRefusedNamingTheLine) {
  const fs::path manifest = dir_ / "m.jsonl";
  const nlohmann::json record = {
      {"id", "a"}, {"class", "human"}, {"source", "local"}, {"path", "a.png"}, {"boxes", "@"}};
  nlohmann::json valid = record;
  valid.erase("boxes");
  WriteFileAtomically(manifest, valid.dump() + "\n" + WithValue(record, Deep()) + "\n");
  ExpectRefused(testing::RunWoc({"dataset", "check", manifest.string()}),
                1,
                {"m.jsonl:2", "nested deeper than 64 levels"});
}

TEST_F(HostileInputTest, ImplausibleIntrinsicsAreRefusedNamingTheKey) {
  struct Case {
    const char* key;
    double value;
    const char* record;
  };
  for (const Case& c : {Case{"width", 65536, "depth.width"},
                        Case{"width", 100000, "depth.width"},
                        Case{"fx", 1e-100, "depth.fx"},
                        Case{"fy", 1e300, "depth.fy"}}) {
    const fs::path recording = Recording();
    nlohmann::json calibration = ReadJson(recording / "calibration.json");
    calibration["depth"][c.key] = c.value;
    if (std::string(c.key) == "width") calibration["depth"]["height"] = c.value;
    WriteFileAtomically(recording / "calibration.json", calibration.dump());
    for (const std::string command : {"detect", "calibrate"}) {
      std::vector<std::string> args = {command, recording.string(), "-q"};
      if (command == "detect") args.insert(args.end(), {"--out", (dir_ / "out").string()});
      ExpectRefused(testing::RunWoc(args), 1, {"calibration.json", c.record});
    }
    fs::remove_all(recording);
  }
}

TEST_F(HostileInputTest, LabelClassesCannotLeaveTheOutputFolder) {
  const fs::path escaped = dir_ / "escaped";
  for (const std::string& name : {std::string("../../escaped"),
                                  (dir_ / "absolute").string(),
                                  std::string(".."),
                                  std::string("a/b")}) {
    const fs::path recording = Recording();
    nlohmann::json labels = ReadJson(recording / "labels.json");
    for (auto& frame : labels["frames"]) {
      for (auto& object : frame["objects"]) object["class"] = name;
    }
    WriteFileAtomically(recording / "labels.json", labels.dump());
    const fs::path out = dir_ / "out" / "inner";
    ExpectRefused(testing::RunWoc({"detect", recording.string(), "--out", out.string(), "-q"}),
                  1,
                  {"labels.json", "].objects[0].class", "expected a class name of"});
    EXPECT_FALSE(fs::exists(escaped)) << name;
    EXPECT_FALSE(fs::exists(dir_ / "absolute")) << name;
    EXPECT_FALSE(fs::exists(out / "crops")) << name;
    fs::remove_all(recording);
  }
}

// Reads the woc binary must not block on: each run has a deadline, so a hang fails the test.
testing::ChildResult RunWithin(std::vector<std::string> args, double seconds = 30) {
  testing::ChildOptions options;
  options.deadline_seconds = seconds;
  return testing::RunWocChild(std::move(args), options);
}

void ExpectRefusedInTime(const testing::ChildResult& result,
                         const std::vector<int>& exit_codes,
                         const std::vector<std::string>& needles) {
  EXPECT_FALSE(result.timed_out) << "still running after " << result.seconds
                                 << " s: " << result.err;
  EXPECT_NE(std::find(exit_codes.begin(), exit_codes.end(), result.exit_code), exit_codes.end())
      << result.exit_code << ": " << result.err;
  for (const std::string& needle : needles) {
    EXPECT_NE(result.err.find(needle), std::string::npos) << "'" << needle << "' in " << result.err;
  }
}

// A FIFO where a file is expected (here with no writer, so opening it would block for ever) is
// refused at once, naming the path and what it is.
TEST_F(HostileInputTest, FifosAsInputsAreRefusedWithoutBlocking) {
  const fs::path recording = Recording();
  fs::remove(recording / "groundtruth.txt");
  ASSERT_EQ(::mkfifo((recording / "groundtruth.txt").c_str(), 0600), 0);
  ExpectRefusedInTime(
      RunWithin({"detect", recording.string(), "--out", (dir_ / "out").string(), "-q"}),
      {1},
      {(recording / "groundtruth.txt").string(), "is a FIFO; expected a regular file"});

  const fs::path fifo = dir_ / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  ExpectRefusedInTime(
      RunWithin({"synth", "--out", (dir_ / "s").string(), "--config", fifo.string()}),
      {1, 2},
      {"--config " + fifo.string(), "is a FIFO"});
  ExpectRefusedInTime(RunWithin({"--config", fifo.string(), "info"}), {1, 2}, {"is a FIFO"});
  ExpectRefusedInTime(RunWithin({"features",
                                 (dir_ / "data").string(),
                                 "--out",
                                 (dir_ / "c.h5").string(),
                                 "--groups",
                                 fifo.string()}),
                      {1, 2},
                      {"--groups", fifo.string(), "is a FIFO"});
  ExpectRefusedInTime(
      RunWithin({"dataset", "check", fifo.string()}), {1, 2}, {fifo.string(), "is a FIFO"});
  EXPECT_FALSE(fs::exists(dir_ / "out" / "summary.json"));
}

// woc report reads each run's evaluation.json: nested too deep, or a FIFO, it is refused naming
// the file, and nothing is written.
TEST_F(HostileInputTest, WocReportRefusesHostileEvaluationFiles) {
  const fs::path a = dir_ / "a", b = dir_ / "b";
  fs::create_directories(a);
  fs::create_directories(b);
  WriteFileAtomically(a / "evaluation.json", Deep());
  ASSERT_EQ(::mkfifo((b / "evaluation.json").c_str(), 0600), 0);
  ExpectRefused(
      testing::RunWoc({"report", a.string(), b.string(), "--out", (dir_ / "r").string(), "-q"}),
      1,
      {"evaluation.json", "nested deeper than 64 levels"});
  ExpectRefusedInTime(
      RunWithin({"report", b.string(), b.string(), "--out", (dir_ / "r").string(), "-q"}),
      {1},
      {(b / "evaluation.json").string(), "is a FIFO; expected a regular file"});
  EXPECT_FALSE(fs::exists(dir_ / "r"));
}

// /dev/zero never ends: as a config or a manifest it is refused before a byte is read, within
// a memory limit far below what reading it would take.
TEST_F(HostileInputTest, DevicesAsInputsAreRefusedAtOnce) {
  constexpr int64_t kLimit = int64_t{3} << 30;
  const std::string woc = testing::WocBinary().string();
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{
            woc, "synth", "--out", (dir_ / "s").string(), "--config", "/dev/zero"},
        std::vector<std::string>{woc, "dataset", "check", "/dev/zero"},
        std::vector<std::string>{woc,
                                 "detect",
                                 Recording().string(),
                                 "--out",
                                 (dir_ / "out").string(),
                                 "--size-table",
                                 "/dev/zero"}}) {
    const auto result = testing::RunProcessWithMemoryLimit(args, kLimit);
    EXPECT_TRUE(result.exit_code == 1 || result.exit_code == 2) << result.exit_code << result.err;
    EXPECT_NE(result.err.find("/dev/zero"), std::string::npos) << result.err;
    EXPECT_NE(result.err.find("is a character device"), std::string::npos) << result.err;
    EXPECT_LT(result.peak_rss_kb, 512 * 1024) << args[1];
  }
}

// Each kind of file has a cap suited to it, checked from the size before reading: a sparse file
// of 1.5 GB costs nothing to make and would cost that much memory to read.
TEST_F(HostileInputTest, OversizedFilesAreRefusedFromTheirSizeStatingTheCap) {
  const auto sparse = [&](const fs::path& path, int64_t bytes) {
    fs::remove(path);
    testing::WriteTextFile(path, "{");
    fs::resize_file(path, static_cast<uintmax_t>(bytes));
  };
  constexpr int64_t kHuge = int64_t{1536} << 20;
  const fs::path recording = Recording();
  sparse(recording / "calibration.json", kHuge);
  auto result = testing::RunProcessWithMemoryLimit(
      {testing::WocBinary().string(), "calibrate", recording.string(), "-q"}, int64_t{3} << 30);
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("calibration.json: expected a file of at most " +
                            std::to_string(kMaxSettingsFileBytes) + " bytes, found " +
                            std::to_string(kHuge) + " bytes"),
            std::string::npos)
      << result.err;
  EXPECT_LT(result.peak_rss_kb, 512 * 1024);

  const fs::path bundle = dir_ / "bundle";
  fs::create_directories(bundle);
  sparse(bundle / "manifest.json", kHuge);
  result = testing::RunProcessWithMemoryLimit(
      {testing::WocBinary().string(), "export", "--check", bundle.string()}, int64_t{3} << 30);
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("at most " + std::to_string(kMaxJsonFileBytes) + " bytes"),
            std::string::npos)
      << result.err;
  EXPECT_LT(result.peak_rss_kb, 512 * 1024);

  const fs::path config = dir_ / "config.json";
  sparse(config, kMaxSettingsFileBytes + 1);
  result = testing::RunProcess({testing::WocBinary().string(),
                                "synth",
                                "--out",
                                (dir_ / "s").string(),
                                "--config",
                                config.string()});
  EXPECT_TRUE(result.exit_code == 1 || result.exit_code == 2) << result.err;
  EXPECT_NE(
      result.err.find("expected a file of at most " + std::to_string(kMaxSettingsFileBytes) +
                      " bytes, found " + std::to_string(kMaxSettingsFileBytes + 1) + " bytes"),
      std::string::npos)
      << result.err;
  EXPECT_FALSE(fs::exists(dir_ / "s"));
}

// A manifest is streamed line by line: a line beyond the bound is refused with its number, and
// memory stays near one line however large the file is.
TEST_F(HostileInputTest, ManifestLinesAreBoundedAndStreamed) {
  const fs::path manifest = dir_ / "m.jsonl";
  testing::WriteTextFile(manifest, "# a comment\n" + std::string(kMaxLineBytes + 10, ' ') + "x\n");
  const auto result = testing::RunWoc({"dataset", "check", manifest.string()});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("m.jsonl:2: expected a line of at most " +
                            std::to_string(kMaxLineBytes) + " bytes"),
            std::string::npos)
      << result.err;
}

}  // namespace
}  // namespace woc
