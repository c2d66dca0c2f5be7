// woc::Classifier: the size prior, unknown, the extractor identity check, thresholds, threads.
#include "woc/runtime/classification/classifier.h"

#include <gtest/gtest.h>
#include <latch>
#include <sstream>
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
  EXPECT_EQ(classifier.AllowedClassIndices({0.3, 0.3}), (std::vector<int>{1, 2}));
  EXPECT_EQ(classifier.AllowedClassIndices({2, 2}), (std::vector<int>{0, 1, 2}));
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

// Every field of a classification, for comparing two of them exactly.
std::string Describe(const Classification& c) {
  std::ostringstream out;
  out.precision(17);
  out << c.class_index << ' ' << c.class_name << ' ' << c.score << " |";
  for (const int candidate : c.candidates) out << ' ' << candidate;
  out << " |";
  for (const int vote : c.details.votes) out << ' ' << vote;
  out << " |";
  for (const double value : c.details.decision_values) out << ' ' << value;
  out << " |";
  for (const double probability : c.details.probabilities) out << ' ' << probability;
  return out.str();
}

// Four threads classify the same rows at once, each in its own order and with sizes that change
// the candidates from row to row, and must each give the serial answers field by field: state
// shared between calls would mix one call's scratch into another's result.
TEST(ClassifierTest, ConcurrentCallsGiveTheSerialAnswers) {
  const Classifier classifier(AxisBundle(true));
  cv::Mat rows(2000, 3, CV_32F);
  cv::randu(rows, 0, 1);
  const ObjectSize sizes[] = {{2.0, 2.0}, {1.0, 0.5}, {0.4, 1.8}, {9.0, 9.0}};
  const auto classify = [&](int r) {
    return Describe(classifier.Classify(rows.row(r), sizes[r % 4]));
  };
  std::vector<std::string> expected;
  for (int r = 0; r < rows.rows; ++r) expected.push_back(classify(r));
  ASSERT_NE(expected[0], expected[1]) << "rows whose answers differ, so a mix-up shows";
  constexpr int kThreads = 4;
  std::vector<std::vector<std::string>> results(kThreads, std::vector<std::string>(rows.rows));
  std::latch start(kThreads);
  std::vector<std::thread> threads;
  const int steps[kThreads] = {1, 1999, 7, 13};  // Coprime to the row count: each a permutation.
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      start.arrive_and_wait();
      for (int k = 0; k < rows.rows; ++k) {
        const int r = (k * steps[t]) % rows.rows;
        results[t][static_cast<size_t>(r)] = classify(r);
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (int t = 0; t < kThreads; ++t) {
    for (int r = 0; r < rows.rows; ++r) {
      ASSERT_EQ(results[t][static_cast<size_t>(r)], expected[static_cast<size_t>(r)])
          << "thread " << t << ", row " << r;
    }
  }
}

}  // namespace
}  // namespace woc
