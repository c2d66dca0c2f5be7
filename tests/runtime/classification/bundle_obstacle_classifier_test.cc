// BundleObstacleClassifier: which obstacles it classifies, the size prior, scores, the identity
// check, and loading a real bundle folder with the HOG extractor.
#include "woc/runtime/classification/bundle_obstacle_classifier.h"

#include <chrono>
#include <functional>
#include <gtest/gtest.h>
#include <thread>

#include "error_message.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/runtime/features/hog_feature_extractor.h"

namespace woc {
namespace {

const FeatureIdentity kIdentity{"fake", std::string(64, 'c'), "mean", "none", 3};

// Writes a bundle folder with the runtime's own encoder, so that this test needs no toolkit and
// runs in a vehicle-only build.
void WriteBundleFolder(const ModelBundle& bundle, const std::filesystem::path& folder) {
  const SerializedModelBundle serialized = SerializeModelBundle(bundle);
  testing::WriteTextFile(folder / ModelBundle::kWeightsFileName, serialized.weights);
  testing::WriteTextFile(folder / ModelBundle::kManifestFileName, serialized.manifest);
}

// One-vs-rest with each class on its own axis: feature (1, 0, 0) is forklift, and so on.
ModelBundle AxisBundle() {
  ModelBundle bundle;
  bundle.classifier = LinearClassifier({"forklift", "pallet", "human"},
                                       ClassifierScheme::kOneVsRest,
                                       FeatureNormalizer(),
                                       LinearClassifier::WeightMatrix::Identity(3, 3),
                                       Eigen::VectorXd::Zero(3),
                                       {});
  bundle.feature = kIdentity;
  return bundle;
}

// The crop's mean B, G, R (over 255) is its feature: blue crops are forklifts, green pallets,
// red humans. Counts the crops it saw and takes at least `delay` for each batch.
class ColourExtractor : public FeatureExtractor {
 public:
  explicit ColourExtractor(FeatureIdentity identity,
                           int* crops_seen,
                           std::chrono::milliseconds delay = {})
      : identity_(std::move(identity)), crops_seen_(crops_seen), delay_(delay) {}
  const FeatureIdentity& identity() const override { return identity_; }
  cv::Mat Extract(const std::vector<cv::Mat>& crops) override {
    *crops_seen_ += static_cast<int>(crops.size());
    std::this_thread::sleep_for(delay_);
    cv::Mat features(static_cast<int>(crops.size()), 3, CV_32F);
    for (size_t i = 0; i < crops.size(); ++i) {
      const cv::Scalar mean = cv::mean(crops[i]);
      for (int c = 0; c < 3; ++c) {
        features.at<float>(static_cast<int>(i), c) = static_cast<float>(mean[c] / 255);
      }
    }
    return features;
  }

 private:
  FeatureIdentity identity_;
  int* crops_seen_;
  std::chrono::milliseconds delay_;
};

Obstacle MakeObstacle(cv::Rect rect, double width_m, double height_m, bool visible = true) {
  Obstacle obstacle;
  obstacle.roi.rect = visible ? rect : cv::Rect();
  obstacle.roi.visible = visible;
  obstacle.cluster.width_m = width_m;
  obstacle.cluster.height_m = height_m;
  obstacle.candidate_classes = SizeTable::PaperTable().CandidateClasses(width_m, height_m);
  return obstacle;
}

TEST(BundleObstacleClassifierTest, ClassifiesVisibleObstaclesThatFitAClass) {
  // Blue, green and red thirds of a 300 x 100 image.
  cv::Mat rgb(100, 300, CV_8UC3, cv::Scalar(255, 0, 0));
  rgb(cv::Rect(100, 0, 100, 100)).setTo(cv::Scalar(0, 255, 0));
  rgb(cv::Rect(200, 0, 100, 100)).setTo(cv::Scalar(0, 0, 255));
  int crops_seen = 0;
  const std::chrono::milliseconds delay(5);
  BundleObstacleClassifier classifier(
      Classifier(AxisBundle()), std::make_unique<ColourExtractor>(kIdentity, &crops_seen, delay));
  std::vector<Obstacle> obstacles = {
      MakeObstacle({10, 10, 50, 50}, 2.0, 2.0),         // Blue, forklift-sized.
      MakeObstacle({210, 10, 50, 50}, 0.4, 1.8),        // Red, human-sized.
      MakeObstacle({110, 10, 50, 50}, 0.4, 1.8),        // Green, but only a human fits its size.
      MakeObstacle({10, 10, 50, 50}, 2.0, 2.0, false),  // Not visible.
      MakeObstacle({10, 10, 50, 50}, 9.0, 9.0),         // Fits no class.
  };
  ASSERT_TRUE(obstacles[4].candidate_classes.empty());
  const ClassificationTimings timings = classifier.Classify(rgb, obstacles);
  EXPECT_EQ(crops_seen, 3);  // One batch of the three eligible ROIs.
  EXPECT_GE(timings.feature_ms, static_cast<double>(delay.count()))
      << "the extraction's time is the feature time";
  EXPECT_EQ(obstacles[0].class_name, "forklift");
  EXPECT_EQ(obstacles[1].class_name, "human");
  EXPECT_EQ(obstacles[2].class_name, "human");
  EXPECT_EQ(obstacles[3].class_name, "");
  EXPECT_EQ(obstacles[4].class_name, "");
  // Scores cover the candidates only; one-vs-rest gives the winner its decision value.
  ASSERT_EQ(obstacles[0].scores.size(), 1u);
  EXPECT_EQ(obstacles[0].scores[0].class_name, "forklift");
  EXPECT_NEAR(obstacles[0].scores[0].score, 1.0, 1e-6);
  ASSERT_EQ(obstacles[2].scores.size(), 1u);
  EXPECT_NEAR(obstacles[2].scores[0].score, 0.0, 1e-6);  // No red in the green crop.

  // Nothing classifiable: no extraction, no time, no answer.
  std::vector<Obstacle> none = {obstacles[3], obstacles[4]};
  const ClassificationTimings idle = classifier.Classify(rgb, none);
  EXPECT_EQ(crops_seen, 3);
  EXPECT_EQ(idle.feature_ms, 0.0);
  EXPECT_EQ(idle.decision_ms, 0.0);
  EXPECT_EQ(none[0].class_name, "");
  EXPECT_EQ(none[1].class_name, "");
}

TEST(BundleObstacleClassifierTest, RefusesAnExtractorOfOtherFeatures) {
  FeatureIdentity other = kIdentity;
  other.layer = "fc6";
  int crops_seen = 0;
  try {
    BundleObstacleClassifier classifier(Classifier(AxisBundle()),
                                        std::make_unique<ColourExtractor>(other, &crops_seen));
    FAIL() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("layer"), std::string::npos) << error.what();
  }
}

// A bundle trained on int8 features rebuilds the same int8 network on the truck, and one whose
// ranges were edited after training is refused rather than run as another network.
TEST(BundleObstacleClassifierTest, AnInt8BundleRunsItsCalibratedNetworkAndOnlyThat) {
  testing::TemporaryDirectory dir;
  testing::WriteTinyModel(dir.path() / "models", testing::TinyNetwork::Random(5));
  FeatureExtractorOptions options;
  options.model = "tiny";
  options.model_search_path = {dir.path() / "models"};
  options.threads = 1;
  options.engine = InferenceEngine::kOneDnn;
  std::vector<cv::Mat> crops;
  cv::RNG rng(3);
  for (int i = 0; i < 6; ++i) {
    cv::Mat crop(40, 30, CV_8UC3);
    rng.fill(crop, cv::RNG::UNIFORM, 0, 256);
    crops.push_back(crop);
  }
  options.keep_opencv_network = true;
  const auto fp32 = CreateFeatureExtractor(options);
  options.keep_opencv_network = false;
  options.int8 = dynamic_cast<DnnFeatureExtractor&>(*fp32).CalibrateInt8(crops);
  const auto int8 = CreateFeatureExtractor(options);
  EXPECT_EQ(int8->engine(), "onednn-int8");
  EXPECT_NE(int8->identity(), fp32->identity());

  ModelBundle bundle;
  LinearClassifier::WeightMatrix weights(1, int8->dimension());
  for (int j = 0; j < int8->dimension(); ++j) weights(0, j) = static_cast<float>(rng.uniform(-1.0, 1.0));
  bundle.classifier = LinearClassifier({"forklift", "human"}, ClassifierScheme::kOneVsOne,
                                       FeatureNormalizer(), weights, Eigen::VectorXd::Zero(1), {});
  bundle.feature = int8->identity();
  bundle.feature_int8 = options.int8;
  bundle.size_table = SizeTable(std::vector<SizeRange>{});
  WriteBundleFolder(bundle, dir.path() / "bundle");
  BundleClassifierOptions load;
  load.model_search_path = {dir.path() / "models"};
  const auto loaded = BundleObstacleClassifier::Load(dir.path() / "bundle", load);
  EXPECT_EQ(loaded->engine(), "onednn-int8");

  const std::filesystem::path manifest = dir.path() / "bundle" / ModelBundle::kManifestFileName;
  const std::string written = ReadFile(manifest);
  // Doubled, and moved by 2e-5 of itself: below the 4 significant digits the digest used to
  // round to, which let such an edit through (issue 21).
  for (const auto& edit : {std::function<double(double)>([](double x) { return x * 2; }),
                           std::function<double(double)>([](double x) { return x * 1.00002; })}) {
    nlohmann::json edited = nlohmann::json::parse(written);
    auto& ranges = edited["feature"]["int8_calibration"]["input_ranges"];
    ASSERT_EQ(ranges.size(), 1u);
    ranges.begin().value() = edit(ranges.begin().value().get<double>());
    testing::WriteTextFile(manifest, edited.dump(2));
    try {
      BundleObstacleClassifier::Load(dir.path() / "bundle", load);
      ADD_FAILURE() << "a bundle with edited int8 ranges was loaded: " << ranges.dump();
    } catch (const InputError& error) {
      EXPECT_NE(std::string(error.what()).find("features made with this int8 calibration"),
                std::string::npos)
          << error.what();
      EXPECT_NE(std::string(error.what()).find("feature.int8_calibration"), std::string::npos)
          << error.what();
    }
  }
}

TEST(BundleObstacleClassifierTest, LoadsABundleFolderAndItsHogExtractor) {
  testing::TemporaryDirectory dir;
  const FeatureIdentity hog = HogFeatureExtractor().identity();
  ModelBundle bundle;
  cv::RNG rng(7);
  LinearClassifier::WeightMatrix weights(1, hog.dimension);
  for (int j = 0; j < hog.dimension; ++j)
    weights(0, j) = static_cast<float>(rng.uniform(-1.0, 1.0));
  bundle.classifier = LinearClassifier({"forklift", "human"},
                                       ClassifierScheme::kOneVsOne,
                                       FeatureNormalizer(),
                                       weights,
                                       Eigen::VectorXd::Zero(1),
                                       {});
  bundle.feature = hog;
  bundle.size_table =
      SizeTable(std::vector<SizeRange>{});  // No size ranges: both classes may always win.
  WriteBundleFolder(bundle, dir.path() / "bundle");

  BundleClassifierOptions load;
  load.model_search_path = {};
  const auto classifier = BundleObstacleClassifier::Load(dir.path() / "bundle", load);
  EXPECT_EQ(classifier->classifier().feature_identity(), hog);
  EXPECT_EQ(classifier->engine(), "");  // HOG runs no inference engine...
  EXPECT_EQ(classifier->engine_note(), "");
  // ...so asking for one changes nothing.
  load.threads = 1;
  load.engine = InferenceEngine::kOneDnn;
  EXPECT_EQ(BundleObstacleClassifier::Load(dir.path() / "bundle", load)->engine(), "");
  cv::Mat rgb(128, 64, CV_8UC3);
  rng.fill(rgb, cv::RNG::UNIFORM, 0, 256);
  std::vector<Obstacle> obstacles = {MakeObstacle({0, 0, 64, 128}, 0.5, 1.8)};
  classifier->Classify(rgb, obstacles);

  // The same answer as extracting and classifying by hand.
  HogFeatureExtractor extractor;
  const Classification expected =
      Classifier(bundle).Classify(extractor.Extract({rgb}), ObjectSize{0.5, 1.8});
  EXPECT_EQ(obstacles[0].class_name, expected.class_name);
  ASSERT_EQ(obstacles[0].scores.size(), 2u);
  EXPECT_EQ(obstacles[0].scores[0].class_name, "forklift");
  EXPECT_EQ(obstacles[0].scores[1].class_name, "human");
  // One pair: the winner holds the one vote.
  const size_t winner = expected.class_index == 0 ? 0 : 1;
  EXPECT_DOUBLE_EQ(obstacles[0].scores[winner].score, 1.0);
  EXPECT_DOUBLE_EQ(obstacles[0].scores[1 - winner].score, 0.0);

  EXPECT_THROW(BundleObstacleClassifier::Load(dir.path() / "missing", load), Error);
}

// Load's batch size is the extractor's: 5 crops in batches of 2 are 3 forward passes.
TEST(BundleObstacleClassifierTest, TheBatchSizeIsAnOptionOfLoad) {
  testing::TemporaryDirectory dir;
  testing::WriteTinyModel(dir.path() / "models", testing::TinyNetwork::Random(4));
  FeatureExtractorOptions features;
  features.model = "tiny";
  features.model_search_path = {dir.path() / "models"};
  features.threads = 1;
  ModelBundle bundle;
  bundle.feature = CreateFeatureExtractor(features)->identity();
  bundle.classifier = LinearClassifier({"forklift", "human"},
                                       ClassifierScheme::kOneVsOne,
                                       FeatureNormalizer(),
                                       LinearClassifier::WeightMatrix::Ones(1, 5),
                                       Eigen::VectorXd::Zero(1));
  WriteBundleFolder(bundle, dir.path() / "bundle");
  BundleClassifierOptions load;
  load.model_search_path = features.model_search_path;
  load.threads = 1;
  load.batch_size = 2;
  const auto classifier = BundleObstacleClassifier::Load(dir.path() / "bundle", load);
  cv::Mat rgb(100, 300, CV_8UC3, cv::Scalar(30, 60, 90));
  std::vector<Obstacle> obstacles(5, MakeObstacle({10, 10, 40, 60}, 0.4, 1.8));
  classifier->Classify(rgb, obstacles);
  const auto& extractor = dynamic_cast<const DnnFeatureExtractor&>(classifier->extractor());
  EXPECT_EQ(extractor.forward_passes(), 3);
  for (const Obstacle& obstacle : obstacles) EXPECT_EQ(obstacle.class_name, "human");

  EXPECT_NE(testing::CheckRefusal(load, [](auto& o) { o.batch_size = 0; }).find("batch_size"),
            std::string::npos);
  EXPECT_NE(testing::CheckRefusal(load, [](auto& o) { o.threads = -1; }).find("threads"),
            std::string::npos);
  EXPECT_EQ(testing::CheckRefusal(load, [](auto&) {}), "(accepted)");
  load.batch_size = 0;
  EXPECT_THROW(BundleObstacleClassifier::Load(dir.path() / "bundle", load), UsageError);
}

// The bundle's CNN runs on the engine asked for, and the classifier says which one it is.
TEST(BundleObstacleClassifierTest, ReportsTheEngineOfItsCnnExtractor) {
  testing::TemporaryDirectory dir;
  const auto files = testing::WriteTinyModel(dir.path(), testing::TinyNetwork::Random(6));
  const auto make = [&](std::optional<InferenceEngine> engine) {
    FeatureExtractorOptions options;
    options.model = "tiny";
    options.model_search_path = {dir.path()};
    options.threads = 1;
    options.engine = engine;
    std::unique_ptr<FeatureExtractor> extractor = CreateFeatureExtractor(options);
    ModelBundle bundle;
    bundle.feature = extractor->identity();
    bundle.classifier = LinearClassifier({"forklift", "human"},
                                         ClassifierScheme::kOneVsOne,
                                         FeatureNormalizer(),
                                         LinearClassifier::WeightMatrix::Ones(1, 5),
                                         Eigen::VectorXd::Zero(1));
    return BundleObstacleClassifier(Classifier(bundle), std::move(extractor));
  };
  EXPECT_EQ(make(InferenceEngine::kOpenCv).engine(), "opencv");
  EXPECT_EQ(make(InferenceEngine::kOneDnn).engine(), "onednn");
  EXPECT_EQ(make(std::nullopt).engine(), "onednn");  // "auto": oneDNN runs the whole Caffe net.
  EXPECT_EQ(make(std::nullopt).engine_note(), "");

  // The ONNX copy has a Flatten layer oneDNN does not run: "auto" falls back and says why.
  std::filesystem::remove(files.caffemodel);
  const BundleObstacleClassifier fallback = make(std::nullopt);
  EXPECT_EQ(fallback.engine(), "opencv");
  EXPECT_NE(fallback.engine_note().find("Flatten"), std::string::npos) << fallback.engine_note();
}

}  // namespace
}  // namespace woc
