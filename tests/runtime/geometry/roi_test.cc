#include "woc/runtime/geometry/roi.h"

#include <cmath>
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

TEST(RoiTest, FootprintBoxesProjectTheirOwnCorners) {
  const Calibration calibration = LevelCalibration();
  // Unturned, the footprint's box is the axis-aligned box above.
  Footprint footprint;
  footprint.center = Eigen::Vector2d(4.5, 0);
  footprint.long_side_m = 1.0;
  footprint.short_side_m = 0.8;
  const Roi straight = ProjectFootprintToRgb(footprint, 0, 2, calibration);
  EXPECT_EQ(straight.rect, cv::Rect(270, 115, 101, 251));
  // Turned by 45 deg about the same centre, corner (a, b) along and across the long side is at
  // x = 4.5 + (a - b) / sqrt 2, y = (a + b) / sqrt 2. The window's left edge (vehicle +y) is the
  // corner with the largest y / x, (0.5, 0.4): y = 0.9 / sqrt 2, x = 4.5 + 0.1 / sqrt 2; its
  // right edge the opposite corner (-0.5, -0.4): y = -0.9 / sqrt 2, x = 4.5 - 0.1 / sqrt 2.
  footprint.yaw_rad = std::atan(1.0);
  const Roi turned = ProjectFootprintToRgb(footprint, 0, 2, calibration);
  ASSERT_TRUE(turned.visible);
  const double side_y = 0.9 / std::sqrt(2.0), offset_x = 0.1 / std::sqrt(2.0);
  EXPECT_NEAR(turned.unclipped.x, 319.5 - 500 * side_y / (4.5 + offset_x), 1e-9);
  EXPECT_NEAR(
      turned.unclipped.x + turned.unclipped.width, 319.5 + 500 * side_y / (4.5 - offset_x), 1e-9);
  const Box3d axis_aligned{Eigen::Vector3d(4.5 - side_y, -side_y, 0),
                           Eigen::Vector3d(4.5 + side_y, side_y, 2)};
  const Roi loose = ProjectBoxToRgb(axis_aligned, calibration);
  // The axis-aligned box around it reaches the same y nearer the camera, so it is wider.
  EXPECT_LT(loose.unclipped.x, turned.unclipped.x - 5);
  EXPECT_TRUE((turned.rect & loose.rect) == turned.rect);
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

TEST(RoiTest, DepthWindowOfARegisteredRigIsItsOwnPixels) {
  const Calibration calibration = LevelCalibration();
  const DepthWindow window{cv::Rect(100, 50, 40, 200), 2.0, 3.5};
  const Roi roi = ProjectDepthWindowToRgb(window, calibration);
  EXPECT_TRUE(roi.visible);
  EXPECT_FALSE(roi.at_border);
  EXPECT_EQ(roi.rect, window.pixels);
}

TEST(RoiTest, DepthWindowCoversTheParallaxOfAnOffsetRgbCamera) {
  Calibration calibration = LevelCalibration();
  // RGB 5 cm to the right of the depth camera: a point at depth d moves 500 * 0.05 / d pixels
  // left, 12.5 px at 2 m and 5 px at 5 m.
  calibration.rgb_from_depth.translation = Eigen::Vector3d(-0.05, 0, 0);
  const DepthWindow window{cv::Rect(300, 200, 20, 10), 2.0, 5.0};
  const Roi roi = ProjectDepthWindowToRgb(window, calibration);
  // Left edge: pixel 300 at 2 m -> 287.5; right edge: pixel 319 at 5 m -> 314.
  EXPECT_NEAR(roi.unclipped.x, 287.5, 1e-4);
  EXPECT_NEAR(roi.unclipped.x + roi.unclipped.width, 314.0, 1e-4);
  EXPECT_NEAR(roi.unclipped.y, 200.0, 1e-4);
  EXPECT_NEAR(roi.unclipped.height, 9.0, 1e-4);
}

TEST(RoiTest, EmptyOrInvalidDepthWindowsAreNotVisible) {
  const Calibration calibration = LevelCalibration();
  EXPECT_FALSE(ProjectDepthWindowToRgb(DepthWindow{}, calibration).visible);
  EXPECT_FALSE(ProjectDepthWindowToRgb({cv::Rect(1, 1, 5, 5), 0.0, 1.0}, calibration).visible);
  EXPECT_FALSE(ProjectDepthWindowToRgb({cv::Rect(1, 1, 5, 5), 2.0, 1.0}, calibration).visible);
}

}  // namespace
}  // namespace woc
