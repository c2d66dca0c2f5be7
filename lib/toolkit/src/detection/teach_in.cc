#include "woc/toolkit/detection/teach_in.h"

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
}

std::string TeachInSummary::BriefReport() const {
  std::ostringstream out;
  out << std::fixed << std::setprecision(3);
  out << "teach-in: " << frames << " frame(s), " << fit.points << " points, " << fit.inliers
      << " inliers (share " << fit.inlier_share << ", rms " << fit.rms_m * 1000 << " mm)\n";
  out << "plane (camera frame): normal [" << fit.plane.normal.x() << ", " << fit.plane.normal.y()
      << ", " << fit.plane.normal.z() << "], offset " << fit.plane.offset_m << " m\n";
  out << "camera " << camera_height_m << " m above the floor, pitched down " << std::setprecision(2)
      << pitch_down_deg << " deg; written to " << calibration_file << "\n";
  return out.str();
}

nlohmann::json TeachInSummary::ToJson() const {
  return {{"calibration_file", Utf8ForJson(calibration_file)},
          {"frames", frames},
          {"points", fit.points},
          {"inliers", fit.inliers},
          {"inlier_share", fit.inlier_share},
          {"rms_m", fit.rms_m},
          {"plane",
           {{"normal", {fit.plane.normal.x(), fit.plane.normal.y(), fit.plane.normal.z()}},
            {"offset_m", fit.plane.offset_m}}},
          {"vehicle_from_camera", vehicle_from_camera.ToJson()},
          {"camera_height_m", camera_height_m},
          {"pitch_down_deg", pitch_down_deg},
          {"seconds", seconds}};
}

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
  try {
    summary.fit = FitPlane(points, options.ransac);
  } catch (const InputError& error) {
    throw InputError("teach-in failed: " + error.reason(), {folder.string()});
  }
  if (summary.fit.inliers < static_cast<size_t>(options.min_inliers)) {
    ThrowTooFewInliers(folder,
                       options.min_inliers,
                       std::to_string(summary.fit.inliers) + " of " +
                           std::to_string(summary.fit.points) + " depth readings");
  }
  summary.fit.plane.frames = summary.frames;
  summary.vehicle_from_camera = VehicleFromCameraForPlane(summary.fit.plane);
  summary.camera_height_m = summary.fit.plane.offset_m;
  // The optical axis in the vehicle frame is the third column of the rotation.
  const Eigen::Vector3d axis = summary.vehicle_from_camera.rotation.col(2);
  summary.pitch_down_deg = std::asin(std::clamp(-axis.z(), -1.0, 1.0)) * 180 / kPi;

  if (cancel) cancel->ThrowIfCancelled("calibration.json is unchanged");
  calibration.ground_plane = summary.fit.plane;
  calibration.vehicle_from_camera = summary.vehicle_from_camera;
  summary.calibration_file = recording.calibration_path().string();
  SaveCalibration(calibration, recording.calibration_path());
  summary.seconds = elapsed.Seconds();
  return summary;
}

}  // namespace woc
