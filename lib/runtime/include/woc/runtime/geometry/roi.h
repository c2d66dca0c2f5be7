// Regions of interest: where an obstacle's 3-D box (axis-aligned, or standing on its footprint)
// appears in the RGB image.
#pragma once

#include <opencv2/core.hpp>

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/geometry/footprint.h"

namespace woc {

struct Roi {
  cv::Rect rect;               // Bounding window clipped to the image; empty when not visible.
  cv::Rect2d unclipped;        // Bounding window before clipping (may reach outside the image).
  bool visible = false;        // Some of the box is in front of the camera and inside the image.
  bool at_border = false;      // The window was clipped or touches the image border.
  bool behind_camera = false;  // Part of the box lies behind the RGB camera's near plane.
};

struct RoiOptions {
  double near_plane_m = 0.05;  // Box edges are cut at this depth in front of the RGB camera.
  int border_margin_px = 1;    // A window within this many pixels of the edge is at the border.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// Projects the eight corners of `box_vehicle` (vehicle frame) into the RGB image: vehicle ->
// depth camera (inverse of vehicle_from_camera) -> RGB camera (rgb_from_depth) -> pixels with the
// RGB intrinsics, distortion included. When part of the box is behind the camera its edges are cut
// at the near plane first, so the window still covers the visible part (it then usually reaches
// the border). The window is the smallest pixel rectangle holding every projected point.
Roi ProjectBoxToRgb(const Box3d& box_vehicle,
                    const Calibration& calibration,
                    const RoiOptions& options = {});

// The same for a box standing on `footprint` (vehicle frame) from min_z_m to max_z_m: its eight
// corners are the footprint's corners at both heights, so a turned obstacle's window is not
// widened by the empty corners of its axis-aligned box.
Roi ProjectFootprintToRgb(const Footprint& footprint,
                          double min_z_m,
                          double max_z_m,
                          const Calibration& calibration,
                          const RoiOptions& options = {});

}  // namespace woc
