#include "woc/runtime/perception/floor_tracking.h"

#include <Eigen/Geometry>
#include <cmath>
#include <gtest/gtest.h>

#include "woc/runtime/base/error.h"
#include "woc/synthetic/synthetic_scene.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A hand-held camera over the floor of a box world: `height_m` up at (x, y), pitched down and
// rolled (about its optical axis) by the given degrees. Its vehicle_from_camera is its pose in
// the scene, whose floor is z = 0.
Calibration CameraAt(double height_m,
                     double pitch_down_deg,
                     double roll_deg = 0,
                     Eigen::Vector2d xy = Eigen::Vector2d::Zero()) {
  Calibration calibration = MakeTruckCalibration(height_m, pitch_down_deg);
  calibration.vehicle_from_camera.rotation =
      calibration.vehicle_from_camera.rotation *
      Eigen::AngleAxisd(roll_deg * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  calibration.vehicle_from_camera.translation = Eigen::Vector3d(xy.x(), xy.y(), height_m);
  calibration.ground_plane = PlaneFromVehicleFrame(calibration.vehicle_from_camera);
  return calibration;
}

// The depth image of an empty floor seen by `camera`.
cv::Mat FloorDepth(const Calibration& camera, uint64_t seed = 1) {
  DepthNoiseModel noise;
  noise.seed = seed;
  return RenderScene(SyntheticScene{}, camera, noise).depth;
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 / kPi;
}

// A world whose z is not up (y is, as in many motion-capture rooms), shifted from the scene.
RigidTransform WorldFromScene() {
  RigidTransform world;
  world.rotation = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  world.translation = Eigen::Vector3d(1, 2, 3);
  return world;
}

TEST(FloorTrackingTest, PlanesGoIntoTheWorldAndBack) {
  const GroundPlane taught = *CameraAt(1.5, 20, 3).ground_plane;
  RigidTransform pose;
  pose.rotation = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(-0.4, 0.9, 2.0);
  const GroundPlane world = PlaneToWorld(taught, pose);
  // A point on the taught plane is on the world plane where the pose puts it.
  const Eigen::Vector3d on_floor = -taught.offset_m * taught.normal;
  EXPECT_NEAR(world.SignedDistance(pose * on_floor), 0, 1e-12);
  const GroundPlane back = PlaneToCamera(world, pose);
  EXPECT_NEAR((back.normal - taught.normal).norm(), 0, 1e-12);
  EXPECT_NEAR(back.offset_m, taught.offset_m, 1e-12);
}

TEST(FloorTrackingTest, APoseCarriesTheTaughtFloorIntoItsFrame) {
  const Calibration frame0 = CameraAt(1.5, 20);
  const Calibration frame1 = CameraAt(1.58, 24, 2, Eigen::Vector2d(0.5, 0.1));
  const RigidTransform world_from_scene = WorldFromScene();
  FloorTracker tracker(frame0);
  const FloorEstimate first =
      tracker.Carry(world_from_scene * frame0.vehicle_from_camera, FloorDepth(frame0));
  EXPECT_EQ(first.source, FloorSource::kCarried);
  EXPECT_NEAR(first.plane.offset_m, 1.5, 1e-9);

  const RigidTransform world_from_camera = world_from_scene * frame1.vehicle_from_camera;
  const FloorEstimate carried = tracker.Carry(world_from_camera, FloorDepth(frame1));
  EXPECT_EQ(carried.source, FloorSource::kCarried);
  const GroundPlane& expected = *frame1.ground_plane;
  EXPECT_NEAR((carried.plane.normal - expected.normal).norm(), 0, 1e-9);
  EXPECT_NEAR(carried.plane.offset_m, 1.58, 1e-9);
  const RigidTransform vehicle = VehicleFromCameraForPlane(expected);
  EXPECT_NEAR((carried.vehicle_from_camera.rotation - vehicle.rotation).norm(), 0, 1e-9);
  EXPECT_NEAR((carried.vehicle_from_camera.translation - vehicle.translation).norm(), 0, 1e-9);

  // The truck stands on the floor below the camera, in a world whose z is the floor's normal:
  // the scene turned back upright and shifted by the world's origin ((1, 2, 3) in the turned
  // world is (1, 3, -2) in the scene; the floor is put at z = 0).
  const std::optional<RigidTransform> truck = tracker.FloorWorldFromVehicle(world_from_camera);
  ASSERT_TRUE(truck.has_value());
  EXPECT_NEAR((truck->rotation - Eigen::Matrix3d::Identity()).norm(), 0, 1e-9);
  EXPECT_NEAR((truck->translation - Eigen::Vector3d(1.5, 3.1, 0)).norm(), 0, 1e-9);
}

TEST(FloorTrackingTest, APoseThatDoesNotFitTheReadingsIsRefittedInstead) {
  const Calibration frame0 = CameraAt(1.5, 20);
  FloorTracker tracker(frame0);
  const RigidTransform world_from_camera = WorldFromScene() * frame0.vehicle_from_camera;
  tracker.Carry(world_from_camera, FloorDepth(frame0));
  // The pose says the camera rose 0.3 m and looks 5 degrees less down; the readings say it rose
  // 3 cm and looks 2 degrees more down.
  const Calibration claimed = CameraAt(1.8, 15);
  const Calibration seen = CameraAt(1.53, 22);
  const FloorEstimate estimate =
      tracker.Carry(WorldFromScene() * claimed.vehicle_from_camera, FloorDepth(seen, 2));
  EXPECT_EQ(estimate.source, FloorSource::kRefitted);
  EXPECT_LT(AngleDeg(estimate.plane.normal, seen.ground_plane->normal), 0.2);
  EXPECT_NEAR(estimate.plane.offset_m, 1.53, 0.01);
  // A refit that lands on the taught plane keeps it exactly.
  const FloorEstimate back = tracker.Refit(FloorDepth(frame0, 3));
  EXPECT_EQ(back.source, FloorSource::kTaught);
  EXPECT_GT(back.refit_inliers, 1000u);
  EXPECT_EQ(back.vehicle_from_camera.rotation, frame0.vehicle_from_camera.rotation);
}

TEST(FloorTrackingTest, RefitFollowsAFloorThatMovesWithinTheBounds) {
  const Calibration taught = CameraAt(1.5, 20);
  FloorTracker tracker(taught);
  const Calibration moved = CameraAt(1.53, 22, 1);
  const FloorEstimate estimate = tracker.Refit(FloorDepth(moved));
  EXPECT_EQ(estimate.source, FloorSource::kRefitted);
  EXPECT_FALSE(estimate.bounded);
  EXPECT_GT(estimate.refit_inliers, 1000u);
  EXPECT_LT(AngleDeg(estimate.plane.normal, moved.ground_plane->normal), 0.2);
  EXPECT_NEAR(estimate.plane.offset_m, 1.53, 0.01);
  EXPECT_NEAR(estimate.vehicle_from_camera.translation.z(), estimate.plane.offset_m, 1e-12);
}

TEST(FloorTrackingTest, RefitMovesAtMostTheBoundsPerFrame) {
  const Calibration taught = CameraAt(1.5, 20);
  FloorTrackingOptions options;
  options.max_tilt_step_deg = 0.5;
  options.max_height_step_m = 0.01;
  FloorTracker tracker(taught, options);
  const cv::Mat depth = FloorDepth(CameraAt(1.55, 22.5));
  const FloorEstimate first = tracker.Refit(depth);
  EXPECT_EQ(first.source, FloorSource::kRefitted);
  EXPECT_TRUE(first.bounded);
  EXPECT_NEAR(AngleDeg(first.plane.normal, taught.ground_plane->normal), 0.5, 1e-6);
  EXPECT_NEAR(first.plane.offset_m, 1.51, 1e-9);
  // The next frame moves on from there, by the bounds again.
  const FloorEstimate second = tracker.Refit(depth);
  EXPECT_NEAR(AngleDeg(second.plane.normal, taught.ground_plane->normal), 1.0, 0.05);
  EXPECT_NEAR(second.plane.offset_m, 1.52, 1e-9);
}

TEST(FloorTrackingTest, AFailedRefitGoesBackToTheTaughtFloor) {
  const Calibration taught = CameraAt(1.5, 20);
  FloorTracker tracker(taught);
  EXPECT_EQ(tracker.Refit(FloorDepth(CameraAt(1.52, 21))).source, FloorSource::kRefitted);
  // No readings at all: nothing to refit on.
  const cv::Mat empty(taught.depth.height, taught.depth.width, CV_16UC1, cv::Scalar(0));
  const FloorEstimate failed = tracker.Refit(empty);
  EXPECT_EQ(failed.source, FloorSource::kTaught);
  EXPECT_EQ(failed.plane.normal, taught.ground_plane->normal);
  EXPECT_EQ(failed.plane.offset_m, taught.ground_plane->offset_m);
  EXPECT_EQ(failed.vehicle_from_camera.rotation, taught.vehicle_from_camera.rotation);
  // A floor far outside the band around the previous plane is no refit either.
  EXPECT_EQ(tracker.Refit(FloorDepth(CameraAt(2.2, 20))).source, FloorSource::kTaught);

  // With refitting off the taught floor is kept.
  FloorTrackingOptions off;
  off.refit = false;
  FloorTracker fixed(taught, off);
  EXPECT_EQ(fixed.Refit(FloorDepth(CameraAt(1.52, 21))).source, FloorSource::kTaught);
}

TEST(FloorTrackingTest, OptionsOutOfRangeAreRefusedByName) {
  const Calibration taught = CameraAt(1.5, 20);
  const auto refused = [&](FloorTrackingOptions options, const std::string& name) {
    try {
      FloorTracker tracker(taught, options);
      ADD_FAILURE() << name << " accepted";
    } catch (const InputError& error) {
      EXPECT_EQ(error.context().record, name) << error.what();
    }
  };
  refused(FloorTrackingOptions{.band_m = 0}, "band_m");
  refused(FloorTrackingOptions{.band_m = 0.05, .inlier_threshold_m = 0.1}, "inlier_threshold_m");
  refused(FloorTrackingOptions{.min_inliers = 2}, "min_inliers");
  refused(FloorTrackingOptions{.max_tilt_step_deg = -1}, "max_tilt_step_deg");
  refused(FloorTrackingOptions{.pixel_stride = 0}, "pixel_stride");
  EXPECT_EQ(ToString(FloorSource::kCarried), "carried_by_pose");
  EXPECT_EQ(FloorSourceFromString("refitted"), FloorSource::kRefitted);
  EXPECT_THROW(FloorSourceFromString("moved"), InputError);
}

}  // namespace
}  // namespace woc
