#include "woc/runtime/pipeline.h"

#include <gtest/gtest.h>

#include "woc/runtime/error.h"
#include "woc/toolkit/synthetic_scene.h"

namespace woc {
namespace {

SceneBox Box(double x, double y, double length, double width, double height) {
  SceneBox box;
  box.center_xy_m = Eigen::Vector2d(x, y);
  box.size_m = Eigen::Vector3d(length, width, height);
  return box;
}

struct Frame {
  Calibration calibration = MakeTruckCalibration(1.2, 10);
  SyntheticScene scene;
  RenderedFrame rendered;
};

// A person and a pallet in full view.
Frame PersonAndPallet() {
  Frame frame;
  frame.scene.AddObject("human", Box(3.5, 0.8, 0.3, 0.5, 1.75));
  frame.scene.AddObject("pallet", Box(3.0, -0.8, 1.0, 1.0, 0.6));
  frame.rendered = RenderScene(frame.scene, frame.calibration);
  return frame;
}

// Takes the first candidate class, as a stand-in for the model bundle's classifier.
class FirstCandidateClassifier : public ObstacleClassifier {
 public:
  ClassificationTimings Classify(const cv::Mat& rgb, std::vector<Obstacle>& obstacles) override {
    ++calls;
    EXPECT_EQ(rgb.type(), CV_8UC3);
    for (Obstacle& obstacle : obstacles) {
      if (!obstacle.roi.visible || obstacle.candidate_classes.empty()) continue;
      obstacle.class_name = obstacle.candidate_classes.front();
      obstacle.scores = {{obstacle.class_name, 1.0}};
    }
    return {1.5, 0.25};  // Distinct values, so the test sees they reach FrameTimings.
  }
  int calls = 0;
};

TEST(PipelineTest, ReportsBoxesRoisAndCandidateClasses) {
  const Frame frame = PersonAndPallet();
  Pipeline pipeline(frame.calibration);
  EXPECT_FALSE(pipeline.has_classifier());
  const FrameResult result = pipeline.Process(frame.rendered.rgb, frame.rendered.depth);
  EXPECT_EQ(result.plane_check.status, PlaneStatus::kValid);
  ASSERT_EQ(result.obstacles.size(), 2u);
  // Nearest first: the pallet (front at 2.5 m), then the person (front at 3.35 m).
  const Obstacle& pallet = result.obstacles[0];
  const Obstacle& person = result.obstacles[1];
  // The nearest reading: the front corner, minus up to ~3 sigma of depth noise (1 cm here).
  EXPECT_NEAR(pallet.cluster.distance_m, std::hypot(2.5, 0.3), 0.05);
  EXPECT_EQ(pallet.candidate_classes, std::vector<std::string>{"pallet"});
  EXPECT_EQ(person.candidate_classes, std::vector<std::string>{"human"});
  for (const Obstacle& obstacle : result.obstacles) {
    EXPECT_TRUE(obstacle.roi.visible);
    EXPECT_FALSE(obstacle.roi.at_border);
    EXPECT_TRUE(obstacle.class_name.empty());
    // The ROI covers the object's pixels in the RGB image: compare with the projected truth.
  }
  const Roi truth = ProjectBoxToRgb(frame.scene.ObjectBounds(0), frame.calibration);
  const cv::Rect overlap = truth.rect & person.roi.rect;
  EXPECT_GT(overlap.area(), 0.8 * truth.rect.area());
  EXPECT_LT(person.roi.rect.area(), 1.2 * truth.rect.area());
  const nlohmann::json json = ObstacleToJson(person);
  EXPECT_EQ(json["candidate_classes"][0], "human");
  EXPECT_EQ(json["roi"]["width"], person.roi.rect.width);
}

TEST(PipelineTest, AClassifierPlugsInWithoutChangingTheSegmentation) {
  const Frame frame = PersonAndPallet();
  Pipeline plain(frame.calibration);
  const FrameResult before = plain.Process(frame.rendered.rgb, frame.rendered.depth);
  Pipeline pipeline(frame.calibration);
  auto classifier = std::make_shared<FirstCandidateClassifier>();
  pipeline.SetClassifier(classifier);
  EXPECT_TRUE(pipeline.has_classifier());
  const FrameResult result = pipeline.Process(frame.rendered.rgb, frame.rendered.depth);
  EXPECT_EQ(classifier->calls, 1);
  EXPECT_EQ(result.timings.feature_ms, 1.5);
  EXPECT_EQ(result.timings.decision_ms, 0.25);
  EXPECT_GE(result.timings.classification_ms, 0.0);
  ASSERT_EQ(result.obstacles.size(), before.obstacles.size());
  for (size_t i = 0; i < result.obstacles.size(); ++i) {
    EXPECT_EQ(result.obstacles[i].roi.rect, before.obstacles[i].roi.rect);
    EXPECT_EQ(result.obstacles[i].class_name, result.obstacles[i].candidate_classes.front());
  }
  pipeline.SetClassifier(nullptr);
  EXPECT_FALSE(pipeline.has_classifier());
}

TEST(PipelineTest, RefusesFramesThatDoNotMatchTheCalibration) {
  const Frame frame = PersonAndPallet();
  Pipeline pipeline(frame.calibration);
  auto expect_error = [&](const cv::Mat& rgb, const cv::Mat& depth, const std::string& expected) {
    try {
      pipeline.Process(rgb, depth);
      ADD_FAILURE() << "no error, expected " << expected;
    } catch (const InputError& error) {
      EXPECT_NE(std::string(error.what()).find(expected), std::string::npos) << error.what();
    }
  };
  cv::Mat depth8;
  frame.rendered.depth.convertTo(depth8, CV_8U);
  expect_error(frame.rendered.rgb, depth8, "16-bit");
  expect_error(frame.rendered.rgb, cv::Mat::zeros(240, 320, CV_16UC1), "640x480");
  expect_error(cv::Mat::zeros(480, 640, CV_16UC3), frame.rendered.depth, "8-bit BGR");
  expect_error(cv::Mat::zeros(100, 100, CV_8UC3), frame.rendered.depth, "calibration's RGB size");
  expect_error(cv::Mat(), frame.rendered.depth, "rgb frame");
}

TEST(PipelineTest, OptionErrorsNameTheStage) {
  PipelineOptions options;
  options.segmentation.max_range_m = -1;
  try {
    Pipeline pipeline(MakeTruckCalibration(), options);
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_EQ(error.context().record, "segmentation.max_range_m") << error.what();
  }
  options = {};
  options.plane_check.min_floor_share = 2;
  try {
    options.Check();
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_EQ(error.context().record, "plane_check.min_floor_share") << error.what();
  }
}

}  // namespace
}  // namespace woc
