// The two inference engines on real crops (../shared/realdata): the same features to 1e-4 per
// vector, and a classifier trained on either engine's features gives the same predictions on
// the test split from both. Tiny Darknet has its real weights; CaffeNet gets random weights
// (BVLC's cannot be downloaded here), which still exercise every layer kind it has: grouped
// convolutions, LRN, Caffe's ceil-rounded pooling, inner products. Skipped with a message when
// the real data is absent.
#include <gtest/gtest.h>


#include "engine_comparison.h"
#include "test_support.h"

#include "woc/runtime/dnn_feature_extractor.h"
#include "woc/runtime/feature_extractor_factory.h"
#include "woc/runtime/model_bundle.h"
#include "woc/toolkit/bundle_export.h"
#include "woc/toolkit/evaluation.h"
#include "woc/toolkit/feature_cache.h"
#include "woc/toolkit/feature_extraction.h"

namespace woc {
namespace {

std::vector<int> Predictions(const ModelEvaluation& evaluation) {
  std::vector<int> predicted;
  for (const RowPrediction& row : evaluation.rows) predicted.push_back(row.predicted);
  return predicted;
}

class EngineEquivalenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto real = testing::RealDataDir();
    if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
    real_ = *real;
  }

  std::filesystem::path ExtractTinyDarknet(InferenceEngine engine, const std::string& name) {
    FeatureExtractorOptions extractor;
    extractor.model = "tiny-darknet";
    extractor.layer = "leaky_18";
    extractor.model_search_path = {real_ / "models" / "tiny-darknet",
                                   testing::SourceDir() / "models"};
    extractor.threads = 1;
    extractor.engine = engine;
    FeatureExtractionOptions extraction;
    extraction.dataset = real_ / "crops";
    extraction.dataset_options.layout = DatasetLayout::kSplitClassFolders;
    extraction.dataset_options.class_names = {"forklift", "pallet", "human"};
    extraction.output = dir_ / (name + ".h5");
    extraction.workers = 2;
    const FeatureExtractionSummary summary = ExtractFeatures(extraction, [&] {
      std::unique_ptr<FeatureExtractor> made = CreateFeatureExtractor(extractor);
      EXPECT_EQ(made->engine(), ToString(engine));
      return made;
    });
    EXPECT_TRUE(summary.failures.empty()) << summary.BriefReport();
    return extraction.output;
  }

  std::filesystem::path real_;
  testing::TemporaryDirectory dir_;
};

TEST_F(EngineEquivalenceTest, TinyDarknetFeaturesAndPredictionsAgreeOnEveryRealCrop) {
  const auto opencv = ExtractTinyDarknet(InferenceEngine::kOpenCv, "opencv");
  const auto onednn = ExtractTinyDarknet(InferenceEngine::kOneDnn, "onednn");
  const FeatureSet a = LoadFeatureCache(opencv);
  const FeatureSet b = LoadFeatureCache(onednn);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), 979u);  // 651 train + 328 test crops.
  EXPECT_EQ(a.identity, b.identity);  // The engine is not part of what the features are.
  for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a.rows[i].id, b.rows[i].id);
  EXPECT_LT(testing::MaxRelativeErrorPerSample(a.features, b.features), 1e-4);

  // The truck's case: trained on one engine's cache, run on the other's features.
  TrainingOptions training;
  TrainModelFromCache(opencv, dir_ / "model-opencv", training);
  TrainModelFromCache(onednn, dir_ / "model-onednn", training);
  const std::vector<int> reference =
      Predictions(EvaluateModelOnCache(dir_ / "model-opencv", opencv, {}));
  ASSERT_EQ(reference.size(), 328u);
  EXPECT_EQ(Predictions(EvaluateModelOnCache(dir_ / "model-opencv", onednn, {})), reference);
  EXPECT_EQ(Predictions(EvaluateModelOnCache(dir_ / "model-onednn", onednn, {})), reference);
  EXPECT_EQ(Predictions(EvaluateModelOnCache(dir_ / "model-onednn", opencv, {})), reference);
}

TEST_F(EngineEquivalenceTest, RandomCaffeNetFc7AgreesOnRealCrops) {
  const ResolvedModel model = testing::CaffeNetWithRandomWeights(testing::SourceDir() / "models");

  std::vector<cv::Mat> crops;
  for (const char* name : {"forklift", "pallet", "human"}) {
    const std::vector<cv::Mat> eight = testing::LoadCrops(real_ / "crops" / "test" / name, 8);
    crops.insert(crops.end(), eight.begin(), eight.end());
  }
  ASSERT_EQ(crops.size(), 24u);
  std::vector<cv::Mat> features;
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    DnnExtractorOptions options;
    options.layers = {"fc7", "pool5"};
    options.engine = engine;
    DnnFeatureExtractor extractor(model, options);
    ASSERT_EQ(extractor.engine(), ToString(engine));
    const std::vector<cv::Mat> layers = extractor.ExtractLayers(crops);
    features.insert(features.end(), layers.begin(), layers.end());
  }
  EXPECT_GT(cv::countNonZero(features[0] > 0), 0) << "random weights gave all-zero fc7";
  EXPECT_LT(testing::MaxRelativeErrorPerSample(features[0], features[2]), 1e-4) << "fc7";
  EXPECT_LT(testing::MaxRelativeErrorPerSample(features[1], features[3]), 1e-4) << "pool5";
}

}  // namespace
}  // namespace woc
