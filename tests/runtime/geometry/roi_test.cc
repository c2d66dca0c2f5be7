#include "woc/runtime/geometry/roi.h"

#include <gtest/gtest.h>

namespace woc {
namespace {

// Camera 1.0 m above the floor looking along vehicle x; depth and RGB cameras coincide;
// 640x480, f = 500, centre (319.5, 239.5).
Calibration LevelCalibration() {
  Calibration calibration;
  CameraIntrinsics camera{500, 500, 319.5, 239.5, 640, 480, {}};
  calibration.depth = camera;
  calibration.rgb = camera;
  calibration.vehicle_from_camera.rotation << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  calibration.vehicle_from_camera.translation = Eigen::Vector3d(0, 0, 1.0);
  return calibration;
}

TEST(RoiTest, BoxInViewGivesTheBoundingWindowOfItsCorners) {
  const Calibration calibration = LevelCalibration();
  // Front face at x = 4: y in [-0.4, 0.4] -> u = 319.5 -+ 500 * 0.4 / 4 = [269.5, 369.5];
  // z in [0, 2] -> v = 239.5 - 500 * (z - 1) / 4 = [114.5, 364.5]. The back face (x = 5) is
  // smaller, so the front face bounds the window.
  const Box3d box{Eigen::Vector3d(4, -0.4, 0), Eigen::Vector3d(5, 0.4, 2)};
  const Roi roi = ProjectBoxToRgb(box, calibration);
  EXPECT_TRUE(roi.visible);
  EXPECT_FALSE(roi.at_border);
  EXPECT_FALSE(roi.behind_camera);
  EXPECT_NEAR(roi.unclipped.x, 269.5, 1e-9);
  EXPECT_NEAR(roi.unclipped.width, 100.0, 1e-9);
  EXPECT_NEAR(roi.unclipped.y, 114.5, 1e-9);
  EXPECT_NEAR(roi.unclipped.height, 250.0, 1e-9);
  // Pixels 270 .. 370 and 115 .. 365 (pixel i covers [i - 0.5, i + 0.5)).
  EXPECT_EQ(roi.rect, cv::Rect(270, 115, 101, 251));
}

TEST(RoiTest, BoxesAtTheBorderAreClippedAndFlagged) {
  const Calibration calibration = LevelCalibration();
  // Reaches far to the left (vehicle +y) at 2 m: clipped at u = 0.
  const Box3d left{Eigen::Vector3d(2, 0.5, 0), Eigen::Vector3d(2.5, 3.0, 1.5)};
  const Roi roi = ProjectBoxToRgb(left, calibration);
  EXPECT_TRUE(roi.visible);
  EXPECT_TRUE(roi.at_border);
  EXPECT_FALSE(roi.behind_camera);
  EXPECT_EQ(roi.rect.x, 0);
  EXPECT_LT(roi.unclipped.x, 0);
  EXPECT_GE(roi.rect.y, 0);
  EXPECT_LE(roi.rect.y + roi.rect.height, 480);
  // Entirely outside the field of view: not visible.
  const Box3d outside{Eigen::Vector3d(1, 5, 0), Eigen::Vector3d(1.5, 6, 1)};
  const Roi hidden = ProjectBoxToRgb(outside, calibration);
  EXPECT_FALSE(hidden.visible);
  EXPECT_TRUE(hidden.rect.empty());
}

TEST(RoiTest, BoxesPartlyBehindTheCameraAreFlaggedAndReachTheBorder) {
  const Calibration calibration = LevelCalibration();
  // From 1 m behind the camera to 2 m ahead, to the right of it.
  const Box3d box{Eigen::Vector3d(-1, -1.0, 0), Eigen::Vector3d(2, -0.5, 1.5)};
  const Roi roi = ProjectBoxToRgb(box, calibration);
  EXPECT_TRUE(roi.behind_camera);
  EXPECT_TRUE(roi.visible);
  EXPECT_TRUE(roi.at_border);
  EXPECT_EQ(roi.rect.x + roi.rect.width, 640);  // Runs off the right edge.
  // Wholly behind: nothing.
  const Box3d behind{Eigen::Vector3d(-3, -1, 0), Eigen::Vector3d(-2, 1, 2)};
  const Roi none = ProjectBoxToRgb(behind, calibration);
  EXPECT_TRUE(none.behind_camera);
  EXPECT_FALSE(none.visible);
}

}  // namespace
}  // namespace woc
