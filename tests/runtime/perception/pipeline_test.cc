#include "woc/runtime/perception/pipeline.h"

#include <chrono>
#include <cmath>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "woc/runtime/base/error.h"
#include "woc/synthetic/synthetic_scene.h"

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
    std::this_thread::sleep_for(std::chrono::milliseconds(2));  // The call's time is counted.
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

TEST(PipelineTest, ATurnedPalletIsAPalletWithItsYaw) {
  Frame frame;
  const double yaw = std::atan(1.0);  // 45 deg: its axis-aligned box spans 1.41 m.
  SceneBox box = Box(3.0, 0.2, 1.2, 0.8, 0.6);
  box.yaw_rad = yaw;
  frame.scene.AddObject("pallet", box);
  DepthNoiseModel noise;  // Without noise: depth noise widens any box (see the segmentation test).
  noise.sigma_per_m2 = 0;
  frame.rendered = RenderScene(frame.scene, frame.calibration, noise);
  Pipeline pipeline(frame.calibration);
  const FrameResult result = pipeline.Process(frame.rendered.rgb, frame.rendered.depth);
  ASSERT_EQ(result.obstacles.size(), 1u);
  const Obstacle& pallet = result.obstacles[0];
  EXPECT_EQ(pallet.candidate_classes, std::vector<std::string>{"pallet"});
  const nlohmann::json json = ObstacleToJson(pallet);
  EXPECT_NEAR(json["footprint"]["yaw_deg"].get<double>(), 45, 2);
  EXPECT_NEAR(json["footprint"]["long_side_m"].get<double>(), 1.2, 0.05);
  EXPECT_EQ(json["width_m"].get<double>(), json["footprint"]["long_side_m"].get<double>());
  // The window holds most of the pallet's pixels: the box starts above the readings taken for
  // floor (ground_threshold_m), so its lowest rows may fall outside.
  const cv::Mat mask = frame.rendered.object == 0;
  const cv::Rect pixels = cv::boundingRect(mask);
  EXPECT_GE((pixels & pallet.roi.rect).area(), 0.9 * pixels.area());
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
  EXPECT_GE(result.timings.classification_ms, 2.0) << "the classifier's call, timed";
  EXPECT_EQ(before.timings.classification_ms, 0.0) << "0 without a classifier";
  ASSERT_EQ(result.obstacles.size(), before.obstacles.size());
  for (size_t i = 0; i < result.obstacles.size(); ++i) {
    EXPECT_EQ(result.obstacles[i].roi.rect, before.obstacles[i].roi.rect);
    EXPECT_EQ(result.obstacles[i].class_name, result.obstacles[i].candidate_classes.front());
  }
  pipeline.SetClassifier(nullptr);
  EXPECT_FALSE(pipeline.has_classifier());
}

// FirstCandidateClassifier that counts the obstacles it is given, as a CNN would count crops.
class CountingClassifier : public FirstCandidateClassifier {
 public:
  ClassificationTimings Classify(const cv::Mat& rgb, std::vector<Obstacle>& obstacles) override {
    given += obstacles.size();
    return FirstCandidateClassifier::Classify(rgb, obstacles);
  }
  size_t given = 0;
};

// The person and the pallet standing still, with fresh depth noise in every frame.
std::vector<RenderedFrame> StaticSceneFrames(int count) {
  const Frame frame = PersonAndPallet();
  std::vector<RenderedFrame> frames;
  for (int i = 0; i < count; ++i) {
    DepthNoiseModel noise;
    noise.seed = 100 + static_cast<uint64_t>(i);
    frames.push_back(RenderScene(frame.scene, frame.calibration, noise));
  }
  return frames;
}

TEST(PipelineTest, TrackingClassifiesFarFewerObstaclesAndKeepsTheirClasses) {
  const Calibration calibration = PersonAndPallet().calibration;
  const std::vector<RenderedFrame> frames = StaticSceneFrames(8);
  Pipeline untracked(calibration);
  auto every_frame = std::make_shared<CountingClassifier>();
  untracked.SetClassifier(every_frame);
  PipelineOptions options;
  options.tracking = TrackerOptions{};
  Pipeline tracked(calibration, options);
  auto once = std::make_shared<CountingClassifier>();
  tracked.SetClassifier(once);
  size_t crops_untracked = 0;
  size_t crops_tracked = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const FrameResult plain = untracked.Process(frames[i].rgb, frames[i].depth);
    // Alternately with and without a frame time: the two-argument form steps frame_interval_s.
    const FrameResult result = i % 2 == 0
                                   ? tracked.Process(frames[i].rgb, frames[i].depth, i / 30.0)
                                   : tracked.Process(frames[i].rgb, frames[i].depth);
    crops_untracked += plain.classified_obstacles;
    crops_tracked += result.classified_obstacles;
    ASSERT_EQ(result.obstacles.size(), 2u) << "frame " << i;
    ASSERT_EQ(result.tracks.size(), 2u) << "frame " << i;
    EXPECT_TRUE(result.ended_tracks.empty());
    EXPECT_TRUE(plain.tracks.empty());
    for (size_t k = 0; k < result.obstacles.size(); ++k) {
      const Obstacle& obstacle = result.obstacles[k];
      EXPECT_EQ(obstacle.class_name, plain.obstacles[k].class_name) << "frame " << i;
      EXPECT_EQ(obstacle.track_id, static_cast<int64_t>(obstacle.class_name == "pallet" ? 1 : 2))
          << "frame " << i;
      ASSERT_EQ(obstacle.scores.size(), 1u);
      EXPECT_DOUBLE_EQ(obstacle.scores[0].score, 1.0);  // The track's posterior.
      EXPECT_EQ(plain.obstacles[k].track_id, 0);
    }
    EXPECT_EQ(result.tracks[0].state, i < 2 ? TrackState::kTentative : TrackState::kConfirmed);
    EXPECT_EQ(plain.timings.tracking_ms, 0.0) << "0 without tracking";
  }
  EXPECT_EQ(crops_untracked, 16u);
  EXPECT_EQ(every_frame->given, 16u);
  EXPECT_EQ(crops_tracked, 2u);  // Each track once, in the first frame.
  EXPECT_EQ(once->given, 2u);
  EXPECT_EQ(once->calls, 1);
  // A static scene with a static truck: the tracks stand still.
  const FrameResult last = tracked.Process(frames[0].rgb, frames[0].depth, 1.0);
  for (const Track& track : last.tracks) EXPECT_LT(track.velocity_mps.norm(), 0.1);
  EXPECT_EQ(ObstacleToJson(last.obstacles[0])["track_id"], last.obstacles[0].track_id);
  EXPECT_FALSE(ObstacleToJson(Obstacle{}).contains("track_id"));
}

TEST(PipelineTest, TrackingRefusesFrameTimesThatDoNotIncrease) {
  const Frame frame = PersonAndPallet();
  PipelineOptions options;
  options.tracking = TrackerOptions{};
  Pipeline pipeline(frame.calibration, options);
  pipeline.Process(frame.rendered.rgb, frame.rendered.depth, 2.0);
  try {
    pipeline.Process(frame.rendered.rgb, frame.rendered.depth, 2.0);
    ADD_FAILURE() << "a repeated frame time was accepted";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("after the previous frame's 2 s, found 2 s"),
              std::string::npos)
        << error.what();
  }
  // A new recording may start again at any time.
  pipeline.ResetTracking();
  const FrameResult result = pipeline.Process(frame.rendered.rgb, frame.rendered.depth, 0.0);
  ASSERT_FALSE(result.tracks.empty());
  EXPECT_EQ(result.tracks.front().id, 1);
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
