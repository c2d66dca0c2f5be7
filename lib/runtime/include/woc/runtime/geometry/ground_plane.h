// The floor: RANSAC plane fits (the teach-in's and the per-frame refit's), and the per-frame check
// that the plane used still matches what the camera sees.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "woc/runtime/geometry/camera.h"

namespace woc {

struct PlaneFitOptions {
  // Each hypothesis scans every point, so more take minutes and gain nothing: even at a 10 %
  // inlier share, 10,000 hypotheses miss the floor less than once in 10,000 fits.
  static constexpr int kMaxIterations = 100000;

  double inlier_threshold_m = 0.02;  // Largest point-to-plane distance of an inlier.
  int iterations = 300;              // RANSAC hypotheses (three random points each), at most
                                     // kMaxIterations.
  double min_inlier_share = 0.3;     // Fail when the best plane explains fewer points than this.
  uint64_t seed = 1;                 // Seed of the random sampling: same seed, same plane.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

struct PlaneFit {
  GroundPlane plane;        // Unit normal oriented towards the origin (the camera) side.
  size_t points = 0;        // Points offered.
  size_t inliers = 0;       // Points within the inlier threshold of the refined plane.
  double inlier_share = 0;  // inliers / points.
  double rms_m = 0;         // Root mean square distance of the inliers to the plane.
};

// RANSAC over `points` (camera frame, metres), then a least-squares refit on the inliers (the
// plane through their centroid along the smallest principal direction) and a second inlier pass.
// The normal is oriented so the origin has a positive distance (offset_m >= 0).
// Throws InputError when fewer than 3 points are given, the points are degenerate (collinear), or
// the best plane's inlier share is below options.min_inlier_share (the message gives the share).
PlaneFit FitPlane(const std::vector<Eigen::Vector3f>& points, const PlaneFitOptions& options);

// How the camera sits on a plane of its own frame (normal towards the camera).
struct PlaneAttitude {
  double height_m = 0;   // The camera's height above the plane (its offset).
  double pitch_deg = 0;  // The optical axis's angle above the plane (negative: looking down).
  double roll_deg = 0;   // The normal's sideways lean from the image's up direction (-y).
};
PlaneAttitude AttitudeOf(const GroundPlane& plane);

struct PlaneSearchOptions {
  PlaneFitOptions ransac;  // Threshold, iterations per plane, seed (min_inlier_share unused).
  int max_planes = 8;      // Planes taken out one after another, at most.
  double min_plane_share = 0.02;  // Stop when the next plane explains fewer of all the points.
  int sample_window = 5000;       // The 2nd and 3rd point of a sample lie within this many
                                  // positions of the 1st (0: anywhere).

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// Sequential RANSAC: the plane with the most inliers, refined as in FitPlane, its inliers set
// aside, and again on the rest, until max_planes are found or the next explains fewer than
// min_plane_share of all points. Each PlaneFit counts its inliers among the points left when it
// was found, and its share is of all the points. Samples are local (sample_window): with
// points in image scan order, three points near each other in the image lie on one surface far
// more often than three drawn anywhere, so a plane seen by 5 % of the points is still found.
// Returns the planes by decreasing inliers (possibly none). Throws InputError when fewer than
// 3 points are given.
std::vector<PlaneFit> FindPlanes(const std::vector<Eigen::Vector3f>& points,
                                 const PlaneSearchOptions& options);

// Whether the plane used in a frame matches what the camera sees.
enum class PlaneStatus {
  kValid,         // Enough of the expected floor region lies on the plane.
  kMoved,         // Too few points of the floor region lie on the plane: the sensor has moved.
  kNoFloorInView  // Too few valid depth readings in the floor region to judge.
};

// "valid", "moved", "no_floor_in_view".
std::string_view ToString(PlaneStatus status);
// Parses ToString's values; throws InputError listing the valid values.
PlaneStatus PlaneStatusFromString(std::string_view text);

// Which floor a frame used (FloorTracker, woc/runtime/perception/floor_tracking.h).
enum class FloorSource {
  kTaught,    // The teach-in's plane (calibration.json), unchanged.
  kCarried,   // The taught plane carried into the frame by the camera's pose.
  kRefitted,  // Refitted on the readings near the previous frame's plane.
  kLost       // The plane used failed the check (PlaneStatus::kMoved): no floor to trust.
};

// "taught", "carried_by_pose", "refitted", "lost".
std::string_view ToString(FloorSource source);
// Parses ToString's values; throws InputError listing the valid values.
FloorSource FloorSourceFromString(std::string_view text);

struct PlaneCheckOptions {
  double min_range_m = 0.5;    // Floor region: nearest forward distance (vehicle x).
  double max_range_m = 3.0;    // Floor region: farthest forward distance.
  double half_width_m = 1.0;   // Floor region: lateral extent either side (|vehicle y|).
  double near_plane_m = 0.05;  // A reading within this distance of the plane is floor.
  // Floor-region readings higher than this above the plane are obstacles hiding the floor (people
  // in front of the camera) and are left out of the count: a wrong plane still shows, as the
  // floor seen below it, or just above it near the camera.
  double obstacle_height_m = 0.3;
  double min_floor_share = 0.4;  // Share of floor-region readings on the plane below which the
                                 // sensor is taken to have moved (obstacles lower it too).
  int min_points = 200;          // Fewer valid readings in the region: kNoFloorInView.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// The outcome of one frame's check.
struct PlaneCheck {
  PlaneStatus status = PlaneStatus::kNoFloorInView;
  size_t region_points = 0;  // Valid readings whose pixel should see the floor region, at most
                             // obstacle_height_m above the plane.
  size_t floor_points = 0;   // Of those, readings within near_plane_m of the plane.
  double floor_share = 0;    // floor_points / region_points (0 when there are none).
  // The floor the frame was segmented with (set by the Pipeline; JudgePlaneCheck leaves the
  // defaults): where it came from, the plane in the camera frame, and the vehicle frame it
  // defines (VehicleFromCameraForPlane). Lost when status is kMoved.
  FloorSource floor = FloorSource::kTaught;
  GroundPlane plane;
  RigidTransform vehicle_from_camera;
};

// Turns the counts of a frame into a PlaneCheck (status by the options' thresholds).
PlaneCheck JudgePlaneCheck(size_t region_points,
                           size_t floor_points,
                           const PlaneCheckOptions& options);

// Whether the ray from the camera centre along `ray_vehicle` (vehicle frame direction; the camera
// centre at `camera_vehicle`) meets the floor (z = 0) inside the options' floor region.
bool RayHitsFloorRegion(const Eigen::Vector3d& camera_vehicle,
                        const Eigen::Vector3d& ray_vehicle,
                        const PlaneCheckOptions& options);

}  // namespace woc
