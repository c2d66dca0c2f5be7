// Segmentation on generated depth frames (floor and boxes ray-cast by the synthetic scene
// renderer) and on one real Kinect frame.
#include "woc/runtime/perception/depth_segmentation.h"

#include <algorithm>
#include <cmath>
#include <gtest/gtest.h>
#include <iostream>
#include <limits>
#include <map>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>
#include <tuple>

#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/geometry/roi.h"
#include "woc/runtime/perception/size_filter.h"
#include "woc/synthetic/synthetic_scene.h"

namespace woc {
namespace {

constexpr double kPi = 3.14159265358979323846;

SceneBox Box(double x, double y, double length, double width, double height, double yaw = 0) {
  SceneBox box;
  box.center_xy_m = Eigen::Vector2d(x, y);
  box.size_m = Eigen::Vector3d(length, width, height);
  box.yaw_rad = yaw;
  return box;
}

DepthNoiseModel NoNoise() {
  DepthNoiseModel noise;
  noise.sigma_per_m2 = 0;
  return noise;
}

// Area of the intersection of two boxes' floor-plane rectangles.
double FootprintOverlap(const Box3d& a, const Box3d& b) {
  const double dx = std::min(a.max.x(), b.max.x()) - std::max(a.min.x(), b.min.x());
  const double dy = std::min(a.max.y(), b.max.y()) - std::max(a.min.y(), b.min.y());
  return dx > 0 && dy > 0 ? dx * dy : 0;
}

Box3d Expanded(Box3d box, double margin) {
  box.min -= Eigen::Vector3d::Constant(margin);
  box.max += Eigen::Vector3d::Constant(margin);
  return box;
}

// The segmentation written the plain, slow way from the segmenter's kept readings: floor-plane
// cells in a map, the noise cells dropped, every pair of cells whose centres are closer than the
// radius joined, each cluster's extent, readings, voxels and nearest reading counted directly,
// its footprint fitted to all its readings.
std::vector<Cluster> ReferenceClusters(const std::vector<Eigen::Vector3f>& points,
                                       const SegmentationOptions& options) {
  const int n = 2 * static_cast<int>(std::ceil(options.max_range_m / options.voxel_size_m));
  const int z_bins = static_cast<int>(std::ceil(options.max_height_m / options.voxel_size_m)) + 1;
  const float voxel = static_cast<float>(options.voxel_size_m);
  const float half = static_cast<float>(n / 2) * voxel;
  const auto cell_of = [&](float coordinate) {
    return std::min(static_cast<int>((coordinate + half) * (1.0f / voxel)), n - 1);
  };
  std::map<std::pair<int, int>, std::vector<Eigen::Vector3f>> readings_of_cell;
  for (const Eigen::Vector3f& p : points)
    readings_of_cell[{cell_of(p.x()), cell_of(p.y())}].push_back(p);
  std::vector<std::pair<int, int>> cells;
  for (const auto& [cell, readings] : readings_of_cell) {
    if (readings.size() >= static_cast<size_t>(options.min_cell_readings)) cells.push_back(cell);
  }
  std::vector<size_t> group(cells.size());
  std::iota(group.begin(), group.end(), 0);
  const auto root = [&](size_t i) {
    while (group[i] != i) i = group[i];
    return i;
  };
  const float radius2 = static_cast<float>(options.cluster_radius_m * options.cluster_radius_m);
  const auto centre = [&](int i) { return (static_cast<float>(i) + 0.5f) * voxel - half; };
  for (size_t i = 0; i < cells.size(); ++i) {
    for (size_t j = i + 1; j < cells.size(); ++j) {
      const float dx = centre(cells[i].first) - centre(cells[j].first);
      const float dy = centre(cells[i].second) - centre(cells[j].second);
      if (dx * dx + dy * dy < radius2) group[root(i)] = root(j);
    }
  }
  std::map<size_t, std::vector<size_t>> cells_of_group;
  for (size_t i = 0; i < cells.size(); ++i) cells_of_group[root(i)].push_back(i);
  std::vector<Cluster> clusters;
  for (const auto& [group_root, members] : cells_of_group) {
    Cluster cluster;
    cluster.box.min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    cluster.box.max = -cluster.box.min;
    std::set<std::tuple<int, int, int>> voxels;
    float nearest2 = std::numeric_limits<float>::infinity();
    std::vector<cv::Point2f> floor_points;
    for (const size_t member : members) {
      for (const Eigen::Vector3f& p : readings_of_cell[cells[member]]) {
        floor_points.emplace_back(p.x(), p.y());
        cluster.box.min = cluster.box.min.cwiseMin(p.cast<double>());
        cluster.box.max = cluster.box.max.cwiseMax(p.cast<double>());
        const int bin = std::min(static_cast<int>(p.z() * (1.0f / voxel)), z_bins - 1);
        voxels.emplace(cells[member].first, cells[member].second, bin);
        nearest2 = std::min(nearest2, p.x() * p.x() + p.y() * p.y());
        ++cluster.raw_point_count;
      }
    }
    cluster.point_count = voxels.size();
    if (cluster.point_count < static_cast<size_t>(options.min_cluster_points)) continue;
    cluster.distance_m = std::sqrt(static_cast<double>(nearest2));
    cluster.footprint = MinimumAreaFootprint(floor_points);
    cluster.width_m = cluster.footprint.long_side_m;
    cluster.height_m = cluster.box.max.z();
    clusters.push_back(cluster);
  }
  return clusters;
}

// How much larger a footprint fitted to cell outlines may be than one fitted to the readings
// themselves (a cell is 5 cm).
constexpr double kOutlineSlackM = 0.02;

// Expects the segmenter's clusters to be the reference's, exactly but for the footprint (in any
// order of equal distance).
void ExpectSameClusters(std::vector<Cluster> found, std::vector<Cluster> expected) {
  const auto order = [](const Cluster& a, const Cluster& b) {
    return std::tie(a.distance_m, a.raw_point_count) < std::tie(b.distance_m, b.raw_point_count);
  };
  EXPECT_TRUE(std::is_sorted(found.begin(), found.end(), [](const Cluster& a, const Cluster& b) {
    return a.distance_m < b.distance_m;
  })) << "nearest first";
  std::sort(found.begin(), found.end(), order);
  std::sort(expected.begin(), expected.end(), order);
  ASSERT_EQ(found.size(), expected.size());
  for (size_t c = 0; c < found.size(); ++c) {
    EXPECT_EQ(found[c].point_count, expected[c].point_count) << "cluster " << c;
    EXPECT_EQ(found[c].raw_point_count, expected[c].raw_point_count) << "cluster " << c;
    EXPECT_EQ(found[c].distance_m, expected[c].distance_m) << "cluster " << c;
    // The segmenter fits its footprint to outlines of cells, the reference to every reading:
    // the outlines hold the readings and stick out by a fraction of a cell, so the area is at
    // least the reference's and not much more. (Sides and yaw are not compared: an irregular
    // cluster can have two rectangles of nearly the same area at different yaws.)
    const Footprint& f = found[c].footprint;
    const Footprint& e = expected[c].footprint;
    EXPECT_EQ(found[c].width_m, f.long_side_m) << "cluster " << c;
    const double area = f.long_side_m * f.short_side_m;
    EXPECT_GE(area, e.long_side_m * e.short_side_m * (1 - 1e-4)) << "cluster " << c;
    EXPECT_LE(area, (e.long_side_m + kOutlineSlackM) * (e.short_side_m + kOutlineSlackM))
        << "cluster " << c;
    EXPECT_EQ(found[c].height_m, expected[c].height_m) << "cluster " << c;
    EXPECT_EQ(found[c].box.min, expected[c].box.min) << "cluster " << c;
    EXPECT_EQ(found[c].box.max, expected[c].box.max) << "cluster " << c;
  }
}

TEST(DepthSegmentationTest, MatchesAPlainReferenceFrameAfterFrame) {
  // One segmenter for all frames, so a buffer left dirty by one frame shows in the next.
  const CrowdedScene first = MakeCrowdedScene(1);
  SegmentationOptions options;
  options.min_cluster_points = 6;
  DepthSegmenter segmenter(first.calibration, options);
  size_t clusters = 0;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    CrowdedScene crowded = MakeCrowdedScene(seed);
    DepthNoiseModel noise;
    noise.sigma_per_m2 = 0.0016;
    noise.seed = seed;
    const cv::Mat depth = RenderScene(crowded.scene, first.calibration, noise).depth;
    const SegmentationResult result = segmenter.Segment(depth);
    SCOPED_TRACE("scene " + std::to_string(seed));
    ExpectSameClusters(result.clusters,
                       ReferenceClusters(segmenter.ObstaclePoints(depth), options));
    clusters += result.clusters.size();
  }
  EXPECT_GE(clusters, 4 * 9u) << "the scenes hold about ten objects each";
}

TEST(DepthSegmentationTest, SeparatesObjectsPointSixApartAndJoinsPartsPointThreeApart) {
  const Calibration calibration = MakeTruckCalibration(1.2, 15);
  DepthSegmenter segmenter(calibration);
  {
    // Two people side by side at 3 m whose footprints are 0.6 m apart.
    SyntheticScene scene;
    scene.AddObject("human", Box(3.0, 0.55, 0.3, 0.5, 1.8));
    scene.AddObject("human", Box(3.0, -0.55, 0.3, 0.5, 1.8));
    const SegmentationResult result = segmenter.Segment(RenderScene(scene, calibration).depth);
    ASSERT_EQ(result.clusters.size(), 2u);
    EXPECT_LT(result.clusters[0].box.Center().y() * result.clusters[1].box.Center().y(), 0)
        << "one cluster on either side";
    const double gap = std::max(result.clusters[0].box.min.y(), result.clusters[1].box.min.y()) -
                       std::min(result.clusters[0].box.max.y(), result.clusters[1].box.max.y());
    EXPECT_NEAR(gap, 0.6, 0.03);
  }
  {
    // Two parts of one object 0.3 m apart (e.g. the two stacks of a pallet) join.
    SyntheticScene scene;
    const int object = scene.AddObject("pallet", Box(3.0, 0.45, 0.8, 0.3, 0.7));
    SceneBox part = Box(3.0, -0.15, 0.8, 0.3, 0.7);
    part.object = object;
    scene.boxes.push_back(part);
    const SegmentationResult result = segmenter.Segment(RenderScene(scene, calibration).depth);
    ASSERT_EQ(result.clusters.size(), 1u);
    EXPECT_NEAR(result.clusters[0].width_m, 0.9, 0.05);
  }
}

// A 1.2 x 0.8 m pallet with goods on it as wide as the pallet (so that its top shows the whole
// footprint), turned by `yaw` about its centre at (x, y).
SyntheticScene TurnedPallet(double x, double y, double yaw) {
  SyntheticScene scene;
  const int object = scene.AddObject("pallet", Box(x, y, 1.2, 0.8, 0.14, yaw));
  SceneBox goods = Box(x, y, 1.2, 0.8, 0.45, yaw);
  goods.base_z_m = 0.14;
  goods.object = object;
  scene.boxes.push_back(goods);
  return scene;
}

TEST(DepthSegmentationTest, TurnedPalletsAreSizedByTheirFootprintAtAnyYaw) {
  const Calibration calibration = MakeTruckCalibration(1.2, 15);
  DepthSegmenter segmenter(calibration);
  const SizeTable table = SizeTable::PaperTable();
  // Without noise the footprint is the pallet's within a fraction of a cell. Kinect-like noise
  // (sigma 1 cm at 2.5 m, along the rays) spreads the readings themselves beyond the edges, and
  // the footprint holds them, as the axis-aligned box did.
  struct Case {
    double x_m, sigma_per_m2, tolerance_m;
  };
  for (const Case& c : {Case{2.5, 0, 0.06}, Case{4.0, 0, 0.06}, Case{2.5, 0.0016, 0.07}}) {
    const double x = c.x_m;
    for (int degrees = 0; degrees <= 90; degrees += 15) {
      SCOPED_TRACE("pallet at " + std::to_string(x) + " m, noise " +
                   std::to_string(c.sigma_per_m2) + ", yaw " + std::to_string(degrees));
      const double yaw = degrees * kPi / 180;
      DepthNoiseModel noise;
      noise.sigma_per_m2 = c.sigma_per_m2;
      noise.seed = static_cast<uint64_t>(degrees + 1);
      const SegmentationResult result =
          segmenter.Segment(RenderScene(TurnedPallet(x, 0.3, yaw), calibration, noise).depth);
      ASSERT_EQ(result.clusters.size(), 1u);
      const Cluster& cluster = result.clusters[0];
      const Footprint& footprint = cluster.footprint;
      // The axis-aligned box of the same readings spans up to 1.45 m.
      std::cout << "    " << x << " m, noise " << c.sigma_per_m2 << ", yaw " << degrees
                << " deg: " << footprint.long_side_m << " x " << footprint.short_side_m << " m\n";
      EXPECT_NEAR(footprint.long_side_m, 1.2, c.tolerance_m);
      EXPECT_NEAR(footprint.short_side_m, 0.8, c.tolerance_m);
      EXPECT_EQ(cluster.width_m, footprint.long_side_m);
      // The long side's direction is the pallet's yaw, up to a half turn.
      EXPECT_NEAR(std::remainder(footprint.yaw_rad - yaw, kPi) * 180 / kPi, 0, 3);
      EXPECT_NEAR((footprint.center - Eigen::Vector2d(x, 0.3)).norm(), 0, 0.05);
      if (c.sigma_per_m2 > 0) continue;  // 1.2 m + noise may pass Table 1's 1.25 m.
      const std::vector<std::string> classes =
          table.CandidateClasses(cluster.width_m, cluster.height_m);
      EXPECT_NE(std::find(classes.begin(), classes.end(), "pallet"), classes.end());
    }
  }
}

TEST(DepthSegmentationTest, EmptyFloorGivesNoClusterAndAValidPlane) {
  const Calibration calibration = MakeTruckCalibration(1.2, 15);
  DepthNoiseModel noise;
  noise.sigma_per_m2 = 0.003;  // Twice a Kinect's: 7.5 cm at 5 m, still no floor cluster.
  const RenderedFrame frame = RenderScene(SyntheticScene{}, calibration, noise);
  DepthSegmenter segmenter(calibration);
  const SegmentationResult result = segmenter.Segment(frame.depth);
  EXPECT_TRUE(result.clusters.empty()) << result.clusters.size() << " clusters";
  EXPECT_GT(result.stats.valid_readings, 100000u);
  EXPECT_EQ(result.plane_check.status, PlaneStatus::kValid);
  EXPECT_GT(result.plane_check.floor_share, 0.95);
}

TEST(DepthSegmentationTest, PlaneCheckWarnsWhenTheSensorHasMoved) {
  // Calibrated at 15 degrees, but the camera now points 8 degrees lower.
  const Calibration calibration = MakeTruckCalibration(1.2, 15);
  const RenderedFrame frame =
      RenderScene(SyntheticScene{}, MakeTruckCalibration(1.2, 23), NoNoise());
  DepthSegmenter segmenter(calibration);
  const SegmentationResult result = segmenter.Segment(frame.depth);
  EXPECT_EQ(result.plane_check.status, PlaneStatus::kMoved)
      << "floor share " << result.plane_check.floor_share;
  // Looking at the sky: no floor readings at all.
  SyntheticScene no_floor;
  no_floor.floor = false;
  const SegmentationResult empty =
      segmenter.Segment(RenderScene(no_floor, calibration, NoNoise()).depth);
  EXPECT_EQ(empty.plane_check.status, PlaneStatus::kNoFloorInView);
}

TEST(DepthSegmentationTest, CrowdedNoisySceneFindsEveryVisibleObjectAndNothingFromTheFloor) {
  const CrowdedScene crowded = MakeCrowdedScene(3);
  ASSERT_EQ(crowded.calibration.depth.fx, 335);
  ASSERT_EQ(crowded.scene.objects.size(), 10u);
  DepthNoiseModel noise;
  noise.sigma_per_m2 = 0.0016;  // Kinect-like: 4 cm at 5 m (Khoshelham and Elberink 2012).
  noise.seed = 5;
  const RenderedFrame frame = RenderScene(crowded.scene, crowded.calibration, noise);
  DepthSegmenter segmenter(crowded.calibration);
  const SegmentationResult result = segmenter.Segment(frame.depth);
  EXPECT_EQ(result.plane_check.status, PlaneStatus::kValid);

  // An object counts as visible with at least 150 depth pixels above the floor threshold.
  const size_t objects = crowded.scene.objects.size();
  std::vector<int> visible_pixels(objects, 0);
  for (int v = 0; v < frame.object.rows; ++v) {
    for (int u = 0; u < frame.object.cols; ++u) {
      const int id = frame.object.at<int32_t>(v, u);
      if (id >= 0) ++visible_pixels[static_cast<size_t>(id)];
    }
  }
  // Each cluster belongs to the object its footprint overlaps most.
  std::vector<int> clusters_of(objects, 0);
  std::vector<const Cluster*> cluster_of(objects, nullptr);
  for (const Cluster& cluster : result.clusters) {
    int best = -1;
    double best_overlap = 0;
    for (size_t o = 0; o < objects; ++o) {
      const double overlap =
          FootprintOverlap(Expanded(cluster.box, 0.01),
                           Expanded(crowded.scene.ObjectBounds(static_cast<int>(o)), 0.15));
      if (overlap > best_overlap) {
        best_overlap = overlap;
        best = static_cast<int>(o);
      }
    }
    ASSERT_GE(best, 0) << "a cluster from the floor or nowhere at (" << cluster.box.Center().x()
                       << ", " << cluster.box.Center().y() << ")";
    ++clusters_of[static_cast<size_t>(best)];
    cluster_of[static_cast<size_t>(best)] = &cluster;
  }
  size_t visible = 0, found = 0;
  double center_error_sum = 0, height_error_sum = 0;
  size_t height_samples = 0;
  for (size_t o = 0; o < objects; ++o) {
    if (visible_pixels[o] < 150) continue;
    ++visible;
    EXPECT_EQ(clusters_of[o], 1) << crowded.scene.objects[o].class_name << " " << o << " ("
                                 << visible_pixels[o] << " pixels)";
    if (clusters_of[o] != 1) continue;
    ++found;
    const Box3d truth = crowded.scene.ObjectBounds(static_cast<int>(o));
    const Cluster& cluster = *cluster_of[o];
    // The box of the seen surface lies inside the true box, up to noise.
    const Box3d loose = Expanded(truth, 0.15);
    EXPECT_TRUE((cluster.box.min.array() >= loose.min.array()).all() &&
                (cluster.box.max.array() <= loose.max.array()).all())
        << "object " << o;
    center_error_sum += (cluster.box.Center() - truth.Center()).head<2>().norm();
    // Heights are comparable where the top is in view (the image's top edge cuts tall ones).
    if (ProjectBoxToRgb(truth, crowded.calibration).rect.y > 0) {
      height_error_sum += std::abs(cluster.height_m - truth.max.z());
      EXPECT_NEAR(cluster.height_m, truth.max.z(), 0.12) << "object " << o;
      ++height_samples;
    }
  }
  EXPECT_GE(visible, 9u) << "the scene should show (almost) all of its objects";
  EXPECT_EQ(found, visible);
  // The two people 0.6 m apart are two obstacles.
  EXPECT_EQ(clusters_of[0], 1);
  EXPECT_EQ(clusters_of[1], 1);
  const double recall = static_cast<double>(found) / static_cast<double>(visible);
  const double mean_center_error = found > 0 ? center_error_sum / found : 0;
  const double mean_height_error = height_samples > 0 ? height_error_sum / height_samples : 0;
  std::cout << "crowded scene: " << found << "/" << visible << " visible objects found (recall "
            << recall << "), " << result.clusters.size() << " clusters; mean floor-plane "
            << "centre error " << mean_center_error << " m (seen surface vs whole box), mean "
            << "height error " << mean_height_error << " m over " << height_samples << "\n";
  ::testing::Test::RecordProperty("recall", std::to_string(recall));
  ::testing::Test::RecordProperty("mean_center_error_m", std::to_string(mean_center_error));
  ::testing::Test::RecordProperty("mean_height_error_m", std::to_string(mean_height_error));
  // Only the visible part is seen, so centres are off by up to half the depth of an object.
  EXPECT_LT(mean_center_error, 0.5);
  EXPECT_LT(mean_height_error, 0.08);
}

TEST(DepthSegmentationTest, SceneSegmentationPartsAPersonFromTheWallBehindIt) {
  const Calibration calibration = MakeTruckCalibration(1.2, 15);
  // A person 0.1 m in front of a wall: one cluster on the floor at r_c = 0.5 m, two surfaces
  // in the depth image (the wall shows above the person's head, so it stays one).
  SyntheticScene scene;
  const int person = scene.AddObject("human", Box(3.5, 0.2, 0.3, 0.5, 1.5));
  scene.AddObject("wall", Box(3.8, 0, 0.1, 3.0, 2.5));
  const RenderedFrame frame = RenderScene(scene, calibration);
  EXPECT_EQ(DepthSegmenter(calibration).Segment(frame.depth).clusters.size(), 1u);

  DepthSegmenter segmenter(calibration, SceneSegmentation());
  const SegmentationResult result = segmenter.Segment(frame.depth);
  ASSERT_EQ(result.clusters.size(), 2u);
  const Cluster& nearest = result.clusters[0];
  EXPECT_NEAR(nearest.width_m, 0.5, 0.05);
  EXPECT_NEAR(nearest.height_m, 1.5, 0.05);
  // Its depth window is the window of the pixels that see the person.
  cv::Rect seen;
  for (int v = 0; v < frame.object.rows; ++v) {
    for (int u = 0; u < frame.object.cols; ++u) {
      if (frame.object.at<int32_t>(v, u) == person) seen |= cv::Rect(u, v, 1, 1);
    }
  }
  const cv::Rect& window = nearest.depth_window.pixels;
  EXPECT_NEAR(window.x, seen.x, 1);
  EXPECT_NEAR(window.width, seen.width, 2);
  EXPECT_NEAR(window.y, seen.y, 1);
  // The lowest 5 cm are floor.
  EXPECT_LT(window.y + window.height, seen.y + seen.height);
  EXPECT_GT(window.y + window.height, seen.y + seen.height - 15);
  EXPECT_GT(nearest.depth_window.near_m, 3.0);
  EXPECT_LT(nearest.depth_window.far_m, 4.0);
}

TEST(DepthSegmentationTest, SceneSegmentationKeepsTheObjectsOfTheCrowdedSceneWhole) {
  const CrowdedScene crowded = MakeCrowdedScene(3);
  DepthNoiseModel noise;
  noise.sigma_per_m2 = 0.0016;
  noise.seed = 5;
  const RenderedFrame frame = RenderScene(crowded.scene, crowded.calibration, noise);
  const SegmentationResult paper = DepthSegmenter(crowded.calibration).Segment(frame.depth);
  const SegmentationResult scene =
      DepthSegmenter(crowded.calibration, SceneSegmentation()).Segment(frame.depth);
  // Every paper cluster large enough to classify (>= 100 voxels) has a scene cluster with most
  // of its voxels: one object, not a spray of pieces.
  size_t checked = 0;
  for (const Cluster& whole : paper.clusters) {
    if (whole.point_count < 100) continue;
    ++checked;
    size_t largest = 0;
    for (const Cluster& part : scene.clusters) {
      const Eigen::Vector3d size = part.box.Size();
      if (FootprintOverlap(part.box, Expanded(whole.box, 0.01)) > 0.5 * size.x() * size.y()) {
        largest = std::max(largest, part.point_count);
      }
    }
    EXPECT_GT(largest, whole.point_count * 6 / 10) << "the cluster at " << whole.distance_m << " m";
  }
  EXPECT_GE(checked, 8u);
}

TEST(DepthSegmentationTest, SceneSegmentationOptionsAreChecked) {
  SegmentationOptions options = SceneSegmentation();
  EXPECT_NO_THROW(options.Check());
  options.link_image_neighbours = false;
  EXPECT_THROW(options.Check(), InputError) << "radius 0 needs image links";
  options = SceneSegmentation();
  options.min_image_links = 0;
  EXPECT_THROW(options.Check(), InputError);
  options = SceneSegmentation();
  options.max_depth_step_m = 0;
  EXPECT_THROW(options.Check(), InputError);
}

TEST(DepthSegmentationTest, RangeAndMinimumSizeDropObjects) {
  const Calibration calibration = MakeTruckCalibration(1.2, 10);
  SyntheticScene scene;
  scene.AddObject("human", Box(3.0, 0.0, 0.3, 0.5, 1.7));
  scene.AddObject("pallet", Box(6.0, -1.5, 1.0, 1.0, 1.0));  // Beyond r_m = 5 m.
  scene.AddObject("box", Box(2.5, 1.0, 0.06, 0.06, 0.12));   // A few voxels only.
  const cv::Mat depth = RenderScene(scene, calibration, NoNoise()).depth;
  SegmentationOptions options;
  options.min_cluster_points = 10;
  DepthSegmenter segmenter(calibration, options);
  SegmentationResult result = segmenter.Segment(depth);
  ASSERT_EQ(result.clusters.size(), 1u);
  EXPECT_NEAR(result.clusters[0].distance_m, 2.85, 0.03);
  EXPECT_NEAR(result.clusters[0].height_m, 1.7, 0.03);
  EXPECT_GE(result.stats.small_clusters, 1u);
  options.max_range_m = 7;
  options.min_cluster_points = 1;
  DepthSegmenter wide(calibration, options);
  const auto wide_result = wide.Segment(depth);
  EXPECT_EQ(wide_result.clusters.size(), 3u);
}

TEST(DepthSegmentationTest, RefusesWrongDepthImagesAndOptions) {
  const Calibration calibration = MakeTruckCalibration();
  DepthSegmenter segmenter(calibration);
  try {
    segmenter.Segment(cv::Mat::zeros(480, 640, CV_8UC1));
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("16-bit"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("8-bit"), std::string::npos) << error.what();
  }
  try {
    segmenter.Segment(cv::Mat::zeros(240, 320, CV_16UC1));
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("640x480"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("320x240"), std::string::npos) << error.what();
  }
  SegmentationOptions options;
  options.cluster_radius_m = 0;
  EXPECT_THROW(DepthSegmenter(calibration, options), InputError);
  options = {};
  options.voxel_size_m = 0.001;  // 5000 cells either side: too many.
  EXPECT_THROW(DepthSegmenter(calibration, options), InputError);
}

// The real Kinect frame: an office desk, no floor necessarily in view and no labels. We give the
// segmenter the pose of a hand-held camera 1.2 m above a floor, level, and check that its
// clusters are exactly those the frame's readings hold (the plain reference above, on real sensor
// noise: holes and ragged edges) and that every reading is a real one (no cluster from depth 0).
TEST(DepthSegmentationTest, RealKinectFrameGivesTheClustersItsReadingsHold) {
  const auto realdata = testing::RealDataDir();
  if (!realdata) GTEST_SKIP() << testing::RealDataMissingMessage();
  const auto folder = *realdata / "rgbd" / "tum-office";
  const cv::Mat depth = cv::imread((folder / "depth.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth.type(), CV_16UC1);
  Calibration calibration;
  CameraIntrinsics camera{
      535.4, 539.2, 320.1, 247.6, 640, 480, {}};  // TUM freiburg3 (undistorted).
  calibration.depth = camera;
  calibration.rgb = camera;
  calibration.depth_scale_per_m = 5000;
  calibration.vehicle_from_camera.rotation << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  calibration.vehicle_from_camera.translation = Eigen::Vector3d(0, 0, 1.2);
  DepthSegmenter segmenter(calibration);
  const SegmentationResult result = segmenter.Segment(depth);
  const size_t zero_pixels = static_cast<size_t>(cv::countNonZero(depth == 0));
  EXPECT_EQ(result.stats.valid_readings, depth.total() - zero_pixels);
  EXPECT_GT(zero_pixels, 0u) << "the frame has holes to test against";
  // The clusters are exactly those the frame's readings hold, counted the plain way.
  ExpectSameClusters(result.clusters,
                     ReferenceClusters(segmenter.ObstaclePoints(depth), segmenter.options()));
  // Every kept point comes from a valid reading: recount them from the valid pixels only.
  size_t kept = 0;
  for (const auto& point : segmenter.ObstaclePoints(depth)) {
    EXPECT_TRUE(point.allFinite());
    ++kept;
  }
  EXPECT_EQ(kept, result.stats.kept_points);
  size_t clustered = 0;
  for (const Cluster& cluster : result.clusters) {
    clustered += cluster.raw_point_count;
    EXPECT_GT(cluster.distance_m, 0.3) << "no cluster at the camera (depth 0 would be there)";
    EXPECT_LE(cluster.distance_m, 5.0);
    EXPECT_GE(cluster.point_count, 10u);
  }
  EXPECT_LE(clustered, result.stats.kept_points);
}

}  // namespace
}  // namespace woc
