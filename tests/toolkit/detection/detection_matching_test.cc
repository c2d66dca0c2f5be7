// MatchDetections (woc/toolkit/detection/detection_run.h): how `woc detect` pairs the detections of a
// frame with its labelled objects, on hand-made boxes whose IoUs are known exactly.
#include <cmath>
#include <gtest/gtest.h>
#include <string>
#include <vector>

#include "woc/runtime/geometry/roi.h"
#include "woc/synthetic/synthetic_scene.h"
#include "woc/toolkit/detection/detection_run.h"

namespace woc {
namespace {

LabelledObject Label(const std::string& class_name, const cv::Rect2d& box_rgb) {
  LabelledObject label;
  label.class_name = class_name;
  label.box_rgb = box_rgb;
  return label;
}

Obstacle Detection(const cv::Rect& rect, std::vector<std::string> candidates = {}) {
  Obstacle obstacle;
  obstacle.roi.rect = rect;
  obstacle.roi.unclipped = cv::Rect2d(rect);
  obstacle.roi.visible = true;
  obstacle.candidate_classes = std::move(candidates);
  return obstacle;
}

class DetectionMatchingTest : public ::testing::Test {
 protected:
  std::vector<DetectionMatch> Match(const std::vector<LabelledObject>& labels,
                                    const std::vector<Obstacle>& obstacles,
                                    double min_iou = 0.5) const {
    return MatchDetections(labels, obstacles, calibration_, min_iou);
  }

  const Calibration calibration_ = MakeTruckCalibration();
};

TEST_F(DetectionMatchingTest, EachLabelGetsItsOwnDetection) {
  const std::vector<LabelledObject> labels = {Label("pallet", {0, 0, 100, 100}),
                                              Label("person", {300, 0, 50, 200})};
  // Listed in the other order, and the second one shifted: IoU 40 * 200 / (2 * 50 * 200 - 8000).
  const std::vector<Obstacle> obstacles = {Detection({310, 0, 50, 200}),
                                           Detection({0, 0, 100, 100})};
  const std::vector<DetectionMatch> matches = Match(labels, obstacles);
  ASSERT_EQ(matches.size(), 2u);
  EXPECT_EQ(matches[0].label, 0u);
  EXPECT_EQ(matches[0].obstacle, 1u);
  EXPECT_DOUBLE_EQ(matches[0].iou, 1.0);
  EXPECT_EQ(matches[1].label, 1u);
  EXPECT_EQ(matches[1].obstacle, 0u);
  EXPECT_DOUBLE_EQ(matches[1].iou, 8000.0 / 12000.0);
}

// One label, two detections over it: the better one matches, the other stays unmatched (it is a
// false detection, not a second hit).
TEST_F(DetectionMatchingTest, TwoDetectionsOnOneLabelMatchOnce) {
  const std::vector<LabelledObject> labels = {Label("pallet", {0, 0, 100, 100})};
  const std::vector<Obstacle> obstacles = {Detection({0, 0, 100, 120}),
                                           Detection({0, 0, 100, 100})};
  const std::vector<DetectionMatch> matches = Match(labels, obstacles);
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].obstacle, 1u);
  EXPECT_DOUBLE_EQ(matches[0].iou, 1.0);
}

// Greedy by IoU, not by label order: detection 1 is the best for both labels and goes to label 1,
// which it fits exactly; label 0 then takes detection 0. Label 0 choosing first would take
// detection 1 and leave label 1 without a match (detection 0 overlaps it by only 0.45).
TEST_F(DetectionMatchingTest, HigherIouIsMatchedFirst) {
  const std::vector<LabelledObject> labels = {Label("pallet", {0, 0, 100, 100}),
                                              Label("pallet", {10, 0, 100, 100})};
  const std::vector<Obstacle> obstacles = {Detection({0, 0, 60, 100}),     // IoU 0.6 and 0.45
                                           Detection({10, 0, 100, 100})};  // 0.82 and 1
  const std::vector<DetectionMatch> matches = Match(labels, obstacles);
  ASSERT_EQ(matches.size(), 2u);
  EXPECT_EQ(matches[0].label, 1u);
  EXPECT_EQ(matches[0].obstacle, 1u);
  EXPECT_EQ(matches[1].label, 0u);
  EXPECT_EQ(matches[1].obstacle, 0u);
  EXPECT_DOUBLE_EQ(matches[1].iou, 0.6);
}

// Equal IoUs: the lower detection index wins, so a run is reproducible.
TEST_F(DetectionMatchingTest, TiesGoToTheFirstDetection) {
  const std::vector<LabelledObject> labels = {Label("pallet", {100, 100, 100, 100})};
  const std::vector<Obstacle> obstacles = {Detection({100, 100, 100, 120}),
                                           Detection({100, 80, 100, 120})};
  const std::vector<DetectionMatch> matches = Match(labels, obstacles);
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].obstacle, 0u);
}

// IoU 100 / 200 = 0.5 exactly: matched at a threshold of 0.5 (>=), not above it; one pixel
// more and it is below.
TEST_F(DetectionMatchingTest, IouAtTheThresholdMatches) {
  const std::vector<LabelledObject> labels = {Label("pallet", {0, 0, 10, 10})};
  const std::vector<Obstacle> half = {Detection({0, 0, 10, 20})};
  ASSERT_EQ(RectIou(*labels[0].box_rgb, cv::Rect2d(half[0].roi.rect)), 0.5);
  const std::vector<DetectionMatch> matches = Match(labels, half, 0.5);
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].iou, 0.5);
  EXPECT_TRUE(Match(labels, half, 0.5000001).empty());
  EXPECT_TRUE(Match(labels, {Detection({0, 0, 10, 21})}, 0.5).empty());
  EXPECT_EQ(Match(labels, {Detection({0, 0, 10, 21})}, 0.4).size(), 1u);
}

// Matching is by position only: a detection the size filter put in another class still finds
// its object. Whether the classes agree is what the per-class counts of RunDetection measure.
TEST_F(DetectionMatchingTest, ClassDoesNotDecideTheMatch) {
  const std::vector<LabelledObject> labels = {Label("pallet", {0, 0, 100, 100})};
  Obstacle person = Detection({0, 0, 100, 100}, {"person"});
  person.class_name = "person";
  const std::vector<DetectionMatch> matches = Match(labels, {person});
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].label, 0u);
  EXPECT_EQ(matches[0].obstacle, 0u);
}

TEST_F(DetectionMatchingTest, LabelsWithoutADetectionStayUnmatched) {
  LabelledObject no_box;
  no_box.class_name = "pallet";  // Neither box: no window, nothing can match it.
  const std::vector<LabelledObject> labels = {
      Label("pallet", {0, 0, 100, 100}), Label("person", {400, 0, 50, 100}), no_box};
  Obstacle hidden = Detection({400, 0, 50, 100});
  hidden.roi.visible = false;  // A ROI that is not in the image never matches.
  const std::vector<Obstacle> obstacles = {
      Detection({0, 0, 100, 100}), hidden, Detection({200, 200, 50, 50}), Detection({0, 0, 0, 0})};
  const std::vector<DetectionMatch> matches = Match(labels, obstacles);
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].label, 0u);
  EXPECT_EQ(matches[0].obstacle, 0u);
}

TEST_F(DetectionMatchingTest, EmptyFramesHaveNoMatches) {
  EXPECT_TRUE(Match({}, {}).empty());
  EXPECT_TRUE(Match({Label("pallet", {0, 0, 100, 100})}, {}).empty());
  EXPECT_TRUE(Match({}, {Detection({0, 0, 100, 100})}).empty());
}

// A label given as a 3-D box in the vehicle frame is compared through its projection into the
// RGB image, the window the pipeline's ROI of that box would have.
TEST_F(DetectionMatchingTest, VehicleBoxLabelsMatchThroughTheirProjection) {
  LabelledObject label;
  label.class_name = "pallet";
  label.box_vehicle = Box3d{Eigen::Vector3d(2.0, -0.6, 0), Eigen::Vector3d(3.2, 0.6, 0.15)};
  const Roi roi = ProjectBoxToRgb(*label.box_vehicle, calibration_);
  ASSERT_TRUE(roi.visible);
  const cv::Rect2d window = LabelWindow(label, calibration_);
  EXPECT_EQ(window, cv::Rect2d(roi.rect));
  const std::vector<DetectionMatch> matches =
      Match({label}, {Detection({0, 0, 50, 50}), Detection(roi.rect)});
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_EQ(matches[0].obstacle, 1u);
  EXPECT_DOUBLE_EQ(matches[0].iou, 1.0);

  // Behind the camera: no window, no match.
  label.box_vehicle = Box3d{Eigen::Vector3d(-3, -0.5, 0), Eigen::Vector3d(-2, 0.5, 1)};
  EXPECT_TRUE(LabelWindow(label, calibration_).empty());
  EXPECT_TRUE(Match({label}, {Detection({0, 0, 640, 480})}).empty());
}

TEST(CompareWithLabelBoxTest, ATurnedObstacleIsComparedByItsAxisAlignedBox) {
  // A 1.2 x 0.8 m pallet at 45 deg: its footprint gives width_m 1.2, its axis-aligned box
  // (like its label's) spans (1.2 + 0.8) / sqrt(2) in x and y.
  Cluster cluster;
  cluster.footprint.center = Eigen::Vector2d(3, 0);
  cluster.footprint.long_side_m = 1.2;
  cluster.footprint.short_side_m = 0.8;
  cluster.footprint.yaw_rad = std::atan(1.0);
  cluster.width_m = 1.2;
  cluster.height_m = 0.55;
  const double half = 1.0 / std::sqrt(2.0);
  cluster.box = Box3d{Eigen::Vector3d(3 - half, -half, 0), Eigen::Vector3d(3 + half, half, 0.55)};
  const Box3d label{Eigen::Vector3d(3.1 - half, -half, 0), Eigen::Vector3d(3.1 + half, half, 0.6)};
  const BoxErrors errors = CompareWithLabelBox(label, cluster);
  EXPECT_NEAR(errors.center_m, 0.1, 1e-9);
  EXPECT_NEAR(errors.width_m, 0, 1e-9) << "not 1.41 - 1.2";
  EXPECT_NEAR(errors.height_m, 0.05, 1e-9);
}

TEST(RectIouTest, KnownOverlaps) {
  EXPECT_EQ(RectIou({0, 0, 10, 10}, {0, 0, 10, 10}), 1.0);
  EXPECT_EQ(RectIou({0, 0, 10, 10}, {5, 0, 10, 10}), 50.0 / 150.0);
  EXPECT_EQ(RectIou({0, 0, 10, 10}, {10, 0, 10, 10}), 0.0);  // Touching edges.
  EXPECT_EQ(RectIou({0, 0, 0, 10}, {0, 0, 10, 10}), 0.0);    // Empty.
}

}  // namespace
}  // namespace woc
