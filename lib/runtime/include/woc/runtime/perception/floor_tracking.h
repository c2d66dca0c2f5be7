// The floor in every frame. The teach-in gives one plane (calibration.json's ground_plane, in the
// depth camera frame); a camera fixed on a truck keeps it, a hand-held one or a truck on an
// uneven floor does not. FloorTracker gives each frame its own floor and the vehicle frame it
// defines (VehicleFromCameraForPlane: origin on the floor below the camera, z up, x along the
// optical axis projected on the floor):
//
//  * with the camera's pose (world_from_camera, e.g. groundtruth.txt): the floor is a fixed plane
//    of the world, anchored by the first pose given: the taught plane holds in that frame's camera
//    frame (woc calibrate takes it from the recording's first frames). Each later pose carries it
//    into its frame; for a camera fixed on a truck this gives the taught plane back in every
//    frame. A carried floor that fails the plane check on a sample of the frame's readings, or
//    that a refit explains clearly better (poses that do not fit the depth camera, a floor that
//    is not flat), gives way to the refit, as without a pose.
//  * without a pose: the plane is refitted on the readings within a band of the previous frame's
//    plane (RANSAC and a least-squares refinement on the floor's inliers), its move from the
//    previous plane bounded per frame in height and tilt, and the taught plane is used again when
//    the refit finds too few floor readings. A frame whose check then loses the floor (people
//    hiding it) still hands its plane on: only a failed refit starts over from the taught one.
//
// Poses for tracking are given in the floor world (FloorWorldFromWorld): the pose world turned
// and shifted the least so that the anchored floor is its x-y plane, z up. For a world whose
// floor already is z = 0 this is the identity; for one whose z is not up (a motion-capture room,
// visual odometry) it is what makes the truck's up axis the world's z, as the tracker needs.
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <vector>

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/geometry/ground_plane.h"

namespace woc {

struct FloorTrackingOptions {
  bool refit = true;  // Without a pose: refit each frame (false: always the taught plane).
  // Readings within this distance of the previous plane are offered to the refit: wide enough for
  // the floor far ahead to stay in it while a hand-held camera turns a few degrees per frame.
  double band_m = 0.15;
  double inlier_threshold_m = 0.02;  // The refit's inliers lie this close to its plane.
  int iterations = 40;               // RANSAC hypotheses of the refit.
  int min_inliers = 200;             // Fewer: the refit fails and the taught plane is used.
  double max_height_step_m = 0.05;   // Largest change of the camera's height per frame.
  double max_tilt_step_deg = 3.0;    // Largest turn of the floor's normal per frame.
  // A refit this close to the taught plane (height and tilt) keeps the taught plane itself: a
  // truck's camera on a flat floor stays as calibrated, frame after frame.
  double keep_taught_height_m = 0.01;
  double keep_taught_tilt_deg = 0.5;
  // With a pose: the refit is taken instead of the carried floor when the share of floor-region
  // readings on it is higher by more than this (poses that do not quite fit the depth camera).
  double carry_share_margin = 0.05;
  int pixel_stride = 4;      // The refit reads every n-th pixel in both directions.
  double max_depth_m = 5.0;  // Farther readings are left out of the refit (noisy).

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// One frame's floor.
struct FloorEstimate {
  FloorSource source = FloorSource::kTaught;  // Taught, carried or refitted (never kLost here).
  GroundPlane plane;                          // Camera frame, normal up (towards the camera).
  RigidTransform vehicle_from_camera;         // The vehicle frame the plane defines.
  size_t refit_inliers = 0;                   // Readings on the refitted plane (0 otherwise).
  bool bounded = false;                       // The refit moved farther than allowed: clamped.
};

// The taught plane `plane_camera` of a camera at `world_from_camera`, as a plane of the world.
GroundPlane PlaneToWorld(const GroundPlane& plane_camera, const RigidTransform& world_from_camera);
// A world plane in the camera frame of a camera at `world_from_camera`.
GroundPlane PlaneToCamera(const GroundPlane& plane_world, const RigidTransform& world_from_camera);
// The floor world of a world whose floor is `floor_world` (normal up): the smallest rotation
// taking the floor's normal to z, then the shift putting the floor at z = 0.
RigidTransform FloorWorldFromWorld(const GroundPlane& floor_world);

// One camera's floor over a sequence of frames. Not thread-safe.
class FloorTracker {
 public:
  // Throws InputError when the calibration fails Check() (no vehicle frame) or the options are
  // invalid. The taught plane is the calibration's ground plane, or without one the vehicle
  // frame's z = 0.
  FloorTracker(const Calibration& calibration,
               FloorTrackingOptions options = {},
               PlaneCheckOptions plane_check = {});

  const FloorTrackingOptions& options() const { return options_; }
  const GroundPlane& taught() const { return taught_; }

  // The taught floor carried into the frame of a camera at `world_from_camera`; the first call
  // (after construction or Reset) anchors the floor in the world. The plane check
  // (PlaneCheckOptions) is run on every pixel_stride-th reading of `depth` (CV_16UC1 of the
  // calibration's depth size, checked by the caller) for the carried floor and for a refit
  // (Refit): the refit is returned instead when the carried floor does not pass (kValid) or the
  // refit's floor share is higher by more than carry_share_margin.
  // Throws InputError when the carried floor leaves no forward direction (the optical axis within
  // 1 degree of its normal).
  FloorEstimate Carry(const RigidTransform& world_from_camera, const cv::Mat& depth);

  // The floor of a frame without a pose: refitted from the previous frame's floor on `depth`
  // (CV_16UC1 of the calibration's depth size, checked by the caller), or the taught plane when
  // refitting is off, fails, or ends within keep_taught_* of the taught plane.
  FloorEstimate Refit(const cv::Mat& depth);

  // The truck's pose in the floor world for a frame whose camera is at `world_from_camera`, from
  // the vehicle frame of the floor carried into it (also when the frame was refitted, so that
  // the poses stay floor-aligned); nullopt before the floor is anchored (Carry).
  std::optional<RigidTransform> FloorWorldFromVehicle(
      const RigidTransform& world_from_camera) const;

  // Forgets the anchor and the previous plane (a new recording starts).
  void Reset();

 private:
  FloorEstimate Estimate(FloorSource source, const GroundPlane& plane) const;
  // The plane check of the estimate on every pixel_stride-th reading.
  PlaneCheck SampledCheck(const cv::Mat& depth, const FloorEstimate& estimate) const;
  // The refit's plane moved at most the per-frame bounds away from `previous`.
  GroundPlane Bound(const GroundPlane& previous, const GroundPlane& fitted, bool& bounded) const;
  // Whether `plane` is within the keep_taught_* tolerances of the taught plane.
  bool NearTaught(const GroundPlane& plane) const;

  FloorTrackingOptions options_;
  PlaneCheckOptions plane_check_;
  GroundPlane taught_;
  RigidTransform taught_vehicle_from_camera_;  // The calibration's, used as it is.
  GroundPlane previous_;                       // The previous frame's plane (refit mode).
  std::optional<GroundPlane> world_;           // The anchored floor, in the world of the poses.
  RigidTransform floor_world_from_world_;
  double depth_per_unit_m_ = 0;
  cv::Mat rays_;                              // Per pixel (x/z, y/z), distortion removed.
  std::vector<Eigen::Vector3f> band_points_;  // Reused from frame to frame.
};

}  // namespace woc
