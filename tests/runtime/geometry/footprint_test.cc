// The minimum-area rectangle on known shapes and against a brute-force search.
#include "woc/runtime/geometry/footprint.h"

#include <cmath>
#include <gtest/gtest.h>
#include <limits>
#include <random>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The corners and a grid of inner points of a length x width rectangle turned by yaw.
std::vector<cv::Point2f> FilledRectangle(
    double cx, double cy, double length, double width, double yaw) {
  std::vector<cv::Point2f> points;
  const double c = std::cos(yaw), s = std::sin(yaw);
  for (int i = 0; i <= 10; ++i) {
    for (int j = 0; j <= 10; ++j) {
      const double a = (i / 10.0 - 0.5) * length, b = (j / 10.0 - 0.5) * width;
      points.emplace_back(cx + c * a - s * b, cy + s * a + c * b);
    }
  }
  return points;
}

// The smallest area over rectangles with a side along the line through two of the points: the
// minimum-area rectangle has a side on a hull edge, and every hull edge joins two points.
double BruteForceArea(const std::vector<cv::Point2f>& points) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < points.size(); ++i) {
    for (size_t j = i + 1; j < points.size(); ++j) {
      const double angle = std::atan2(points[j].y - points[i].y, points[j].x - points[i].x);
      const double c = std::cos(angle), s = std::sin(angle);
      double low_a = 1e9, high_a = -1e9, low_b = 1e9, high_b = -1e9;
      for (const cv::Point2f& p : points) {
        const double a = c * p.x + s * p.y, b = -s * p.x + c * p.y;
        low_a = std::min(low_a, a);
        high_a = std::max(high_a, a);
        low_b = std::min(low_b, b);
        high_b = std::max(high_b, b);
      }
      best = std::min(best, (high_a - low_a) * (high_b - low_b));
    }
  }
  return best;
}

TEST(FootprintTest, TurnedRectangleGivesItsSidesYawAndCentre) {
  for (int degrees = -90; degrees <= 90; degrees += 15) {
    SCOPED_TRACE("yaw " + std::to_string(degrees));
    const double yaw = degrees * kPi / 180;
    const Footprint f = MinimumAreaFootprint(FilledRectangle(3.0, -1.0, 1.2, 0.8, yaw));
    EXPECT_NEAR(f.long_side_m, 1.2, 1e-5);
    EXPECT_NEAR(f.short_side_m, 0.8, 1e-5);
    EXPECT_NEAR(f.center.x(), 3.0, 1e-5);
    EXPECT_NEAR(f.center.y(), -1.0, 1e-5);
    EXPECT_GT(f.yaw_rad, -kPi / 2);
    EXPECT_LE(f.yaw_rad, kPi / 2);
    EXPECT_NEAR(std::remainder(f.yaw_rad - yaw, kPi), 0, 1e-5);
  }
}

TEST(FootprintTest, CornersAreTheRectanglesCornersWithSidesByBit) {
  Footprint f;
  f.center = Eigen::Vector2d(1, 2);
  f.long_side_m = 2;
  f.short_side_m = 1;
  f.yaw_rad = kPi / 2;  // Long side along vehicle y.
  EXPECT_NEAR((f.Corner(0) - Eigen::Vector2d(1.5, 1)).norm(), 0, 1e-12);
  EXPECT_NEAR((f.Corner(1) - Eigen::Vector2d(1.5, 3)).norm(), 0, 1e-12);
  EXPECT_NEAR((f.Corner(2) - Eigen::Vector2d(0.5, 1)).norm(), 0, 1e-12);
  EXPECT_NEAR((f.Corner(3) - Eigen::Vector2d(0.5, 3)).norm(), 0, 1e-12);
}

TEST(FootprintTest, DegenerateSetsGiveEmptySides) {
  const Footprint point = MinimumAreaFootprint({cv::Point2f(2, 3)});
  EXPECT_EQ(point.long_side_m, 0);
  EXPECT_EQ(point.short_side_m, 0);
  EXPECT_NEAR((point.center - Eigen::Vector2d(2, 3)).norm(), 0, 1e-6);
  const Footprint line =
      MinimumAreaFootprint({cv::Point2f(0, 0), cv::Point2f(1, 1), cv::Point2f(2, 2)});
  EXPECT_NEAR(line.long_side_m, 2 * std::sqrt(2.0), 1e-5);
  EXPECT_NEAR(line.short_side_m, 0, 1e-5);
  EXPECT_NEAR(line.yaw_rad, kPi / 4, 1e-5);
}

TEST(FootprintTest, MatchesABruteForceSearchOnRandomSets) {
  std::mt19937 random(5);
  std::normal_distribution<float> spread(0, 0.4f);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<cv::Point2f> points(3 + trial % 30);
    for (cv::Point2f& p : points) p = cv::Point2f(3 + spread(random), 2 * spread(random));
    const Footprint f = MinimumAreaFootprint(points);
    EXPECT_NEAR(f.long_side_m * f.short_side_m, BruteForceArea(points), 1e-5) << trial;
    for (const cv::Point2f& p : points) {  // Every point inside.
      const Eigen::Vector2d d = Eigen::Vector2d(p.x, p.y) - f.center;
      const Eigen::Vector2d along(std::cos(f.yaw_rad), std::sin(f.yaw_rad));
      EXPECT_LE(std::abs(d.dot(along)), f.long_side_m / 2 + 1e-5) << trial;
      EXPECT_LE(std::abs(d.x() * -along.y() + d.y() * along.x()), f.short_side_m / 2 + 1e-5);
    }
  }
}

TEST(FootprintTest, RefusesEmptyAndNonFiniteInput) {
  try {
    MinimumAreaFootprint(std::vector<cv::Point2f>{});
    FAIL() << "no throw";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("no points"), std::string::npos) << error.what();
  }
  const std::vector<cv::Point2f> bad = {{0, 0}, {std::nanf(""), 1}};
  try {
    MinimumAreaFootprint(bad);
    FAIL() << "no throw";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("footprint point 1"), std::string::npos)
        << error.what();
  }
}

}  // namespace
}  // namespace woc
