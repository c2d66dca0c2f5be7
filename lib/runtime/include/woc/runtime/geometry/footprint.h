// Footprints: where an obstacle stands on the floor, as the smallest rectangle at any yaw that
// holds its readings. An axis-aligned box overstates a turned object (a 1.2 x 0.8 m pallet at
// 45 deg spans 1.41 m in x and y); the oriented rectangle does not.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

namespace woc {

// A rectangle on the floor plane (vehicle x, y), metres.
struct Footprint {
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  double long_side_m = 0;   // Side along the yaw direction; long_side_m >= short_side_m.
  double short_side_m = 0;  // Side across it.
  double yaw_rad = 0;       // Direction of the long side from vehicle x towards y, in
                            // (-pi/2, pi/2] (a rectangle turned by pi is the same one).

  // Corner i (0..3): +long_side_m / 2 along the yaw when bit 0 of i is set, else -; +short_side_m
  // / 2 across it when bit 1 is set, else -. Corners differing in one bit share a side.
  Eigen::Vector2d Corner(int i) const;
};

// The minimum-area rectangle holding every point (vehicle x, y in metres): rotating calipers
// over the convex hull (cv::minAreaRect). One point gives a rectangle of size 0, collinear points
// one of width 0. Throws InputError when `points` is empty or holds a non-finite coordinate.
Footprint MinimumAreaFootprint(const cv::Point2f* points, size_t count);
inline Footprint MinimumAreaFootprint(const std::vector<cv::Point2f>& points) {
  return MinimumAreaFootprint(points.data(), points.size());
}

}  // namespace woc
