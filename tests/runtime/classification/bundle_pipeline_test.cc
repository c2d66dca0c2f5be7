// MakeBundlePipeline: a bundle's size table, score kind and features reach the pipeline it
// makes; each test is one way the hand wiring (Pipeline + SetClassifier) went wrong.
#include "woc/runtime/classification/bundle_pipeline.h"

#include <gtest/gtest.h>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/hog_feature_extractor.h"
#include "woc/synthetic/synthetic_scene.h"

namespace woc {
namespace {

const std::vector<std::string> kFourClasses = {"forklift", "pallet", "human", "cart"};

SceneBox Box(double x, double y, double length, double width, double height) {
  SceneBox box;
  box.center_xy_m = Eigen::Vector2d(x, y);
  box.size_m = Eigen::Vector3d(length, width, height);
  return box;
}

// The paper's table and a cart: 0.5-1.0 m wide, 0.95-1.3 m high, a size no paper class has.
SizeTable TableWithCart(double cart_min_height_m = 0.95, double cart_max_height_m = 1.3) {
  std::vector<SizeRange> ranges = SizeTable::PaperTable().ranges();
  ranges.push_back({"cart", 0.5, 1.0, cart_min_height_m, cart_max_height_m});
  return SizeTable(ranges);
}

// HOG features with zero weights, so that the biases alone decide: one-vs-rest gives each class
// its bias as decision value, 3 for `favoured` and -3 for the others; one-vs-one ties.
// `sigmoids` adds Platt sigmoids (probabilities).
ModelBundle BiasBundle(const std::vector<std::string>& classes,
                       ClassifierScheme scheme,
                       const std::string& favoured,
                       bool sigmoids,
                       SizeTable size_table) {
  const int k = static_cast<int>(classes.size());
  const int rows = scheme == ClassifierScheme::kOneVsRest ? k : k * (k - 1) / 2;
  Eigen::VectorXd bias = Eigen::VectorXd::Zero(rows);
  if (scheme == ClassifierScheme::kOneVsRest) {
    for (int c = 0; c < k; ++c) bias(c) = classes[static_cast<size_t>(c)] == favoured ? 3 : -3;
  }
  ModelBundle bundle;
  bundle.feature = HogFeatureExtractor().identity();
  bundle.classifier =
      LinearClassifier(classes,
                       scheme,
                       FeatureNormalizer(),
                       LinearClassifier::WeightMatrix::Zero(rows, bundle.feature.dimension),
                       bias,
                       sigmoids ? std::vector<PlattSigmoid>(static_cast<size_t>(rows), {-1, 0})
                                : std::vector<PlattSigmoid>{});
  bundle.size_table = std::move(size_table);
  return bundle;
}

std::filesystem::path WriteBundle(const ModelBundle& bundle, const std::filesystem::path& folder) {
  const SerializedModelBundle serialized = SerializeModelBundle(bundle);
  testing::WriteTextFile(folder / ModelBundle::kWeightsFileName, serialized.weights);
  testing::WriteTextFile(folder / ModelBundle::kManifestFileName, serialized.manifest);
  return folder;
}

struct Scene {
  Calibration calibration = MakeTruckCalibration(1.2, 10);
  std::vector<RenderedFrame> frames;  // The same scene, fresh depth noise in each.
};

Scene Render(const SyntheticScene& scene, int frames) {
  Scene result;
  for (int i = 0; i < frames; ++i) {
    DepthNoiseModel noise;
    noise.seed = 10 + static_cast<uint64_t>(i);
    result.frames.push_back(RenderScene(scene, result.calibration, noise));
  }
  return result;
}

// A cart 0.8 m long and 1.1 m high: too low for a human, too high for a pallet, too short for a
// forklift.
Scene CartScene() {
  SyntheticScene scene;
  scene.AddObject("cart", Box(3.0, 0.0, 0.8, 0.6, 1.1));
  return Render(scene, 1);
}

Scene PersonAndPalletScene(int frames) {
  SyntheticScene scene;
  scene.AddObject("human", Box(3.5, 0.8, 0.3, 0.5, 1.75));
  scene.AddObject("pallet", Box(3.0, -0.8, 1.0, 1.0, 0.6));
  return Render(scene, frames);
}

BundlePipelineOptions NoModelFiles() {
  BundlePipelineOptions options;
  options.classifier.model_search_path = {};  // HOG needs none.
  options.classifier.threads = 1;
  return options;
}

TEST(BundlePipelineTest, ANewClassOfTheBundlesSizeTableReachesTheClassifier) {
  testing::TemporaryDirectory dir;
  const auto folder = WriteBundle(
      BiasBundle(kFourClasses, ClassifierScheme::kOneVsRest, "cart", false, TableWithCart()),
      dir / "bundle");
  const Scene scene = CartScene();
  Pipeline pipeline = MakeBundlePipeline(folder, scene.calibration, NoModelFiles());
  EXPECT_TRUE(pipeline.has_classifier());
  EXPECT_EQ(pipeline.options().size_table.ToJson(), TableWithCart().ToJson());
  const FrameResult result = pipeline.Process(scene.frames[0].rgb, scene.frames[0].depth);
  ASSERT_EQ(result.obstacles.size(), 1u);
  EXPECT_EQ(result.obstacles[0].candidate_classes, std::vector<std::string>{"cart"})
      << "width " << result.obstacles[0].cluster.width_m << " m, height "
      << result.obstacles[0].cluster.height_m << " m";
  EXPECT_EQ(result.obstacles[0].class_name, "cart");
  EXPECT_EQ(result.classified_obstacles, 1u);
}

// A table given in place of the bundle's is the size filter's and the classifier's prior both.
TEST(BundlePipelineTest, ASizeTableGivenForTheBundleIsTheFilterAndThePrior) {
  testing::TemporaryDirectory dir;
  const auto folder = WriteBundle(
      BiasBundle(kFourClasses, ClassifierScheme::kOneVsRest, "cart", false, TableWithCart()),
      dir / "bundle");
  BundlePipelineOptions options = NoModelFiles();
  const SizeTable low_carts = TableWithCart(0.2, 0.5);  // The cart above no longer fits.
  options.classifier.size_table = low_carts;
  const auto classifier = BundleObstacleClassifier::Load(folder, options.classifier);
  EXPECT_EQ(classifier->classifier().bundle().size_table.ToJson(), low_carts.ToJson());

  const Scene scene = CartScene();
  Pipeline pipeline = MakeBundlePipeline(folder, scene.calibration, options);
  EXPECT_EQ(pipeline.options().size_table.ToJson(), low_carts.ToJson());
  const FrameResult result = pipeline.Process(scene.frames[0].rgb, scene.frames[0].depth);
  ASSERT_EQ(result.obstacles.size(), 1u);
  EXPECT_TRUE(result.obstacles[0].candidate_classes.empty());
  EXPECT_EQ(result.obstacles[0].class_name, "");
}

TEST(BundlePipelineTest, RefusesASizeTableThatDisagreesWithTheBundlesClasses) {
  testing::TemporaryDirectory dir;
  const auto folder = WriteBundle(
      BiasBundle(kFourClasses, ClassifierScheme::kOneVsRest, "cart", false, TableWithCart()),
      dir / "bundle");
  const Calibration calibration = MakeTruckCalibration(1.2, 10);
  BundlePipelineOptions options = NoModelFiles();

  // A class the bundle does not have could never be chosen.
  std::vector<SizeRange> ranges = TableWithCart().ranges();
  ranges.push_back({"trolley", 0.5, 1.0, 0.2, 0.5});
  options.classifier.size_table = SizeTable(ranges);
  std::string message =
      testing::ErrorMessage([&] { MakeBundlePipeline(folder, calibration, options); });
  EXPECT_NE(message.find("\"trolley\""), std::string::npos) << message;
  EXPECT_NE(message.find("forklift, pallet, human, cart"), std::string::npos) << message;
  EXPECT_NE(message.find(folder.string()), std::string::npos) << message;

  // The paper's table leaves the cart without its range: it would never reach the classifier.
  options.classifier.size_table = SizeTable::PaperTable();
  message = testing::ErrorMessage([&] { MakeBundlePipeline(folder, calibration, options); });
  EXPECT_NE(message.find("\"cart\""), std::string::npos) << message;

  // A table in the pipeline options would filter while the prior kept the bundle's.
  options.classifier.size_table.reset();
  options.pipeline.size_table = TableWithCart(0.2, 0.5);
  message = testing::ErrorMessage([&] { MakeBundlePipeline(folder, calibration, options); });
  EXPECT_NE(message.find("size_table"), std::string::npos) << message;
  // The bundle's own table there is no disagreement.
  options.pipeline.size_table = TableWithCart();
  EXPECT_NO_THROW(MakeBundlePipeline(folder, calibration, options));
}

// Decision values of 3 and -3 are no probabilities: fused as such, AddClassification throws.
TEST(BundlePipelineTest, OneVsRestDecisionValuesWithoutSigmoidsAreTrackedAsDecisionValues) {
  testing::TemporaryDirectory dir;
  const auto folder = WriteBundle(BiasBundle({"forklift", "pallet", "human"},
                                             ClassifierScheme::kOneVsRest,
                                             "human",
                                             false,
                                             SizeTable::PaperTable()),
                                  dir / "bundle");
  BundlePipelineOptions options = NoModelFiles();
  options.pipeline.tracking = TrackerOptions();
  options.pipeline.tracking->score_kind = ScoreKind::kProbability;  // Replaced by the bundle's.
  const Scene scene = PersonAndPalletScene(4);
  Pipeline pipeline = MakeBundlePipeline(folder, scene.calibration, options);
  ASSERT_TRUE(pipeline.options().tracking);
  EXPECT_EQ(pipeline.options().tracking->score_kind, ScoreKind::kDecisionValue);
  FrameResult result;
  for (size_t i = 0; i < scene.frames.size(); ++i) {
    ASSERT_NO_THROW(result = pipeline.Process(
                        scene.frames[i].rgb, scene.frames[i].depth, static_cast<double>(i) / 10))
        << "frame " << i;
  }
  ASSERT_EQ(result.tracks.size(), 2u);
  for (const Obstacle& obstacle : result.obstacles) {
    // Each obstacle fits one class of the paper's table, which its track is then sure of.
    ASSERT_EQ(obstacle.candidate_classes.size(), 1u);
    EXPECT_EQ(obstacle.class_name, obstacle.candidate_classes[0]);
    const Track& track = result.tracks[static_cast<size_t>(obstacle.track_id - 1)];
    EXPECT_EQ(track.class_name, obstacle.candidate_classes[0]);
    EXPECT_GE(track.classifications, 1);
  }
}

// One-vs-one vote shares lie in [0, 1], so fusing them as probabilities would not throw: it
// would silently treat 1 of 2 votes as a certainty of one half.
TEST(BundlePipelineTest, OneVsOneVoteSharesAreNotTakenForProbabilities) {
  testing::TemporaryDirectory dir;
  const std::vector<std::string> classes = {"forklift", "pallet", "human"};
  BundlePipelineOptions options = NoModelFiles();
  options.pipeline.tracking = TrackerOptions();
  const Scene scene = PersonAndPalletScene(2);
  const auto votes = WriteBundle(
      BiasBundle(classes, ClassifierScheme::kOneVsOne, "", false, SizeTable::PaperTable()),
      dir / "votes");
  Pipeline pipeline = MakeBundlePipeline(votes, scene.calibration, options);
  EXPECT_EQ(pipeline.options().tracking->score_kind, ScoreKind::kDecisionValue);
  EXPECT_EQ(BundleObstacleClassifier::Load(votes, options.classifier)->score_kind(),
            ScoreKind::kDecisionValue);
  for (size_t i = 0; i < scene.frames.size(); ++i) {
    EXPECT_NO_THROW(pipeline.Process(scene.frames[i].rgb, scene.frames[i].depth));
  }

  // With Platt sigmoids the scores are probabilities, and fused as such.
  options.pipeline.tracking->score_kind = ScoreKind::kDecisionValue;
  const auto platt = WriteBundle(
      BiasBundle(classes, ClassifierScheme::kOneVsOne, "", true, SizeTable::PaperTable()),
      dir / "platt");
  Pipeline calibrated = MakeBundlePipeline(platt, scene.calibration, options);
  EXPECT_EQ(calibrated.options().tracking->score_kind, ScoreKind::kProbability);
  EXPECT_NO_THROW(calibrated.Process(scene.frames[0].rgb, scene.frames[0].depth));
}

TEST(BundlePipelineTest, WithoutTrackingTheOptionsAreTheTrucks) {
  testing::TemporaryDirectory dir;
  const auto folder = WriteBundle(BiasBundle({"forklift", "pallet", "human"},
                                             ClassifierScheme::kOneVsRest,
                                             "human",
                                             false,
                                             SizeTable::PaperTable()),
                                  dir / "bundle");
  BundlePipelineOptions options = NoModelFiles();
  options.pipeline.segmentation.max_range_m = 6.5;
  const Scene scene = PersonAndPalletScene(1);
  const Pipeline pipeline = MakeBundlePipeline(folder, scene.calibration, options);
  EXPECT_FALSE(pipeline.options().tracking);
  EXPECT_EQ(pipeline.options().segmentation.max_range_m, 6.5);
}

}  // namespace
}  // namespace woc
