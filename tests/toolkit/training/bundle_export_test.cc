// Trained models and bundles on disk: train -> write -> export -> classify, atomic replacement,
// size tables, and refusing altered bundles.
#include "woc/toolkit/training/bundle_export.h"

#include <gtest/gtest.h>

#include "generated_features.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/classification/classifier.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/training/train_model.h"

namespace woc {
namespace {

TrainedClassifier Train(const FeatureSet& set, bool probability = false) {
  TrainingOptions options;
  options.c_grid = {0.01, 0.1};
  options.folds = 3;
  options.threads = 2;
  options.probability = probability;
  return TrainLinearSvm(set, options, "generated.h5");
}

size_t EntriesIn(const std::filesystem::path& folder) {
  size_t count = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(folder)) ++count;
  return count;
}

TEST(BundleExportTest, TrainExportClassifyEndToEnd) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const TrainedClassifier trained = Train(set, true);
  const DataSource data{"caches/generated.h5", std::string(64, '9')};
  WriteModelBundle(MakeTrainedModel(trained, set.identity, data), dir / "trained" / "blobs",
                   {{kTrainingSummaryFileName, trained.summary.ToJson().dump()}});
  EXPECT_TRUE(std::filesystem::exists(dir / "trained" / "blobs" / kTrainingSummaryFileName));

  const BundleDescription exported = ExportModelBundle(dir / "trained" / "blobs", dir / "bundle", {});
  EXPECT_EQ(exported.classes, set.class_names);
  EXPECT_TRUE(exported.probability);
  EXPECT_EQ(exported.training["data"]["sha256"], std::string(64, '9'));
  EXPECT_EQ(exported.training["data"]["rows_per_class"]["pallet"], 60);
  EXPECT_FALSE(std::filesystem::exists(dir / "bundle" / kTrainingSummaryFileName));
  EXPECT_EQ(EntriesIn(dir.path()), 2u);  // No temporary folders left behind.

  // The vehicle side: the loaded bundle classifies every test row as the trained model does,
  // with the same probabilities, and the standardisation came through unchanged.
  const Classifier classifier = Classifier::Load(dir / "bundle");
  EXPECT_TRUE(classifier.bundle().classifier.normalizer() == trained.classifier.normalizer());
  EXPECT_EQ(classifier.bundle().classifier.normalizer().method(), FeatureNormalization::kStandardize);
  const FeatureSet test = SelectSplit(set, "test");
  const auto expected = trained.classifier.PredictBatch(test.features);
  int correct = 0;
  for (int r = 0; r < test.features.rows; ++r) {
    const Classification result = classifier.Classify(test.features.row(r));
    EXPECT_EQ(result.class_index, expected[r].class_index);
    ASSERT_EQ(result.details.probabilities.size(), 3u);
    for (int c = 0; c < 3; ++c) {
      // Batch and single predictions round the float dot products differently.
      EXPECT_NEAR(result.details.probabilities[c], expected[r].probabilities[c], 1e-5);
    }
    correct += result.class_index == test.rows[r].label;
  }
  EXPECT_GT(correct, test.features.rows * 9 / 10);
  const std::string brief = CheckModelBundle(dir / "bundle").BriefReport();
  EXPECT_NE(brief.find("verified"), std::string::npos) << brief;
  EXPECT_NE(brief.find("caches/generated.h5"), std::string::npos) << brief;
}

TEST(BundleExportTest, ExportReplacesTheSizeTable) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  WriteModelBundle(MakeTrainedModel(Train(set), set.identity, {"c.h5", std::string(64, '9')}),
                   dir / "model");
  const SizeTable table({{"forklift", 1, 5, 1, 4}, {"human", 0.1, 0.9, 1.0, 2.2}});
  testing::WriteTextFile(dir / "sizes.json", table.ToJson().dump());
  ExportOptions options;
  options.size_table = (dir / "sizes.json").string();
  const BundleDescription description = ExportModelBundle(dir / "model", dir / "bundle", options);
  EXPECT_EQ(description.classes_without_size, (std::vector<std::string>{"pallet"}));
  const ModelBundle loaded = LoadModelBundle(dir / "bundle");
  EXPECT_EQ(loaded.size_table.ToJson(), table.ToJson());
  options.size_table = (dir / "absent.json").string();
  EXPECT_THROW(ExportModelBundle(dir / "model", dir / "bundle2", options), UsageError);
}

TEST(BundleExportTest, ReplacesABundleButNeverAnotherFolder) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const TrainedClassifier trained = Train(set);
  const ModelBundle bundle = MakeTrainedModel(trained, set.identity, {"c.h5", std::string(64, '9')});
  WriteModelBundle(bundle, dir / "model", {{"notes.txt", "first"}});
  WriteModelBundle(bundle, dir / "model");
  EXPECT_FALSE(std::filesystem::exists(dir / "model" / "notes.txt"));  // The old folder is gone.
  EXPECT_NO_THROW(LoadModelBundle(dir / "model"));
  EXPECT_EQ(EntriesIn(dir.path()), 1u);

  testing::WriteTextFile(dir / "home" / "thesis.tex", "precious");
  try {
    WriteModelBundle(bundle, dir / "home");
    FAIL() << "a folder that is not a bundle was replaced";
  } catch (const UsageError& error) {
    EXPECT_NE(std::string(error.what()).find("thesis.tex"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("--force"), std::string::npos) << error.what();
  }
  EXPECT_EQ(ReadFile(dir / "home" / "thesis.tex"), "precious");
  std::filesystem::create_directories(dir / "empty");
  EXPECT_NO_THROW(WriteModelBundle(bundle, dir / "empty"));
}

TEST(BundleExportTest, RefusesToExportAnAlteredModel) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  WriteModelBundle(MakeTrainedModel(Train(set), set.identity, {"c.h5", std::string(64, '9')}),
                   dir / "model");
  std::string weights = ReadFile(dir / "model" / "weights.bin");
  weights[weights.size() / 2] ^= 0x40;
  testing::WriteTextFile(dir / "model" / "weights.bin", weights);
  try {
    ExportModelBundle(dir / "model", dir / "bundle", {});
    FAIL() << "an altered model was exported";
  } catch (const InputError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find((dir / "model" / "weights.bin").string()), std::string::npos) << message;
    EXPECT_NE(message.find("SHA-256"), std::string::npos) << message;
  }
  EXPECT_FALSE(std::filesystem::exists(dir / "bundle"));
  EXPECT_THROW(CheckModelBundle(dir / "model"), InputError);
}

TEST(BundleExportTest, TrainsFromAFeatureCache) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  FeatureCacheWriteOptions write_options;
  write_options.engine = "onednn";
  WriteFeatureCache(dir / "features.h5", set, write_options);
  TrainingOptions options;
  options.c_grid = {0.01, 0.1};
  options.folds = 3;
  const TrainModelSummary summary = TrainModelFromCache(dir / "features.h5", dir / "model", options);
  EXPECT_EQ(summary.training.rows, 180);
  const ModelBundle model = LoadModelBundle(dir / "model");
  EXPECT_EQ(model.training["data"]["path"], (dir / "features.h5").string());
  EXPECT_EQ(model.training["data"]["sha256"], summary.cache_sha256);
  EXPECT_EQ(model.feature, set.identity);
  EXPECT_EQ(model.feature_engine, "onednn");  // The cache's record, now the bundle's.
  const nlohmann::json full = nlohmann::json::parse(ReadFile(dir / "model" / kTrainingSummaryFileName));
  EXPECT_EQ(full["training"]["cross_validation"].size(), 2u);
}

TEST(BundleExportTest, RecordsTheEngineOfTheTrainingFeaturesThroughExport) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const TrainedClassifier trained = Train(set);
  DataSource data{"c.h5", std::string(64, '9'), "onednn+opencv"};
  WriteModelBundle(MakeTrainedModel(trained, set.identity, data), dir / "model");
  const BundleDescription exported = ExportModelBundle(dir / "model", dir / "bundle", {});
  EXPECT_EQ(exported.feature_engine, "onednn+opencv");
  EXPECT_EQ(LoadModelBundle(dir / "bundle").feature_engine, "onednn+opencv");
  const std::string brief = CheckModelBundle(dir / "bundle").BriefReport();
  EXPECT_NE(brief.find(", engine onednn+opencv, fp32\n"), std::string::npos) << brief;
  EXPECT_EQ(exported.ToJson()["feature"]["engine"], "onednn+opencv");

  // Trained from a cache that does not record its engine: unknown, and said so.
  data.engine = std::nullopt;
  WriteModelBundle(MakeTrainedModel(trained, set.identity, data), dir / "unknown");
  const BundleDescription unknown = CheckModelBundle(dir / "unknown");
  EXPECT_EQ(unknown.feature_engine, std::nullopt);
  EXPECT_NE(unknown.BriefReport().find(", engine unknown (not recorded), fp32\n"), std::string::npos)
      << unknown.BriefReport();
  EXPECT_TRUE(unknown.ToJson()["feature"]["engine"].is_null());
}

}  // namespace
}  // namespace woc

namespace woc {
namespace {

// The output-folder rule (output_folder.h) for model folders: the user's files stay, whatever
// the folder held before.
TEST(BundleExportTest, KeepsTheUsersFilesInABundleFolder) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const ModelBundle bundle =
      MakeTrainedModel(Train(set), set.identity, {"c.h5", std::string(64, '9')});
  WriteModelBundle(bundle, dir / "model", {{kTrainingSummaryFileName, "{}"}});
  ExportModelBundle(dir / "model", dir / "bundle", {});
  testing::WriteTextFile(dir / "bundle" / "README.md", "the user's");
  testing::WriteTextFile(dir / "bundle" / "sub" / "data.txt", "the user's");
  ExportModelBundle(dir / "model", dir / "bundle", {});
  EXPECT_EQ(ReadFile(dir / "bundle" / "README.md"), "the user's");
  EXPECT_EQ(ReadFile(dir / "bundle" / "sub" / "data.txt"), "the user's");
  EXPECT_NO_THROW(LoadModelBundle(dir / "bundle"));

  // Onto the model folder itself, or inside it: refused, and nothing of it lost.
  for (const std::filesystem::path& out : {dir / "model", dir / "model" / "bundle"}) {
    EXPECT_THROW(ExportModelBundle(dir / "model", out, {}), UsageError) << out;
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "model" / kTrainingSummaryFileName));
  EXPECT_FALSE(std::filesystem::exists(dir / "model" / "bundle"));
}

TEST(BundleExportTest, ForeignFolderWithAManifestIsRefusedAndForceKeepsItsFiles) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const ModelBundle bundle =
      MakeTrainedModel(Train(set), set.identity, {"c.h5", std::string(64, '9')});
  testing::WriteTextFile(dir / "home" / "manifest.json", "{\"not\": \"a bundle\"}");
  testing::WriteTextFile(dir / "home" / "notes.txt", "precious");
  EXPECT_THROW(WriteModelBundle(bundle, dir / "home"), UsageError);
  // Even with force, a manifest.json that is not woc's is not replaced.
  EXPECT_THROW(WriteModelBundle(bundle, dir / "home", {}, /*force=*/true), UsageError);
  EXPECT_EQ(ReadFile(dir / "home" / "manifest.json"), "{\"not\": \"a bundle\"}");
  std::filesystem::remove(dir / "home" / "manifest.json");
  WriteModelBundle(bundle, dir / "home", {}, /*force=*/true);
  EXPECT_EQ(ReadFile(dir / "home" / "notes.txt"), "precious");
  EXPECT_NO_THROW(LoadModelBundle(dir / "home"));
}

// Beside the user's files a bundle is replaced file by file, weights first: a reader in between
// sees the old manifest with the new weights, which the loader must refuse.
TEST(BundleExportTest, AManifestWithOtherWeightsIsRefused) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  const TrainedClassifier trained = Train(set);
  WriteModelBundle(MakeTrainedModel(trained, set.identity, {"a.h5", std::string(64, '1')}),
                   dir / "a");
  TrainingOptions other;
  other.c_grid = {1.0};
  other.folds = 0;
  other.threads = 2;
  WriteModelBundle(
      MakeTrainedModel(
          TrainLinearSvm(set, other, "b.h5"), set.identity, {"b.h5", std::string(64, '2')}),
      dir / "b");
  ASSERT_NE(ReadFile(dir / "a" / "weights.bin"), ReadFile(dir / "b" / "weights.bin"));
  WriteFileAtomically(dir / "a" / "weights.bin", ReadFile(dir / "b" / "weights.bin"));
  EXPECT_THROW(LoadModelBundle(dir / "a"), InputError);
}

}  // namespace
}  // namespace woc
