#include "woc/runtime/geometry/ground_plane.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

size_t CountInliers(const std::vector<Eigen::Vector3f>& points,
                    const Eigen::Vector3f& normal,
                    float offset,
                    float threshold) {
  size_t count = 0;
  for (const Eigen::Vector3f& p : points) {
    if (std::abs(normal.dot(p) + offset) <= threshold) ++count;
  }
  return count;
}

// Least-squares plane through the points within `threshold` of the given plane.
bool RefineOnInliers(const std::vector<Eigen::Vector3f>& points,
                     float threshold,
                     Eigen::Vector3f& normal,
                     float& offset) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  size_t count = 0;
  for (const Eigen::Vector3f& p : points) {
    if (std::abs(normal.dot(p) + offset) <= threshold) {
      sum += p.cast<double>();
      ++count;
    }
  }
  if (count < 3) return false;
  const Eigen::Vector3d centroid = sum / static_cast<double>(count);
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3f& p : points) {
    if (std::abs(normal.dot(p) + offset) <= threshold) {
      const Eigen::Vector3d d = p.cast<double>() - centroid;
      covariance += d * d.transpose();
    }
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(covariance);
  Eigen::Vector3d refined = solver.eigenvectors().col(0);  // Smallest eigenvalue first.
  if (refined.dot(normal.cast<double>()) < 0) refined = -refined;
  normal = refined.cast<float>();
  offset = static_cast<float>(-refined.dot(centroid));
  return true;
}

// One plane of FindPlanes, in float as RANSAC scores it; `left` marks the points not yet taken
// by an earlier plane.
struct Hypothesis {
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  float offset = 0;
  size_t inliers = 0;
};

size_t CountLeftInliers(const std::vector<Eigen::Vector3f>& points,
                        const std::vector<uint8_t>& left,
                        const Hypothesis& plane,
                        float threshold) {
  size_t count = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (left[i] && std::abs(plane.normal.dot(points[i]) + plane.offset) <= threshold) ++count;
  }
  return count;
}

// The sample's first point drawn among those left; the other two near it (sample_window).
Hypothesis BestLocalHypothesis(const std::vector<Eigen::Vector3f>& points,
                               const std::vector<uint8_t>& left,
                               const PlaneSearchOptions& options,
                               std::mt19937_64& random) {
  const float threshold = static_cast<float>(options.ransac.inlier_threshold_m);
  const size_t n = points.size();
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  const size_t window = options.sample_window > 0 ? static_cast<size_t>(options.sample_window) : n;
  Hypothesis best;
  for (int iteration = 0; iteration < options.ransac.iterations; ++iteration) {
    size_t first = pick(random);
    for (int tries = 0; tries < 16 && !left[first]; ++tries) first = pick(random);
    if (!left[first]) continue;
    const size_t low = first > window ? first - window : 0;
    const size_t high = std::min(n - 1, first + window);
    std::uniform_int_distribution<size_t> near(low, high);
    const size_t second = near(random), third = near(random);
    if (!left[second] || !left[third]) continue;
    const Eigen::Vector3f& a = points[first];
    Hypothesis candidate;
    candidate.normal = (points[second] - a).cross(points[third] - a);
    const float length = candidate.normal.norm();
    if (!(length > 1e-9f)) continue;
    candidate.normal /= length;
    candidate.offset = -candidate.normal.dot(a);
    candidate.inliers = CountLeftInliers(points, left, candidate, threshold);
    if (candidate.inliers > best.inliers) best = candidate;
  }
  return best;
}

// Least-squares refit on the inliers among the points left (as RefineOnInliers).
void RefineOnLeftInliers(const std::vector<Eigen::Vector3f>& points,
                         const std::vector<uint8_t>& left,
                         float threshold,
                         Hypothesis& plane) {
  std::vector<Eigen::Vector3f> inliers;
  for (size_t i = 0; i < points.size(); ++i) {
    if (left[i] && std::abs(plane.normal.dot(points[i]) + plane.offset) <= threshold) {
      inliers.push_back(points[i]);
    }
  }
  if (RefineOnInliers(inliers, threshold, plane.normal, plane.offset)) {
    plane.inliers = CountLeftInliers(points, left, plane, threshold);
  }
}

// The PlaneFit of a hypothesis (normal towards the camera), and its inliers taken out of `left`.
PlaneFit TakePlane(const std::vector<Eigen::Vector3f>& points,
                   std::vector<uint8_t>& left,
                   const Hypothesis& plane,
                   float threshold) {
  PlaneFit fit;
  fit.points = points.size();
  double squared_sum = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const double distance = plane.normal.dot(points[i]) + plane.offset;
    if (left[i] && std::abs(distance) <= threshold) {
      ++fit.inliers;
      squared_sum += distance * distance;
      left[i] = 0;
    }
  }
  fit.inlier_share = static_cast<double>(fit.inliers) / static_cast<double>(fit.points);
  fit.rms_m = fit.inliers > 0 ? std::sqrt(squared_sum / static_cast<double>(fit.inliers)) : 0;
  const double length = plane.normal.cast<double>().norm();
  fit.plane.normal = plane.normal.cast<double>() / length;
  fit.plane.offset_m = plane.offset / length;
  if (fit.plane.offset_m < 0) {
    fit.plane.normal = -fit.plane.normal;
    fit.plane.offset_m = -fit.plane.offset_m;
  }
  fit.plane.inlier_share = fit.inlier_share;
  return fit;
}

}  // namespace

void PlaneSearchOptions::Check() const {
  ransac.Check();
  RequireOption(max_planes >= 1 && max_planes <= 100, "max_planes", "1 to 100", max_planes);
  RequireOption(min_plane_share > 0 && min_plane_share <= 1,
                "min_plane_share",
                "a share in (0, 1]",
                min_plane_share);
  RequireOption(sample_window >= 0, "sample_window", "a count >= 0", sample_window);
}

std::vector<PlaneFit> FindPlanes(const std::vector<Eigen::Vector3f>& points,
                                 const PlaneSearchOptions& options) {
  options.Check();
  if (points.size() < 3) {
    throw InputError(ExpectedFound("at least 3 points for a plane search",
                                   std::to_string(points.size()) + " points"));
  }
  const float threshold = static_cast<float>(options.ransac.inlier_threshold_m);
  const double min_inliers = options.min_plane_share * static_cast<double>(points.size());
  std::mt19937_64 random(options.ransac.seed);
  std::vector<uint8_t> left(points.size(), 1);
  std::vector<PlaneFit> planes;
  while (planes.size() < static_cast<size_t>(options.max_planes)) {
    Hypothesis best = BestLocalHypothesis(points, left, options, random);
    if (best.inliers < 3 || static_cast<double>(best.inliers) < min_inliers) break;
    for (int round = 0; round < 2; ++round) RefineOnLeftInliers(points, left, threshold, best);
    if (static_cast<double>(best.inliers) < min_inliers) break;
    planes.push_back(TakePlane(points, left, best, threshold));
  }
  std::stable_sort(planes.begin(), planes.end(), [](const PlaneFit& a, const PlaneFit& b) {
    return a.inliers > b.inliers;
  });
  return planes;
}

void PlaneFitOptions::Check() const {
  RequireOption(std::isfinite(inlier_threshold_m) && inlier_threshold_m > 0,
                "inlier_threshold_m",
                "a distance > 0 m",
                inlier_threshold_m);
  RequireOption(iterations >= 1 && iterations <= kMaxIterations,
                "iterations",
                "1 to " + std::to_string(kMaxIterations),
                iterations);
  RequireOption(min_inlier_share >= 0 && min_inlier_share <= 1,
                "min_inlier_share",
                "a share in [0, 1]",
                min_inlier_share);
}

PlaneFit FitPlane(const std::vector<Eigen::Vector3f>& points, const PlaneFitOptions& options) {
  options.Check();
  if (points.size() < 3) {
    throw InputError(ExpectedFound("at least 3 points for a plane fit",
                                   std::to_string(points.size()) + " points"));
  }
  std::mt19937_64 random(options.seed);
  std::uniform_int_distribution<size_t> pick(0, points.size() - 1);
  const float threshold = static_cast<float>(options.inlier_threshold_m);

  Eigen::Vector3f best_normal = Eigen::Vector3f::Zero();
  float best_offset = 0;
  size_t best_inliers = 0;
  for (int iteration = 0; iteration < options.iterations; ++iteration) {
    const Eigen::Vector3f& a = points[pick(random)];
    const Eigen::Vector3f& b = points[pick(random)];
    const Eigen::Vector3f& c = points[pick(random)];
    Eigen::Vector3f normal = (b - a).cross(c - a);
    const float length = normal.norm();
    if (!(length > 1e-9f)) continue;  // Repeated or collinear sample.
    normal /= length;
    const float offset = -normal.dot(a);
    const size_t inliers = CountInliers(points, normal, offset, threshold);
    if (inliers > best_inliers) {
      best_inliers = inliers;
      best_normal = normal;
      best_offset = offset;
    }
  }
  if (best_inliers < 3) {
    throw InputError(ExpectedFound("points spanning a plane", "collinear or repeated points"));
  }
  // Two rounds: the refined plane can gather inliers the sampled one missed.
  for (int round = 0; round < 2; ++round) {
    if (!RefineOnInliers(points, threshold, best_normal, best_offset)) break;
  }

  PlaneFit fit;
  fit.points = points.size();
  double squared_sum = 0;
  for (const Eigen::Vector3f& p : points) {
    const double distance = best_normal.dot(p) + best_offset;
    if (std::abs(distance) <= threshold) {
      ++fit.inliers;
      squared_sum += distance * distance;
    }
  }
  fit.inlier_share = static_cast<double>(fit.inliers) / static_cast<double>(fit.points);
  fit.rms_m = fit.inliers > 0 ? std::sqrt(squared_sum / static_cast<double>(fit.inliers)) : 0;
  Eigen::Vector3d normal = best_normal.cast<double>().normalized();
  double offset = best_offset / best_normal.cast<double>().norm();
  if (offset < 0) {
    normal = -normal;
    offset = -offset;
  }
  fit.plane.normal = normal;
  fit.plane.offset_m = offset;
  fit.plane.inlier_share = fit.inlier_share;
  if (fit.inlier_share < options.min_inlier_share) {
    std::ostringstream found;
    found << "an inlier share of " << fit.inlier_share << " (" << fit.inliers << " of "
          << fit.points << " points)";
    throw InputError(ExpectedFound("a plane explaining at least " +
                                       std::to_string(options.min_inlier_share) +
                                       " of the points (is the floor in view and empty?)",
                                   found.str()));
  }
  return fit;
}

PlaneAttitude AttitudeOf(const GroundPlane& plane) {
  constexpr double kDegPerRad = 180 / 3.14159265358979323846;
  const Eigen::Vector3d& n = plane.normal;
  PlaneAttitude attitude;
  attitude.height_m = plane.offset_m;
  // The optical axis (0, 0, 1) makes the angle asin(n . axis) with the plane.
  attitude.pitch_deg = std::asin(std::clamp(n.z(), -1.0, 1.0)) * kDegPerRad;
  // Up in the image is -y; a side wall's normal is along x, the ceiling's along +y.
  attitude.roll_deg = std::atan2(n.x(), -n.y()) * kDegPerRad;
  return attitude;
}

std::string_view ToString(FloorSource source) {
  switch (source) {
    case FloorSource::kTaught:
      return "taught";
    case FloorSource::kCarried:
      return "carried_by_pose";
    case FloorSource::kRefitted:
      return "refitted";
    case FloorSource::kLost:
      return "lost";
  }
  return "unknown";
}

FloorSource FloorSourceFromString(std::string_view text) {
  for (const FloorSource source :
       {FloorSource::kTaught, FloorSource::kCarried, FloorSource::kRefitted, FloorSource::kLost}) {
    if (text == ToString(source)) return source;
  }
  throw InputError(
      ExpectedFound("one of taught, carried_by_pose, refitted, lost", std::string(text)));
}

std::string_view ToString(PlaneStatus status) {
  switch (status) {
    case PlaneStatus::kValid:
      return "valid";
    case PlaneStatus::kMoved:
      return "moved";
    case PlaneStatus::kNoFloorInView:
      return "no_floor_in_view";
  }
  return "unknown";
}

PlaneStatus PlaneStatusFromString(std::string_view text) {
  for (const PlaneStatus status :
       {PlaneStatus::kValid, PlaneStatus::kMoved, PlaneStatus::kNoFloorInView}) {
    if (text == ToString(status)) return status;
  }
  throw InputError(ExpectedFound("one of valid, moved, no_floor_in_view", std::string(text)));
}

void PlaneCheckOptions::Check() const {
  RequireOption(min_range_m >= 0 && std::isfinite(min_range_m),
                "min_range_m",
                "a distance >= 0 m",
                min_range_m);
  RequireOption(max_range_m > min_range_m && std::isfinite(max_range_m),
                "max_range_m",
                "a distance above min_range_m",
                max_range_m);
  RequireOption(half_width_m > 0 && std::isfinite(half_width_m),
                "half_width_m",
                "a distance > 0 m",
                half_width_m);
  RequireOption(near_plane_m > 0 && std::isfinite(near_plane_m),
                "near_plane_m",
                "a distance > 0 m",
                near_plane_m);
  RequireOption(obstacle_height_m > near_plane_m && std::isfinite(obstacle_height_m),
                "obstacle_height_m",
                "a height above near_plane_m",
                obstacle_height_m);
  RequireOption(min_floor_share >= 0 && min_floor_share <= 1,
                "min_floor_share",
                "a share in [0, 1]",
                min_floor_share);
  RequireOption(min_points >= 1, "min_points", "at least 1", min_points);
}

PlaneCheck JudgePlaneCheck(size_t region_points,
                           size_t floor_points,
                           const PlaneCheckOptions& options) {
  PlaneCheck check;
  check.region_points = region_points;
  check.floor_points = floor_points;
  check.floor_share = region_points > 0
                          ? static_cast<double>(floor_points) / static_cast<double>(region_points)
                          : 0.0;
  if (region_points < static_cast<size_t>(options.min_points)) {
    check.status = PlaneStatus::kNoFloorInView;
  } else if (check.floor_share < options.min_floor_share) {
    check.status = PlaneStatus::kMoved;
  } else {
    check.status = PlaneStatus::kValid;
  }
  return check;
}

bool RayHitsFloorRegion(const Eigen::Vector3d& camera_vehicle,
                        const Eigen::Vector3d& ray_vehicle,
                        const PlaneCheckOptions& options) {
  if (!(ray_vehicle.z() < 0) || !(camera_vehicle.z() > 0)) return false;
  const double t = -camera_vehicle.z() / ray_vehicle.z();
  const Eigen::Vector3d hit = camera_vehicle + t * ray_vehicle;
  return hit.x() >= options.min_range_m && hit.x() <= options.max_range_m &&
         std::abs(hit.y()) <= options.half_width_m;
}

}  // namespace woc
