// Regions of interest: where an obstacle appears in the RGB image, either from its own depth
// pixels (the tight window the pipeline uses) or from the corners of its 3-D box (the paper's
// window: it covers more than the object, by the box's depth and where the box reaches past the
// image).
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
  // The pipeline's window: the obstacle's own depth pixels (ProjectDepthWindowToRgb) when true,
  // the corners of its 3-D box (ProjectBoxToRgb, the paper's) when false.
  bool from_depth_pixels = false;

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// Where an obstacle's own readings lie in the depth image: the window of their pixels and the
// nearest and farthest of their depths (along the depth camera's optical axis).
struct DepthWindow {
  cv::Rect pixels;    // Depth-image pixels, every reading inside; empty when there are none.
  double near_m = 0;  // Smallest depth of a reading, metres.
  double far_m = 0;   // Largest depth of a reading, metres.
};

// The RGB window of the readings in `window`: its four corners (pixel edges, distortion of the
// depth image removed) at the near and the far depth, moved into the RGB camera (rgb_from_depth)
// and projected. For a registered rig (rgb_from_depth the identity, equal intrinsics) that is
// the depth window itself; otherwise it also covers the parallax between the two cameras over
// the readings' depth range. Does not depend on the vehicle frame.
Roi ProjectDepthWindowToRgb(const DepthWindow& window,
                            const Calibration& calibration,
                            const RoiOptions& options = {});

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
