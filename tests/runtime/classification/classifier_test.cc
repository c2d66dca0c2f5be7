// woc::Classifier: the size prior, unknown, the extractor identity check, thresholds, threads.
#include "woc/runtime/classification/classifier.h"

#include <gtest/gtest.h>

#include <thread>

#include "test_support.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

const FeatureIdentity kIdentity{"fake", std::string(64, 'c'), "mean", "none", 3};

// One-vs-rest with each class on its own axis: feature (1, 0, 0) is forklift, and so on.
ModelBundle AxisBundle(bool platt = false) {
  LinearClassifier::WeightMatrix weights = LinearClassifier::WeightMatrix::Identity(3, 3);
  std::vector<PlattSigmoid> sigmoids;
  if (platt) sigmoids.assign(3, PlattSigmoid{-4, 2});
  ModelBundle bundle;
  bundle.classifier = LinearClassifier({"forklift", "pallet", "human"},
                                       ClassifierScheme::kOneVsRest, FeatureNormalizer(), weights,
                                       Eigen::VectorXd::Zero(3), sigmoids);
  bundle.feature = kIdentity;
  return bundle;
}

cv::Mat Feature(float a, float b, float c) { return (cv::Mat_<float>(1, 3) << a, b, c); }

// Maps each crop's mean intensity of its three channels to the feature vector.
class FakeExtractor : public FeatureExtractor {
 public:
  explicit FakeExtractor(FeatureIdentity identity) : identity_(std::move(identity)) {}
  const FeatureIdentity& identity() const override { return identity_; }
  cv::Mat Extract(const std::vector<cv::Mat>& crops) override {
    cv::Mat features(static_cast<int>(crops.size()), 3, CV_32F);
    for (size_t i = 0; i < crops.size(); ++i) {
      const cv::Scalar mean = cv::mean(crops[i]);
      for (int c = 0; c < 3; ++c) features.at<float>(static_cast<int>(i), c) = static_cast<float>(mean[c] / 255);
    }
    return features;
  }

 private:
  FeatureIdentity identity_;
};

TEST(ClassifierTest, ClassifiesAFeatureVector) {
  const Classifier classifier(AxisBundle());
  const Classification result = classifier.Classify(Feature(0.1f, 0.9f, 0.2f));
  EXPECT_EQ(result.class_name, "pallet");
  EXPECT_EQ(result.class_index, 1);
  EXPECT_FLOAT_EQ(static_cast<float>(result.score), 0.9f);
  EXPECT_EQ(result.candidates, (std::vector<int>{0, 1, 2}));
}

TEST(ClassifierTest, SizePriorLetsOnlyFittingClassesWin) {
  const Classifier classifier(AxisBundle());
  const cv::Mat human_like = Feature(0.5f, 0.1f, 0.9f);
  // A 0.4 x 1.8 m obstacle fits only "human" in Table 1.
  EXPECT_EQ(classifier.Classify(human_like, ObjectSize{0.4, 1.8}).class_name, "human");
  // A 2 x 2 m obstacle is only a forklift: the human-like features cannot win.
  const Classification forklift = classifier.Classify(human_like, ObjectSize{2.0, 2.0});
  EXPECT_EQ(forklift.class_name, "forklift");
  EXPECT_EQ(forklift.candidates, (std::vector<int>{0}));
  // 10 x 10 m fits nothing.
  const Classification unknown = classifier.Classify(human_like, ObjectSize{10, 10});
  EXPECT_EQ(unknown.class_name, Classifier::kUnknownClass);
  EXPECT_EQ(unknown.class_index, -1);
  EXPECT_TRUE(unknown.candidates.empty());
  EXPECT_EQ(unknown.score, 0);
}

TEST(ClassifierTest, ClassesWithoutASizeRangeAreAlwaysCandidates) {
  ModelBundle bundle = AxisBundle();
  bundle.size_table = SizeTable({{"forklift", 1.0, 4.0, 1.0, 3.0}});
  const Classifier classifier(bundle);
  EXPECT_EQ(classifier.CandidateClasses({0.3, 0.3}), (std::vector<int>{1, 2}));
  EXPECT_EQ(classifier.CandidateClasses({2, 2}), (std::vector<int>{0, 1, 2}));
}

TEST(ClassifierTest, MinProbabilityGivesUnknown) {
  ClassifierOptions options;
  options.min_probability = 0.6;
  const Classifier classifier(AxisBundle(true), options);
  const Classification sure = classifier.Classify(Feature(0, 0, 3));
  EXPECT_EQ(sure.class_name, "human");
  EXPECT_GT(sure.score, 0.6);
  const Classification unsure = classifier.Classify(Feature(0.5f, 0.5f, 0.52f));
  EXPECT_EQ(unsure.class_name, Classifier::kUnknownClass);
  ASSERT_EQ(unsure.details.probabilities.size(), 3u);  // The scores stay available.
  options.min_probability = 1.5;
  EXPECT_THROW(Classifier(AxisBundle(true), options), UsageError);
}

TEST(ClassifierTest, ClassifiesCropsThroughAMatchingExtractor) {
  const Classifier classifier(AxisBundle());
  FakeExtractor extractor(kIdentity);
  const cv::Mat blue(20, 10, CV_8UC3, cv::Scalar(250, 10, 10));
  const cv::Mat red(20, 10, CV_8UC3, cv::Scalar(10, 10, 250));
  EXPECT_EQ(classifier.ClassifyCrop(extractor, blue).class_name, "forklift");
  const auto results = classifier.ClassifyCrops(extractor, {blue, red}, {std::nullopt, ObjectSize{2, 2}});
  ASSERT_EQ(results.size(), 2u);
  EXPECT_EQ(results[0].class_name, "forklift");
  EXPECT_EQ(results[1].class_name, "forklift");  // Red says human, the size says forklift.
  EXPECT_THROW(classifier.ClassifyCrops(extractor, {blue, red}, {std::nullopt}), InputError);
}

TEST(ClassifierTest, RefusesAnExtractorOfOtherFeatures) {
  const Classifier classifier(AxisBundle());
  FeatureIdentity other = kIdentity;
  other.layer = "fc6";
  other.model_sha256 = std::string(64, 'd');
  FakeExtractor extractor(other);
  try {
    classifier.ClassifyCrop(extractor, cv::Mat(8, 8, CV_8UC3, cv::Scalar(1, 2, 3)));
    FAIL() << "an extractor of other features was accepted";
  } catch (const InputError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("layer: expected 'mean', found 'fc6'"), std::string::npos) << message;
    EXPECT_NE(message.find("model_sha256"), std::string::npos) << message;
    EXPECT_EQ(message.find("dimension:"), std::string::npos) << message;
  }
}

TEST(ClassifierTest, RefusesBadInput) {
  const Classifier classifier(AxisBundle());
  EXPECT_THROW(classifier.Classify((cv::Mat_<float>(1, 2) << 1, 2)), InputError);
  EXPECT_THROW(classifier.Classify(cv::Mat(1, 3, CV_64F, cv::Scalar(1))), InputError);
  ModelBundle named_unknown = AxisBundle();
  named_unknown.classifier = LinearClassifier(
      {"forklift", "unknown", "human"}, ClassifierScheme::kOneVsRest, FeatureNormalizer(),
      LinearClassifier::WeightMatrix::Identity(3, 3), Eigen::VectorXd::Zero(3));
  EXPECT_THROW(Classifier{named_unknown}, InputError);
}

TEST(ClassifierTest, LoadsABundleFolder) {
  testing::TemporaryDirectory dir;
  const SerializedModelBundle serialized = SerializeModelBundle(AxisBundle(true));
  testing::WriteTextFile(dir / ModelBundle::kManifestFileName, serialized.manifest);
  testing::WriteTextFile(dir / ModelBundle::kWeightsFileName, serialized.weights);
  const Classifier classifier = Classifier::Load(dir.path());
  EXPECT_EQ(classifier.Classify(Feature(0, 0, 1), ObjectSize{0.4, 1.8}).class_name, "human");
  EXPECT_EQ(classifier.feature_identity(), kIdentity);
}

TEST(ClassifierTest, ConcurrentCallsAgree) {
  const Classifier classifier(AxisBundle(true));
  cv::Mat rows(300, 3, CV_32F);
  cv::randu(rows, 0, 1);
  std::vector<std::string> expected;
  for (int r = 0; r < rows.rows; ++r) expected.push_back(classifier.Classify(rows.row(r)).class_name);
  std::vector<std::vector<std::string>> results(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int r = 0; r < rows.rows; ++r) results[t].push_back(classifier.Classify(rows.row(r)).class_name);
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (const auto& result : results) EXPECT_EQ(result, expected);
}

}  // namespace
}  // namespace woc
