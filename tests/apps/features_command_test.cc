// `woc features`, `woc features info` and `woc features merge` run as a user runs them: the real
// binary with HOG features on a few hundred generated PNG images.
#include <gtest/gtest.h>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "image_bombs.h"
#include "test_support.h"

#include "woc/toolkit/atomic_file.h"
#include "woc/toolkit/feature_cache.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using testing::TemporaryDirectory;

testing::ProcessResult Woc(std::vector<std::string> args) {
  args.insert(args.begin(), testing::WocBinary().string());
  return testing::RunProcess(args);
}

// ROOT/SPLIT/CLASS/*.png: `per_class` images of each class, one in four in test.
std::map<std::string, std::map<std::string, size_t>> MakeDataset(const fs::path& root,
                                                                 int per_class) {
  std::map<std::string, std::map<std::string, size_t>> counts;
  const char* classes[] = {"forklift", "human", "pallet"};
  cv::RNG rng(42);
  for (const char* name : classes) {
    for (int i = 0; i < per_class; ++i) {
      const std::string split = i % 4 == 0 ? "test" : "train";
      cv::Mat image(24 + i % 9, 20 + i % 7, CV_8UC3);
      rng.fill(image, cv::RNG::UNIFORM, 0, 256);
      const fs::path path = root / split / name / (std::to_string(i) + ".png");
      fs::create_directories(path.parent_path());
      cv::imwrite(path.string(), image);
      counts[name][split]++;
    }
  }
  return counts;
}

TEST(FeaturesCommandTest, BuildsDescribesAndKeepsAnUpToDateCache) {
  TemporaryDirectory dir;
  const auto counts = MakeDataset(dir / "data", 100);
  const std::string cache = (dir / "cache.h5").string();
  auto result = Woc({"features", (dir / "data").string(), "--out", cache, "--model", "hog"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("300 computed"), std::string::npos) << result.out;
  const auto summary = nlohmann::json::parse(ReadFile(cache + ".summary.json"));
  EXPECT_EQ(summary["rows_computed"], 300);
  EXPECT_EQ(summary["features"]["model_name"], "hog");

  result = Woc({"features", "info", cache, "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto info = nlohmann::json::parse(result.out);
  EXPECT_EQ(info["rows"], 300);
  EXPECT_EQ(info["model_name"], "hog");
  EXPECT_GT(info["dimension"].get<int>(), 0);
  for (const auto& [name, by_split] : counts) {
    for (const auto& [split, count] : by_split) {
      EXPECT_EQ(info["counts"][name][split].get<size_t>(), count) << name << " " << split;
    }
  }
  result = Woc({"features", "info", cache});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  for (const char* text : {"hog", "forklift", "pallet", "human", "train", "test", "300"}) {
    EXPECT_NE(result.out.find(text), std::string::npos) << text << "\n" << result.out;
  }

  // A rerun computes nothing and leaves the file as it was.
  const std::string before = ReadFile(cache);
  result = Woc({"features", (dir / "data").string(), "--out", cache, "--workers", "1"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto again = nlohmann::json::parse(ReadFile(cache + ".summary.json"));
  EXPECT_EQ(again["rows_computed"], 0);
  EXPECT_EQ(again["rows_reused"], 300);
  EXPECT_EQ(again["cache_written"], false);
  EXPECT_EQ(ReadFile(cache), before);
}

TEST(FeaturesCommandTest, ShardsMergedEqualOneRun) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 20);
  const std::string data = (dir / "data").string();
  ASSERT_EQ(Woc({"features", data, "--out", (dir / "all.h5").string()}).exit_code, 0);
  std::vector<std::string> merge = {"features", "merge", (dir / "merged.h5").string()};
  for (int k = 0; k < 3; ++k) {
    const std::string shard = (dir / ("part" + std::to_string(k) + ".h5")).string();
    const auto result =
        Woc({"features", data, "--out", shard, "--shard", std::to_string(k) + "/3", "-q"});
    ASSERT_EQ(result.exit_code, 0) << result.err;
    merge.push_back(shard);
  }
  const auto result = Woc(merge);
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("60 rows"), std::string::npos) << result.out;
  EXPECT_TRUE(
      SameFeatureSet(LoadFeatureCache(dir / "merged.h5"), LoadFeatureCache(dir / "all.h5")));
}

TEST(FeaturesCommandTest, FailedImagesExitWithThreeAndTheCacheIsWritten) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 4);
  testing::WriteTextFile(dir / "data/train/pallet/broken.png", "<html>404</html>");
  const std::string cache = (dir / "cache.h5").string();
  const auto result = Woc({"features",
                           (dir / "data").string(),
                           "--out",
                           cache,
                           "--summary",
                           (dir / "summary.json").string()});
  EXPECT_EQ(result.exit_code, 3) << result.err;
  EXPECT_NE(result.out.find("train/pallet/broken.png"), std::string::npos) << result.out;
  const auto summary = nlohmann::json::parse(ReadFile(dir / "summary.json"));
  ASSERT_EQ(summary["failures"].size(), 1u);
  EXPECT_EQ(summary["failures"][0]["reason"], "undecodable");
  EXPECT_EQ(LoadFeatureCache(cache).size(), 12u);
}

// Decoding either bomb would take 2.7 GB; refused from the header, the run stays small. The
// child's address space is capped, so a regression fails the allocation instead of the machine.
TEST(FeaturesCommandTest, DecompressionBombsAreRefusedBeforeDecoding) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 4);
  testing::WriteTextFile(dir / "data/train/human/bomb.png", testing::PngBomb(30000, 30000));
  testing::WriteTextFile(dir / "data/test/pallet/bomb.jpg", testing::JpegBomb(30000, 30000));
  const std::string cache = (dir / "cache.h5").string();
  const auto result = testing::RunProcessWithMemoryLimit({testing::WocBinary().string(),
                                                          "features",
                                                          (dir / "data").string(),
                                                          "--out",
                                                          cache,
                                                          "--model",
                                                          "hog",
                                                          "--threads",
                                                          "1"},
                                                         int64_t{1} << 30);
  EXPECT_EQ(result.exit_code, 3) << result.err;
  EXPECT_NE(result.out.find("2 too_large_pixels"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("train/human/bomb.png: too_large_pixels: image is 30000x30000 (900 "
                            "Mpx), above the limit of 64 Mpx (--max-pixels)"),
            std::string::npos)
      << result.out;
  EXPECT_LT(result.peak_rss_kb, 200 * 1024) << "peak RSS " << result.peak_rss_kb << " KB";
  const auto summary = nlohmann::json::parse(ReadFile(cache + ".summary.json"));
  EXPECT_EQ(summary["failures_by_reason"]["too_large_pixels"], 2);
  EXPECT_EQ(summary["rows_written"], 12);
  EXPECT_EQ(LoadFeatureCache(cache).size(), 12u);

  const auto refused =
      Woc({"features", (dir / "data").string(), "--out", cache, "--max-pixels", "0"});
  EXPECT_EQ(refused.exit_code, 2) << refused.err;
  EXPECT_NE(refused.err.find("--max-pixels"), std::string::npos) << refused.err;
}

TEST(FeaturesCommandTest, RealCropsGiveOneRowPerImage) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  TemporaryDirectory dir;
  const fs::path crops = *real / "crops";
  const std::string cache = (dir / "crops.h5").string();
  const auto result = Woc({"features", crops.string(), "--out", cache, "--model", "hog", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  std::map<std::string, std::map<std::string, size_t>> expected;
  size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(crops)) {
    if (entry.path().extension() != ".png") continue;
    const fs::path relative = entry.path().lexically_relative(crops);
    expected[std::next(relative.begin())->string()][relative.begin()->string()]++;
    ++files;
  }
  const FeatureCacheInfo info = ReadFeatureCacheInfo(cache);
  EXPECT_EQ(info.rows, files);
  EXPECT_EQ(info.class_names, (std::vector<std::string>{"forklift", "human", "pallet"}));
  for (const auto& [name, by_split] : info.counts) EXPECT_EQ(by_split, expected[name]) << name;
}

TEST(FeaturesCommandTest, ReportsUsageAndInputErrors) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 2);
  const std::string data = (dir / "data").string();
  auto result = Woc({"features", data});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.err.find("--out"), std::string::npos) << result.err;
  result = Woc({"features", data, "--out", (dir / "c.h5").string(), "--shard", "2/2"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.err.find("'2/2'"), std::string::npos) << result.err;
  result = Woc({"features", (dir / "missing").string(), "--out", (dir / "c.h5").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("missing"), std::string::npos) << result.err;

  testing::WriteTextFile(dir / "notes.h5", "not a cache");
  result = Woc({"features", "info", (dir / "notes.h5").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("notes.h5"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("expected an HDF5 file"), std::string::npos) << result.err;
  result = Woc({"features", data, "--out", (dir / "notes.h5").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("not a readable feature cache"), std::string::npos) << result.err;
  EXPECT_EQ(ReadFile(dir / "notes.h5"), "not a cache");
  result = Woc({"features", "merge", (dir / "m.h5").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
}

}  // namespace
}  // namespace woc
