// Training and evaluation on the real crops of ../shared/realdata with Tiny Darknet leaky_18
// features (spatial mean, 512-d): features -> cache -> train (standardised, C by 5-fold CV) ->
// evaluate on test, the chain `woc features`, `woc train` and `woc eval` run; and the recipe
// comparison of `woc reproduce --compare-recipes` with folds by source photo. Skipped with a
// message when the real data is absent.
#include <gtest/gtest.h>
#include <iostream>

#include "test_support.h"

#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/experiments/reproduction.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/features/feature_extraction.h"
#include "woc/toolkit/training/evaluation.h"
#include "woc/toolkit/training/train_model.h"

namespace woc {
namespace {

TEST(RealCropsTrainingTest, TinyDarknetFeaturesClassifyTheTestSplit) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  testing::TemporaryDirectory dir;

  FeatureExtractorOptions extractor;
  extractor.model = "tiny-darknet";
  extractor.layer = "leaky_18";
  extractor.model_search_path = {*real / "models" / "tiny-darknet", testing::SourceDir() / "models"};
  extractor.threads = 1;
  FeatureExtractionOptions extraction;
  extraction.dataset = *real / "crops";
  extraction.dataset_options.layout = DatasetLayout::kSplitClassFolders;
  extraction.dataset_options.class_names = {"forklift", "pallet", "human"};  // The README's order.
  extraction.output = dir / "crops.h5";
  extraction.workers = 2;
  const FeatureExtractionSummary features =
      ExtractFeatures(extraction, [&] { return CreateFeatureExtractor(extractor); });
  ASSERT_TRUE(features.failures.empty()) << features.BriefReport();

  TrainingOptions training;  // Defaults: libsvm one-vs-one, standardise, 7 C values, 5 folds.
  const TrainModelSummary trained = TrainModelFromCache(dir / "crops.h5", dir / "model", training);
  std::cout << trained.training.BriefReport();
  EXPECT_EQ(trained.training.rows_per_class, (std::vector<int64_t>{213, 79, 359}));

  const ModelEvaluation evaluation = EvaluateModelOnCache(dir / "model", dir / "crops.h5", {});
  const EvaluationResult& result = evaluation.result;
  std::cout << result.BriefReport()
            << "reference (README, scikit-learn on the same features): overall 0.918, forklift "
               "0.925, pallet 0.791, human 0.944, [98 0 8; 1 34 8; 7 3 169]\n";
  EXPECT_EQ(result.rows, 106 + 43 + 179);
  // Loose bounds, far above chance but below the reference: always answering "human" scores
  // 179 / 328 = 0.546 overall and 1/3 balanced; OpenCV's HOG scores 0.805 on this split. A
  // pipeline that trains at all on these features is near the reference's 0.918; the bounds
  // leave room for a different C or solver tolerance, not for a broken one.
  EXPECT_GT(result.accuracy, 0.85);
  EXPECT_GT(result.balanced_accuracy, 0.75);
  for (const ClassMetrics& m : result.classes) EXPECT_GT(m.accuracy, 0.6) << m.class_name;
}

// Two recipes from one extraction, cross-validated by photo (crops.csv) and tested: the figures
// of the comparison table are the runs' own, and each recipe keeps every photo in one fold.
TEST(RealCropsTrainingTest, CompareRecipesRunsEndToEndWithFoldsByPhoto) {
  const auto real = testing::RealDataDir();
  if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
  testing::TemporaryDirectory dir;
  ReproductionOptions options;
  options.dataset = *real / "crops";
  options.groups_file = *real / "crops.csv";
  options.out_dir = dir / "reports";
  options.feature_model = "tiny-darknet";
  options.layer = "leaky_18";
  options.compare_layers = {"leaky18-meanmax"};
  options.model_search_path = {*real / "models" / "tiny-darknet", testing::SourceDir() / "models"};
  options.training.c_grid = {0.001, 0.1};
  options.evaluation.bootstrap_resamples = 200;
  const ReproductionSummary summary = RunReproduction(options);
  ASSERT_EQ(summary.layer_runs.size(), 2u);
  // One forward pass: a cache of both recipes, split into one per recipe.
  EXPECT_TRUE(std::filesystem::exists(dir / "reports" / "work" / "features" /
                                      "tiny-darknet-recipes.h5"));
  const std::string table = ReadFile(dir / "reports" / "layers.md");
  for (const ReproductionRun& run : summary.layer_runs) {
    SCOPED_TRACE(run.layer);
    EXPECT_EQ(run.test.result.rows, 328);
    ASSERT_EQ(run.cross_validation.fold_accuracy.size(), 5u);
    ASSERT_EQ(run.cross_validation.fold_balanced_accuracy.size(), 5u);
    EXPECT_GT(run.cross_validation.balanced_accuracy, 0.75);
    EXPECT_NE(table.find("| " + run.layer + " | " + std::to_string(run.dimension) + " | "),
              std::string::npos)
        << table;
    EXPECT_NE(table.find(FormatFoldAccuracy(run.cross_validation.fold_balanced_accuracy)),
              std::string::npos)
        << table;
  }
  EXPECT_EQ(summary.layer_runs[1].dimension, 1024);
  ASSERT_TRUE(summary.layer_runs[1].versus_main.has_value());
  const PairedComparison paired =
      CompareEvaluations(summary.layer_runs[0].test, summary.layer_runs[1].test);
  EXPECT_EQ(summary.layer_runs[1].versus_main->only_first, paired.only_first);
  EXPECT_EQ(summary.layer_runs[1].versus_main->only_second, paired.only_second);
  // Folds by photo: 651 training crops from 427 photos.
  const FeatureSet set = LoadFeatureCache(summary.layer_runs[1].cache);
  EXPECT_EQ(CountGroups(SelectSplit(set, "train").rows).groups, 427u);
}

}  // namespace
}  // namespace woc
