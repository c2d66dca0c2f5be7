// The two inference engines on real crops (../shared/realdata): the same features to 1e-4 per
// vector, and a classifier trained on either engine's features gives the same predictions on
// the test split from both. Tiny Darknet has its real weights; CaffeNet gets random weights
// (BVLC's cannot be downloaded here), which still exercise every layer kind it has: grouped
// convolutions, LRN, Caffe's ceil-rounded pooling, inner products. Skipped with a message when
// the real data is absent.
#include <gtest/gtest.h>
#include <iostream>
#include <optional>

#include "engine_comparison.h"
#include "test_support.h"

#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/features/feature_extraction.h"
#include "woc/toolkit/training/evaluation.h"
#include "woc/toolkit/training/train_model.h"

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

  FeatureExtractorOptions TinyDarknetOptions(InferenceEngine engine) const {
    FeatureExtractorOptions extractor;
    extractor.model = "tiny-darknet";
    extractor.layer = "leaky_18";
    extractor.model_search_path = {real_ / "models" / "tiny-darknet",
                                   testing::SourceDir() / "models"};
    extractor.threads = 1;
    extractor.engine = engine;
    return extractor;
  }

  std::filesystem::path ExtractTinyDarknet(InferenceEngine engine, const std::string& name,
                                           std::optional<Int8Calibration> int8 = std::nullopt) {
    FeatureExtractorOptions extractor = TinyDarknetOptions(engine);
    extractor.int8 = int8;
    FeatureExtractionOptions extraction;
    extraction.dataset = real_ / "crops";
    extraction.dataset_options.layout = DatasetLayout::kSplitClassFolders;
    extraction.dataset_options.class_names = {"forklift", "pallet", "human"};
    extraction.output = dir_ / (name + ".h5");
    extraction.workers = 2;
    const FeatureExtractionSummary summary = ExtractFeatures(extraction, [&] {
      std::unique_ptr<FeatureExtractor> made = CreateFeatureExtractor(extractor);
      EXPECT_EQ(made->engine(), int8 ? "onednn-int8" : ToString(engine));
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

// int8 is opt-in and only worth having when it costs at most half a point of test accuracy
// (the bar): calibrated on every training crop, trained and tested on int8 features.
TEST_F(EngineEquivalenceTest, TinyDarknetInt8LosesAtMostHalfAPointOfTestAccuracy) {
  std::vector<cv::Mat> train;
  for (const char* name : {"forklift", "pallet", "human"}) {
    const std::vector<cv::Mat> all = testing::LoadCrops(real_ / "crops" / "train" / name, 100000);
    train.insert(train.end(), all.begin(), all.end());
  }
  ASSERT_EQ(train.size(), 651u);
  FeatureExtractorOptions calibrating = TinyDarknetOptions(InferenceEngine::kOneDnn);
  calibrating.keep_opencv_network = true;
  const auto fp32_extractor = CreateFeatureExtractor(calibrating);
  auto* dnn = dynamic_cast<DnnFeatureExtractor*>(fp32_extractor.get());
  ASSERT_NE(dnn, nullptr);
  const Int8Calibration calibration = dnn->CalibrateInt8(train);
  EXPECT_EQ(calibration.samples, 651);
  std::cout << "int8 calibration: " << DescribePrecision(calibration) << "\n";
  for (const auto& [step, error] : calibration.step_errors) {
    std::cout << "  " << step << ": error alone " << error
              << (calibration.fp32_steps.count(step) != 0 ? " (kept FP32)" : "") << "\n";
  }

  const auto fp32 = ExtractTinyDarknet(InferenceEngine::kOneDnn, "fp32");
  const auto int8 = ExtractTinyDarknet(InferenceEngine::kOneDnn, "int8", calibration);
  EXPECT_NE(LoadFeatureCache(fp32).identity, LoadFeatureCache(int8).identity);
  TrainingOptions training;
  TrainModelFromCache(fp32, dir_ / "model-fp32", training);
  TrainModelFromCache(int8, dir_ / "model-int8", training);
  const EvaluationResult reference = EvaluateModelOnCache(dir_ / "model-fp32", fp32, {}).result;
  const EvaluationResult quantized = EvaluateModelOnCache(dir_ / "model-int8", int8, {}).result;
  std::cout << "Tiny Darknet leaky_18, test split: FP32 accuracy " << reference.accuracy
            << ", int8 " << quantized.accuracy << "\n"
            << "FP32:\n" << reference.BriefReport() << "int8:\n" << quantized.BriefReport();
  EXPECT_GE(quantized.accuracy, reference.accuracy - 0.005);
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
