// The phases of DepthSegmenter::Segment one by one, on hand-placed readings (the whole
// segmentation on rendered frames is in depth_segmentation_test.cc).
#include "perception/depth_segmentation_phases.h"

#include <algorithm>
#include <cmath>
#include <gtest/gtest.h>
#include <numeric>
#include <random>

namespace woc::segmentation {
namespace {

SegmentationOptions SmallGrid() {
  SegmentationOptions options;
  options.max_range_m = 1.0;
  options.max_height_m = 7.0;  // 71 height bins: two words per cell.
  options.voxel_size_m = 0.1;
  return options;
}

// The grid index of the cell holding floor-plane point (x, y), by its centre's position.
uint32_t CellAt(const CellGrid& grid, float x, float y) {
  for (uint32_t index = 0; index < grid.cells.size(); ++index) {
    if (std::abs(grid.CentreX(index) - x) < grid.voxel / 2 &&
        std::abs(grid.CentreY(index) - y) < grid.voxel / 2) {
      return index;
    }
  }
  ADD_FAILURE() << "no cell at (" << x << ", " << y << ")";
  return 0;
}

bool IsEmpty(const CellGrid& grid) {
  return grid.occupied.empty() &&
         std::all_of(
             grid.cells.begin(), grid.cells.end(), [](const Cell& c) { return c.count == 0; }) &&
         std::all_of(grid.bins.begin(), grid.bins.end(), [](uint64_t word) { return word == 0; });
}

TEST(CellGridTest, AddPutsEachReadingInItsCellWithExtentDistanceAndHeightBins) {
  CellGrid grid(SmallGrid());
  ASSERT_EQ(grid.cells_per_side, 20);
  ASSERT_EQ(grid.words_per_cell, 2);
  grid.Add(0.42f, -0.33f, 0.5f, 0, 0, 1.0f);
  grid.Add(0.48f, -0.31f, 6.55f, 0, 0, 1.0f);  // Same cell, a bin in the second word.
  grid.Add(0.44f, -0.38f, 0.52f, 0, 0, 1.0f);  // Same cell and height bin as the first.
  grid.Add(-0.05f, 0.05f, 1.0f, 0, 0, 1.0f);   // Another cell.
  ASSERT_EQ(grid.occupied.size(), 2u);
  const uint32_t first = CellAt(grid, 0.45f, -0.35f);
  EXPECT_EQ(grid.occupied[0], first) << "cells in the order of their first reading";
  EXPECT_EQ(grid.occupied[1], CellAt(grid, -0.05f, 0.05f));
  const Cell& cell = grid.cells[first];
  EXPECT_EQ(cell.count, 3u);
  EXPECT_FLOAT_EQ(cell.min_x, 0.42f);
  EXPECT_FLOAT_EQ(cell.max_x, 0.48f);
  EXPECT_FLOAT_EQ(cell.min_y, -0.38f);
  EXPECT_FLOAT_EQ(cell.max_y, -0.31f);
  EXPECT_FLOAT_EQ(cell.min_z, 0.5f);
  EXPECT_FLOAT_EQ(cell.max_z, 6.55f);
  EXPECT_FLOAT_EQ(cell.min_distance2, 0.42f * 0.42f + 0.33f * 0.33f);
  EXPECT_EQ(grid.Voxels(first), 2u) << "two distinct height bins";
  EXPECT_EQ(grid.Voxels(grid.occupied[1]), 1u);
}

TEST(CellGridTest, ReadingsAtTheEdgeOfRangeAndHeightStayInTheGrid) {
  CellGrid grid(SmallGrid());
  grid.Add(1.0f, 1.0f, 7.0f, 0, 0, 1.0f);  // The far corner at the top: clamped into the last cell.
  ASSERT_EQ(grid.occupied.size(), 1u);
  EXPECT_EQ(grid.occupied[0], grid.cells.size() - 1);
  EXPECT_EQ(grid.Voxels(grid.occupied[0]), 1u);
  grid.Add(-1.0f, -1.0f, 0.06f, 0, 0, 1.0f);
  EXPECT_EQ(grid.occupied[1], 0u);
}

TEST(DropNoiseCellsTest, EmptiesAndForgetsCellsWithTooFewReadingsKeepingTheOrderOfTheRest) {
  CellGrid grid(SmallGrid());
  const float xs[] = {-0.55f, -0.25f, 0.05f, 0.35f, 0.65f};
  const int readings[] = {5, 1, 4, 6, 2};
  for (int c = 0; c < 5; ++c) {
    for (int r = 0; r < readings[c]; ++r) grid.Add(xs[c], 0.05f, 0.1f + 0.1f * r, 0, 0, 1.0f);
  }
  const std::vector<uint32_t> before = grid.occupied;
  EXPECT_EQ(DropNoiseCells(grid, 4), 2u);
  EXPECT_EQ(grid.occupied, (std::vector<uint32_t>{before[0], before[2], before[3]}));
  for (const int dropped : {1, 4}) {
    EXPECT_EQ(grid.cells[before[dropped]].count, 0u);
    EXPECT_EQ(grid.Voxels(before[dropped]), 0u);
  }
  EXPECT_EQ(grid.cells[before[2]].count, 4u);
  EXPECT_EQ(DropNoiseCells(grid, 1), 0u);
}

// Labels by brute force: union of every pair of cells closer than the radius, then numbered in
// the order of each group's first cell.
std::vector<int> BruteForceLabels(const CellGrid& grid, double radius_m) {
  const size_t n = grid.occupied.size();
  std::vector<size_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  const auto root = [&](size_t i) {
    while (parent[i] != i) i = parent[i];
    return i;
  };
  const float radius2 = static_cast<float>(radius_m * radius_m);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      const float dx = grid.CentreX(grid.occupied[i]) - grid.CentreX(grid.occupied[j]);
      const float dy = grid.CentreY(grid.occupied[i]) - grid.CentreY(grid.occupied[j]);
      if (dx * dx + dy * dy < radius2) parent[root(i)] = root(j);
    }
  }
  std::vector<int> label_of_root(n, -1), labels(n);
  int next = 0;
  for (size_t i = 0; i < n; ++i) {
    int& label = label_of_root[root(i)];
    if (label < 0) label = next++;
    labels[i] = label;
  }
  return labels;
}

TEST(LabelClustersTest, JoinsChainsOfCellsCloserThanTheRadiusAndSeparatesTheRest) {
  CellGrid grid(SmallGrid());
  // A chain 0.2 m a step (its ends 0.4 m apart), then a cell 0.5 m beyond its end.
  for (const float x : {-0.75f, -0.55f, -0.35f, 0.15f}) grid.Add(x, 0.05f, 1.0f, 0, 0, 1.0f);
  const CellLabels joined = LabelClusters(grid, 0.25);
  EXPECT_EQ(joined.cluster_count, 2);
  EXPECT_EQ(joined.of_cell, (std::vector<int>{0, 0, 0, 1}));
  const CellLabels apart = LabelClusters(grid, 0.15);
  EXPECT_EQ(apart.cluster_count, 4);
  EXPECT_EQ(apart.of_cell, (std::vector<int>{0, 1, 2, 3}));
  const CellLabels all = LabelClusters(grid, 0.55);
  EXPECT_EQ(all.cluster_count, 1);
  EXPECT_TRUE(LabelClusters(CellGrid(SmallGrid()), 0.5).of_cell.empty());
}

TEST(LabelClustersTest, AgreesWithBruteForceOnRandomCells) {
  SegmentationOptions options;  // The default 0.05 m grid over 5 m.
  std::mt19937 random(7);
  std::uniform_real_distribution<float> position(-4.9f, 4.9f);
  for (int trial = 0; trial < 5; ++trial) {
    CellGrid grid(options);
    for (int i = 0; i < 400; ++i) grid.Add(position(random), position(random), 1.0f, 0, 0, 1.0f);
    const CellLabels labels = LabelClusters(grid, options.cluster_radius_m);
    const std::vector<int> expected = BruteForceLabels(grid, options.cluster_radius_m);
    EXPECT_EQ(labels.of_cell, expected) << "trial " << trial;
    EXPECT_EQ(labels.cluster_count, *std::max_element(expected.begin(), expected.end()) + 1);
  }
}

TEST(GatherClustersTest, SumsEachClustersCellsAndEmptiesTheGrid) {
  CellGrid grid(SmallGrid());
  grid.Add(0.31f, 0.12f, 0.4f, 0, 0, 1.0f);   // Cell A, cluster 0.
  grid.Add(0.35f, 0.18f, 1.45f, 0, 0, 1.0f);  // Cell A.
  grid.Add(-0.52f, 0.6f, 0.2f, 0, 0, 1.0f);   // Cell B, cluster 1.
  grid.Add(0.45f, 0.25f, 2.0f, 0, 0, 1.0f);   // Cell C, cluster 0.
  CellLabels labels;
  labels.of_cell = {0, 1, 0};
  labels.cluster_count = 2;
  const std::vector<Cluster> clusters = GatherClusters(grid, labels);
  ASSERT_EQ(clusters.size(), 2u);
  const Cluster& a = clusters[0];
  EXPECT_EQ(a.raw_point_count, 3u);
  EXPECT_EQ(a.point_count, 3u);
  EXPECT_DOUBLE_EQ(a.box.min.x(), 0.31f);
  EXPECT_DOUBLE_EQ(a.box.min.y(), 0.12f);
  EXPECT_DOUBLE_EQ(a.box.min.z(), 0.4f);
  EXPECT_DOUBLE_EQ(a.box.max.x(), 0.45f);
  EXPECT_DOUBLE_EQ(a.box.max.y(), 0.25f);
  EXPECT_DOUBLE_EQ(a.box.max.z(), 2.0f);
  EXPECT_DOUBLE_EQ(a.distance_m, std::sqrt(static_cast<double>(0.31f * 0.31f + 0.12f * 0.12f)));
  EXPECT_EQ(clusters[1].raw_point_count, 1u);
  EXPECT_DOUBLE_EQ(clusters[1].distance_m,
                   std::sqrt(static_cast<double>(0.52f * 0.52f + 0.6f * 0.6f)));
  EXPECT_TRUE(IsEmpty(grid)) << "the next frame starts from an empty grid";
  // Cluster 0's footprint holds its readings, which lie nearly on a line 0.19 m long; a cell's
  // outline adds a fraction of a cell.
  const Footprint& f = a.footprint;
  const Eigen::Vector2d along(std::cos(f.yaw_rad), std::sin(f.yaw_rad));
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(0.31f, 0.12f),
                                   Eigen::Vector2d(0.35f, 0.18f),
                                   Eigen::Vector2d(0.45f, 0.25f)}) {
    const Eigen::Vector2d d = p - f.center;
    EXPECT_LE(std::abs(d.dot(along)), f.long_side_m / 2 + 1e-6);
    EXPECT_LE(std::abs(d.x() * -along.y() + d.y() * along.x()), f.short_side_m / 2 + 1e-6);
  }
  const double length = std::hypot(0.45 - 0.31, 0.25 - 0.12);
  EXPECT_GE(f.long_side_m, length - 1e-6);
  EXPECT_LE(f.long_side_m, length + 0.02);
  EXPECT_LE(f.short_side_m, 0.03);
  EXPECT_EQ(clusters[1].footprint.long_side_m, 0) << "one reading";
}

TEST(CellTest, OutlineIsTheOctagonAroundTheReadings) {
  CellGrid grid(SmallGrid());
  // Three readings of one cell on a line at 45 deg: the box's corners off the line are cut.
  for (const float t : {0.0f, 0.01f, 0.02f}) grid.Add(0.31f + t, 0.11f + t, 1.0f, 0, 0, 1.0f);
  std::vector<cv::Point2f> outline;
  grid.cells[grid.occupied[0]].AppendOutline(outline);
  ASSERT_EQ(outline.size(), 8u);
  for (const cv::Point2f& p : outline) {
    EXPECT_NEAR(p.x - p.y, 0.2f, 1e-6) << p.x << ", " << p.y << " on the readings' line";
    EXPECT_GE(p.x, 0.31f - 1e-6);
    EXPECT_LE(p.x, 0.33f + 1e-6);
  }
}

// A cluster whose footprint (turned, longer than the box's sides) gives its width.
Cluster ClusterAt(double distance_m, size_t voxels, Eigen::Vector3d min, Eigen::Vector3d max) {
  Cluster cluster;
  cluster.distance_m = distance_m;
  cluster.point_count = voxels;
  cluster.box.min = min;
  cluster.box.max = max;
  const Eigen::Vector3d size = max - min;
  cluster.footprint.long_side_m = std::hypot(size.x(), size.y());
  cluster.footprint.short_side_m = 0.01;
  return cluster;
}

TEST(ReportClustersTest, KeepsLargeEnoughClustersNearestFirstWithWidthAndHeight) {
  std::vector<Cluster> clusters;
  clusters.push_back(ClusterAt(3.0, 40, {2.9, -0.2, 0.06}, {3.4, 0.1, 1.7}));
  clusters.push_back(ClusterAt(1.0, 9, {1.0, 0.0, 0.06}, {1.1, 0.1, 0.3}));  // Too small.
  clusters.push_back(ClusterAt(2.0, 10, {2.0, 1.0, 0.1}, {2.2, 1.8, 0.9}));
  SegmentationResult result;
  ReportClusters(clusters, 10, result);
  ASSERT_EQ(result.clusters.size(), 2u);
  EXPECT_EQ(result.clusters[0].distance_m, 2.0);
  EXPECT_NEAR(result.clusters[0].width_m, std::hypot(0.2, 0.8), 1e-12)
      << "the footprint's long side, not the box's larger extent";
  EXPECT_EQ(result.clusters[0].height_m, 0.9);
  EXPECT_EQ(result.clusters[1].distance_m, 3.0);
  EXPECT_NEAR(result.clusters[1].width_m, std::hypot(0.5, 0.3), 1e-12);
  EXPECT_EQ(result.clusters[1].height_m, 1.7);
  EXPECT_EQ(result.stats.voxels, 59u) << "voxels of every cluster, the dropped one too";
  EXPECT_EQ(result.stats.small_clusters, 1u);
  EXPECT_EQ(result.stats.clusters, 2u);
}

TEST(CellGridTest, AddKeepsEachCellsPixelWindowAndDepthRange) {
  CellGrid grid(SmallGrid());
  const uint32_t a = grid.Add(0.42f, -0.33f, 0.5f, 10, 20, 1.5f);
  EXPECT_EQ(grid.Add(0.44f, -0.38f, 0.9f, 14, 5, 1.25f), a);
  const Cell& cell = grid.cells[a];
  EXPECT_EQ(cell.min_u, 10);
  EXPECT_EQ(cell.max_u, 14);
  EXPECT_EQ(cell.min_v, 5);
  EXPECT_EQ(cell.max_v, 20);
  EXPECT_FLOAT_EQ(cell.min_depth, 1.25f);
  EXPECT_FLOAT_EQ(cell.max_depth, 1.5f);
}

TEST(ImageLinkerTest, LinksTouchingPixelsOfOtherCellsWithASmallDepthStep) {
  ImageLinker linker(8, 1, 0.02);
  linker.StartFrame();
  std::vector<std::pair<uint32_t, uint32_t>> links;
  // Row 0: cells 1, 1, 2 at 2 m, then cell 3 at 2.5 m (a jump of 0.5 m > 0.02 * 4 = 0.08 m).
  linker.Add(0, 0, 2.0f, 1, links);
  linker.Add(1, 0, 2.0f, 1, links);  // Same cell: no link.
  linker.Add(2, 0, 2.05f, 2, links);
  linker.Add(3, 0, 2.5f, 3, links);  // Too deep a step.
  linker.Add(5, 0, 2.5f, 4, links);  // Not next to pixel 3.
  // Row 1: below pixel 2 and right of nothing kept.
  linker.Add(2, 1, 2.0f, 5, links);
  const std::vector<std::pair<uint32_t, uint32_t>> expected = {{1, 2}, {2, 5}};
  EXPECT_EQ(links, expected);
  // A new frame forgets the last rows.
  linker.StartFrame();
  links.clear();
  linker.Add(2, 1, 2.0f, 7, links);
  EXPECT_TRUE(links.empty());
}

TEST(ImageLinkerTest, AStrideLinksPixelsAStrideApart) {
  ImageLinker linker(9, 3, 0.02);
  linker.StartFrame();
  std::vector<std::pair<uint32_t, uint32_t>> links;
  linker.Add(0, 0, 1.0f, 1, links);
  linker.Add(3, 0, 1.0f, 2, links);
  linker.Add(3, 3, 1.0f, 3, links);
  const std::vector<std::pair<uint32_t, uint32_t>> expected = {{1, 2}, {2, 3}};
  EXPECT_EQ(links, expected);
}

TEST(LabelClustersTest, ImageLinksJoinCellsOnlyWithEnoughLinksAndNeverThroughNoise) {
  CellGrid grid(SmallGrid());
  const uint32_t a = grid.Add(-0.75f, 0.05f, 1.0f, 0, 0, 1.0f);
  const uint32_t b = grid.Add(-0.15f, 0.05f, 1.0f, 0, 0, 1.0f);
  const uint32_t c = grid.Add(0.45f, 0.05f, 1.0f, 0, 0, 1.0f);
  for (int i = 0; i < 3; ++i) grid.image_links.emplace_back(a, b);
  grid.image_links.emplace_back(c, b);  // One link only: a brush, not a surface.
  const CellLabels three_links = LabelClusters(grid, 0, LinkRule{3});
  ASSERT_EQ(three_links.cluster_count, 2);
  EXPECT_EQ(three_links.of_cell[0], three_links.of_cell[1]);
  EXPECT_NE(three_links.of_cell[2], three_links.of_cell[1]);
  EXPECT_EQ(LabelClusters(grid, 0, LinkRule{1}).cluster_count, 1);
  // Enough links through a cell that DropNoiseCells took out join nothing.
  const uint32_t noise = grid.Add(0.85f, 0.05f, 1.0f, 0, 0, 1.0f);
  for (int i = 0; i < 3; ++i) {
    grid.image_links.emplace_back(c, noise);
    grid.image_links.emplace_back(noise, a);
  }
  EXPECT_EQ(LabelClusters(grid, 0, LinkRule{3}).cluster_count, 1)
      << "through a kept cell they join";
  EXPECT_EQ(DropNoiseCells(grid, 1), 0u);
  grid.Empty(noise);
  grid.occupied.pop_back();
  EXPECT_EQ(LabelClusters(grid, 0, LinkRule{3}).cluster_count, 2);
}

TEST(LabelClustersTest, CountsTheLinksOfACellWithManyNeighbours) {
  // One cell linked to twelve others: more pairs than a cell keeps slots for, so some are
  // counted apart; each must still need its own three links.
  SegmentationOptions options = SmallGrid();
  options.max_range_m = 2.0;
  CellGrid grid(options);
  const uint32_t hub = grid.Add(0.05f, 0.05f, 1.0f, 0, 0, 1.0f);
  for (int i = 0; i < 12; ++i) {
    const uint32_t other = grid.Add(-1.75f + 0.3f * static_cast<float>(i), 1.25f, 1.0f, 0, 0, 1.0f);
    const int links = i == 11 ? 2 : 3;  // The last one is short of the rule.
    for (int k = 0; k < links; ++k) grid.image_links.emplace_back(other, hub);
  }
  const CellLabels labels = LabelClusters(grid, 0, LinkRule{3});
  EXPECT_EQ(labels.cluster_count, 2);
  for (int i = 1; i <= 11; ++i) EXPECT_EQ(labels.of_cell[static_cast<size_t>(i)], 0) << i;
  EXPECT_EQ(labels.of_cell[12], 1);
}

TEST(LabelClustersTest, AFragmentJoinsItsNearestLargerClusterAndNeverBridgesTwo) {
  CellGrid grid(SmallGrid());
  // Two clusters of two cells each (joined by image links), 50 voxels per cell, and a one-voxel
  // fragment between them, 0.3 m from the left one and 0.4 m from the right one.
  const auto tall_cell = [&](float x) {
    uint32_t cell = 0;
    for (int bin = 0; bin < 50; ++bin) {
      cell = grid.Add(x, 0.05f, 0.05f + 0.1f * static_cast<float>(bin), 0, 0, 1.0f);
    }
    return cell;
  };
  const uint32_t a0 = tall_cell(-0.45f), a1 = tall_cell(-0.35f);
  const uint32_t b0 = tall_cell(0.35f), b1 = tall_cell(0.45f);
  grid.Add(-0.05f, 0.05f, 1.0f, 0, 0, 1.0f);
  for (int k = 0; k < 3; ++k) {
    grid.image_links.emplace_back(a0, a1);
    grid.image_links.emplace_back(b0, b1);
  }
  LinkRule rule{3};
  EXPECT_EQ(LabelClusters(grid, 0, rule).cluster_count, 3) << "no fragment rule";
  rule.fragment_voxels = 60;
  rule.fragment_radius_m = 0.45;  // Both clusters are in reach: only the nearer takes it.
  const CellLabels labels = LabelClusters(grid, 0, rule);
  ASSERT_EQ(labels.cluster_count, 2);
  EXPECT_EQ(labels.of_cell[4], labels.of_cell[0]);
  EXPECT_NE(labels.of_cell[4], labels.of_cell[2]);
  rule.fragment_radius_m = 0.25;  // Out of reach of both.
  EXPECT_EQ(LabelClusters(grid, 0, rule).cluster_count, 3);
}

}  // namespace
}  // namespace woc::segmentation
