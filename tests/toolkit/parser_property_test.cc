// Property test for every parser: thousands of random mutations of valid inputs (the fuzz
// corpus) must each end in a result or an InputError, never in another exception or a crash;
// and the round-trip checks the fuzz entries run must catch a writer that loses a field.
// Under scripts/test.sh --sanitize this also catches memory errors.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <gtest/gtest.h>
#include <iterator>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "parser_fuzz_entries.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/perception/size_filter.h"
#include "woc/toolkit/dataset/dataset_build.h"
#include "woc/toolkit/dataset/fetch.h"
#include "woc/toolkit/dataset/image_dataset.h"
#include "woc/toolkit/dataset/manifest.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/support/csv_reader.h"
#include "woc/toolkit/support/image_check.h"

namespace woc {
namespace {

// The seed files of one fuzz target, sorted by name. Seeds named hostile-* (deep nesting and
// the like) are meant to be refused; `valid_only` leaves them out.
std::vector<std::string> ReadCorpus(const std::string& target, bool valid_only = false) {
  const std::filesystem::path folder = testing::SourceDir() / "tests/fuzz/corpus" / target;
  std::vector<std::filesystem::path> files;
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator(folder, error)) {
    const bool hostile = entry.path().filename().string().rfind("hostile-", 0) == 0;
    if (entry.is_regular_file() && !(valid_only && hostile)) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  std::vector<std::string> seeds;
  for (const auto& file : files) seeds.push_back(ReadFile(file));
  return seeds;
}

std::string Mutate(const std::string& seed, std::mt19937& random) {
  std::string text = seed;
  const int edits = 1 + static_cast<int>(random() % 8);
  static const char kInteresting[] = "{}[]\":,<>/()-0123456789 \n\t\\x";
  for (int e = 0; e < edits; ++e) {
    const size_t position = text.empty() ? 0 : random() % text.size();
    switch (random() % 6) {
      case 0:  // Flip a byte.
        if (!text.empty()) text[position] = static_cast<char>(random());
        break;
      case 1:  // Insert a syntax character.
        text.insert(position, 1, kInteresting[random() % (sizeof(kInteresting) - 1)]);
        break;
      case 2:  // Delete a run.
        text.erase(position, random() % 12);
        break;
      case 3:  // Truncate.
        text.resize(position);
        break;
      case 4: {  // Duplicate a chunk.
        const std::string chunk = text.substr(position, random() % 40);
        text.insert(random() % (text.size() + 1), chunk);
        break;
      }
      default: {  // Insert a number out of the range of int, int64, uint64 or double.
        static const char* const kNumbers[] = {"-99999999999",
                                               "4294967296",
                                               "4294967297",
                                               "18446744073709551616",
                                               "-9223372036854775809",
                                               "1e999",
                                               "-1e400",
                                               "1.5",
                                               "-0"};
        text.insert(position, kNumbers[random() % std::size(kNumbers)]);
        break;
      }
    }
  }
  return text;
}

// Each seed of `target` as it is, then mutations of the seeds in turn: 3000 inputs in all.
void RunMutations(const std::string& target,
                  const std::function<void(const uint8_t*, size_t)>& entry) {
  const std::vector<std::string> seeds = ReadCorpus(target);
  ASSERT_FALSE(seeds.empty()) << "no seed inputs in tests/fuzz/corpus/" << target;
  std::mt19937 random(12345);
  for (int i = 0; i < 3000; ++i) {
    const std::string& seed = seeds[static_cast<size_t>(i) % seeds.size()];
    const std::string input = static_cast<size_t>(i) < seeds.size() ? seed : Mutate(seed, random);
    EXPECT_NO_THROW(entry(reinterpret_cast<const uint8_t*>(input.data()), input.size()))
        << "input: " << input;
  }
}

// Each seed of `target` with 100,000 levels of nesting put in place of a value: after each of
// its first 20 colons and opening brackets (issue 10: such input once overflowed the stack).
void RunDeepNesting(const std::string& target,
                    const std::function<void(const uint8_t*, size_t)>& entry) {
  const std::vector<std::string> seeds = ReadCorpus(target);
  ASSERT_FALSE(seeds.empty()) << "no seed inputs in tests/fuzz/corpus/" << target;
  const std::string deep = std::string(100000, '[') + std::string(100000, ']');
  for (const std::string& seed : seeds) {
    int places = 0;
    for (size_t i = 0; i < seed.size() && places < 20; ++i) {
      if (seed[i] != ':' && seed[i] != '[') continue;
      ++places;
      const std::string input = seed.substr(0, i + 1) + deep + seed.substr(i + 1);
      EXPECT_NO_THROW(entry(reinterpret_cast<const uint8_t*>(input.data()), input.size()))
          << target << ": nesting after byte " << i;
    }
    EXPECT_NO_THROW(entry(reinterpret_cast<const uint8_t*>(deep.data()), deep.size())) << target;
  }
}

TEST(ParserPropertyTest, DeepNestingInEveryJsonParser) {
  RunDeepNesting("manifest", fuzz::FuzzManifestRecord);
  RunDeepNesting("bing", fuzz::FuzzBingResponse);
  RunDeepNesting("dataset_index", fuzz::FuzzDatasetIndex);
  RunDeepNesting("model_description", fuzz::FuzzModelDescription);
  RunDeepNesting("calibration", fuzz::FuzzCalibration);
  RunDeepNesting("labels", fuzz::FuzzRecordingLabels);
  RunDeepNesting("size_table", fuzz::FuzzSizeTable);
  RunDeepNesting("model_bundle", fuzz::FuzzModelBundle);
  RunDeepNesting("url_map", fuzz::FuzzDownloadCacheIndex);
}

TEST(ParserPropertyTest, ManifestRecord) { RunMutations("manifest", fuzz::FuzzManifestRecord); }
TEST(ParserPropertyTest, InriaAnnotation) { RunMutations("inria", fuzz::FuzzInriaAnnotation); }
TEST(ParserPropertyTest, VocAnnotation) { RunMutations("voc", fuzz::FuzzVocAnnotation); }
TEST(ParserPropertyTest, BingResponse) { RunMutations("bing", fuzz::FuzzBingResponse); }
TEST(ParserPropertyTest, DatasetIndex) { RunMutations("dataset_index", fuzz::FuzzDatasetIndex); }
TEST(ParserPropertyTest, Csv) { RunMutations("csv", fuzz::FuzzCsv); }
TEST(ParserPropertyTest, ModelDescription) {
  RunMutations("model_description", fuzz::FuzzModelDescription);
}
TEST(ParserPropertyTest, Calibration) { RunMutations("calibration", fuzz::FuzzCalibration); }
TEST(ParserPropertyTest, RecordingLabels) { RunMutations("labels", fuzz::FuzzRecordingLabels); }
TEST(ParserPropertyTest, RecordingLists) {
  RunMutations("recording_lists", fuzz::FuzzRecordingLists);
}
TEST(ParserPropertyTest, SizeTable) { RunMutations("size_table", fuzz::FuzzSizeTable); }
TEST(ParserPropertyTest, ModelBundle) { RunMutations("model_bundle", fuzz::FuzzModelBundle); }
TEST(ParserPropertyTest, Rejects) { RunMutations("rejects", fuzz::FuzzRejects); }
TEST(ParserPropertyTest, DownloadCacheIndex) {
  RunMutations("url_map", fuzz::FuzzDownloadCacheIndex);
}
TEST(ParserPropertyTest, ImageHeader) { RunMutations("image_header", fuzz::FuzzImageHeader); }

// The seeds must be accepted, or the mutations would only ever test the first error check.
TEST(ParserPropertyTest, SeedsParse) {
  for (const std::string& seed : ReadCorpus("calibration", /*valid_only=*/true)) {
    EXPECT_NO_THROW(ParseCalibration(seed, "seed")) << seed;
  }
  for (const std::string& seed : ReadCorpus("size_table", /*valid_only=*/true)) {
    EXPECT_NO_THROW(ParseSizeTable(seed, "seed")) << seed;
  }
  for (const std::string& seed : ReadCorpus("model_description", /*valid_only=*/true)) {
    EXPECT_NO_THROW(ParseModelDescription(seed, "seed")) << seed;
  }
  for (const std::string& seed : ReadCorpus("dataset_index", /*valid_only=*/true)) {
    EXPECT_FALSE(ParseDatasetIndex(seed, "seed").empty()) << seed;
  }
  for (const std::string& seed : ReadCorpus("csv", /*valid_only=*/true)) {
    EXPECT_FALSE(ParseCsv(seed, "seed").rows.empty()) << seed;
  }
  for (const std::string& seed : ReadCorpus("rejects", /*valid_only=*/true)) {
    EXPECT_FALSE(ParseRejects(seed, "seed").empty()) << seed;
  }
  for (const std::string& seed : ReadCorpus("url_map", /*valid_only=*/true)) {
    size_t skipped = 0;
    EXPECT_FALSE(DownloadCache::ParseUrlMap(seed, &skipped).empty()) << seed;
  }
  std::vector<RecordingFrame> frames(3);
  for (size_t i = 0; i < frames.size(); ++i) {
    frames[i].rgb_path = "rgb/000" + std::to_string(i + 1) + ".png";
  }
  for (const std::string& seed : ReadCorpus("labels", /*valid_only=*/true)) {
    EXPECT_NO_THROW(ParseLabels(seed, "seed", frames)) << seed;
  }
  for (const std::string& seed : ReadCorpus("recording_lists", /*valid_only=*/true)) {
    // A seed is an rgb.txt / depth.txt, an associations.txt or a groundtruth.txt.
    size_t entries = 0;
    try {
      entries = ParseTimestampList(seed, "seed").size();
    } catch (const InputError&) {
      try {
        entries = ParseAssociations(seed, "seed").size();
      } catch (const InputError&) {
        entries = ParseTrajectory(seed, "seed").size();
      }
    }
    EXPECT_GT(entries, 0u) << seed;
  }
  // Small images that decode within the fuzz target's limit, and bombs that it refuses.
  size_t decoded = 0;
  size_t too_large = 0;
  for (const std::string& seed : ReadCorpus("image_header", /*valid_only=*/true)) {
    const DecodedImage image = DecodeImageWithin(seed, 64 * 64, cv::IMREAD_UNCHANGED);
    decoded += image.ok() ? 1 : 0;
    too_large += !image.ok() && image.failure->reason == FailureReason::kTooLargePixels ? 1 : 0;
  }
  EXPECT_GE(decoded, 2u);
  EXPECT_GE(too_large, 2u);
  for (const std::string& seed : ReadCorpus("model_bundle", /*valid_only=*/true)) {
    const size_t magic = seed.find("WOCLINW");
    ASSERT_NE(magic, std::string::npos);
    EXPECT_NO_THROW(ParseModelBundle(
        std::string_view(seed).substr(0, magic), std::string_view(seed).substr(magic), "seed"));
  }
}

// The message of the InternalError that `check` throws, "(no error)" when it throws none. Any
// other exception propagates and fails the test.
template <typename Check>
std::string InternalErrorOf(const Check& check) {
  try {
    check();
  } catch (const InternalError& error) {
    return error.what();
  }
  return "(no error)";
}

// The round-trip checks the fuzz entries run on whatever parsed, given writers that lose or
// change a field or write what the parser refuses: each must fail loudly, naming the format and
// the field, where the entries once swallowed a failed second parse as bad input.
TEST(ParserPropertyTest, BrokenManifestRoundTripIsCaught) {
  const std::vector<std::string> seeds = ReadCorpus("manifest", /*valid_only=*/true);
  ASSERT_FALSE(seeds.empty());
  const ManifestRecord record = ParseManifestRecord(seeds[0], "seed", 1);
  ASSERT_FALSE(record.license.empty());
  ASSERT_FALSE(record.boxes.empty());
  EXPECT_NO_THROW(fuzz::CheckManifestRecordRoundTrip(record, FormatManifestRecord));
  std::string message = InternalErrorOf([&] {
    fuzz::CheckManifestRecordRoundTrip(record, [](ManifestRecord copy) {
      copy.license.clear();
      return FormatManifestRecord(copy);
    });
  });
  EXPECT_NE(message.find("manifest record changed in a write/parse round trip: license differs"),
            std::string::npos)
      << message;
  message = InternalErrorOf([&] {
    fuzz::CheckManifestRecordRoundTrip(record, [](ManifestRecord copy) {
      copy.boxes[0].x_max += 1;
      return FormatManifestRecord(copy);
    });
  });
  EXPECT_NE(message.find("round trip: boxes differs"), std::string::npos) << message;
  message = InternalErrorOf([&] {
    fuzz::CheckManifestRecordRoundTrip(record, [](const ManifestRecord& value) {
      return FormatManifestRecord(value).substr(0, 20);
    });
  });
  EXPECT_NE(message.find("manifest record written by woc was refused when read back ("),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("written: " + FormatManifestRecord(record).substr(0, 20)),
            std::string::npos)
      << message;
  message = InternalErrorOf([&] {
    fuzz::CheckManifestRecordRoundTrip(record, [](const ManifestRecord&) -> std::string {
      throw InputError("no place to write");
    });
  });
  EXPECT_NE(message.find("manifest record that parsed could not be written (no place to write)"),
            std::string::npos)
      << message;
}

TEST(ParserPropertyTest, BrokenCalibrationRoundTripIsCaught) {
  const std::string seed =
      ReadFile(testing::SourceDir() / "tests/fuzz/corpus/calibration/ground_plane.json");
  const Calibration calibration = ParseCalibration(seed, "seed");
  ASSERT_TRUE(calibration.ground_plane.has_value());
  const auto json_text = [](const Calibration& value) { return value.ToJson().dump(); };
  EXPECT_NO_THROW(fuzz::CheckCalibrationRoundTrip(calibration, json_text));
  std::string message = InternalErrorOf([&] {
    fuzz::CheckCalibrationRoundTrip(calibration, [&](Calibration copy) {
      copy.ground_plane.reset();
      return json_text(copy);
    });
  });
  EXPECT_NE(message.find("calibration changed in a write/parse round trip: ground_plane differs"),
            std::string::npos)
      << message;
  message = InternalErrorOf([&] {
    fuzz::CheckCalibrationRoundTrip(calibration, [&](Calibration copy) {
      copy.rgb.cx += 0.5;
      return json_text(copy);
    });
  });
  EXPECT_NE(message.find("round trip: rgb focal/centre differs"), std::string::npos) << message;
  message = InternalErrorOf([&] {
    fuzz::CheckCalibrationRoundTrip(calibration, [&](const Calibration& value) {
      nlohmann::json json = value.ToJson();
      json.erase("depth");
      return json.dump();
    });
  });
  EXPECT_NE(message.find("calibration written by woc was refused when read back ("),
            std::string::npos)
      << message;
}

TEST(ParserPropertyTest, BrokenSizeTableRoundTripIsCaught) {
  const std::string seed =
      ReadFile(testing::SourceDir() / "tests/fuzz/corpus/size_table/paper.json");
  const SizeTable table = ParseSizeTable(seed, "seed");
  ASSERT_GE(table.ranges().size(), 2u);
  const auto json_text = [](const SizeTable& value) { return value.ToJson().dump(); };
  EXPECT_NO_THROW(fuzz::CheckSizeTableRoundTrip(table, json_text));
  std::string message = InternalErrorOf([&] {
    fuzz::CheckSizeTableRoundTrip(table, [&](const SizeTable& value) {
      std::vector<SizeRange> ranges = value.ranges();
      ranges.pop_back();
      return json_text(SizeTable(ranges));
    });
  });
  EXPECT_NE(message.find("size table changed in a write/parse round trip: the number of size "
                         "ranges differs"),
            std::string::npos)
      << message;
  message = InternalErrorOf([&] {
    fuzz::CheckSizeTableRoundTrip(table, [&](const SizeTable& value) {
      std::vector<SizeRange> ranges = value.ranges();
      ranges[0].max_height_m += 0.01;
      return json_text(SizeTable(ranges));
    });
  });
  EXPECT_NE(message.find("round trip: size range '" + table.ranges()[0].class_name + "' differs"),
            std::string::npos)
      << message;
}

TEST(ParserPropertyTest, BrokenLabelsRoundTripIsCaught) {
  std::vector<RecordingFrame> frames(3);
  for (size_t i = 0; i < frames.size(); ++i) {
    frames[i].rgb_path = "rgb/000" + std::to_string(i + 1) + ".png";
  }
  const std::string seed = ReadFile(testing::SourceDir() / "tests/fuzz/corpus/labels/labels.json");
  const fuzz::FrameLabels labels = ParseLabels(seed, "seed", frames);
  ASSERT_EQ(labels[0].size(), 3u);
  ASSERT_TRUE(labels[0][2].box_rgb && labels[0][2].box_vehicle);
  const auto json_text = [&frames](const fuzz::FrameLabels& value) {
    return LabelsToJson(frames, value).dump();
  };
  EXPECT_NO_THROW(fuzz::CheckLabelsRoundTrip(frames, labels, json_text));
  std::string message = InternalErrorOf([&] {
    fuzz::CheckLabelsRoundTrip(frames, labels, [&](fuzz::FrameLabels copy) {
      copy[0][2].box_vehicle.reset();
      return json_text(copy);
    });
  });
  EXPECT_NE(message.find("labels changed in a write/parse round trip: frame 0 object 2 "
                         "box_vehicle differs"),
            std::string::npos)
      << message;
  message = InternalErrorOf([&] {
    fuzz::CheckLabelsRoundTrip(frames, labels, [&](fuzz::FrameLabels copy) {
      copy[0][0].class_name = "pallet";
      return json_text(copy);
    });
  });
  EXPECT_NE(message.find("round trip: frame 0 object 0 class differs"), std::string::npos)
      << message;
}

TEST(ParserPropertyTest, BrokenModelBundleRoundTripIsCaught) {
  const std::string seed = ReadFile(
      testing::SourceDir() / "tests/fuzz/corpus/model_bundle/one_vs_rest_standardize_platt.bin");
  const size_t magic = seed.find("WOCLINW");
  ASSERT_NE(magic, std::string::npos);
  const ModelBundle bundle = ParseModelBundle(
      std::string_view(seed).substr(0, magic), std::string_view(seed).substr(magic), "seed");
  EXPECT_NO_THROW(fuzz::CheckModelBundleRoundTrip(bundle, SerializeModelBundle));
  std::string message = InternalErrorOf([&] {
    fuzz::CheckModelBundleRoundTrip(bundle, [](ModelBundle copy) {
      std::vector<SizeRange> ranges = copy.size_table.ranges();
      ranges.pop_back();
      copy.size_table = SizeTable(ranges);
      return SerializeModelBundle(copy);
    });
  });
  EXPECT_NE(message.find("model bundle changed in a write/parse round trip: the number of size "
                         "ranges differs"),
            std::string::npos)
      << message;
  message = InternalErrorOf([&] {
    fuzz::CheckModelBundleRoundTrip(bundle, [](const ModelBundle& value) {
      SerializedModelBundle files = SerializeModelBundle(value);
      files.weights.pop_back();
      return files;
    });
  });
  EXPECT_NE(message.find("model bundle written by woc was refused when read back ("),
            std::string::npos)
      << message;
}

}  // namespace
}  // namespace woc
