// The threading contract of the truck's library: one pipeline per camera on its own thread, the
// bundle loaded once and shared read-only, each pipeline with its own classifier and extractor.
// Two pipelines (one untracked, one tracked) run on two threads over rendered frames, and each
// thread's results must equal a serial run's. The extractor is a small Caffe network on oneDNN
// int8, so the engine's per-network state is under test too; `sh scripts/test.sh --tsan` runs
// this under ThreadSanitizer.
#include <Eigen/Core>
#include <gtest/gtest.h>
#include <string>
#include <thread>
#include <vector>

#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/classification/classifier.h"
#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/perception/pipeline.h"
#include "woc/synthetic/synthetic_scene.h"

namespace woc {
namespace {

constexpr int kFrames = 4;

SceneBox Box(double x, double y, double length, double width, double height) {
  SceneBox box;
  box.center_xy_m = Eigen::Vector2d(x, y);
  box.size_m = Eigen::Vector3d(length, width, height);
  return box;
}

// A person, a pallet and a forklift in front of the truck; fresh depth noise in each frame.
std::vector<RenderedFrame> RenderFrames(const Calibration& calibration, uint64_t first_seed) {
  SyntheticScene scene;
  scene.AddObject("human", Box(3.5, 0.8, 0.3, 0.5, 1.75));
  scene.AddObject("pallet", Box(3.0, -0.8, 1.0, 1.0, 0.6));
  scene.AddObject("forklift", Box(5.5, 0.0, 2.2, 1.1, 2.1));
  std::vector<RenderedFrame> frames;
  for (int i = 0; i < kFrames; ++i) {
    DepthNoiseModel noise;
    noise.seed = first_seed + static_cast<uint64_t>(i);
    frames.push_back(RenderScene(scene, calibration, noise));
  }
  return frames;
}

// The tests' tiny Caffe network (tiny_networks.h) and its int8 calibration on random crops.
struct TinyInt8Model {
  explicit TinyInt8Model(const std::filesystem::path& dir) {
    const testing::TinyModelFiles files =
        testing::WriteTinyModel(dir, testing::TinyNetwork::Random(31));
    model = ResolveModel(LoadModelDescription(files.description), {files.dir});
    DnnExtractorOptions fp32 = Options();
    fp32.int8.reset();
    fp32.keep_opencv_network = true;
    cv::RNG rng(32);
    std::vector<cv::Mat> crops;
    for (int i = 0; i < 16; ++i) {
      cv::Mat crop(24, 16, CV_8UC3);
      rng.fill(crop, cv::RNG::UNIFORM, 0, 256);
      crops.push_back(crop);
    }
    calibration = DnnFeatureExtractor(model, fp32).CalibrateInt8(crops);
  }
  DnnExtractorOptions Options() const {
    DnnExtractorOptions options;
    options.engine = InferenceEngine::kOneDnn;
    options.threads = 1;
    options.int8 = calibration;
    return options;
  }
  std::unique_ptr<FeatureExtractor> Extractor() const {
    return std::make_unique<DnnFeatureExtractor>(model, Options());
  }
  ResolvedModel model;
  Int8Calibration calibration;
};

// One-vs-one SVMs with fixed random weights over the extractor's features, with the paper's
// size table, written as a bundle folder by the runtime's own encoder.
std::filesystem::path WriteBundle(const FeatureExtractor& extractor,
                                  const std::filesystem::path& folder) {
  ModelBundle bundle;
  bundle.feature = extractor.identity();
  bundle.feature_int8 = *extractor.int8_calibration();
  std::srand(33);  // Eigen's Random() draws from rand().
  const LinearClassifier::WeightMatrix weights =
      LinearClassifier::WeightMatrix::Random(3, bundle.feature.dimension);
  bundle.classifier = LinearClassifier({"forklift", "pallet", "human"},
                                       ClassifierScheme::kOneVsOne,
                                       FeatureNormalizer(),
                                       weights,
                                       Eigen::VectorXd::Constant(3, 0.1),
                                       {});
  bundle.size_table = SizeTable::PaperTable();
  const SerializedModelBundle serialized = SerializeModelBundle(bundle);
  testing::WriteTextFile(folder / ModelBundle::kWeightsFileName, serialized.weights);
  testing::WriteTextFile(folder / ModelBundle::kManifestFileName, serialized.manifest);
  return folder;
}

// A camera's set-up: the pipeline options (tracked or not) and its frames.
struct Camera {
  bool tracked = false;
  std::vector<RenderedFrame> frames;
};

// Every obstacle of every frame as JSON (box, ROI, candidates, class, scores, track id).
using Results = std::vector<std::string>;

Results RunCamera(const Camera& camera,
                  const Calibration& calibration,
                  const Classifier& shared_classifier,
                  const TinyInt8Model& model) {
  PipelineOptions options;
  options.size_table = shared_classifier.bundle().size_table;
  if (camera.tracked) {
    options.tracking = TrackerOptions();
    options.tracking->score_kind = ScoreKind::kDecisionValue;  // Vote shares: no sigmoids.
  }
  Pipeline pipeline(calibration, options);
  // The bundle is loaded once; each pipeline gets a copy of it and an extractor of its own.
  pipeline.SetClassifier(
      std::make_shared<BundleObstacleClassifier>(shared_classifier, model.Extractor()));
  Results results;
  for (size_t i = 0; i < camera.frames.size(); ++i) {
    const FrameResult frame = pipeline.Process(
        camera.frames[i].rgb, camera.frames[i].depth, 0.1 * static_cast<double>(i));
    std::string text = "frame " + std::to_string(i) + ":";
    for (const Obstacle& obstacle : frame.obstacles) text += " " + ObstacleToJson(obstacle).dump();
    results.push_back(text);
  }
  return results;
}

TEST(PipelineThreadsTest, TwoPipelinesOnTwoThreadsGiveTheSerialResults) {
  testing::TemporaryDirectory dir;
  const TinyInt8Model model(dir / "model");
  ASSERT_EQ(model.Extractor()->engine(), "onednn-int8");
  const Classifier classifier = Classifier::Load(WriteBundle(*model.Extractor(), dir / "bundle"));
  const Calibration calibration = MakeTruckCalibration(1.2, 10);
  const std::vector<Camera> cameras = {{false, RenderFrames(calibration, 40)},
                                       {true, RenderFrames(calibration, 50)}};

  std::vector<Results> serial;
  for (const Camera& camera : cameras) {
    serial.push_back(RunCamera(camera, calibration, classifier, model));
  }
  size_t classified = 0;
  for (const std::string& frame : serial[0]) {
    for (const char* name : {"\"forklift\"", "\"pallet\"", "\"human\""}) {
      classified += frame.find(std::string("\"class\":") + name) != std::string::npos;
    }
  }
  ASSERT_GT(classified, 0u) << "no obstacle was classified, so the classifier is not under test: "
                            << serial[0].front();

  std::vector<Results> threaded(cameras.size());
  std::vector<std::string> errors(cameras.size());
  std::vector<std::thread> threads;
  for (size_t c = 0; c < cameras.size(); ++c) {
    threads.emplace_back([&, c] {
      try {
        threaded[c] = RunCamera(cameras[c], calibration, classifier, model);
      } catch (const std::exception& error) {
        errors[c] = error.what();
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (size_t c = 0; c < cameras.size(); ++c) {
    EXPECT_EQ(errors[c], "") << "camera " << c;
    EXPECT_EQ(threaded[c], serial[c]) << "camera " << c;
  }
}

}  // namespace
}  // namespace woc
