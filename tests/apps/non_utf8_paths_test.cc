// Paths that are not UTF-8 (byte 0xFF in a folder or file name), as a user's disk may hold them:
// every command finishes its work, exits 0 and writes JSON that parses, with each path written
// as Utf8ForJson documents (the byte as the text \xFF) and recoverable from it.
#include <cctype>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "generated_features.h"
#include "test_support.h"

#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

constexpr char kBadByte[] = "\xFF";

// The bytes a Utf8ForJson text stands for, by the rule in json_input.h.
std::string Decode(const std::string& text) {
  std::string bytes;
  for (size_t i = 0; i < text.size(); ++i) {
    if (text.compare(i, 2, "\\\\") == 0) {
      bytes += '\\';
      ++i;
    } else if (text.compare(i, 2, "\\x") == 0 && i + 3 < text.size() &&
               std::isxdigit(static_cast<unsigned char>(text[i + 2])) &&
               std::isxdigit(static_cast<unsigned char>(text[i + 3]))) {
      bytes += static_cast<char>(std::stoi(text.substr(i + 2, 2), nullptr, 16));
      i += 3;
    } else {
      bytes += text[i];
    }
  }
  return bytes;
}

// Parses a JSON file woc wrote; fails the test when it is not valid JSON.
Json ReadJson(const fs::path& path) {
  Json json;
  EXPECT_NO_THROW(json = Json::parse(ReadFile(path))) << path;
  return json;
}

// nlohmann refuses to write text that is not UTF-8: a way to check a Markdown or CSV file.
bool IsUtf8(const std::string& text) {
  try {
    Json(text).dump();
    return true;
  } catch (const Json::exception&) {
    return false;
  }
}

void ExpectNoLibraryError(const testing::ProcessResult& result) {
  EXPECT_EQ(result.err.find("json.exception"), std::string::npos) << result.err;
}

// A synthetic recording with labels, in `out`/recording.
void Synth(const fs::path& out) {
  const auto result = testing::RunWoc({"synth", "--out", out.string(), "--frames", "4", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
}

TEST(NonUtf8PathsTest, SynthWritesItsSummary) {
  testing::TemporaryDirectory dir;
  const fs::path out = dir / (std::string("synth") + kBadByte);
  Synth(out);
  const Json summary = ReadJson(out / "summary.json");
  EXPECT_EQ(summary["out_dir"], (dir.path().string() + "/synth\\xFF"));
  EXPECT_EQ(Decode(summary["out_dir"]), out.string());
  EXPECT_TRUE(fs::is_regular_file(out / "recording" / "labels.json"));
}

TEST(NonUtf8PathsTest, CalibrateWritesCalibrationAndTeachInSummary) {
  testing::TemporaryDirectory dir;
  Synth(dir / "synth");
  const fs::path recording = dir / (std::string("rec") + kBadByte);
  fs::rename(dir / "synth" / "recording", recording);
  const std::string before = ReadFile(recording / "calibration.json");
  const auto result = testing::RunWoc({"calibrate", recording.string(), "--frames", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  ExpectNoLibraryError(result);
  EXPECT_NE(ReadFile(recording / "calibration.json"), before);
  const Json summary = ReadJson(recording / "teach_in.json");
  EXPECT_EQ(Decode(summary["calibration_file"]), (recording / "calibration.json").string());
}

TEST(NonUtf8PathsTest, DetectWritesSummaryFramesAndCropIndex) {
  testing::TemporaryDirectory dir;
  Synth(dir / "synth");
  const fs::path recording = dir / (std::string("rec") + kBadByte);
  fs::rename(dir / "synth" / "recording", recording);
  const fs::path out = dir / (std::string("out") + kBadByte);
  const auto result = testing::RunWoc({"detect", recording.string(), "--out", out.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  ExpectNoLibraryError(result);
  const Json summary = ReadJson(out / "summary.json");
  EXPECT_EQ(Decode(summary["recording"]), recording.string());
  EXPECT_EQ(Decode(summary["out_dir"]), out.string());
  EXPECT_EQ(Decode(summary["validation_index"]), (out / "crops" / "index.jsonl").string());
  EXPECT_EQ(summary["frames"], 4);
  EXPECT_GT(summary["crops"].get<int>(), 0);
  size_t frame_files = 0;
  for (const auto& entry : fs::directory_iterator(out / "frames")) {
    ReadJson(entry.path());
    ++frame_files;
  }
  EXPECT_EQ(frame_files, 4u);
}

// A frame whose RGB file name is not UTF-8 names its output files by the escaped stem, so the
// frame JSON can refer to them.
TEST(NonUtf8PathsTest, DetectNamesFramesOfANonUtf8RgbFile) {
  testing::TemporaryDirectory dir;
  Synth(dir / "synth");
  const fs::path recording = dir / "synth" / "recording";
  fs::remove(recording / "labels.json");
  const std::string old_name = "rgb/00000.png";
  const std::string new_name = std::string("rgb/0") + kBadByte + ".png";
  fs::rename(recording / old_name, recording / new_name);
  for (const char* list : {"rgb.txt", "associations.txt"}) {
    std::string text = ReadFile(recording / list);
    const size_t at = text.find(old_name);
    ASSERT_NE(at, std::string::npos) << list;
    text.replace(at, old_name.size(), new_name);
    WriteFileAtomically(recording / list, text);
  }
  const fs::path out = dir / "out";
  const auto result = testing::RunWoc({"detect", recording.string(), "--out", out.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const Json frame = ReadJson(out / "frames" / "0\\xFF.json");
  EXPECT_EQ(frame["rgb"], "rgb/0\\xFF.png");
  EXPECT_EQ(Decode(frame["rgb"]), new_name);
  EXPECT_TRUE(fs::is_regular_file(out / "annotated" / "0\\xFF.png"));
}

// ROOT/SPLIT/CLASS/*.png with one file name that is not UTF-8 and one of those undecodable.
fs::path MakeImageDataset(const fs::path& root) {
  cv::RNG rng(3);
  for (const char* split : {"train", "test"}) {
    for (const char* name : {"human", "pallet"}) {
      for (int i = 0; i < 3; ++i) {
        cv::Mat image(40, 24, CV_8UC3);
        rng.fill(image, cv::RNG::UNIFORM, 0, 256);
        const fs::path path = root / split / name / (std::to_string(i) + kBadByte + ".png");
        fs::create_directories(path.parent_path());
        EXPECT_TRUE(cv::imwrite(path.string(), image));
      }
    }
  }
  const fs::path broken = root / "train" / "human" / (std::string("broken") + kBadByte + ".png");
  testing::WriteTextFile(broken, "not a PNG");
  return broken;
}

TEST(NonUtf8PathsTest, FeaturesWritesCacheAndSummaryWithFailures) {
  testing::TemporaryDirectory dir;
  const fs::path dataset = dir / (std::string("data") + kBadByte);
  const fs::path broken = MakeImageDataset(dataset);
  const fs::path cache = dir / (std::string("o") + kBadByte + ".h5");
  auto result =
      testing::RunWoc({"features", dataset.string(), "--out", cache.string(), "--model", "hog", "-q"});
  // One image fails to decode: "finished with some items failed", not a failure of the run.
  ASSERT_EQ(result.exit_code, 3) << result.err;
  ExpectNoLibraryError(result);
  EXPECT_EQ(LoadFeatureCache(cache).size(), 12u);
  const Json summary = ReadJson(cache.string() + ".summary.json");
  EXPECT_EQ(Decode(summary["dataset"]), dataset.string());
  EXPECT_EQ(Decode(summary["output"]), cache.string());
  ASSERT_EQ(summary["failures"].size(), 1u);
  const Json& failure = summary["failures"][0];
  EXPECT_EQ(Decode(failure["path"]), fs::relative(broken, dataset).string());
  EXPECT_EQ(Decode(failure["id"]), fs::relative(broken, dataset).string());

  result = testing::RunWoc({"features", "info", cache.string(), "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  Json info;
  ASSERT_NO_THROW(info = Json::parse(result.out)) << result.out;
  EXPECT_EQ(Decode(info["path"]), cache.string());
}

TEST(NonUtf8PathsTest, TrainAndEvalWriteModelAndReport) {
  testing::TemporaryDirectory dir;
  const fs::path cache = dir / (std::string("c") + kBadByte + ".h5");
  WriteFeatureCache(cache, testing::GeneratedFeatures());
  const fs::path model = dir / (std::string("m") + kBadByte);
  auto result = testing::RunWoc(
      {"train", cache.string(), "--out", model.string(), "--c-grid", "0.01", "--folds", "0", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  ExpectNoLibraryError(result);
  const Json training = ReadJson(model / "training_summary.json");
  EXPECT_EQ(Decode(training["cache"]), cache.string());
  EXPECT_EQ(Decode(training["model"]), model.string());
  const Json manifest = ReadJson(model / "manifest.json");
  EXPECT_EQ(Decode(manifest["training"]["data"]["path"]), cache.string());

  const fs::path report = dir / (std::string("r") + kBadByte);
  result = testing::RunWoc({"eval", model.string(), cache.string(), "--out", report.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  ExpectNoLibraryError(result);
  const Json evaluation = ReadJson(report / "evaluation.json");
  EXPECT_EQ(Decode(evaluation["provenance"]["data_path"]), cache.string());
  EXPECT_EQ(Decode(evaluation["provenance"]["model_path"]), model.string());
  for (const char* name : {"evaluation.md", "metrics.csv", "predictions.csv"}) {
    const std::string text = ReadFile(report / name);
    EXPECT_TRUE(IsUtf8(text)) << name;
    EXPECT_NE(text.find("c\\xFF.h5"), std::string::npos) << name;
  }
}

// A class name goes into manifest.json verbatim (eval matches it against the cache), so one
// that is not UTF-8 is refused before training, with a message that says what to do.
TEST(NonUtf8PathsTest, TrainRefusesAClassNameThatIsNotUtf8) {
  testing::TemporaryDirectory dir;
  testing::GeneratedFeaturesOptions options;
  options.class_names = {"forklift", std::string("pallet") + kBadByte, "human"};
  const fs::path cache = dir / "c.h5";
  WriteFeatureCache(cache, testing::GeneratedFeatures(options));
  const fs::path model = dir / "m";
  const auto result = testing::RunWoc(
      {"train", cache.string(), "--out", model.string(), "--folds", "0", "--c-grid", "0.01", "-q"});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  ExpectNoLibraryError(result);
  EXPECT_NE(result.err.find("class name \"pallet\\xFF\" is not valid UTF-8"), std::string::npos)
      << result.err;
  EXPECT_NE(result.err.find("rename its folder"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(model));
}

TEST(NonUtf8PathsTest, DatasetFetchWritesSummaryAndIndex) {
  testing::TemporaryDirectory dir;
  const fs::path root = dir / (std::string("d") + kBadByte);
  Synth(root / "synth");
  // The import's manifest sits beside the photos, so their paths are inside its folder.
  const fs::path photos = root / "synth" / "crops" / "human";
  const fs::path manifest = root / "synth" / "crops" / "m.jsonl";
  auto result = testing::RunWoc({"dataset", "import", "--from", "folder", photos.string(), "--class", "human",
                     "--out", manifest.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const fs::path out = root / (std::string("set") + kBadByte);
  result = testing::RunWoc({"dataset", "fetch", manifest.string(), "--out", out.string(), "--train-fraction",
                "0.5", "--test-fraction", "0.5", "-q"});
  ExpectNoLibraryError(result);
  ASSERT_TRUE(result.exit_code == 0 || result.exit_code == 3) << result.err;
  const Json summary = ReadJson(out / "summary.json");
  EXPECT_EQ(Decode(summary.at("dataset").get<std::string>()), fs::absolute(out).string())
      << summary.at("dataset");
  EXPECT_TRUE(IsUtf8(ReadFile(out / "index.jsonl")));
}

}  // namespace
}  // namespace woc
