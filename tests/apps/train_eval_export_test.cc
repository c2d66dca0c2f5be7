// woc train, eval and export as a user runs them: a generated feature cache in, a model, a
// report and a bundle out, with the exit codes of the conventions.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "generated_features.h"
#include "test_support.h"
#include "woc/runtime/classification/classifier.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

TEST(TrainEvalExportTest, TrainEvalExportClassify) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const std::string cache = (dir / "features.h5").string();
  FeatureCacheWriteOptions write_options;
  write_options.engine = "onednn";
  WriteFeatureCache(cache, set, write_options);
  const std::string model = (dir / "models" / "trained" / "blobs").string();

  auto result = testing::RunWoc({"train", cache, "--out", model, "--c-grid", "0.001,0.01,0.1", "--folds", "3",
                     "--probability", "--threads", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("3-fold cross-validation"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("<- chosen"), std::string::npos) << result.out;
  for (const char* c : {"0.001", "0.01", "0.1"}) EXPECT_NE(result.out.find(c), std::string::npos);
  const nlohmann::json summary =
      nlohmann::json::parse(ReadFile(std::filesystem::path(model) / "training_summary.json"));
  EXPECT_EQ(summary["training"]["cross_validation"].size(), 3u);
  EXPECT_TRUE(summary["training"]["options"]["probability"].get<bool>());

  const std::string report = (dir / "report").string();
  result = testing::RunWoc({"eval", model, cache, "--out", report, "--bootstrap", "200"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("confusion matrix"), std::string::npos) << result.out;
  const nlohmann::json evaluation = nlohmann::json::parse(ReadFile(dir / "report" / "evaluation.json"));
  EXPECT_GT(evaluation["result"]["accuracy"].get<double>(), 0.9);
  EXPECT_EQ(evaluation["result"]["rows"], 120);
  EXPECT_EQ(evaluation["provenance"]["data_path"], cache);
  for (const char* file : {"evaluation.md", "confusion_matrix.csv", "metrics.csv",
                           "predictions.csv", "confusion_matrix.png"}) {
    EXPECT_TRUE(std::filesystem::exists(dir / "report" / file)) << file;
  }

  const std::string bundle = (dir / "bundle").string();
  result = testing::RunWoc({"export", model, "--out", bundle});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("verified"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find(", engine onednn, fp32\n"), std::string::npos) << result.out;
  result = testing::RunWoc({"export", "--check", bundle, "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(nlohmann::json::parse(result.out)["classes"].size(), 3u);
  EXPECT_EQ(nlohmann::json::parse(result.out)["feature"]["engine"], "onednn");

  // The vehicle side classifies the test rows as eval counted them.
  const Classifier classifier = Classifier::Load(bundle);
  const FeatureSet test = SelectSplit(set, "test");
  int correct = 0;
  for (int r = 0; r < test.features.rows; ++r) {
    correct += classifier.Classify(test.features.row(r)).class_index == test.rows[r].label;
  }
  int64_t diagonal = 0;
  for (int c = 0; c < 3; ++c) diagonal += evaluation["result"]["confusion"][c][c].get<int64_t>();
  EXPECT_EQ(correct, diagonal);
}

// Two caches of the same images, one with barely separable features: cross-validation on the
// training split picks the other, whatever the order, and the model is trained on it.
TEST(TrainEvalExportTest, SelectRecipeTrainsOnTheCacheThatCrossValidatesBest) {
  testing::TemporaryDirectory dir;
  testing::GeneratedFeaturesOptions weak_options;
  weak_options.separation = 0.3;
  FeatureSet weak = testing::GeneratedFeatures(weak_options);
  weak.identity.layer = "weak";
  FeatureSet strong = testing::GeneratedFeatures();
  strong.identity.layer = "strong";
  WriteFeatureCache(dir / "weak.h5", weak);
  WriteFeatureCache(dir / "strong.h5", strong);
  const std::string model = (dir / "chosen").string();
  const std::vector<std::string> common = {"--out", model, "--c-grid", "0.01,0.1", "--folds",
                                           "3", "--threads", "2", "-q"};
  std::vector<std::string> args = {"train", (dir / "weak.h5").string(),
                                   (dir / "strong.h5").string(), "--select-recipe"};
  args.insert(args.end(), common.begin(), common.end());
  auto result = testing::RunWoc(args);
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("  * strong (50-d"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("    weak (50-d"), std::string::npos) << result.out;
  const nlohmann::json summary =
      nlohmann::json::parse(ReadFile(std::filesystem::path(model) / "training_summary.json"));
  EXPECT_EQ(summary["feature_selection"]["chosen"], 1);
  EXPECT_GT(summary["feature_selection"]["candidates"][1]["cv_balanced_accuracy"].get<double>(),
            summary["feature_selection"]["candidates"][0]["cv_balanced_accuracy"].get<double>());
  EXPECT_EQ(Classifier::Load(model).class_names().size(), 3u);
  const nlohmann::json manifest =
      nlohmann::json::parse(ReadFile(std::filesystem::path(model) / "manifest.json"));
  EXPECT_NE(manifest.dump().find("strong"), std::string::npos);

  // Several caches need --select-recipe; selecting needs several caches of the same images.
  args = {"train", (dir / "weak.h5").string(), (dir / "strong.h5").string()};
  args.insert(args.end(), common.begin(), common.end());
  result = testing::RunWoc(args);
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--select-recipe"), std::string::npos) << result.err;
  args = {"train", (dir / "weak.h5").string(), "--select-recipe"};
  args.insert(args.end(), common.begin(), common.end());
  result = testing::RunWoc(args);
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("at least two feature caches"), std::string::npos) << result.err;
  testing::GeneratedFeaturesOptions fewer;
  fewer.train_per_class = {50, 60, 60};
  WriteFeatureCache(dir / "fewer.h5", testing::GeneratedFeatures(fewer));
  args = {"train", (dir / "strong.h5").string(), (dir / "fewer.h5").string(), "--select-recipe"};
  args.insert(args.end(), common.begin(), common.end());
  result = testing::RunWoc(args);
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("fewer.h5"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("the same 180 'train' images"), std::string::npos) << result.err;
}

TEST(TrainEvalExportTest, AlteredBundleAndBadOptionsExitWithTheirCodes) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const std::string cache = (dir / "features.h5").string();
  WriteFeatureCache(cache, set);
  const std::string model = (dir / "model").string();

  auto result = testing::RunWoc({"train", cache, "--out", model, "--folds", "1"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("folds"), std::string::npos) << result.err;
  result = testing::RunWoc({"train", cache, "--out", model, "--trainer", "liblinear"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("libsvm"), std::string::npos) << result.err;
  result = testing::RunWoc({"train", cache, "--out", model, "--split", "validation", "-q"});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("'train' x 180"), std::string::npos) << result.err;

  result = testing::RunWoc({"train", cache, "--out", model, "--c-grid", "0.01", "--folds", "0",
                "--trainer", "opencv", "--scheme", "one_vs_rest", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  std::string weights = ReadFile(dir / "model" / "weights.bin");
  weights[weights.size() - 3] ^= 0x10;
  testing::WriteTextFile(dir / "model" / "weights.bin", weights);
  result = testing::RunWoc({"export", "--check", model});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find((dir / "model" / "weights.bin").string()), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("SHA-256"), std::string::npos) << result.err;
  result = testing::RunWoc({"eval", model, cache, "--out", (dir / "report").string()});
  EXPECT_EQ(result.exit_code, 1);
  result = testing::RunWoc({"export", "--check", model, "--out", (dir / "x").string()});
  EXPECT_EQ(result.exit_code, 2);
}

// A bundle written before woc recorded the features' engine still verifies, the engine unknown.
TEST(TrainEvalExportTest, BundlesWithoutAFeatureEngineStillVerify) {
  testing::TemporaryDirectory dir;
  const std::string cache = (dir / "features.h5").string();
  WriteFeatureCache(cache, testing::GeneratedFeatures());  // Records no engine.
  const std::string model = (dir / "model").string();
  auto result = testing::RunWoc({"train", cache, "--out", model, "--c-grid", "0.01", "--folds", "0", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const std::filesystem::path manifest = dir / "model" / "manifest.json";
  EXPECT_FALSE(nlohmann::json::parse(ReadFile(manifest))["feature"].contains("engine"));
  result = testing::RunWoc({"export", "--check", model});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find(", engine unknown (not recorded), fp32\n"), std::string::npos) << result.out;

  result = testing::RunWoc({"export", "--check", model, "--json"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_TRUE(nlohmann::json::parse(result.out)["feature"]["engine"].is_null()) << result.out;
}

// A flipped bit in a stored feature value: train and eval stop with woc's message naming the
// cache, and HDF5 prints no error stack of its own.
TEST(TrainEvalExportTest, ACorruptFeatureValueIsRefusedWithAClearMessage) {
  testing::TemporaryDirectory dir;
  FeatureSet set = testing::GeneratedFeatures();
  const float marker = 4321.125f;  // Bytes that occur once in the file.
  set.features.at<float>(3, 2) = marker;
  FeatureCacheWriteOptions plain;
  plain.deflate_level = 0;  // The values are then stored as they are.
  const std::filesystem::path cache = dir / "features.h5";
  WriteFeatureCache(cache, set, plain);
  const std::string model = (dir / "model").string();
  auto result = testing::RunWoc({"train", cache.string(), "--out", model, "--c-grid", "0.01", "--folds", "0",
                     "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;

  std::string bytes = ReadFile(cache);
  const size_t at = bytes.find(std::string(reinterpret_cast<const char*>(&marker), 4));
  ASSERT_NE(at, std::string::npos);
  bytes[at] ^= 0x01;
  testing::WriteTextFile(cache, bytes);
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"train", cache.string(), "--out", (dir / "m2").string()},
        std::vector<std::string>{"eval", model, cache.string(), "--out", (dir / "r").string()}}) {
    result = testing::RunWoc(args);
    EXPECT_EQ(result.exit_code, 1) << args[0] << ": " << result.err;
    EXPECT_NE(result.err.find(cache.string() + ": /features: feature values fail their checksum: "
                              "the cache is corrupt; delete it and rerun woc features"),
              std::string::npos)
        << args[0] << ": " << result.err;
    EXPECT_EQ(result.err.find("HDF5-DIAG"), std::string::npos) << args[0] << ": " << result.err;
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "m2"));
  EXPECT_FALSE(std::filesystem::exists(dir / "r"));
}

}  // namespace
}  // namespace woc

namespace woc {
namespace {

namespace fs = std::filesystem;

testing::ProcessResult RunWocIn(const fs::path& folder, const std::vector<std::string>& args) {
  std::string command =
      "cd '" + folder.string() + "' && exec '" + testing::WocBinary().string() + "'";
  for (const std::string& arg : args) command += " '" + arg + "'";
  return testing::RunProcess({"/bin/sh", "-c", command});
}

// The output-folder rule (README, "What woc refuses"), as a user meets it with train and export.
TEST(TrainEvalExportTest, OutputFoldersKeepTheUsersFiles) {
  testing::TemporaryDirectory dir;
  const std::string cache = (dir / "features.h5").string();
  WriteFeatureCache(cache, testing::GeneratedFeatures(), {});
  const std::vector<std::string> fast = {"--c-grid", "0.1", "--folds", "0", "-q"};
  const auto train = [&](const fs::path& out, std::vector<std::string> more = {}) {
    std::vector<std::string> args = {"train", cache, "--out", out.string()};
    args.insert(args.end(), fast.begin(), fast.end());
    args.insert(args.end(), more.begin(), more.end());
    return testing::RunWoc(args);
  };

  // A folder with a manifest.json that is not woc's: refused, naming the folder, a few of its
  // files and the ways out; nothing deleted.
  testing::WriteTextFile(dir / "home" / "manifest.json", "{}");
  testing::WriteTextFile(dir / "home" / "notes.txt", "mine");
  testing::WriteTextFile(dir / "home" / "sub" / "data.txt", "mine");
  auto result = train(dir / "home");
  EXPECT_EQ(result.exit_code, 2) << result.err;
  for (const std::string& part : {(dir / "home").string(),
                                  std::string("--out"),
                                  std::string("notes.txt"),
                                  std::string("sub/data.txt"),
                                  std::string("--force")}) {
    EXPECT_NE(result.err.find(part), std::string::npos) << part << " in " << result.err;
  }
  EXPECT_EQ(ReadFile(dir / "home" / "notes.txt"), "mine");
  EXPECT_EQ(ReadFile(dir / "home" / "sub" / "data.txt"), "mine");
  // --force writes beside the user's files, but never over one of them.
  EXPECT_EQ(train(dir / "home", {"--force"}).exit_code, 2);
  EXPECT_EQ(ReadFile(dir / "home" / "manifest.json"), "{}");
  fs::remove(dir / "home" / "manifest.json");
  result = train(dir / "home", {"--force"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(dir / "home" / "notes.txt"), "mine");
  EXPECT_EQ(ReadFile(dir / "home" / "sub" / "data.txt"), "mine");

  // Its own folder: a rerun works and keeps a README the user put there.
  const fs::path model = dir / "model";
  ASSERT_EQ(train(model).exit_code, 0);
  testing::WriteTextFile(model / "README.md", "about this model");
  result = train(model);
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(model / "README.md"), "about this model");

  // export: into its own bundle folder again, keeping the README; never onto or into the model.
  const fs::path bundle = dir / "bundle";
  ASSERT_EQ(testing::RunWoc({"export", model.string(), "--out", bundle.string()}).exit_code, 0);
  testing::WriteTextFile(bundle / "README.md", "for the truck");
  result = testing::RunWoc({"export", model.string(), "--out", bundle.string()});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(bundle / "README.md"), "for the truck");
  for (const fs::path& out : {model, model / "bundle", dir.path()}) {
    result = testing::RunWoc({"export", model.string(), "--out", out.string(), "--force"});
    EXPECT_EQ(result.exit_code, 2) << out;
    EXPECT_NE(result.err.find("input"), std::string::npos) << result.err;
  }
  EXPECT_TRUE(fs::exists(model / "training_summary.json"));
  // Training into the cache's own folder is refused the same way.
  EXPECT_EQ(train(dir.path(), {"--force"}).exit_code, 2);
  EXPECT_TRUE(fs::exists(cache));

  // From inside the folder: "." is the folder, which must survive (it is the shell's).
  fs::create_directories(dir / "here");
  result = RunWocIn(dir / "here", {"export", "../model", "--out", "."});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NO_THROW(LoadModelBundle(dir / "here"));
  testing::WriteTextFile(dir / "there" / "notes.txt", "mine");
  result = RunWocIn(dir / "there", {"export", "../model", "--out", "."});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_EQ(ReadFile(dir / "there" / "notes.txt"), "mine");

  // An empty --out is a usage error naming the flag, not the current folder.
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"train", cache, "--out", ""},
        std::vector<std::string>{"export", model.string(), "--out", ""},
        std::vector<std::string>{"eval", model.string(), cache, "--out", ""}}) {
    result = RunWocIn(dir / "here", args);
    EXPECT_EQ(result.exit_code, 2) << args[0] << ": " << result.err;
    EXPECT_NE(result.err.find("--out"), std::string::npos) << result.err;
  }
}

TEST(TrainEvalExportTest, EvalRerunReplacesItsReportOnly) {
  testing::TemporaryDirectory dir;
  const std::string cache = (dir / "features.h5").string();
  WriteFeatureCache(cache, testing::GeneratedFeatures(), {});
  const std::string model = (dir / "model").string();
  ASSERT_EQ(
      testing::RunWoc({"train", cache, "--out", model, "--c-grid", "0.1", "--folds", "0", "-q"})
          .exit_code,
      0);
  const std::string report = (dir / "report").string();
  ASSERT_EQ(testing::RunWoc({"eval", model, cache, "--out", report}).exit_code, 0);
  testing::WriteTextFile(dir / "report" / "notes.md", "mine");
  const auto result = testing::RunWoc({"eval", model, cache, "--out", report});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(dir / "report" / "notes.md"), "mine");
  // Eval's folder is not a model folder: train refuses it.
  EXPECT_EQ(testing::RunWoc({"train", cache, "--out", report, "-q"}).exit_code, 2);
  // Nor may the report go into the model it reads.
  EXPECT_EQ(testing::RunWoc({"eval", model, cache, "--out", model, "--force"}).exit_code, 2);
}

}  // namespace
}  // namespace woc
