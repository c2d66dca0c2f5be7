#include "woc/runtime/geometry/footprint.h"

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

Eigen::Vector2d Footprint::Corner(int i) const {
  const Eigen::Vector2d along(std::cos(yaw_rad), std::sin(yaw_rad));
  const Eigen::Vector2d across(-along.y(), along.x());
  const double a = (i & 1) ? long_side_m / 2 : -long_side_m / 2;
  const double b = (i & 2) ? short_side_m / 2 : -short_side_m / 2;
  return center + a * along + b * across;
}

Footprint MinimumAreaFootprint(const cv::Point2f* points, size_t count) {
  if (count == 0) throw InputError("no points to fit a footprint to", {"", 0, "footprint"});
  for (size_t i = 0; i < count; ++i) {
    if (!std::isfinite(points[i].x) || !std::isfinite(points[i].y)) {
      throw InputError(ExpectedFound("finite floor-plane coordinates",
                                     NumberText(points[i].x) + ", " + NumberText(points[i].y)),
                       {"", 0, "footprint point " + std::to_string(i)});
    }
  }
  const cv::Mat view(static_cast<int>(count), 1, CV_32FC2, const_cast<cv::Point2f*>(points));
  const cv::RotatedRect rect = cv::minAreaRect(view);
  // OpenCV's angle and side conventions have changed between releases, so read the sides off
  // the corners instead of trusting rect.size and rect.angle.
  cv::Point2f corners[4];
  rect.points(corners);
  const Eigen::Vector2d first(corners[1].x - corners[0].x, corners[1].y - corners[0].y);
  const Eigen::Vector2d second(corners[2].x - corners[1].x, corners[2].y - corners[1].y);
  const bool first_longer = first.norm() >= second.norm();
  const Eigen::Vector2d along = first_longer ? first : second;
  Footprint footprint;
  footprint.center = Eigen::Vector2d(rect.center.x, rect.center.y);
  footprint.long_side_m = along.norm();
  footprint.short_side_m = first_longer ? second.norm() : first.norm();
  double yaw = footprint.long_side_m > 0 ? std::atan2(along.y(), along.x()) : 0;
  if (yaw <= -kPi / 2) yaw += kPi;
  if (yaw > kPi / 2) yaw -= kPi;
  footprint.yaw_rad = yaw;
  return footprint;
}

}  // namespace woc
