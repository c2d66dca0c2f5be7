// The real Tiny Darknet from ../shared/realdata on real crops: ImageNet predictions of forklift
// photos, and features that separate forklift / pallet / human with a nearest-class-mean rule.
// Skipped with a message when the real data is absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <iostream>
#include <map>
#include <numeric>
#include <opencv2/imgcodecs.hpp>

#include "engine_comparison.h"
#include "test_support.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_extractor_factory.h"

namespace woc {
namespace {

using testing::LoadCrops;

class TinyDarknetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto real = testing::RealDataDir();
    if (!real) GTEST_SKIP() << testing::RealDataMissingMessage();
    real_ = *real;
    options_.model = "tiny-darknet";
    options_.model_search_path = {real_ / "models" / "tiny-darknet", testing::SourceDir() / "models"};
  }

  std::filesystem::path real_;
  FeatureExtractorOptions options_;
};

TEST_F(TinyDarknetTest, ForkliftCropsScoreImageNetForkliftHigh) {
  std::ifstream names_file(real_ / "models" / "tiny-darknet" / "imagenet.shortnames.list");
  std::vector<std::string> names;
  for (std::string line; std::getline(names_file, line);) names.push_back(line);
  // Darknet's list has 21842 names (ImageNet-22k); the first 1000 are the 1k outputs in order.
  ASSERT_GE(names.size(), 1000u);
  names.resize(1000);
  const auto forklift = std::find(names.begin(), names.end(), "forklift") - names.begin();
  ASSERT_LT(forklift, 1000);

  options_.layer = "softmax_21";
  const auto extractor = CreateFeatureExtractor(options_);
  const std::vector<cv::Mat> crops = LoadCrops(real_ / "crops" / "test" / "forklift", 20);
  ASSERT_EQ(crops.size(), 20u);
  const cv::Mat probabilities = extractor->Extract(crops);
  ASSERT_EQ(probabilities.cols, 1000);
  int top1 = 0, top5 = 0;
  double forklift_probability = 0;
  for (int i = 0; i < probabilities.rows; ++i) {
    const float* row = probabilities.ptr<float>(i);
    EXPECT_NEAR(std::accumulate(row, row + 1000, 0.0), 1.0, 1e-3);  // A distribution.
    const int higher = static_cast<int>(std::count_if(row, row + 1000, [&](float p) {
      return p > row[forklift];
    }));
    top1 += higher == 0;
    top5 += higher < 5;
    forklift_probability += row[forklift] / probabilities.rows;
  }
  std::cout << "forklift top-1 for " << top1 << ", top-5 for " << top5
            << " of 20 crops; mean probability " << forklift_probability << "\n";
  // By chance "forklift" is in the top 5 of 1000 classes for 0.5 % of crops (0.1 of 20) and gets
  // 0.1 % of the probability. Many of these crops are rotated or flipped augmentations, which an
  // ImageNet network often misses, so ask for a quarter of them in the top 5 and a mean
  // probability 50 times chance: far from what a broken network or preprocessing gives.
  EXPECT_GE(top5, 5);
  EXPECT_GT(forklift_probability, 0.05);
}

TEST_F(TinyDarknetTest, NearestClassMeanSeparatesTheClasses) {
  // A subset keeps the run short: the first 40 train and 25 test crops of each class.
  const std::vector<std::string> classes = {"forklift", "pallet", "human"};
  options_.threads = 0;
  options_.layer = "leaky_18";  // The plain layer (the default recipe adds the maxima).
  const auto extractor = CreateFeatureExtractor(options_);  // leaky_18, spatial mean, 512-d.
  ASSERT_EQ(extractor->dimension(), 512);
  const auto features_of = [&](const std::string& split, const std::string& name, size_t count) {
    cv::Mat features = extractor->Extract(LoadCrops(real_ / "crops" / split / name, count));
    for (int i = 0; i < features.rows; ++i) cv::normalize(features.row(i), features.row(i));
    return features;
  };
  std::vector<cv::Mat> means;
  for (const std::string& name : classes) {
    const cv::Mat train = features_of("train", name, 40);
    ASSERT_EQ(train.rows, 40) << name;
    cv::Mat mean;
    cv::reduce(train, mean, 0, cv::REDUCE_AVG);
    means.push_back(mean);
  }
  double balanced_accuracy = 0;
  for (size_t c = 0; c < classes.size(); ++c) {
    const cv::Mat test = features_of("test", classes[c], 25);
    ASSERT_EQ(test.rows, 25);
    int correct = 0;
    for (int i = 0; i < test.rows; ++i) {
      size_t nearest = 0;
      for (size_t k = 1; k < means.size(); ++k) {
        if (cv::norm(test.row(i), means[k]) < cv::norm(test.row(i), means[nearest])) nearest = k;
      }
      correct += nearest == c;
    }
    const double recall = static_cast<double>(correct) / test.rows;
    std::cout << classes[c] << " recall " << recall << "\n";
    balanced_accuracy += recall / classes.size();
  }
  // Chance is 1/3. A nearest-class-mean rule is weaker than the linear SVM of the reference
  // (0.92 on all crops), so ask for twice chance: features that did not separate the classes, or
  // a preprocessing bug (wrong channel order, scale or pooling), would not get there.
  EXPECT_GE(balanced_accuracy, 2.0 / 3.0) << "balanced accuracy " << balanced_accuracy;
}

// The recipes of models/tiny-darknet.json load on the real network with the dimensions they
// declare, all from one forward pass per batch.
TEST_F(TinyDarknetTest, RecipesLoadWithTheirDeclaredDimensions) {
  const ModelDescription description =
      LoadModelDescription(FindModelDescription("tiny-darknet", options_.model_search_path));
  DnnExtractorOptions options;
  options.layers = description.FeatureNames();
  DnnFeatureExtractor extractor(ResolveModel(description, options_.model_search_path), options);
  const std::vector<cv::Mat> crops = LoadCrops(real_ / "crops" / "test" / "pallet", 4);
  ASSERT_EQ(crops.size(), 4u);
  const std::vector<cv::Mat> features = extractor.ExtractLayers(crops);
  EXPECT_EQ(extractor.forward_passes(), 1);
  std::map<std::string, cv::Mat> by_name;
  for (size_t i = 0; i < features.size(); ++i) {
    const FeatureRecipe& recipe = extractor.recipes()[i];
    EXPECT_EQ(features[i].rows, 4) << recipe.name;
    EXPECT_EQ(features[i].cols, recipe.dimension) << recipe.name;
    by_name[recipe.name] = features[i];
  }
  const std::map<std::string, int> declared = {{"leaky18-mean", 512},
                                               {"leaky18-meanmax", 1024},
                                               {"leaky18-pyramid", 2560},
                                               {"leaky18+avgpool20", 1512},
                                               {"leaky18-mean-flip", 512}};
  for (const auto& [name, dimension] : declared) {
    ASSERT_EQ(by_name.count(name), 1u) << name;
    EXPECT_EQ(by_name[name].cols, dimension) << name;
  }
  // leaky18-mean is the layer leaky_18 under a recipe's name; the pyramid starts with it.
  EXPECT_LT(cv::norm(by_name["leaky18-mean"], by_name["leaky_18"], cv::NORM_INF), 1e-6);
  EXPECT_LT(cv::norm(by_name["leaky18-pyramid"].colRange(0, 512), by_name["leaky_18"],
                     cv::NORM_INF),
            1e-5);
  // Both parts of leaky18+avgpool20 have unit length.
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(cv::norm(by_name["leaky18+avgpool20"].row(i).colRange(0, 512)), 1.0, 1e-5);
    EXPECT_NEAR(cv::norm(by_name["leaky18+avgpool20"].row(i).colRange(512, 1512)), 1.0, 1e-5);
  }
}

}  // namespace
}  // namespace woc
