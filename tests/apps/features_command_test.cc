// `woc features`, `woc features info` and `woc features merge` run as a user runs them: the real
// binary with HOG features on a few hundred generated PNG images, and with the tests' tiny CNN
// on each inference engine.
#include <csignal>
#include <cstdio>
#include <gtest/gtest.h>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include "image_bombs.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using testing::TemporaryDirectory;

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
  auto result = testing::RunWoc({"features", (dir / "data").string(), "--out", cache, "--model", "hog"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("300 computed"), std::string::npos) << result.out;
  const auto summary = nlohmann::json::parse(ReadFile(cache + ".summary.json"));
  EXPECT_EQ(summary["rows_computed"], 300);
  EXPECT_EQ(summary["features"]["model_name"], "hog");

  result = testing::RunWoc({"features", "info", cache, "--json"});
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
  result = testing::RunWoc({"features", "info", cache});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  for (const char* text : {"hog", "forklift", "pallet", "human", "train", "test", "300"}) {
    EXPECT_NE(result.out.find(text), std::string::npos) << text << "\n" << result.out;
  }

  // A rerun computes nothing and leaves the file as it was.
  const std::string before = ReadFile(cache);
  result = testing::RunWoc({"features", (dir / "data").string(), "--out", cache, "--workers", "1"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto again = nlohmann::json::parse(ReadFile(cache + ".summary.json"));
  EXPECT_EQ(again["rows_computed"], 0);
  EXPECT_EQ(again["rows_reused"], 300);
  EXPECT_EQ(again["cache_written"], false);
  EXPECT_EQ(ReadFile(cache), before);
}

// Crops cut from one photo: `woc features --groups` records each crop's photo in the cache, and
// `woc train` then deals its cross-validation folds by photo.
TEST(FeaturesCommandTest, GroupsFileGroupsTheRowsAndTrainFoldsByThem) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 40);
  // Three crops of a class per photo, paths relative to the CSV's folder as in crops.csv.
  std::string csv = "path,class,photo,box_in_photo\n";
  for (const char* name : {"forklift", "human", "pallet"}) {
    for (int i = 0; i < 40; ++i) {
      csv += std::string("data/") + (i % 4 == 0 ? "test/" : "train/") + name + "/" +
             std::to_string(i) + ".png," + name + "," + name + "-photo-" + std::to_string(i / 3) +
             ",\"0,0,10,10\"\n";
    }
  }
  csv += "data/train/pallet/gone.png,pallet,pallet-photo-99,\"0,0,1,1\"\n";
  testing::WriteTextFile(dir / "photos.csv", csv);
  const std::string cache = (dir / "cache.h5").string();
  auto result = testing::RunWoc({"features",
                     (dir / "data").string(),
                     "--out",
                     cache,
                     "--model",
                     "hog",
                     "--groups",
                     (dir / "photos.csv").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("groups   120 of 120 rows in 42 groups\n"), std::string::npos)
      << result.out;
  EXPECT_NE(result.out.find("photos.csv, column \"photo\", 121 rows\n"), std::string::npos)
      << result.out;
  EXPECT_NE(result.out.find("120 images listed, 0 not listed (no group); 1 paths not in the "
                            "dataset\n"),
            std::string::npos)
      << result.out;

  result = testing::RunWoc({"features", "info", cache});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("groups       42 groups over 120 rows"), std::string::npos)
      << result.out;
  result = testing::RunWoc({"features", "info", cache, "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(nlohmann::json::parse(result.out)["rows_with_group"], 120);

  const std::string model = (dir / "model").string();
  result = testing::RunWoc({"train", cache, "--out", model, "--c-grid", "0.1", "--folds", "3", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  // 14 photos per class hold training crops.
  EXPECT_NE(result.out.find("3-fold cross-validation by group (42 groups; seed 1"),
            std::string::npos)
      << result.out;
  const auto summary =
      nlohmann::json::parse(ReadFile(std::filesystem::path(model) / "training_summary.json"));
  EXPECT_EQ(summary["training"]["folds_by"], "group");
  EXPECT_EQ(summary["training"]["cv_groups"], 42);

  // A groups file without a photo column is refused, naming the file.
  testing::WriteTextFile(dir / "bad.csv", "path,class\ndata/train/pallet/1.png,pallet\n");
  result = testing::RunWoc({"features",
                (dir / "data").string(),
                "--out",
                cache,
                "--model",
                "hog",
                "--groups",
                (dir / "bad.csv").string()});
  EXPECT_EQ(result.exit_code, 1) << result.out;
  EXPECT_NE(result.err.find("bad.csv:1: expected a header with the columns \"path\" and "
                            "\"group\" (or \"photo\"), found the columns path, class"),
            std::string::npos)
      << result.err;
}

TEST(FeaturesCommandTest, AugmentFlipGivesMirrorRowsThatTrainAugmentTrainsOn) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 40);
  const std::string data = (dir / "data").string();
  const std::string cache = (dir / "cache.h5").string();
  auto result = testing::RunWoc({"features", data, "--out", cache, "--model", "hog", "--augment", "flip"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("240 computed"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("augment  flip: 120 of the images are mirror images"),
            std::string::npos)
      << result.out;
  result = testing::RunWoc({"features", "info", cache, "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(nlohmann::json::parse(result.out)["rows_augmented"], 120);

  const std::string model = (dir / "model").string();
  result = testing::RunWoc({"train", cache, "--out", model, "--c-grid", "0.1", "--folds", "3", "--augment",
                "flip", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("on 90 rows"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("+ 90 flip rows (derived from training rows)"), std::string::npos)
      << result.out;
  const auto summary =
      nlohmann::json::parse(ReadFile(std::filesystem::path(model) / "training_summary.json"));
  EXPECT_EQ(summary["training"]["augmented_rows"], 90);
  EXPECT_EQ(summary["training"]["options"]["augment"], "flip");

  // Without --augment the mirror rows are left out, and the summary says so.
  result = testing::RunWoc({"train", cache, "--out", (dir / "plain").string(), "--c-grid", "0.1", "--folds",
                "3", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("90 derived rows of split 'train' not trained on (train with "
                            "--augment to use them)"),
            std::string::npos)
      << result.out;

  // Evaluation scores the test split's own 30 images only.
  result = testing::RunWoc({"eval", model, cache, "--out", (dir / "report").string(), "--bootstrap", "0"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.err.find("skipped 30 derived rows (--augment) of split 'test'"),
            std::string::npos)
      << result.err;
  EXPECT_EQ(nlohmann::json::parse(ReadFile(dir / "report" / "evaluation.json"))["result"]["rows"],
            30);

  // A run without --augment drops the mirror rows again; an unknown augmentation is a usage
  // error naming the valid ones.
  result = testing::RunWoc({"features", data, "--out", cache, "--model", "hog"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("0 computed, 0 resumed, 120 reused, 120 dropped (120 derived rows"),
            std::string::npos)
      << result.out;
  // Training on mirror rows the cache no longer has is refused, saying how to make them.
  result = testing::RunWoc({"train",
                            cache,
                            "--out",
                            (dir / "no-mirrors").string(),
                            "--c-grid",
                            "0.1",
                            "--folds",
                            "3",
                            "--augment",
                            "flip",
                            "-q"});
  EXPECT_EQ(result.exit_code, 1) << result.out;
  EXPECT_NE(result.err.find(cache + ": --augment flip: the cache has no flip rows (mirror "
                                    "images) to train on; make them with woc features DATASET "
                                    "--out CACHE --augment flip"),
            std::string::npos)
      << result.err;
  result = testing::RunWoc({"features", data, "--out", cache, "--model", "hog", "--augment", "mirror"});
  EXPECT_EQ(result.exit_code, 2) << result.out;
  EXPECT_NE(result.err.find("none"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("flip"), std::string::npos) << result.err;
}

TEST(FeaturesCommandTest, ShardsMergedEqualOneRun) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 20);
  const std::string data = (dir / "data").string();
  ASSERT_EQ(testing::RunWoc({"features", data, "--out", (dir / "all.h5").string()}).exit_code, 0);
  std::vector<std::string> merge = {"features", "merge", "--out", (dir / "merged.h5").string()};
  for (int k = 0; k < 3; ++k) {
    const std::string shard = (dir / ("part" + std::to_string(k) + ".h5")).string();
    const auto result =
        testing::RunWoc({"features", data, "--out", shard, "--shard", std::to_string(k) + "/3", "-q"});
    ASSERT_EQ(result.exit_code, 0) << result.err;
    merge.push_back(shard);
  }
  const auto result = testing::RunWoc(merge);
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
  const auto result = testing::RunWoc({"features",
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
      testing::RunWoc({"features", (dir / "data").string(), "--out", cache, "--max-pixels", "0"});
  EXPECT_EQ(refused.exit_code, 2) << refused.err;
  EXPECT_NE(refused.err.find("--max-pixels"), std::string::npos) << refused.err;
}

TEST(FeaturesCommandTest, RealCropsGiveOneRowPerImage) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  TemporaryDirectory dir;
  const fs::path crops = *real / "crops";
  const std::string cache = (dir / "crops.h5").string();
  const auto result = testing::RunWoc({"features", crops.string(), "--out", cache, "--model", "hog", "-q"});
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

// The tiny Caffe net (which oneDNN runs whole) as model "tiny" in `dir`.
std::vector<std::string> TinyModelArgs(const fs::path& dir) {
  testing::WriteTinyModel(dir, testing::TinyNetwork::Random(11));
  return {"--model", "tiny", "--model-dir", dir.string(), "--threads", "1"};
}

testing::ProcessResult Features(const fs::path& data,
                                const fs::path& cache,
                                const std::vector<std::string>& model_args,
                                const std::string& engine) {
  std::vector<std::string> args = {"features", data.string(), "--out", cache.string()};
  args.insert(args.end(), model_args.begin(), model_args.end());
  if (!engine.empty()) args.insert(args.end(), {"--engine", engine});
  return testing::RunWoc(args);
}

TEST(FeaturesCommandTest, TheEngineChosenIsRecordedInTheCacheAndTheSummary) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 4);
  const auto model = TinyModelArgs(dir / "models");
  for (const std::string engine : {"opencv", "onednn"}) {
    SCOPED_TRACE(engine);
    const fs::path cache = dir / (engine + ".h5");
    auto result = Features(dir / "data", cache, model, engine);
    ASSERT_EQ(result.exit_code, 0) << result.err;
    EXPECT_NE(result.out.find("  engine   " + engine + "\n"), std::string::npos) << result.out;
    const auto summary = nlohmann::json::parse(ReadFile(cache.string() + ".summary.json"));
    EXPECT_EQ(summary["rows_computed"], 12);
    EXPECT_EQ(summary["engine"], engine);
    EXPECT_EQ(summary["engine_note"], "");
    EXPECT_EQ(summary["cache_engine"], engine);
    EXPECT_EQ(ReadFeatureCacheInfo(cache).engine, engine);

    result = testing::RunWoc({"features", "info", cache.string()});
    ASSERT_EQ(result.exit_code, 0) << result.err;
    EXPECT_NE(result.out.find("  engine       " + engine + "\n"), std::string::npos) << result.out;
    result = testing::RunWoc({"features", "info", cache.string(), "--json"});
    ASSERT_EQ(result.exit_code, 0) << result.err;
    EXPECT_EQ(nlohmann::json::parse(result.out)["engine"], engine);
  }
  // Same identity whichever engine ran, so the caches are interchangeable and merge.
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "opencv.h5").identity,
            ReadFeatureCacheInfo(dir / "onednn.h5").identity);

  // New images added by the other engine: the cache says both made its rows.
  cv::RNG rng(7);
  for (int i = 0; i < 3; ++i) {
    cv::Mat image(30, 26, CV_8UC3);
    rng.fill(image, cv::RNG::UNIFORM, 0, 256);
    cv::imwrite((dir / "data" / "train" / "pallet" / ("new" + std::to_string(i) + ".png")).string(),
                image);
  }
  const auto result = Features(dir / "data", dir / "opencv.h5", model, "onednn");
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("3 computed, 0 resumed, 12 reused"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("15 rows, written, engine onednn+opencv\n"), std::string::npos)
      << result.out;
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "opencv.h5").engine, "onednn+opencv");

  // Rows both engines computed agree to rounding, not to the bit: merge refuses them, and says
  // why.
  const auto merged = testing::RunWoc({"features",
                                       "merge",
                                       "--out",
                                       (dir / "merged.h5").string(),
                                       (dir / "onednn.h5").string(),
                                       (dir / "opencv.h5").string()});
  EXPECT_EQ(merged.exit_code, 1) << merged.err;
  EXPECT_NE(merged.err.find("different feature values (the caches' engines are onednn and "
                            "onednn+opencv, which agree to rounding, not to the bit"),
            std::string::npos)
      << merged.err;
}

// --int8 end to end: calibrated on the training split only, recorded in the cache, carried into
// the trained model and its vehicle bundle, refused where it cannot apply.
TEST(FeaturesCommandTest, Int8IsCalibratedOnTrainingImagesAndTravelsToTheBundle) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 8);  // 6 train and 2 test images per class.
  std::vector<std::string> model = TinyModelArgs(dir / "models");
  model.push_back("--int8");
  const fs::path cache = dir / "int8.h5";
  auto result = Features(dir / "data", cache, model, "");
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("int8 calibration: 18 images of split 'train': int8 ("),
            std::string::npos) << result.out;
  const auto summary = nlohmann::json::parse(ReadFile(cache.string() + ".summary.json"));
  EXPECT_EQ(summary["engine"], "onednn-int8");
  EXPECT_EQ(summary["rows_computed"], 24);
  const FeatureCacheInfo info = ReadFeatureCacheInfo(cache);
  ASSERT_TRUE(info.int8.has_value());
  EXPECT_EQ(info.int8->samples, 18);
  EXPECT_NE(info.identity.preprocessing.find(" int8=" + Int8Digest(*info.int8)), std::string::npos);
  result = testing::RunWoc({"features", "info", cache.string()});
  // The tiny network has one step that may run on int8 (fc7: conv1 reads the input).
  EXPECT_EQ(info.int8->step_errors.size(), 1u);
  EXPECT_NE(result.out.find("  precision    " + DescribePrecision(info.int8)), std::string::npos)
      << result.out;
  EXPECT_NE(result.out.find(" of 1 steps, calibrated on 18 crops, digest " + Int8Digest(*info.int8)),
            std::string::npos) << result.out;

  // An FP32 cache of the same model is other features.
  ASSERT_EQ(Features(dir / "data", dir / "fp32.h5", TinyModelArgs(dir / "models"), "").exit_code, 0);
  EXPECT_NE(ReadFeatureCacheInfo(dir / "fp32.h5").identity, info.identity);
  EXPECT_FALSE(ReadFeatureCacheInfo(dir / "fp32.h5").int8.has_value());

  const std::string trained = (dir / "model").string();
  result = testing::RunWoc({"train", cache.string(), "--out", trained, "--folds", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  result = testing::RunWoc({"export", "--check", trained});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("engine onednn-int8, " + DescribePrecision(info.int8)),
            std::string::npos) << result.out;

  // Where int8 cannot apply, the run says why and writes nothing.
  std::vector<std::string> opencv = model;
  opencv.insert(opencv.end(), {"--engine", "opencv"});
  result = Features(dir / "data", dir / "x.h5", opencv, "");
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("int8 features run on the oneDNN engine only"), std::string::npos)
      << result.err;
  fs::create_directories(dir / "flat" / "human");
  cv::imwrite((dir / "flat" / "human" / "a.png").string(), cv::Mat(20, 20, CV_8UC3, cv::Scalar(9)));
  result = Features(dir / "flat", dir / "y.h5", model, "");
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("int8 calibration needs images of split 'train'"), std::string::npos)
      << result.err;
  EXPECT_FALSE(fs::exists(dir / "x.h5"));
  EXPECT_FALSE(fs::exists(dir / "y.h5"));
}

// Several --layer: one cache of the recipes side by side, equal column by column to caches of
// each alone; training takes one (--recipe) or chooses (--select-recipe), eval finds the model's.
TEST(FeaturesCommandTest, SeveralLayersGiveOneCacheThatTrainAndEvalTakeApart) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 8);
  const auto model = TinyModelArgs(dir / "models");
  std::vector<std::string> both = model;
  both.insert(both.end(), {"--layer", "fc7", "--layer", "conv1_mean"});
  const fs::path cache = dir / "both.h5";
  auto result = Features(dir / "data", cache, both, "onednn");
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const FeatureSet set = LoadFeatureCache(cache);
  EXPECT_EQ(set.identity.layer, "recipes:relu7,relu1");
  EXPECT_EQ(set.identity.dimension, 9);  // 5 + 4.
  for (const auto& [layer, first_column] : {std::pair<std::string, int>{"fc7", 0},
                                            std::pair<std::string, int>{"conv1_mean", 5}}) {
    std::vector<std::string> alone = model;
    alone.insert(alone.end(), {"--layer", layer});
    const fs::path single = dir / (layer + ".h5");
    ASSERT_EQ(Features(dir / "data", single, alone, "onednn").exit_code, 0);
    const FeatureSet part = LoadFeatureCache(single);
    ASSERT_EQ(part.rows.size(), set.rows.size());
    EXPECT_LT(cv::norm(part.features,
                       set.features.colRange(first_column, first_column + part.identity.dimension),
                       cv::NORM_INF),
              1e-6)
        << layer;
  }
  result = testing::RunWoc({"features", "info", cache.string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("  recipe       relu7: columns 0-4, "), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("  recipe       relu1: columns 5-8, "), std::string::npos) << result.out;

  const std::string trained = (dir / "model").string();
  result = testing::RunWoc({"train", cache.string(), "--out", trained, "--folds", "2", "-q"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("a cache of 2 recipes: relu7, relu1"), std::string::npos) << result.err;
  result = testing::RunWoc({"train", cache.string(), "--recipe", "relu1", "--out", trained, "--folds", "2",
                "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  result = testing::RunWoc({"eval", trained, cache.string(), "--out", (dir / "report").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto evaluation = nlohmann::json::parse(ReadFile(dir / "report" / "evaluation.json"));
  EXPECT_EQ(evaluation["result"]["rows"], 6);
  EXPECT_NE(evaluation["provenance"]["feature"].get<std::string>().find("relu1"),
            std::string::npos);
  result = testing::RunWoc({"train", cache.string(), "--select-recipe", "--out", (dir / "chosen").string(),
                "--folds", "2"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find(" relu7 (5-d, "), std::string::npos) << result.out;
  EXPECT_NE(result.out.find(" relu1 (4-d, "), std::string::npos) << result.out;
  result = testing::RunWoc({"train", cache.string(), "--recipe", "nope", "--out", trained, "-q"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("one of the cache's recipes (relu7, relu1)"), std::string::npos)
      << result.err;
}

TEST(FeaturesCommandTest, AutoSaysWhyItFellBackToOpenCv) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 2);
  const auto model = TinyModelArgs(dir / "models");
  auto result = Features(dir / "data", dir / "auto.h5", model, "");
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("  engine   onednn\n"), std::string::npos) << result.out;

  // Without the Caffe weights woc reads the ONNX copy, whose Flatten oneDNN does not run.
  fs::remove(dir / "models" / "tiny.caffemodel");
  result = Features(dir / "data", dir / "onnx.h5", model, "auto");
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("  engine   opencv, since oneDNN cannot run the network: "),
            std::string::npos)
      << result.out;
  EXPECT_NE(result.out.find("Flatten"), std::string::npos) << result.out;
  const auto summary = nlohmann::json::parse(ReadFile(dir / "onnx.h5.summary.json"));
  EXPECT_EQ(summary["engine"], "opencv");
  EXPECT_NE(summary["engine_note"].get<std::string>().find("Flatten"), std::string::npos)
      << summary["engine_note"];
  EXPECT_EQ(ReadFeatureCacheInfo(dir / "onnx.h5").engine, "opencv");
}

TEST(FeaturesCommandTest, EnginesAreCheckedAndOldCachesShowAnUnknownEngine) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 2);
  const auto model = TinyModelArgs(dir / "models");
  auto result = Features(dir / "data", dir / "c.h5", model, "gpu");
  EXPECT_EQ(result.exit_code, 2) << result.err;
  for (const char* text : {"--engine", "gpu", "auto", "opencv", "onednn"}) {
    EXPECT_NE(result.err.find(text), std::string::npos) << text << "\n" << result.err;
  }
  EXPECT_FALSE(fs::exists(dir / "c.h5"));

  // HOG runs no network; a cache written without the attribute (an older woc) is unknown.
  result = testing::RunWoc({"features", (dir / "data").string(), "--out", (dir / "hog.h5").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("  engine   none (no network)\n"), std::string::npos) << result.out;
  WriteFeatureCache(dir / "old.h5", LoadFeatureCache(dir / "hog.h5"));
  result = testing::RunWoc({"features", "info", (dir / "old.h5").string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("  engine       unknown (not recorded)\n"), std::string::npos)
      << result.out;
  result = testing::RunWoc({"features", "info", (dir / "old.h5").string(), "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_TRUE(nlohmann::json::parse(result.out)["engine"].is_null()) << result.out;
}

// --- Merge outputs, a full disk, temporaries of killed runs ---------------------------------

// Runs woc as on a disk that fills up at `max_file_bytes`: writes beyond it fail with EFBIG.
// SIGXFSZ is ignored in the child before exec (an ignored signal stays ignored across exec), so
// the test does not depend on woc ignoring it itself.
testing::ProcessResult RunWocWithFileSizeLimit(const std::vector<std::string>& args,
                                               rlim_t max_file_bytes) {
  TemporaryDirectory capture;
  const fs::path out_path = capture / "stdout";
  const fs::path err_path = capture / "stderr";
  std::vector<std::string> argv_strings = {testing::WocBinary().string()};
  argv_strings.insert(argv_strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& arg : argv_strings) argv.push_back(arg.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (std::freopen(out_path.c_str(), "w", stdout) == nullptr ||
        std::freopen(err_path.c_str(), "w", stderr) == nullptr) {
      ::_exit(127);
    }
    std::signal(SIGXFSZ, SIG_IGN);
    const rlimit limit{max_file_bytes, max_file_bytes};
    if (::setrlimit(RLIMIT_FSIZE, &limit) != 0) ::_exit(126);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  testing::ProcessResult result;
  int status = 0;
  if (pid < 0 || ::waitpid(pid, &status, 0) != pid) return result;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  result.out = ReadFile(out_path);
  result.err = ReadFile(err_path);
  return result;
}

// Names in `dir` that start with ".<name>.tmp-": the temporaries of writes of `name`.
std::vector<std::string> TemporariesOf(const fs::path& dir, const std::string& name) {
  std::vector<std::string> found;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string file = entry.path().filename().string();
    if (file.rfind("." + name + ".tmp-", 0) == 0) found.push_back(file);
  }
  return found;
}

void ExpectFullDiskError(const testing::ProcessResult& result, const fs::path& output) {
  EXPECT_EQ(result.exit_code, 1) << result.err;  // Not 139 (SIGSEGV) nor 153 (SIGXFSZ).
  EXPECT_NE(result.err.find(output.string() + ": cannot write the feature cache: File too large"),
            std::string::npos)
      << result.err;
  EXPECT_EQ(result.err.find("HDF5-DIAG"), std::string::npos) << result.err;
  EXPECT_TRUE(TemporariesOf(output.parent_path(), output.filename().string()).empty());
}

TEST(FeaturesCommandTest, AFullDiskEndsInAnErrorAndKeepsTheOldCache) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 20);
  const std::string data = (dir / "data").string();
  const fs::path cache = dir / "cache.h5";
  ASSERT_EQ(testing::RunWoc({"features", data, "--out", cache.string(), "-q"}).exit_code, 0);
  const std::string before = ReadFile(cache);
  const rlim_t limit = before.size() / 2;  // Room for the journal's header, not for a cache.
  ASSERT_GT(limit, 100000u);

  // An image gone: the cache is rewritten from the rows it has, nothing computed.
  fs::remove(dir / "data/train/human/1.png");
  auto result = RunWocWithFileSizeLimit({"features", data, "--out", cache.string()}, limit);
  ExpectFullDiskError(result, cache);
  EXPECT_TRUE(ReadFile(cache) == before) << "the old cache changed";

  std::vector<std::string> merge = {"features", "merge", "--out", cache.string()};
  for (int k = 0; k < 2; ++k) {
    const std::string part = (dir / ("part" + std::to_string(k) + ".h5")).string();
    ASSERT_EQ(testing::RunWoc(
                  {"features", data, "--out", part, "--shard", std::to_string(k) + "/2", "-q"})
                  .exit_code,
              0);
    merge.push_back(part);
  }
  result = RunWocWithFileSizeLimit(merge, limit);
  ExpectFullDiskError(result, cache);
  EXPECT_TRUE(ReadFile(cache) == before) << "the old cache changed";
  // Just below the output's size the last writes fail, as HDF5 closes the file: errors there
  // were once lost, and a truncated cache replaced the old one.
  std::vector<std::string> reference = merge;
  reference[3] = (dir / "reference.h5").string();
  ASSERT_EQ(testing::RunWoc(reference).exit_code, 0);
  const auto size = static_cast<rlim_t>(fs::file_size(reference[3]));
  result = RunWocWithFileSizeLimit(merge, size - 100);
  ExpectFullDiskError(result, cache);
  EXPECT_TRUE(ReadFile(cache) == before) << "the old cache changed";
  // With room again, the same merge succeeds.
  result = RunWocWithFileSizeLimit(merge, size);
  EXPECT_EQ(result.exit_code, 0) << result.err;
  EXPECT_TRUE(ReadFile(cache) == ReadFile(reference[3]));
}

TEST(FeaturesCommandTest, MergeNeedsOutAndNeverReplacesWhatIsNotItsOwn) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 8);
  const std::string data = (dir / "data").string();
  std::vector<std::string> parts;
  for (int k = 0; k < 3; ++k) {
    parts.push_back((dir / ("part-" + std::to_string(k) + ".h5")).string());
    ASSERT_EQ(
        testing::RunWoc(
            {"features", data, "--out", parts.back(), "--shard", std::to_string(k) + "/3", "-q"})
            .exit_code,
        0);
  }
  const std::string part0 = ReadFile(parts[0]);
  // The old form, with the output forgotten, would have replaced part-0's rows.
  auto result = testing::RunWoc({"features", "merge", parts[0], parts[1], parts[2]});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("expected the output as --out CACHE.h5 (woc features merge --out "
                            "features.h5 part-*.h5"),
            std::string::npos)
      << result.err;
  EXPECT_TRUE(ReadFile(parts[0]) == part0) << "part-0 changed";
  result = testing::RunWoc({"features", "merge", "--out", parts[0], parts[0], parts[1]});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("is also an input"), std::string::npos) << result.err;
  EXPECT_TRUE(ReadFile(parts[0]) == part0) << "part-0 changed";

  testing::WriteTextFile(dir / "notes.txt", "notes\n");
  const std::string notes = (dir / "notes.txt").string();
  result = testing::RunWoc({"features", "merge", "--out", notes, parts[0], parts[1]});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find(notes + ": refusing to replace a file that is not a readable "
                                    "feature cache"),
            std::string::npos)
      << result.err;
  EXPECT_EQ(ReadFile(dir / "notes.txt"), "notes\n");
  result = testing::RunWoc({"features", "merge", "--out", notes, "--force", parts[0], parts[1]});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFeatureCacheInfo(notes).rows,
            ReadFeatureCacheInfo(parts[0]).rows + ReadFeatureCacheInfo(parts[1]).rows);
}

// A process id that no process has any more.
pid_t DeadProcessId() {
  const pid_t pid = ::fork();
  if (pid == 0) ::_exit(0);
  ::waitpid(pid, nullptr, 0);
  return pid;
}

TEST(FeaturesCommandTest, TheNextRunRemovesTemporariesOfKilledRuns) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 4);
  const std::string data = (dir / "data").string();
  const std::string part = (dir / "part.h5").string();
  ASSERT_EQ(testing::RunWoc({"features", data, "--out", part, "-q"}).exit_code, 0);
  const pid_t dead = DeadProcessId();
  for (const std::string name : {"merged.h5", "cache.h5"}) {
    testing::WriteTextFile(dir / ("." + name + ".tmp-" + std::to_string(dead) + "-0"), "partial");
  }
  // A live process's temporary (this test's) is left alone.
  const fs::path live = dir / (".merged.h5.tmp-" + std::to_string(::getpid()) + "-7");
  testing::WriteTextFile(live, "in use");
  auto result = testing::RunWoc({"features", "merge", "--out", (dir / "merged.h5").string(), part});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(TemporariesOf(dir.path(), "merged.h5"),
            std::vector<std::string>{live.filename().string()});
  result = testing::RunWoc({"features", data, "--out", (dir / "cache.h5").string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_TRUE(TemporariesOf(dir.path(), "cache.h5").empty());
}

TEST(FeaturesCommandTest, ReportsUsageAndInputErrors) {
  TemporaryDirectory dir;
  MakeDataset(dir / "data", 2);
  const std::string data = (dir / "data").string();
  auto result = testing::RunWoc({"features", data});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.err.find("--out"), std::string::npos) << result.err;
  result = testing::RunWoc({"features", data, "--out", (dir / "c.h5").string(), "--shard", "2/2"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.err.find("--shard: expected a shard K/N with 0 <= K < N, e.g. 0/4, found 2/2"),
            std::string::npos)
      << result.err;
  result = testing::RunWoc({"features", (dir / "missing").string(), "--out", (dir / "c.h5").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("missing"), std::string::npos) << result.err;

  testing::WriteTextFile(dir / "notes.h5", "not a cache");
  result = testing::RunWoc({"features", "info", (dir / "notes.h5").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("notes.h5"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("expected an HDF5 file"), std::string::npos) << result.err;
  result = testing::RunWoc({"features", data, "--out", (dir / "notes.h5").string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("not a readable feature cache"), std::string::npos) << result.err;
  EXPECT_EQ(ReadFile(dir / "notes.h5"), "not a cache");
  result = testing::RunWoc({"features", "merge", (dir / "m.h5").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
}

}  // namespace
}  // namespace woc
