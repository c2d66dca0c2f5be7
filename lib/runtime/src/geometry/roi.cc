#include "woc/runtime/geometry/roi.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <sstream>
#include <vector>

#include "woc/runtime/base/error.h"

namespace woc {

void RoiOptions::Check() const {
  if (!(near_plane_m > 0) || !std::isfinite(near_plane_m)) {
    throw InputError(ExpectedFound("a depth > 0 m", NumberText(near_plane_m)),
                     {"", 0, "near_plane_m"});
  }
  if (border_margin_px < 0) {
    throw InputError(ExpectedFound("a margin >= 0 pixels", std::to_string(border_margin_px)),
                     {"", 0, "border_margin_px"});
  }
}

namespace {

// Corners of a box in the vehicle frame; corners whose indices differ in one bit share an edge.
using BoxCorners = std::array<Eigen::Vector3d, 8>;

// The window of a box whose corners are given in the RGB camera frame.
Roi ProjectRgbCorners(const BoxCorners& corners,
                      const Calibration& calibration,
                      const RoiOptions& options) {
  bool any_behind = false;
  bool any_in_front = false;
  for (int i = 0; i < 8; ++i) {
    if (corners[i].z() < options.near_plane_m) {
      any_behind = true;
    } else {
      any_in_front = true;
    }
  }
  Roi roi;
  roi.behind_camera = any_behind;
  if (!any_in_front) return roi;

  // The corners in front, plus where each edge crosses the near plane.
  std::vector<Eigen::Vector3d> points;
  points.reserve(20);
  for (int i = 0; i < 8; ++i) {
    if (corners[i].z() >= options.near_plane_m) points.push_back(corners[i]);
  }
  if (any_behind) {
    for (int i = 0; i < 8; ++i) {
      for (int bit = 1; bit < 8; bit <<= 1) {
        const int j = i | bit;
        if (j == i) continue;
        const Eigen::Vector3d& a = corners[i];
        const Eigen::Vector3d& b = corners[j];
        const bool a_front = a.z() >= options.near_plane_m;
        const bool b_front = b.z() >= options.near_plane_m;
        if (a_front == b_front) continue;
        const double t = (options.near_plane_m - a.z()) / (b.z() - a.z());
        points.push_back(a + t * (b - a));
      }
    }
  }

  double min_u = std::numeric_limits<double>::infinity();
  double min_v = min_u;
  double max_u = -min_u;
  double max_v = -min_u;
  for (const Eigen::Vector3d& point : points) {
    const std::optional<Eigen::Vector2d> pixel = calibration.rgb.Project(point);
    if (!pixel) continue;
    min_u = std::min(min_u, pixel->x());
    max_u = std::max(max_u, pixel->x());
    min_v = std::min(min_v, pixel->y());
    max_v = std::max(max_v, pixel->y());
  }
  if (!(min_u <= max_u) || !(min_v <= max_v)) return roi;
  roi.unclipped = cv::Rect2d(min_u, min_v, max_u - min_u, max_v - min_v);

  // Pixel i covers [i - 0.5, i + 0.5): the window runs from the pixel of the smallest
  // coordinate to the pixel of the largest one. Clamp in double before converting to int.
  const int width = calibration.rgb.width;
  const int height = calibration.rgb.height;
  const double x0 = std::floor(std::clamp(min_u + 0.5, -1.0, static_cast<double>(width)));
  const double x1 = std::floor(std::clamp(max_u + 0.5, -1.0, static_cast<double>(width)));
  const double y0 = std::floor(std::clamp(min_v + 0.5, -1.0, static_cast<double>(height)));
  const double y1 = std::floor(std::clamp(max_v + 0.5, -1.0, static_cast<double>(height)));
  const cv::Rect whole(0, 0, width, height);
  const cv::Rect window(static_cast<int>(x0),
                        static_cast<int>(y0),
                        static_cast<int>(x1 - x0) + 1,
                        static_cast<int>(y1 - y0) + 1);
  roi.rect = window & whole;
  roi.visible = roi.rect.area() > 0;
  if (!roi.visible) {
    roi.rect = cv::Rect();
    return roi;
  }
  const int margin = options.border_margin_px;
  roi.at_border = roi.rect != window || roi.rect.x < margin || roi.rect.y < margin ||
                  roi.rect.x + roi.rect.width > width - margin ||
                  roi.rect.y + roi.rect.height > height - margin;
  return roi;
}

Roi ProjectCorners(const BoxCorners& corners_vehicle,
                   const Calibration& calibration,
                   const RoiOptions& options) {
  const RigidTransform rgb_from_vehicle =
      calibration.rgb_from_depth * calibration.vehicle_from_camera.Inverse();
  BoxCorners corners;
  for (int i = 0; i < 8; ++i) corners[i] = rgb_from_vehicle * corners_vehicle[i];
  return ProjectRgbCorners(corners, calibration, options);
}

}  // namespace

Roi ProjectDepthWindowToRgb(const DepthWindow& window,
                            const Calibration& calibration,
                            const RoiOptions& options) {
  if (window.pixels.empty() || !(window.near_m > 0) || !(window.far_m >= window.near_m)) {
    return Roi{};
  }
  // Pixel centres of the window's corners; corner i takes the right column when bit 0 is set,
  // the bottom row when bit 1 is, as BoxCorners expects with bit 2 for the far depth.
  std::vector<cv::Point2f> pixels;
  for (int i = 0; i < 4; ++i) {
    pixels.emplace_back(
        static_cast<float>(window.pixels.x + ((i & 1) ? window.pixels.width - 1 : 0)),
        static_cast<float>(window.pixels.y + ((i & 2) ? window.pixels.height - 1 : 0)));
  }
  std::vector<cv::Point2f> rays(4);
  const CameraIntrinsics& depth = calibration.depth;
  if (depth.distortion.IsZero()) {
    for (int i = 0; i < 4; ++i) {
      rays[i] = cv::Point2f(static_cast<float>((pixels[i].x - depth.cx) / depth.fx),
                            static_cast<float>((pixels[i].y - depth.cy) / depth.fy));
    }
  } else {
    cv::undistortPoints(pixels, rays, depth.CameraMatrix(), depth.DistortionCoefficients());
  }
  BoxCorners corners;
  for (int i = 0; i < 8; ++i) {
    const double d = (i & 4) ? window.far_m : window.near_m;
    const cv::Point2f& ray = rays[i & 3];
    corners[i] = calibration.rgb_from_depth * Eigen::Vector3d(ray.x * d, ray.y * d, d);
  }
  return ProjectRgbCorners(corners, calibration, options);
}

Roi ProjectBoxToRgb(const Box3d& box_vehicle,
                    const Calibration& calibration,
                    const RoiOptions& options) {
  BoxCorners corners;
  for (int i = 0; i < 8; ++i) corners[i] = box_vehicle.Corner(i);
  return ProjectCorners(corners, calibration, options);
}

Roi ProjectFootprintToRgb(const Footprint& footprint,
                          double min_z_m,
                          double max_z_m,
                          const Calibration& calibration,
                          const RoiOptions& options) {
  BoxCorners corners;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector2d floor = footprint.Corner(i & 3);
    corners[i] = Eigen::Vector3d(floor.x(), floor.y(), (i & 4) ? max_z_m : min_z_m);
  }
  return ProjectCorners(corners, calibration, options);
}

}  // namespace woc
