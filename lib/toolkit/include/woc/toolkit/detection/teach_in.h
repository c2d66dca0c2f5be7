// The teach-in (`woc calibrate`): find the floor in a few frames of an ordinary scene (walls,
// furniture, people; no empty frame needed) and store it, with the vehicle frame it defines, in
// the recording's calibration.json, which may hold intrinsics only.
//
// The floor is told apart from the other planes by geometry alone. Planes are taken out one after
// another (FindPlanes); each is judged in the camera frame, where its normal points towards the
// camera: the camera's height above it, the pitch of the optical axis (its angle above the plane,
// negative looking down) and the roll (how far the normal leans sideways from the image's up
// direction) must be plausible for a camera on a truck or in a hand, which rules out walls
// (normal nearly along the optical axis or sideways) and the ceiling (above the camera). A plane
// that passes but lies more than max_step_m above another passing, parallel plane is a desk top
// or shelf. Of the planes left, the one with the largest share of the points is the floor.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/geometry/ground_plane.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

struct TeachInOptions {
  int frames = 10;           // Frames used, from first_frame on (fewer when the recording ends).
  int first_frame = 0;       // Index of the first frame the floor is taken from.
  int pixel_stride = 4;      // Use every n-th depth pixel in both directions.
  double max_depth_m = 6.0;  // Readings farther away are left out (their noise is large).
  int min_inliers = 1000;    // Fewer inliers: the plane is not trusted and nothing is written.
  // Inlier threshold, iterations per plane, seed; min_inlier_share is the smallest share of all
  // points a plane must explain to be searched for and taken as the floor (a real scene shows
  // little floor: 5 % is common).
  PlaneFitOptions ransac{.min_inlier_share = 0.03};
  int max_planes = 8;  // Planes taken out of the points, at most (walls, desks, floor, ...).
  // Camera height above the floor: a hand-held camera is rarely below 0.3 m and a truck's is
  // mounted below 2.5 m; a desk top seen from 1.5 m is 0.75 m down, so height alone cannot
  // rule it out (max_step_m does).
  double min_height_m = 0.3;
  double max_height_m = 2.5;
  // Pitch of the optical axis above the floor, degrees (negative: looking down). A truck camera
  // looks 5-30 degrees down, a hand-held one up to 60 down or slightly up; a wall straight ahead
  // reads as -90.
  double min_pitch_deg = -60;
  double max_pitch_deg = 30;
  double max_roll_deg = 30;  // Sideways lean of the floor normal; a side wall reads as 90.
  // A passing plane this far above another passing one (normals within 10 degrees) is a desk
  // top or shelf, not the floor; steps and ramps of the floor itself stay below it.
  double max_step_m = 0.15;

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// One plane the teach-in found, and why it is or is not the floor.
struct FloorCandidate {
  PlaneFit fit;           // Plane (camera frame, normal towards the camera), inliers, share.
  double height_m = 0;    // The camera's height above the plane.
  double pitch_deg = 0;   // The optical axis's angle above the plane (negative: down).
  double roll_deg = 0;    // The normal's sideways lean from the image's up direction.
  std::string rejection;  // Why it is not the floor; empty when it passes.

  // "share 0.123, height 1.50 m, pitch -17.7 deg, roll 0.3 deg".
  std::string Describe() const;
  nlohmann::json ToJson() const;
};

struct TeachInSummary {
  std::string calibration_file;            // The file written.
  int frames = 0;                          // Frames read.
  PlaneFit fit;                            // Plane (camera frame), points, inliers, share, rms.
  std::vector<FloorCandidate> candidates;  // Every plane found, by decreasing share.
  int floor_candidate = -1;                // Index of the floor in candidates.
  bool had_vehicle_frame = false;          // calibration.json had a vehicle frame (replaced).
  RigidTransform vehicle_from_camera;      // The vehicle frame the plane defines.
  double camera_height_m = 0;              // Height of the depth camera above the floor.
  double pitch_down_deg = 0;               // Angle of the optical axis below the horizontal.
  double seconds = 0;

  // For the console: frames and points, the plane taken and why, the runner-up and why not,
  // inlier share and rms, the plane, height and pitch, the file written.
  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// Reads the recording, finds the floor among the planes of the chosen frames' readings (pooled
// in the camera frame: the camera should not move much over them; `woc detect` carries the
// plane by the poses from the recording's first frame), and rewrites its
// calibration.json atomically with ground_plane and vehicle_from_camera set (the other values
// kept; keys woc does not know are dropped). A vehicle_from_camera already there is replaced by
// the one the floor defines, as it always was: the floor is measured, the old frame was a guess.
// Throws what Recording::Open and ReadDepth throw, and InputError when the recording has no
// frame at first_frame, no valid depth, no plane passes as the floor (the message names the
// largest plane found and why it is not the floor), or the floor has fewer than min_inliers
// inliers (the message gives the numbers). On every error, and when cancelled
// (CancelledError), calibration.json is left as it was.
TeachInSummary TeachIn(const std::filesystem::path& recording,
                       const TeachInOptions& options,
                       ProgressReporter* progress = nullptr,
                       const CancellationToken* cancel = nullptr);

}  // namespace woc
