// SqueezeNet v1.0 from ../shared/realdata: a real Caffe network with real ImageNet weights, the
// stand-in for CaffeNet (whose weights cannot be had here). Through woc's own description,
// loading and preprocessing: both engines give the same features on real crops, the ImageNet
// "forklift" class ranks as the reference run with OpenCV found, and int8 keeps the top-1 class.
// Skipped with a message when the real data is absent.
#include <algorithm>
#include <fstream>
#include <gtest/gtest.h>
#include <iostream>
#include <opencv2/core.hpp>

#include "engine_comparison.h"
#include "test_support.h"

#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_extractor_factory.h"

namespace woc {
namespace {

using testing::LoadCrops;

// The README of ../shared/realdata: with OpenCV's importer and blobFromImage, 48 of the 106
// forklift test crops have class 561 in their top 5.
constexpr int kReferenceForkliftTop5 = 48;
constexpr int kForkliftTestCrops = 106;

// Rank of `cls` in a row of scores: how many classes score strictly higher (0 = top-1).
int RankOf(const cv::Mat& scores, int row, int cls) {
  const float* values = scores.ptr<float>(row);
  return static_cast<int>(
      std::count_if(values, values + scores.cols, [&](float v) { return v > values[cls]; }));
}

int Top1(const cv::Mat& scores, int row) {
  const float* values = scores.ptr<float>(row);
  return static_cast<int>(std::max_element(values, values + scores.cols) - values);
}

// The smallest cosine similarity between corresponding rows.
double MinRowCosine(const cv::Mat& a, const cv::Mat& b) {
  double worst = 1;
  for (int i = 0; i < a.rows; ++i) {
    const double norms = cv::norm(a.row(i)) * cv::norm(b.row(i));
    worst = std::min(worst, norms > 0 ? a.row(i).dot(b.row(i)) / norms : 0.0);
  }
  return worst;
}

class SqueezeNetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto real = testing::RealDataDir();
    if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
    real_ = *real;
    model_dir_ = real_ / "models" / "squeezenet";
    if (!std::filesystem::exists(model_dir_)) {
      GTEST_SKIP() << "SqueezeNet is not in " << model_dir_
                   << " (see ../shared/realdata/README.md)";
    }
    options_.model = "squeezenet";
    options_.model_search_path = {model_dir_, testing::SourceDir() / "models"};
  }

  std::unique_ptr<FeatureExtractor> Extractor(const std::string& layer, InferenceEngine engine) {
    FeatureExtractorOptions options = options_;
    options.layer = layer;
    options.engine = engine;
    auto extractor = CreateFeatureExtractor(options);
    EXPECT_EQ(extractor->engine(), ToString(engine));
    return extractor;
  }

  // The index of "forklift" in the labels file, checked to be the README's 561.
  int ForkliftClass() const {
    std::ifstream labels(model_dir_ / "imagenet_1k_caffe_order.txt");
    int index = 0;
    for (std::string line; std::getline(labels, line); ++index) {
      if (line.substr(line.find(' ') + 1) == "forklift") return index;
    }
    ADD_FAILURE() << "no class forklift in imagenet_1k_caffe_order.txt";
    return -1;
  }

  std::filesystem::path real_;
  std::filesystem::path model_dir_;
  FeatureExtractorOptions options_;
};

TEST_F(SqueezeNetTest, EnginesGiveTheSameFeaturesOnRealCrops) {
  std::vector<cv::Mat> crops;
  for (const char* name : {"forklift", "pallet", "human"}) {
    const std::vector<cv::Mat> eight = LoadCrops(real_ / "crops" / "test" / name, 8);
    crops.insert(crops.end(), eight.begin(), eight.end());
  }
  ASSERT_EQ(crops.size(), 24u);
  for (const char* layer : {"fire9", "pool_final", "fire9-meanmax"}) {
    const cv::Mat opencv = Extractor(layer, InferenceEngine::kOpenCv)->Extract(crops);
    const cv::Mat onednn = Extractor(layer, InferenceEngine::kOneDnn)->Extract(crops);
    ASSERT_EQ(opencv.size(), onednn.size()) << layer;
    EXPECT_GT(cv::countNonZero(opencv != 0), opencv.total() / 10) << layer << ": mostly zero";
    const double relative = testing::MaxRelativeErrorPerSample(opencv, onednn);
    const double cosine = MinRowCosine(opencv, onednn);
    std::cout << layer << ": max |opencv - onednn| " << cv::norm(opencv, onednn, cv::NORM_INF)
              << ", worst relative per vector " << relative << ", worst cosine " << cosine << "\n";
    // The engines' promise (model_description.h), which Tiny Darknet and a random CaffeNet keep:
    // only float rounding differs, measured about 1e-6 here; a wrong layer (padding, pooling
    // rounding, concatenation order) moves the vectors by far more than 1e-4.
    EXPECT_LT(relative, 1e-4) << layer;
    EXPECT_GT(cosine, 1 - 1e-6) << layer;
  }
}

TEST_F(SqueezeNetTest, ForkliftTop5CountMatchesTheReferenceOnBothEngines) {
  const int forklift = ForkliftClass();
  ASSERT_EQ(forklift, 561);
  const std::vector<cv::Mat> crops =
      LoadCrops(real_ / "crops" / "test" / "forklift", kForkliftTestCrops + 1);
  ASSERT_EQ(crops.size(), static_cast<size_t>(kForkliftTestCrops));
  for (const InferenceEngine engine : {InferenceEngine::kOpenCv, InferenceEngine::kOneDnn}) {
    const cv::Mat scores = Extractor("pool_final", engine)->Extract(crops);
    ASSERT_EQ(scores.cols, 1000);
    int top1 = 0, top5 = 0;
    for (int i = 0; i < scores.rows; ++i) {
      top1 += RankOf(scores, i, forklift) == 0;
      top5 += RankOf(scores, i, forklift) < 5;
    }
    std::cout << ToString(engine) << ": forklift top-1 for " << top1 << ", top-5 for " << top5
              << " of " << scores.rows << " crops\n";
    // woc resizes as blobFromImage does (plain bilinear resize, BGR, mean subtracted), so the
    // count must be the reference's exactly: a preprocessing slip (RGB, no mean, a crop instead
    // of a stretch) changes it by several.
    EXPECT_EQ(top5, kReferenceForkliftTop5) << ToString(engine);
  }
}

// int8 as woc makes it: ranges calibrated on training crops, then the test crops' class scores
// on int8 against FP32.
TEST_F(SqueezeNetTest, Int8KeepsTheTop1ClassOfMostCrops) {
  std::vector<cv::Mat> train, test;
  for (const char* name : {"forklift", "pallet", "human"}) {
    const std::vector<cv::Mat> some = LoadCrops(real_ / "crops" / "train" / name, 30);
    train.insert(train.end(), some.begin(), some.end());
    const std::vector<cv::Mat> all = LoadCrops(real_ / "crops" / "test" / name, 100000);
    test.insert(test.end(), all.begin(), all.end());
  }
  ASSERT_EQ(train.size(), 90u);
  ASSERT_EQ(test.size(), 328u);

  FeatureExtractorOptions options = options_;
  options.layer = "pool_final";
  options.engine = InferenceEngine::kOneDnn;
  options.keep_opencv_network = true;
  const auto fp32_extractor = CreateFeatureExtractor(options);
  auto* dnn = dynamic_cast<DnnFeatureExtractor*>(fp32_extractor.get());
  ASSERT_NE(dnn, nullptr);
  const Int8Calibration calibration = dnn->CalibrateInt8(train);
  std::cout << "int8 calibration: " << DescribePrecision(calibration) << ", feature error "
            << calibration.feature_error << "\n";
  for (const std::string& step : calibration.fp32_steps)
    std::cout << "  kept FP32: " << step << "\n";

  options.keep_opencv_network = false;
  options.int8 = calibration;
  const auto int8_extractor = CreateFeatureExtractor(options);
  ASSERT_EQ(int8_extractor->engine(), "onednn-int8");
  const cv::Mat fp32 = fp32_extractor->Extract(test);
  const cv::Mat int8 = int8_extractor->Extract(test);
  int same = 0;
  for (int i = 0; i < fp32.rows; ++i) same += Top1(fp32, i) == Top1(int8, i);
  // The first 106 test crops are the forklifts (LoadCrops above, class by class).
  const int forklift = ForkliftClass();
  int int8_top5 = 0;
  for (int i = 0; i < kForkliftTestCrops; ++i) int8_top5 += RankOf(int8, i, forklift) < 5;
  std::cout << "int8: forklift top-5 for " << int8_top5 << " of " << kForkliftTestCrops
            << " forklift crops (FP32: " << kReferenceForkliftTop5 << ")\n";
  const double share = static_cast<double>(same) / fp32.rows;
  std::cout << "int8 top-1 equals FP32's for " << same << " of " << fp32.rows << " test crops ("
            << share << "), worst relative error per vector "
            << testing::MaxRelativeErrorPerSample(fp32, int8) << "\n";
  // Calibration keeps the features within 5 % of FP32 (kInt8FeatureErrorBudget); on these
  // crops the top two classes are often close (no class is the truth), so some flips are
  // expected, yet a broken int8 path (wrong scales, saturation) would agree on few crops.
  EXPECT_GE(share, 0.8);
}

}  // namespace
}  // namespace woc
