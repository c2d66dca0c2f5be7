// The teach-in (`woc calibrate`): fit the floor on frames of empty floor and store it, with the
// vehicle frame it defines, in the recording's calibration.json.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/geometry/ground_plane.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

struct TeachInOptions {
  int frames = 10;           // Frames used, from first_frame on (fewer when the recording ends).
  int first_frame = 0;       // Index of the first frame of empty floor.
  int pixel_stride = 4;      // Use every n-th depth pixel in both directions.
  double max_depth_m = 6.0;  // Readings farther away are left out (their noise is large).
  int min_inliers = 1000;    // Fewer inliers: the plane is not trusted and nothing is written.
  PlaneFitOptions ransac;    // Inlier threshold, iterations, minimum inlier share, seed.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

struct TeachInSummary {
  std::string calibration_file;        // The file written.
  int frames = 0;                      // Frames read.
  PlaneFit fit;                        // Plane (camera frame), points, inliers, share, rms.
  RigidTransform vehicle_from_camera;  // The vehicle frame the plane defines.
  double camera_height_m = 0;          // Height of the depth camera above the floor.
  double pitch_down_deg = 0;           // Angle of the optical axis below the horizontal.
  double seconds = 0;

  // Three lines for the console: frames and points, inlier share and rms, plane and height.
  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// Reads the recording, fits the plane to the readings of the chosen frames, and rewrites its
// calibration.json atomically with ground_plane and vehicle_from_camera set (the other values
// kept; keys woc does not know are dropped).
// Throws what Recording::Open and ReadDepth throw, and InputError when the recording has no
// frame at first_frame, no valid depth, or the fit fails (inlier share too low, or fewer than
// min_inliers inliers: the message gives the numbers). On every error, and when cancelled
// (CancelledError), calibration.json is left as it was.
TeachInSummary TeachIn(const std::filesystem::path& recording,
                       const TeachInOptions& options,
                       ProgressReporter* progress = nullptr,
                       const CancellationToken* cancel = nullptr);

}  // namespace woc
