// Hostile inputs of issue 10 through the real binary: deeply nested JSON in every file a user
// can hand to woc, implausible intrinsics, and label classes that try to leave the output
// folder. Each must end in exit status 1 or 2 with a message naming the file, never in a crash,
// and nothing may be written outside the output folder.
#include <filesystem>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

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

}  // namespace
}  // namespace woc
