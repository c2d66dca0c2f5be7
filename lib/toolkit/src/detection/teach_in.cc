#include "woc/toolkit/detection/teach_in.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/detection/recording.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A plane through a handful of points fits them all and says nothing about the floor.
[[noreturn]] void ThrowTooFewInliers(const std::filesystem::path& folder,
                                     int min_inliers,
                                     const std::string& found) {
  throw InputError(
      "too few points to trust a floor plane, calibration.json is unchanged (use a "
      "smaller --pixel-stride or more --frames): " +
          ExpectedFound("at least " + std::to_string(min_inliers) + " inliers", found),
      {folder.string()});
}

constexpr double kDegPerRad = 180 / kPi;
// Planes whose normals are this close are one family (floor and desk top, floor and its step).
constexpr double kParallelDeg = 10;

std::string Fixed(double value, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << value;
  return out.str();
}

FloorCandidate MakeCandidate(const PlaneFit& fit) {
  FloorCandidate candidate;
  candidate.fit = fit;
  const PlaneAttitude attitude = AttitudeOf(fit.plane);
  candidate.height_m = attitude.height_m;
  candidate.pitch_deg = attitude.pitch_deg;
  candidate.roll_deg = attitude.roll_deg;
  return candidate;
}

// The first of the per-plane rules a candidate breaks, or "" (max_step_m is judged later).
std::string GeometryRejection(const FloorCandidate& c, const TeachInOptions& options) {
  if (c.pitch_deg < options.min_pitch_deg) {
    return "the camera would look " + Fixed(-c.pitch_deg, 1) + " deg down onto it (min_pitch_deg " +
           NumberText(options.min_pitch_deg) + "): a wall or surface facing the camera";
  }
  if (c.pitch_deg > options.max_pitch_deg) {
    return "the camera would look " + Fixed(c.pitch_deg, 1) + " deg up from it (max_pitch_deg " +
           NumberText(options.max_pitch_deg) + ")";
  }
  // Roll means little for a plane facing the camera, so pitch is judged first.
  if (std::abs(c.roll_deg) > options.max_roll_deg) {
    return "its normal leans " + Fixed(std::abs(c.roll_deg), 1) + " deg sideways (max_roll_deg " +
           NumberText(options.max_roll_deg) +
           "): " + (std::abs(c.roll_deg) > 90 ? "above the camera, a ceiling" : "a side wall");
  }
  if (c.height_m < options.min_height_m || c.height_m > options.max_height_m) {
    return "the camera would be " + Fixed(c.height_m, 2) + " m above it (outside min_height_m " +
           NumberText(options.min_height_m) + " to max_height_m " +
           NumberText(options.max_height_m) + ")";
  }
  return "";
}

// Judges every plane; a passing plane well above a lower, parallel passing one is a desk top.
void JudgeCandidates(std::vector<FloorCandidate>& candidates, const TeachInOptions& options) {
  for (FloorCandidate& c : candidates) c.rejection = GeometryRejection(c, options);
  std::vector<std::string> step(candidates.size());
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (!candidates[i].rejection.empty()) continue;
    for (size_t j = 0; j < candidates.size(); ++j) {
      const FloorCandidate& lower = candidates[j];
      if (j == i || !lower.rejection.empty()) continue;
      const double cosine = candidates[i].fit.plane.normal.dot(lower.fit.plane.normal);
      const double rise = lower.height_m - candidates[i].height_m;
      if (cosine >= std::cos(kParallelDeg / kDegPerRad) && rise > options.max_step_m &&
          step[i].empty()) {
        step[i] = "it lies " + Fixed(rise, 2) + " m above a parallel plane (" + lower.Describe() +
                  "; max_step_m " + NumberText(options.max_step_m) + "): a desk top or shelf";
      }
    }
  }
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (!step[i].empty()) candidates[i].rejection = step[i];
  }
}

// The readings of frames [first, end) as camera-frame points, in scan order.
std::vector<Eigen::Vector3f> ReadPoints(const Recording& recording,
                                        size_t first,
                                        size_t end,
                                        const TeachInOptions& options,
                                        ProgressReporter* progress,
                                        const CancellationToken* cancel) {
  const Calibration& calibration = recording.calibration();
  const cv::Mat rays = calibration.depth.UndistortedRays();
  const double metres_per_unit = 1.0 / calibration.depth_scale_per_m;
  std::vector<Eigen::Vector3f> points;
  if (progress) progress->Start("teach-in frames", end - first);
  for (size_t i = first; i < end; ++i) {
    if (cancel) cancel->ThrowIfCancelled("calibration.json is unchanged");
    const cv::Mat depth = recording.ReadDepth(i);
    for (int v = 0; v < depth.rows; v += options.pixel_stride) {
      const uint16_t* row = depth.ptr<uint16_t>(v);
      for (int u = 0; u < depth.cols; u += options.pixel_stride) {
        if (row[u] == 0) continue;
        const double z = row[u] * metres_per_unit;
        if (z > options.max_depth_m) continue;
        const cv::Vec2f ray = rays.at<cv::Vec2f>(v, u);
        points.emplace_back(
            static_cast<float>(ray[0] * z), static_cast<float>(ray[1] * z), static_cast<float>(z));
      }
    }
    if (progress) progress->Advance();
  }
  if (progress) progress->Finish();
  return points;
}

// Nothing passed: the message names the largest plane and why it is not the floor.
[[noreturn]] void ThrowNoFloor(const std::filesystem::path& folder,
                               const std::vector<FloorCandidate>& candidates,
                               const TeachInOptions& options) {
  std::string found;
  if (candidates.empty()) {
    found = "no plane explaining " + NumberText(options.ransac.min_inlier_share) +
            " of the points (is the floor in view? a lower --min-inlier-share finds smaller "
            "planes)";
  } else {
    found = std::to_string(candidates.size()) + " plane(s), none a floor; the largest (" +
            candidates.front().Describe() + ") is not, as " + candidates.front().rejection;
  }
  throw InputError(
      "teach-in found no floor, calibration.json is unchanged: " +
          ExpectedFound("a plane below the camera at a plausible height and pitch", found),
      {folder.string()});
}

}  // namespace

void TeachInOptions::Check() const {
  RequireOption(frames >= 1, "frames", "at least 1", frames);
  RequireOption(first_frame >= 0, "first_frame", "an index >= 0", first_frame);
  RequireOption(pixel_stride >= 1, "pixel_stride", "at least 1", pixel_stride);
  RequireOption(
      max_depth_m > 0 && std::isfinite(max_depth_m), "max_depth_m", "a depth > 0 m", max_depth_m);
  RequireOption(
      min_inliers >= 3, "min_inliers", "at least 3 (a plane needs 3 points)", min_inliers);
  ransac.Check();
  RequireOption(ransac.min_inlier_share > 0,
                "min_inlier_share",
                "a share in (0, 1] (0 would take planes of any size)",
                ransac.min_inlier_share);
  RequireOption(max_planes >= 1 && max_planes <= 100, "max_planes", "1 to 100", max_planes);
  RequireOption(min_height_m > 0 && std::isfinite(min_height_m),
                "min_height_m",
                "a height > 0 m",
                min_height_m);
  RequireOption(max_height_m > min_height_m && std::isfinite(max_height_m),
                "max_height_m",
                "a height above min_height_m",
                max_height_m);
  RequireOption(min_pitch_deg >= -90 && min_pitch_deg < 90,
                "min_pitch_deg",
                "an angle in [-90, 90) degrees",
                min_pitch_deg);
  RequireOption(max_pitch_deg > min_pitch_deg && max_pitch_deg <= 90,
                "max_pitch_deg",
                "an angle above min_pitch_deg, at most 90 degrees",
                max_pitch_deg);
  RequireOption(max_roll_deg >= 0 && max_roll_deg <= 180,
                "max_roll_deg",
                "an angle in [0, 180] degrees",
                max_roll_deg);
  RequireOption(
      max_step_m > 0 && std::isfinite(max_step_m), "max_step_m", "a height > 0 m", max_step_m);
}

std::string FloorCandidate::Describe() const {
  return "share " + Fixed(fit.inlier_share, 3) + ", height " + Fixed(height_m, 2) + " m, pitch " +
         Fixed(pitch_deg, 1) + " deg, roll " + Fixed(roll_deg, 1) + " deg";
}

nlohmann::json FloorCandidate::ToJson() const {
  return {{"inliers", fit.inliers},
          {"inlier_share", fit.inlier_share},
          {"rms_m", fit.rms_m},
          {"normal", {fit.plane.normal.x(), fit.plane.normal.y(), fit.plane.normal.z()}},
          {"offset_m", fit.plane.offset_m},
          {"height_m", height_m},
          {"pitch_deg", pitch_deg},
          {"roll_deg", roll_deg},
          {"floor", rejection.empty()},
          {"rejection", Utf8ForJson(rejection)}};
}

std::string TeachInSummary::BriefReport() const {
  std::ostringstream out;
  out << std::fixed << std::setprecision(3);
  out << "teach-in: " << frames << " frame(s), " << fit.points << " points, " << fit.inliers
      << " inliers (share " << fit.inlier_share << ", rms " << fit.rms_m * 1000 << " mm) on the "
      << "floor, " << candidates.size() << " plane(s) found\n";
  if (floor_candidate >= 0) {
    out << "floor: plane " << floor_candidate + 1 << " ("
        << candidates[static_cast<size_t>(floor_candidate)].Describe()
        << "), the largest that lies below the camera at a plausible height and pitch\n";
  }
  for (size_t i = 0; i < candidates.size(); ++i) {
    if (static_cast<int>(i) == floor_candidate) continue;
    out << "runner-up: plane " << i + 1 << " (" << candidates[i].Describe() << "): "
        << (candidates[i].rejection.empty() ? "passes, but explains fewer points"
                                            : "rejected, " + candidates[i].rejection)
        << "\n";
    break;
  }
  out << "plane (camera frame): normal [" << fit.plane.normal.x() << ", " << fit.plane.normal.y()
      << ", " << fit.plane.normal.z() << "], offset " << fit.plane.offset_m << " m\n";
  out << "camera " << camera_height_m << " m above the floor, pitched down " << std::setprecision(2)
      << pitch_down_deg << " deg; vehicle frame " << (had_vehicle_frame ? "replaced" : "written")
      << " in " << calibration_file << " (" << std::setprecision(3) << seconds << " s)\n";
  return out.str();
}

nlohmann::json TeachInSummary::ToJson() const {
  nlohmann::json planes = nlohmann::json::array();
  for (const FloorCandidate& candidate : candidates) planes.push_back(candidate.ToJson());
  return {{"calibration_file", Utf8ForJson(calibration_file)},
          {"frames", frames},
          {"points", fit.points},
          {"inliers", fit.inliers},
          {"inlier_share", fit.inlier_share},
          {"rms_m", fit.rms_m},
          {"plane",
           {{"normal", {fit.plane.normal.x(), fit.plane.normal.y(), fit.plane.normal.z()}},
            {"offset_m", fit.plane.offset_m}}},
          {"candidates", planes},
          {"floor_candidate", floor_candidate},
          {"had_vehicle_frame", had_vehicle_frame},
          {"vehicle_from_camera", vehicle_from_camera.ToJson()},
          {"camera_height_m", camera_height_m},
          {"pitch_down_deg", pitch_down_deg},
          {"seconds", seconds}};
}

namespace {

// The planes of the points judged, and the floor among them (or the refusal).
void FindFloor(const std::filesystem::path& folder,
               const std::vector<Eigen::Vector3f>& points,
               int image_width,
               const TeachInOptions& options,
               TeachInSummary& summary) {
  PlaneSearchOptions search;
  search.ransac = options.ransac;
  search.max_planes = options.max_planes;
  search.min_plane_share = options.ransac.min_inlier_share;
  // About 30 rows of the sampled grid: samples span some 120 pixels at the default stride.
  search.sample_window = 30 * ((image_width + options.pixel_stride - 1) / options.pixel_stride);
  for (const PlaneFit& fit : FindPlanes(points, search)) {
    summary.candidates.push_back(MakeCandidate(fit));
  }
  JudgeCandidates(summary.candidates, options);
  for (size_t i = 0; i < summary.candidates.size(); ++i) {
    if (summary.candidates[i].rejection.empty()) {
      summary.floor_candidate = static_cast<int>(i);  // Sorted by share: the first is largest.
      break;
    }
  }
  if (summary.floor_candidate < 0) ThrowNoFloor(folder, summary.candidates, options);
  summary.fit = summary.candidates[static_cast<size_t>(summary.floor_candidate)].fit;
  if (summary.fit.inliers < static_cast<size_t>(options.min_inliers)) {
    ThrowTooFewInliers(folder,
                       options.min_inliers,
                       std::to_string(summary.fit.inliers) + " of " +
                           std::to_string(summary.fit.points) + " depth readings");
  }
}

}  // namespace

TeachInSummary TeachIn(const std::filesystem::path& folder,
                       const TeachInOptions& options,
                       ProgressReporter* progress,
                       const CancellationToken* cancel) {
  options.Check();
  const internal::Stopwatch elapsed;
  const Recording recording = Recording::Open(folder);
  const size_t first = static_cast<size_t>(options.first_frame);
  if (first >= recording.size()) {
    throw InputError(ExpectedFound("a first frame below the recording's " +
                                       std::to_string(recording.size()) + " frames",
                                   std::to_string(first)),
                     {folder.string(), 0, "first_frame"});
  }
  const size_t end = std::min(recording.size(), first + static_cast<size_t>(options.frames));
  Calibration calibration = recording.calibration();
  const std::vector<Eigen::Vector3f> points =
      ReadPoints(recording, first, end, options, progress, cancel);
  if (points.empty()) {
    throw InputError(
        ExpectedFound("valid depth readings within " + NumberText(options.max_depth_m) + " m",
                      "none"),
        {folder.string()});
  }
  if (points.size() < static_cast<size_t>(options.min_inliers)) {
    ThrowTooFewInliers(
        folder, options.min_inliers, std::to_string(points.size()) + " depth readings in all");
  }

  TeachInSummary summary;
  summary.frames = static_cast<int>(end - first);
  summary.had_vehicle_frame = calibration.has_vehicle_frame;
  FindFloor(folder, points, calibration.depth.width, options, summary);
  summary.fit.plane.frames = summary.frames;
  summary.vehicle_from_camera = VehicleFromCameraForPlane(summary.fit.plane);
  summary.camera_height_m = summary.fit.plane.offset_m;
  // The optical axis in the vehicle frame is the third column of the rotation.
  const Eigen::Vector3d axis = summary.vehicle_from_camera.rotation.col(2);
  summary.pitch_down_deg = std::asin(std::clamp(-axis.z(), -1.0, 1.0)) * 180 / kPi;

  if (cancel) cancel->ThrowIfCancelled("calibration.json is unchanged");
  calibration.ground_plane = summary.fit.plane;
  calibration.vehicle_from_camera = summary.vehicle_from_camera;
  calibration.has_vehicle_frame = true;
  summary.calibration_file = recording.calibration_path().string();
  SaveCalibration(calibration, recording.calibration_path());
  summary.seconds = elapsed.Seconds();
  return summary;
}

}  // namespace woc
