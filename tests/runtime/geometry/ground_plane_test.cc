#include "woc/runtime/geometry/ground_plane.h"

#include <cmath>
#include <gtest/gtest.h>
#include <random>

#include "error_message.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// Points of the plane n . p + d = 0 with Gaussian noise along the normal, plus a share of
// outliers spread through the volume in front of the camera.
std::vector<Eigen::Vector3f> NoisyPlane(const Eigen::Vector3d& normal,
                                        double offset,
                                        size_t inliers,
                                        size_t outliers,
                                        double sigma_m,
                                        uint64_t seed) {
  std::mt19937_64 random(seed);
  std::normal_distribution<double> noise(0, sigma_m);
  std::uniform_real_distribution<double> coordinate(-3, 3);
  std::uniform_real_distribution<double> depth(0.5, 6);
  const Eigen::Vector3d n = normal.normalized();
  // Two directions in the plane.
  const Eigen::Vector3d a = n.unitOrthogonal();
  const Eigen::Vector3d b = n.cross(a);
  std::vector<Eigen::Vector3f> points;
  for (size_t i = 0; i < inliers; ++i) {
    const Eigen::Vector3d p =
        -offset * n + coordinate(random) * a + coordinate(random) * b + noise(random) * n;
    points.push_back(p.cast<float>());
  }
  for (size_t i = 0; i < outliers; ++i) {
    points.emplace_back(coordinate(random), coordinate(random), depth(random));
  }
  std::shuffle(points.begin(), points.end(), random);
  return points;
}

TEST(GroundPlaneTest, RecoversAKnownPlaneUnderNoiseAndThirtyPercentOutliers) {
  // A floor 1.4 m below a camera pitched down: normal "up" in camera coordinates.
  const Eigen::Vector3d normal = Eigen::Vector3d(0, -0.94, 0.34).normalized();
  const double offset = 1.4;
  const auto points = NoisyPlane(normal, offset, 7000, 3000, 0.005, 7);
  PlaneFitOptions options;
  const PlaneFit fit = FitPlane(points, options);
  const double angle = std::acos(std::min(1.0, fit.plane.normal.dot(normal)));
  EXPECT_LT(angle, 0.2 * 3.14159265 / 180) << "normal off by " << angle << " rad";
  EXPECT_NEAR(fit.plane.offset_m, offset, 0.005);
  EXPECT_GT(fit.inlier_share, 0.65);
  EXPECT_LT(fit.inlier_share, 0.75);  // About 7000 inliers plus the few outliers near the plane.
  EXPECT_NEAR(fit.rms_m, 0.005, 0.002);
  EXPECT_EQ(fit.points, points.size());
  EXPECT_GE(fit.plane.offset_m, 0);  // Oriented towards the camera.

  // The same seed gives the same plane.
  const PlaneFit again = FitPlane(points, options);
  EXPECT_EQ(again.inliers, fit.inliers);
  EXPECT_EQ(again.plane.normal, fit.plane.normal);
}

TEST(GroundPlaneTest, RefusesTooFewPointsAndTooSmallInlierShare) {
  PlaneFitOptions options;
  EXPECT_THROW(FitPlane({Eigen::Vector3f(0, 0, 1), Eigen::Vector3f(1, 0, 1)}, options), InputError);
  // Only 20 % on a plane: below the default minimum share of 30 %.
  const auto points = NoisyPlane(Eigen::Vector3d(0, -1, 0), 1.0, 200, 800, 0.002, 3);
  try {
    FitPlane(points, options);
    ADD_FAILURE() << "no error for a 20 % plane";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("inlier share"), std::string::npos) << error.what();
  }
  options.min_inlier_share = 0.1;
  EXPECT_NO_THROW(FitPlane(points, options));
  options.iterations = 0;
  EXPECT_THROW(FitPlane(points, options), InputError);
  options.iterations = 10;
  options.inlier_threshold_m = -1;
  try {
    options.Check();
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_EQ(error.context().record, "inlier_threshold_m");
  }
}

// A wall explaining most points, a floor explaining 6 %, and scattered readings: the wall comes
// out first, then the floor with its share of all the points, and the scatter forms no plane.
TEST(GroundPlaneTest, FindPlanesTakesOutTheLargestPlaneThenTheNext) {
  const Eigen::Vector3d wall_normal(0, 0, -1), floor_normal = Eigen::Vector3d(0, -0.94, -0.34);
  std::vector<Eigen::Vector3f> points = NoisyPlane(wall_normal, 3.0, 6000, 0, 0.005, 11);
  const auto floor = NoisyPlane(floor_normal.normalized(), 1.4, 600, 3400, 0.005, 12);
  points.insert(points.end(), floor.begin(), floor.end());
  PlaneSearchOptions options;
  options.ransac.iterations = 5000;  // Uniform samples hit the floor rarely; many are needed.
  options.sample_window = 0;
  const std::vector<PlaneFit> planes = FindPlanes(points, options);
  ASSERT_EQ(planes.size(), 2u);
  EXPECT_GT(planes[0].plane.normal.dot(wall_normal), std::cos(0.5 * 3.14159265 / 180));
  EXPECT_NEAR(planes[0].plane.offset_m, 3.0, 0.01);
  EXPECT_GT(planes[1].plane.normal.dot(floor_normal.normalized()), std::cos(1 * 3.14159265 / 180));
  EXPECT_NEAR(planes[1].plane.offset_m, 1.4, 0.01);
  EXPECT_GE(planes[1].inliers, 570u);  // Most of the 600, a few scattered ones besides.
  EXPECT_LT(planes[1].inliers, 700u);
  EXPECT_NEAR(planes[1].inlier_share, static_cast<double>(planes[1].inliers) / 10000, 1e-12);

  options.max_planes = 1;
  EXPECT_EQ(FindPlanes(points, options).size(), 1u);
  options.min_plane_share = 0.7;  // Not even the wall.
  EXPECT_TRUE(FindPlanes(points, options).empty());
  options.min_plane_share = 0;
  EXPECT_EQ(testing::ErrorMessage([&] { options.Check(); }),
            "min_plane_share: expected a share in (0, 1], found 0");
  EXPECT_THROW(FindPlanes({Eigen::Vector3f(0, 0, 1)}, PlaneSearchOptions()), InputError);
}

TEST(GroundPlaneTest, StatusStringsRoundTripAndJudgeUsesTheThresholds) {
  for (const PlaneStatus status :
       {PlaneStatus::kValid, PlaneStatus::kMoved, PlaneStatus::kNoFloorInView}) {
    EXPECT_EQ(PlaneStatusFromString(ToString(status)), status);
  }
  try {
    PlaneStatusFromString("tilted");
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("valid, moved, no_floor_in_view"), std::string::npos);
  }
  PlaneCheckOptions options;
  EXPECT_EQ(JudgePlaneCheck(1000, 900, options).status, PlaneStatus::kValid);
  EXPECT_EQ(JudgePlaneCheck(1000, 100, options).status, PlaneStatus::kMoved);
  EXPECT_EQ(JudgePlaneCheck(50, 50, options).status, PlaneStatus::kNoFloorInView);
  EXPECT_DOUBLE_EQ(JudgePlaneCheck(1000, 400, options).floor_share, 0.4);
}

}  // namespace
}  // namespace woc
