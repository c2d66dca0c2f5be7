#include "woc/runtime/perception/floor_tracking.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr double kRadPerDeg = 3.14159265358979323846 / 180;

}  // namespace

void FloorTrackingOptions::Check() const {
  RequireOption(std::isfinite(band_m) && band_m > 0, "band_m", "a distance > 0 m", band_m);
  RequireOption(
      std::isfinite(inlier_threshold_m) && inlier_threshold_m > 0 && inlier_threshold_m <= band_m,
      "inlier_threshold_m",
      "a distance > 0 m and at most band_m",
      inlier_threshold_m);
  RequireOption(iterations >= 1 && iterations <= PlaneFitOptions::kMaxIterations,
                "iterations",
                "1 to " + std::to_string(PlaneFitOptions::kMaxIterations),
                iterations);
  RequireOption(
      min_inliers >= 3, "min_inliers", "at least 3 (a plane needs 3 points)", min_inliers);
  RequireOption(std::isfinite(max_height_step_m) && max_height_step_m >= 0,
                "max_height_step_m",
                "a height >= 0 m",
                max_height_step_m);
  RequireOption(
      std::isfinite(max_tilt_step_deg) && max_tilt_step_deg >= 0 && max_tilt_step_deg <= 90,
      "max_tilt_step_deg",
      "an angle in [0, 90] degrees",
      max_tilt_step_deg);
  RequireOption(std::isfinite(keep_taught_height_m) && keep_taught_height_m >= 0,
                "keep_taught_height_m",
                "a height >= 0 m",
                keep_taught_height_m);
  RequireOption(std::isfinite(keep_taught_tilt_deg) && keep_taught_tilt_deg >= 0 &&
                    keep_taught_tilt_deg <= 90,
                "keep_taught_tilt_deg",
                "an angle in [0, 90] degrees",
                keep_taught_tilt_deg);
  RequireOption(
      std::isfinite(carry_share_margin) && carry_share_margin >= 0 && carry_share_margin <= 1,
      "carry_share_margin",
      "a share in [0, 1]",
      carry_share_margin);
  RequireOption(pixel_stride >= 1, "pixel_stride", "at least 1", pixel_stride);
  RequireOption(
      std::isfinite(max_depth_m) && max_depth_m > 0, "max_depth_m", "a depth > 0 m", max_depth_m);
}

GroundPlane PlaneToWorld(const GroundPlane& plane_camera, const RigidTransform& world_from_camera) {
  // n . p_c + d = 0 with p_c = R^T (p_w - t): the world normal is R n, the offset d - (R n) . t.
  GroundPlane plane = plane_camera;
  plane.normal = world_from_camera.rotation * plane_camera.normal;
  plane.offset_m = plane_camera.offset_m - plane.normal.dot(world_from_camera.translation);
  return plane;
}

GroundPlane PlaneToCamera(const GroundPlane& plane_world, const RigidTransform& world_from_camera) {
  GroundPlane plane = plane_world;
  plane.normal = world_from_camera.rotation.transpose() * plane_world.normal;
  plane.offset_m = plane_world.offset_m + plane_world.normal.dot(world_from_camera.translation);
  return plane;
}

RigidTransform FloorWorldFromWorld(const GroundPlane& floor_world) {
  RigidTransform floor_from_world;
  floor_from_world.rotation =
      Eigen::Quaterniond::FromTwoVectors(floor_world.normal, Eigen::Vector3d::UnitZ())
          .toRotationMatrix();
  // A floor point p has n . p = -offset, so its height R p . z = n . p needs +offset.
  floor_from_world.translation = Eigen::Vector3d(0, 0, floor_world.offset_m);
  return floor_from_world;
}

FloorTracker::FloorTracker(const Calibration& calibration,
                           FloorTrackingOptions options,
                           PlaneCheckOptions plane_check)
    : options_((options.Check(), options)), plane_check_((plane_check.Check(), plane_check)) {
  calibration.Check("calibration");
  taught_ =
      calibration.ground_plane.value_or(PlaneFromVehicleFrame(calibration.vehicle_from_camera));
  taught_vehicle_from_camera_ = calibration.vehicle_from_camera;
  previous_ = taught_;
  depth_per_unit_m_ = 1.0 / calibration.depth_scale_per_m;
  rays_ = calibration.depth.UndistortedRays();
}

FloorEstimate FloorTracker::Estimate(FloorSource source, const GroundPlane& plane) const {
  FloorEstimate estimate;
  estimate.source = source;
  estimate.plane = plane;
  // The taught frame is the calibration's own, bit for bit, so a truck's frames are unchanged.
  estimate.vehicle_from_camera = source == FloorSource::kTaught ? taught_vehicle_from_camera_
                                                                : VehicleFromCameraForPlane(plane);
  return estimate;
}

FloorEstimate FloorTracker::Carry(const RigidTransform& world_from_camera, const cv::Mat& depth) {
  if (!world_) {
    world_ = PlaneToWorld(taught_, world_from_camera);
    floor_world_from_world_ = FloorWorldFromWorld(*world_);
  }
  const FloorEstimate carried =
      Estimate(FloorSource::kCarried, PlaneToCamera(*world_, world_from_camera));
  const PlaneCheck carried_check = SampledCheck(depth, carried);
  const FloorEstimate refitted = Refit(depth);  // Sets previous_ to what it returns.
  // The pose is trusted unless the readings fit a refitted floor clearly better.
  if (carried_check.status == PlaneStatus::kValid &&
      (refitted.source == FloorSource::kTaught ||
       SampledCheck(depth, refitted).floor_share <=
           carried_check.floor_share + options_.carry_share_margin)) {
    previous_ = carried.plane;
    return carried;
  }
  return refitted;
}

PlaneCheck FloorTracker::SampledCheck(const cv::Mat& depth, const FloorEstimate& estimate) const {
  const int stride = options_.pixel_stride;
  const Eigen::Matrix3d& rotation = estimate.vehicle_from_camera.rotation;
  const Eigen::Vector3d& camera = estimate.vehicle_from_camera.translation;
  size_t region = 0, floor = 0;
  for (int v = 0; v < depth.rows; v += stride) {
    const uint16_t* row = depth.ptr<uint16_t>(v);
    const cv::Vec2f* ray = rays_.ptr<cv::Vec2f>(v);
    for (int u = 0; u < depth.cols; u += stride) {
      if (row[u] == 0) continue;
      const Eigen::Vector3d direction = rotation * Eigen::Vector3d(ray[u][0], ray[u][1], 1.0);
      if (!RayHitsFloorRegion(camera, direction, plane_check_)) continue;
      const double height = camera.z() + row[u] * depth_per_unit_m_ * direction.z();
      if (!(height <= plane_check_.obstacle_height_m)) continue;  // As the segmenter counts.
      ++region;
      if (std::abs(height) <= plane_check_.near_plane_m) ++floor;
    }
  }
  PlaneCheckOptions sampled = plane_check_;
  sampled.min_points = std::max(1, plane_check_.min_points / (stride * stride));
  return JudgePlaneCheck(region, floor, sampled);
}

FloorEstimate FloorTracker::Refit(const cv::Mat& depth) {
  if (!options_.refit) return Estimate(FloorSource::kTaught, taught_);
  const Eigen::Vector3f normal = previous_.normal.cast<float>();
  const float offset = static_cast<float>(previous_.offset_m);
  const float band = static_cast<float>(options_.band_m);
  const float max_depth = static_cast<float>(options_.max_depth_m);
  const float per_unit = static_cast<float>(depth_per_unit_m_);
  band_points_.clear();
  for (int v = 0; v < depth.rows; v += options_.pixel_stride) {
    const uint16_t* row = depth.ptr<uint16_t>(v);
    const cv::Vec2f* ray = rays_.ptr<cv::Vec2f>(v);
    for (int u = 0; u < depth.cols; u += options_.pixel_stride) {
      if (row[u] == 0) continue;
      const float z = row[u] * per_unit;
      if (z > max_depth) continue;
      const Eigen::Vector3f point(ray[u][0] * z, ray[u][1] * z, z);
      if (std::abs(normal.dot(point) + offset) <= band) band_points_.push_back(point);
    }
  }
  const size_t min_inliers = static_cast<size_t>(options_.min_inliers);
  if (band_points_.size() >= min_inliers) {
    PlaneFitOptions fit_options;
    fit_options.inlier_threshold_m = options_.inlier_threshold_m;
    fit_options.iterations = options_.iterations;
    fit_options.min_inlier_share = 0;
    try {
      const PlaneFit fit = FitPlane(band_points_, fit_options);
      if (fit.inliers >= min_inliers) {
        bool bounded = false;
        const GroundPlane plane = Bound(previous_, fit.plane, bounded);
        FloorEstimate estimate = NearTaught(plane) ? Estimate(FloorSource::kTaught, taught_)
                                                   : Estimate(FloorSource::kRefitted, plane);
        estimate.refit_inliers = fit.inliers;
        estimate.bounded = bounded;
        previous_ = estimate.plane;
        return estimate;
      }
    } catch (const InputError&) {
      // Degenerate readings, or a plane that leaves no forward direction: a failed refit.
    }
  }
  previous_ = taught_;
  return Estimate(FloorSource::kTaught, taught_);
}

GroundPlane FloorTracker::Bound(const GroundPlane& previous,
                                const GroundPlane& fitted,
                                bool& bounded) const {
  GroundPlane plane = fitted;
  // FitPlane turns the normal towards the camera; the floor's normal is up, the same side.
  if (plane.normal.dot(previous.normal) < 0) {
    plane.normal = -plane.normal;
    plane.offset_m = -plane.offset_m;
  }
  const double max_tilt = options_.max_tilt_step_deg * kRadPerDeg;
  const double tilt = std::acos(std::clamp(plane.normal.dot(previous.normal), -1.0, 1.0));
  bounded = false;
  if (tilt > max_tilt) {
    const Eigen::Vector3d axis = previous.normal.cross(plane.normal).normalized();
    plane.normal = Eigen::AngleAxisd(max_tilt, axis) * previous.normal;
    bounded = true;
  }
  const double rise = plane.offset_m - previous.offset_m;
  if (std::abs(rise) > options_.max_height_step_m) {
    plane.offset_m = previous.offset_m + std::copysign(options_.max_height_step_m, rise);
    bounded = true;
  }
  return plane;
}

bool FloorTracker::NearTaught(const GroundPlane& plane) const {
  const double tilt = std::acos(std::clamp(plane.normal.dot(taught_.normal), -1.0, 1.0));
  return tilt <= options_.keep_taught_tilt_deg * kRadPerDeg &&
         std::abs(plane.offset_m - taught_.offset_m) <= options_.keep_taught_height_m;
}

std::optional<RigidTransform> FloorTracker::FloorWorldFromVehicle(
    const RigidTransform& world_from_camera) const {
  if (!world_) return std::nullopt;
  const RigidTransform vehicle_from_camera =
      VehicleFromCameraForPlane(PlaneToCamera(*world_, world_from_camera));
  return floor_world_from_world_ * world_from_camera * vehicle_from_camera.Inverse();
}

void FloorTracker::Reset() {
  world_.reset();
  previous_ = taught_;
}

}  // namespace woc
