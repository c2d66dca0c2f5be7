#include "woc/runtime/perception/depth_segmentation.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <nanoflann.hpp>
#include <sstream>

#include "perception/depth_segmentation_phases.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// Cells either side of the vehicle origin; bounds the grid's memory (40 k cells by default).
constexpr int kMaxCellsPerHalfSide = 1000;

std::string DescribeMatType(const cv::Mat& mat) {
  if (mat.empty()) return "an empty image";
  const int depth = mat.depth();
  const char* name = depth == CV_8U    ? "8-bit unsigned"
                     : depth == CV_8S  ? "8-bit signed"
                     : depth == CV_16U ? "16-bit unsigned"
                     : depth == CV_16S ? "16-bit signed"
                     : depth == CV_32S ? "32-bit integer"
                     : depth == CV_32F ? "32-bit float"
                                       : "64-bit float";
  return std::string(name) + " with " + std::to_string(mat.channels()) + " channel(s)";
}

// nanoflann's view of the occupied cells' centres.
struct CellCentres {
  std::vector<float> xy;  // x0, y0, x1, y1, ...

  size_t kdtree_get_point_count() const { return xy.size() / 2; }
  float kdtree_get_pt(size_t index, size_t dim) const { return xy[2 * index + dim]; }
  template <class BoundingBox>
  bool kdtree_get_bbox(BoundingBox&) const {
    return false;
  }
};

using CellTree = nanoflann::KDTreeSingleIndexAdaptor<
    nanoflann::L2_Simple_Adaptor<float, CellCentres, float, uint32_t>,
    CellCentres,
    2,
    uint32_t>;

}  // namespace

namespace segmentation {

CellGrid::CellGrid(const SegmentationOptions& options)
    : cells_per_side(2 * static_cast<int>(std::ceil(options.max_range_m / options.voxel_size_m))),
      z_bins(static_cast<int>(std::ceil(options.max_height_m / options.voxel_size_m)) + 1),
      words_per_cell((z_bins + 63) / 64),
      voxel(static_cast<float>(options.voxel_size_m)),
      inverse_voxel(1.0f / voxel),
      half_extent(static_cast<float>(cells_per_side / 2) * voxel),
      cells(static_cast<size_t>(cells_per_side) * cells_per_side),
      bins(cells.size() * words_per_cell, 0) {}

float CellGrid::CentreX(uint32_t index) const {
  return (static_cast<float>(index % cells_per_side) + 0.5f) * voxel - half_extent;
}

float CellGrid::CentreY(uint32_t index) const {
  return (static_cast<float>(index / cells_per_side) + 0.5f) * voxel - half_extent;
}

size_t CellGrid::Voxels(uint32_t index) const {
  const uint64_t* cell_bins = &bins[static_cast<size_t>(index) * words_per_cell];
  size_t voxels = 0;
  for (int w = 0; w < words_per_cell; ++w)
    voxels += static_cast<size_t>(std::popcount(cell_bins[w]));
  return voxels;
}

void CellGrid::Empty(uint32_t index) {
  cells[index].count = 0;
  std::fill_n(&bins[static_cast<size_t>(index) * words_per_cell], words_per_cell, 0);
}

// Each corner of the box is cut by the diagonal through it. The readings bound every cut to its
// own corner (a reading on the bottom edge has min_sum - min_y <= x <= max_difference + min_y),
// so the eight points go round the octagon in order.
void Cell::AppendOutline(std::vector<cv::Point2f>& out) const {
  out.emplace_back(std::max(min_x, min_sum - min_y), min_y);
  out.emplace_back(std::min(max_x, max_difference + min_y), min_y);
  out.emplace_back(max_x, std::max(min_y, max_x - max_difference));
  out.emplace_back(max_x, std::min(max_y, max_sum - max_x));
  out.emplace_back(std::min(max_x, max_sum - max_y), max_y);
  out.emplace_back(std::max(min_x, min_difference + max_y), max_y);
  out.emplace_back(min_x, std::min(max_y, min_x - min_difference));
  out.emplace_back(min_x, std::max(min_y, min_sum - min_x));
}

size_t DropNoiseCells(CellGrid& grid, int min_cell_readings) {
  const uint32_t min_readings = static_cast<uint32_t>(min_cell_readings);
  size_t kept = 0;
  for (const uint32_t index : grid.occupied) {
    if (grid.cells[index].count >= min_readings) {
      grid.occupied[kept++] = index;
    } else {
      grid.Empty(index);
    }
  }
  const size_t dropped = grid.occupied.size() - kept;
  grid.occupied.resize(kept);
  return dropped;
}

// A breadth-first radius search over the cell centres, one seed per unlabelled cell.
CellLabels LabelClusters(const CellGrid& grid, double cluster_radius_m) {
  const size_t cell_count = grid.occupied.size();
  CellLabels labels;
  labels.of_cell.assign(cell_count, -1);
  if (cell_count == 0) return labels;
  CellCentres centres;
  centres.xy.resize(2 * cell_count);
  for (size_t i = 0; i < cell_count; ++i) {
    centres.xy[2 * i] = grid.CentreX(grid.occupied[i]);
    centres.xy[2 * i + 1] = grid.CentreY(grid.occupied[i]);
  }
  CellTree tree(2, centres, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  const float radius2 = static_cast<float>(cluster_radius_m * cluster_radius_m);
  const nanoflann::SearchParams search(32, 0, false);
  std::vector<std::pair<uint32_t, float>> neighbours;
  std::vector<uint32_t> queue;
  for (size_t seed = 0; seed < cell_count; ++seed) {
    if (labels.of_cell[seed] >= 0) continue;
    const int label = labels.cluster_count++;
    labels.of_cell[seed] = label;
    queue.assign(1, static_cast<uint32_t>(seed));
    while (!queue.empty()) {
      const uint32_t current = queue.back();
      queue.pop_back();
      tree.radiusSearch(&centres.xy[2 * current], radius2, neighbours, search);
      for (const auto& [neighbour, distance2] : neighbours) {
        if (labels.of_cell[neighbour] < 0) {
          labels.of_cell[neighbour] = label;
          queue.push_back(neighbour);
        }
      }
    }
  }
  return labels;
}

namespace {

// Whether the four diagonal neighbours of cell `index` are occupied and in its cluster. One
// reading in each of them already encloses the cell, so its own readings cannot be on the hull.
bool IsInnerCell(const CellGrid& grid, uint32_t index) {
  const int side = grid.cells_per_side;
  const int ix = static_cast<int>(index) % side, iy = static_cast<int>(index) / side;
  if (ix == 0 || iy == 0 || ix == side - 1 || iy == side - 1) return false;
  const int label = grid.cells[index].label;
  for (const int offset : {-side - 1, -side + 1, side - 1, side + 1}) {
    const Cell& neighbour = grid.cells[static_cast<size_t>(static_cast<int>(index) + offset)];
    if (neighbour.count == 0 || neighbour.label != label) return false;
  }
  return true;
}

// The outlines of the cells that can be on a cluster's hull, each cluster's in one slice: the
// cells go in the order of their labels (a counting sort), so no cluster needs a buffer of its
// own. Cluster c's points are first_point[c] .. first_point[c + 1] - 1.
std::vector<cv::Point2f> ClusterOutlines(CellGrid& grid,
                                         const CellLabels& labels,
                                         std::vector<size_t>& first_point) {
  const size_t cell_count = grid.occupied.size();
  for (size_t i = 0; i < cell_count; ++i) grid.cells[grid.occupied[i]].label = labels.of_cell[i];
  std::vector<uint8_t> outlined(cell_count);
  first_point.assign(static_cast<size_t>(labels.cluster_count) + 1, 0);
  for (size_t i = 0; i < cell_count; ++i) {
    outlined[i] = IsInnerCell(grid, grid.occupied[i]) ? 0 : 1;
    first_point[static_cast<size_t>(labels.of_cell[i]) + 1] += 8 * outlined[i];
  }
  for (size_t c = 1; c < first_point.size(); ++c) first_point[c] += first_point[c - 1];
  std::vector<size_t> next(first_point.begin(), first_point.end() - 1);
  std::vector<cv::Point2f> outline(first_point.back());
  std::vector<cv::Point2f> cell_outline;
  for (size_t i = 0; i < cell_count; ++i) {
    if (!outlined[i]) continue;
    cell_outline.clear();
    grid.cells[grid.occupied[i]].AppendOutline(cell_outline);
    size_t& at = next[static_cast<size_t>(labels.of_cell[i])];
    std::copy(cell_outline.begin(), cell_outline.end(), outline.begin() + at);
    at += 8;
  }
  return outline;
}

}  // namespace

std::vector<Cluster> GatherClusters(CellGrid& grid, const CellLabels& labels) {
  std::vector<Cluster> clusters(static_cast<size_t>(labels.cluster_count));
  std::vector<double> nearest2(clusters.size(), std::numeric_limits<double>::infinity());
  std::vector<size_t> first_point;
  const std::vector<cv::Point2f> outline = ClusterOutlines(grid, labels, first_point);
  for (size_t i = 0; i < grid.occupied.size(); ++i) {
    const uint32_t index = grid.occupied[i];
    const Cell& cell = grid.cells[index];
    const size_t label = static_cast<size_t>(labels.of_cell[i]);
    Cluster& cluster = clusters[label];
    const Eigen::Vector3d low(cell.min_x, cell.min_y, cell.min_z);
    const Eigen::Vector3d high(cell.max_x, cell.max_y, cell.max_z);
    if (cluster.raw_point_count == 0) {
      cluster.box.min = low;
      cluster.box.max = high;
    } else {
      cluster.box.min = cluster.box.min.cwiseMin(low);
      cluster.box.max = cluster.box.max.cwiseMax(high);
    }
    cluster.raw_point_count += cell.count;
    cluster.point_count += grid.Voxels(index);
    nearest2[label] = std::min(nearest2[label], static_cast<double>(cell.min_distance2));
    grid.Empty(index);
  }
  grid.occupied.clear();
  for (size_t c = 0; c < clusters.size(); ++c) {
    clusters[c].distance_m = std::sqrt(nearest2[c]);
    clusters[c].footprint =
        MinimumAreaFootprint(&outline[first_point[c]], first_point[c + 1] - first_point[c]);
  }
  return clusters;
}

void ReportClusters(std::vector<Cluster> clusters,
                    int min_cluster_points,
                    SegmentationResult& result) {
  SegmentationStats& stats = result.stats;
  for (Cluster& cluster : clusters) {
    stats.voxels += cluster.point_count;
    if (cluster.point_count < static_cast<size_t>(min_cluster_points)) {
      ++stats.small_clusters;
      continue;
    }
    cluster.width_m = cluster.footprint.long_side_m;
    cluster.height_m = cluster.box.max.z();
    result.clusters.push_back(cluster);
  }
  std::sort(result.clusters.begin(), result.clusters.end(), [](const Cluster& a, const Cluster& b) {
    return a.distance_m < b.distance_m;
  });
  stats.clusters = result.clusters.size();
}

}  // namespace segmentation

void SegmentationOptions::Check() const {
  RequireOption(std::isfinite(ground_threshold_m) && ground_threshold_m >= 0,
                "ground_threshold_m",
                "a height >= 0 m",
                ground_threshold_m);
  RequireOption(std::isfinite(max_range_m) && max_range_m > 0,
                "max_range_m",
                "a distance > 0 m",
                max_range_m);
  RequireOption(std::isfinite(max_height_m) && max_height_m > ground_threshold_m,
                "max_height_m",
                "a height above ground_threshold_m",
                max_height_m);
  RequireOption(std::isfinite(voxel_size_m) && voxel_size_m > 0,
                "voxel_size_m",
                "a size > 0 m",
                voxel_size_m);
  RequireOption(max_range_m / voxel_size_m <= kMaxCellsPerHalfSide,
                "voxel_size_m",
                "at most " + std::to_string(kMaxCellsPerHalfSide) +
                    " voxels across max_range_m (a larger voxel or a shorter range)",
                voxel_size_m);
  RequireOption(std::isfinite(cluster_radius_m) && cluster_radius_m > 0,
                "cluster_radius_m",
                "a radius > 0 m",
                cluster_radius_m);
  RequireOption(min_cluster_points >= 1, "min_cluster_points", "at least 1", min_cluster_points);
  RequireOption(pixel_stride >= 1, "pixel_stride", "at least 1", pixel_stride);
  RequireOption(min_cell_readings >= 1, "min_cell_readings", "at least 1", min_cell_readings);
}

void CheckDepthFrame(const cv::Mat& depth, int width, int height, const std::string& what) {
  if (depth.empty() || depth.type() != CV_16UC1) {
    throw InputError(
        ExpectedFound("a 16-bit single-channel depth image (CV_16UC1)", DescribeMatType(depth)),
        {"", 0, what});
  }
  if (depth.cols != width || depth.rows != height) {
    throw InputError(ExpectedFound(std::to_string(width) + "x" + std::to_string(height) +
                                       " pixels (the calibration's depth size)",
                                   std::to_string(depth.cols) + "x" + std::to_string(depth.rows)),
                     {"", 0, what});
  }
}

struct DepthSegmenter::State {
  Calibration calibration;
  SegmentationOptions options;
  PlaneCheckOptions plane_check;
  int width = 0;
  int height = 0;
  float depth_per_unit_m = 0;
  Eigen::Vector3f camera_vehicle;     // The camera centre in the vehicle frame.
  std::vector<float> directions;      // Per pixel the vehicle-frame ray per metre of depth (xyz).
  std::vector<uint8_t> floor_region;  // Per pixel: 1 when its ray should meet the floor region.

  segmentation::CellGrid grid;  // Reused from frame to frame; empty between frames.

  // Calls visit(x, y, z) for each kept reading; counts the plane check on the way.
  template <class Visit>
  void ForEachPoint(
      const cv::Mat& depth, size_t& valid, size_t& region, size_t& floor, Visit&& visit) const {
    const int stride = options.pixel_stride;
    const float ground = static_cast<float>(options.ground_threshold_m);
    const float top = static_cast<float>(options.max_height_m);
    const float range2 = static_cast<float>(options.max_range_m * options.max_range_m);
    const float near_plane = static_cast<float>(plane_check.near_plane_m);
    const float tx = camera_vehicle.x(), ty = camera_vehicle.y(), tz = camera_vehicle.z();
    for (int v = 0; v < height; v += stride) {
      const uint16_t* row = depth.ptr<uint16_t>(v);
      for (int u = 0; u < width; u += stride) {
        const uint16_t raw = row[u];
        if (raw == 0) continue;
        ++valid;
        const size_t index = static_cast<size_t>(v) * width + u;
        const float d = raw * depth_per_unit_m;
        const float* direction = &directions[3 * index];
        const float x = tx + d * direction[0];
        const float y = ty + d * direction[1];
        const float z = tz + d * direction[2];
        if (floor_region[index]) {
          ++region;
          if (std::abs(z) <= near_plane) ++floor;
        }
        // Written so that a NaN (from a degenerate ray) fails the test and is dropped.
        if (!(z > ground && z <= top)) continue;
        if (!(x * x + y * y <= range2)) continue;
        visit(x, y, z);
      }
    }
  }
};

DepthSegmenter::DepthSegmenter(const Calibration& calibration,
                               SegmentationOptions options,
                               PlaneCheckOptions plane_check)
    : state_(std::make_unique<State>()) {
  calibration.Check("calibration");
  options.Check();
  plane_check.Check();
  State& s = *state_;
  s.calibration = calibration;
  s.options = options;
  s.plane_check = plane_check;
  s.width = calibration.depth.width;
  s.height = calibration.depth.height;
  s.depth_per_unit_m = static_cast<float>(1.0 / calibration.depth_scale_per_m);
  const RigidTransform& vehicle_from_camera = calibration.vehicle_from_camera;
  s.camera_vehicle = vehicle_from_camera.translation.cast<float>();

  const cv::Mat rays = calibration.depth.UndistortedRays();
  const size_t pixels = static_cast<size_t>(s.width) * s.height;
  s.directions.resize(3 * pixels);
  s.floor_region.assign(pixels, 0);
  for (int v = 0; v < s.height; ++v) {
    for (int u = 0; u < s.width; ++u) {
      const cv::Vec2f ray = rays.at<cv::Vec2f>(v, u);
      const Eigen::Vector3d direction =
          vehicle_from_camera.rotation * Eigen::Vector3d(ray[0], ray[1], 1.0);
      const size_t index = static_cast<size_t>(v) * s.width + u;
      for (int k = 0; k < 3; ++k) s.directions[3 * index + k] = static_cast<float>(direction[k]);
      s.floor_region[index] =
          RayHitsFloorRegion(vehicle_from_camera.translation, direction, plane_check) ? 1 : 0;
    }
  }

  s.grid = segmentation::CellGrid(options);
}

DepthSegmenter::~DepthSegmenter() = default;
DepthSegmenter::DepthSegmenter(DepthSegmenter&&) noexcept = default;
DepthSegmenter& DepthSegmenter::operator=(DepthSegmenter&&) noexcept = default;

const SegmentationOptions& DepthSegmenter::options() const { return state_->options; }

std::vector<Eigen::Vector3f> DepthSegmenter::ObstaclePoints(const cv::Mat& depth) const {
  const State& s = *state_;
  CheckDepthFrame(depth, s.width, s.height, "depth frame");
  std::vector<Eigen::Vector3f> points;
  size_t valid = 0, region = 0, floor = 0;
  s.ForEachPoint(depth, valid, region, floor, [&](float x, float y, float z) {
    points.emplace_back(x, y, z);
  });
  return points;
}

SegmentationResult DepthSegmenter::Segment(const cv::Mat& depth) {
  State& s = *state_;
  CheckDepthFrame(depth, s.width, s.height, "depth frame");
  SegmentationResult result;
  SegmentationStats& stats = result.stats;
  size_t region = 0, floor = 0;
  s.ForEachPoint(depth, stats.valid_readings, region, floor, [&](float x, float y, float z) {
    ++stats.kept_points;
    s.grid.Add(x, y, z);
  });
  result.plane_check = JudgePlaneCheck(region, floor, s.plane_check);
  stats.cells = s.grid.occupied.size();
  stats.noise_cells = segmentation::DropNoiseCells(s.grid, s.options.min_cell_readings);
  const segmentation::CellLabels labels =
      segmentation::LabelClusters(s.grid, s.options.cluster_radius_m);
  segmentation::ReportClusters(
      segmentation::GatherClusters(s.grid, labels), s.options.min_cluster_points, result);
  return result;
}

}  // namespace woc
