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

ImageLinker::ImageLinker(int width, int stride, double max_depth_step_m)
    : stride_(stride),
      max_step_(static_cast<float>(max_depth_step_m)),
      row_of_(static_cast<size_t>((width + stride - 1) / stride), -1),
      depth_of_(row_of_.size(), 0),
      cell_of_(row_of_.size(), 0) {}

void ImageLinker::StartFrame() {
  last_u_ = last_v_ = -1;
  std::fill(row_of_.begin(), row_of_.end(), -1);
}

namespace {

// Union-find over the positions in grid.occupied.
struct CellSets {
  explicit CellSets(size_t count) : parent(count) {
    for (size_t i = 0; i < count; ++i) parent[i] = static_cast<uint32_t>(i);
  }
  uint32_t Root(uint32_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  }
  void Join(uint32_t a, uint32_t b) {
    a = Root(a);
    b = Root(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
  std::vector<uint32_t> parent;
};

// The occupied cells' floor-plane centres, by position in grid.occupied, and a kd-tree over them.
struct CentreIndex {
  explicit CentreIndex(const CellGrid& grid)
      : centres(CentresOf(grid)), tree(2, centres, nanoflann::KDTreeSingleIndexAdaptorParams(16)) {}

  static CellCentres CentresOf(const CellGrid& grid) {
    CellCentres centres;
    centres.xy.resize(2 * grid.occupied.size());
    for (size_t i = 0; i < grid.occupied.size(); ++i) {
      centres.xy[2 * i] = grid.CentreX(grid.occupied[i]);
      centres.xy[2 * i + 1] = grid.CentreY(grid.occupied[i]);
    }
    return centres;
  }

  CellCentres centres;
  CellTree tree;  // Refers to `centres`, declared first.
};

// Joins the cells closer than `radius_m` on the floor (a radius search over the cell centres).
void JoinNearCells(const CellGrid& grid, double radius_m, CellSets& sets) {
  const size_t cell_count = grid.occupied.size();
  const CentreIndex index(grid);
  const float radius2 = static_cast<float>(radius_m * radius_m);
  const nanoflann::SearchParams search(32, 0, false);
  std::vector<std::pair<uint32_t, float>> neighbours;
  for (size_t i = 0; i < cell_count; ++i) {
    index.tree.radiusSearch(&index.centres.xy[2 * i], radius2, neighbours, search);
    for (const auto& [neighbour, distance2] : neighbours) {
      if (neighbour > i) sets.Join(static_cast<uint32_t>(i), neighbour);
    }
  }
}

// Joins each set of fewer than min_voxels voxels (a fragment: an arm in front of a body, the far
// side of a box) to the one larger set with a cell nearest to one of its cells within radius_m,
// so that a fragment never bridges two objects.
void JoinFragments(const CellGrid& grid, double radius_m, size_t min_voxels, CellSets& sets) {
  const size_t cell_count = grid.occupied.size();
  std::vector<size_t> voxels(cell_count, 0);
  for (size_t i = 0; i < cell_count; ++i) {
    voxels[sets.Root(static_cast<uint32_t>(i))] += grid.Voxels(grid.occupied[i]);
  }
  const CentreIndex index(grid);
  const float radius2 = static_cast<float>(radius_m * radius_m);
  const nanoflann::SearchParams search(32, 0, true);
  std::vector<std::pair<uint32_t, float>> neighbours;
  // Per fragment root: the nearest large root and its squared distance.
  std::vector<std::pair<uint32_t, float>> best(cell_count, {0, radius2 * 2 + 1});
  for (size_t i = 0; i < cell_count; ++i) {
    const uint32_t root = sets.Root(static_cast<uint32_t>(i));
    if (voxels[root] >= min_voxels) continue;
    index.tree.radiusSearch(&index.centres.xy[2 * i], radius2, neighbours, search);
    for (const auto& [neighbour, distance2] : neighbours) {
      const uint32_t other = sets.Root(neighbour);
      if (voxels[other] < min_voxels) continue;
      if (distance2 < best[root].second) best[root] = {other, distance2};
      break;  // Sorted: the first large one is the nearest.
    }
  }
  for (size_t root = 0; root < cell_count; ++root) {
    if (best[root].second <= radius2) sets.Join(static_cast<uint32_t>(root), best[root].first);
  }
}

// The number of image links of each pair of occupied cells (by position in grid.occupied),
// counted with the pair's first cell in a few slots: a cell touches few others in the image.
// Pairs that find every slot of their first cell taken go to `spill`, counted by sorting.
struct LinkCounts {
  static constexpr uint8_t kSlots = 8;
  struct Slot {
    uint32_t other = 0;
    uint32_t count = 0;
  };

  explicit LinkCounts(size_t cells) : slots(cells * kSlots), used(cells, 0) {}

  void Add(uint32_t a, uint32_t b) {
    if (a > b) std::swap(a, b);
    Slot* first = &slots[static_cast<size_t>(a) * kSlots];
    uint8_t& count = used[a];
    for (uint8_t k = 0; k < count; ++k) {
      if (first[k].other == b) {
        ++first[k].count;
        return;
      }
    }
    if (count < kSlots) {
      first[count++] = Slot{b, 1};
    } else {
      spill.emplace_back(a, b);
    }
  }

  // Calls visit(a, b, links) once per pair.
  template <class Visit>
  void ForEach(Visit&& visit) {
    for (size_t a = 0; a < used.size(); ++a) {
      for (uint8_t k = 0; k < used[a]; ++k) {
        const Slot& slot = slots[a * kSlots + k];
        visit(static_cast<uint32_t>(a), slot.other, static_cast<size_t>(slot.count));
      }
    }
    std::sort(spill.begin(), spill.end());
    for (size_t i = 0; i < spill.size();) {
      size_t j = i;
      while (j < spill.size() && spill[j] == spill[i]) ++j;
      visit(spill[i].first, spill[i].second, j - i);
      i = j;
    }
  }

  std::vector<Slot> slots;
  std::vector<uint8_t> used;
  std::vector<std::pair<uint32_t, uint32_t>> spill;
};

// Joins two cells that survived DropNoiseCells when enough image links join them (LinkRule):
// one surface seen across a cell boundary gives a link per pixel along it, a hand that brushes a
// desk or the stray readings at a depth edge only a few.
void JoinLinkedCells(const CellGrid& grid, const LinkRule& rule, CellSets& sets) {
  if (grid.image_links.empty()) return;
  std::vector<int32_t> position(grid.cells.size(), -1);
  for (size_t i = 0; i < grid.occupied.size(); ++i) {
    position[grid.occupied[i]] = static_cast<int32_t>(i);
  }
  LinkCounts counts(grid.occupied.size());
  for (const auto& [a, b] : grid.image_links) {
    if (position[a] >= 0 && position[b] >= 0) {
      counts.Add(static_cast<uint32_t>(position[a]), static_cast<uint32_t>(position[b]));
    }
  }
  counts.ForEach([&](uint32_t a, uint32_t b, size_t links) {
    const Cell& first = grid.cells[grid.occupied[a]];
    const Cell& second = grid.cells[grid.occupied[b]];
    if (static_cast<double>(links) >= rule.Needed(first, second)) sets.Join(a, b);
  });
}

}  // namespace

double LinkRule::Needed(const Cell& a, const Cell& b) const {
  const double depth = std::max(0.5 * (a.min_depth + b.min_depth), 0.1);
  return std::max(min_links, share * edge_pixels_at_1m / depth);
}

CellLabels LabelClusters(const CellGrid& grid, double cluster_radius_m, const LinkRule& rule) {
  const size_t cell_count = grid.occupied.size();
  CellLabels labels;
  labels.of_cell.assign(cell_count, -1);
  if (cell_count == 0) return labels;
  CellSets sets(cell_count);
  if (cluster_radius_m > 0) JoinNearCells(grid, cluster_radius_m, sets);
  JoinLinkedCells(grid, rule, sets);
  if (rule.fragment_voxels > 0) {
    JoinFragments(grid, rule.fragment_radius_m, rule.fragment_voxels, sets);
  }
  // A root is its set's first cell (Join keeps the smaller position), so labelling in order of
  // position numbers the clusters in the order of their first cells.
  for (size_t i = 0; i < cell_count; ++i) {
    const uint32_t root = sets.Root(static_cast<uint32_t>(i));
    labels.of_cell[i] = root == i ? labels.cluster_count++ : labels.of_cell[root];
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

// Grows a cluster's depth window by one of its cells (`first`: the cluster's first cell).
void ExtendDepthWindow(const Cell& cell, bool first, DepthWindow& window) {
  const cv::Rect pixels(
      cell.min_u, cell.min_v, cell.max_u - cell.min_u + 1, cell.max_v - cell.min_v + 1);
  if (first) {
    window = DepthWindow{pixels, cell.min_depth, cell.max_depth};
    return;
  }
  window.pixels |= pixels;
  window.near_m = std::min(window.near_m, static_cast<double>(cell.min_depth));
  window.far_m = std::max(window.far_m, static_cast<double>(cell.max_depth));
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
    ExtendDepthWindow(cell, cluster.raw_point_count == 0, cluster.depth_window);
    cluster.raw_point_count += cell.count;
    cluster.point_count += grid.Voxels(index);
    nearest2[label] = std::min(nearest2[label], static_cast<double>(cell.min_distance2));
    grid.Empty(index);
  }
  grid.occupied.clear();
  grid.image_links.clear();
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
  RequireOption(std::isfinite(cluster_radius_m) && cluster_radius_m >= 0,
                "cluster_radius_m",
                "a radius >= 0 m",
                cluster_radius_m);
  RequireOption(cluster_radius_m > 0 || link_image_neighbours,
                "cluster_radius_m",
                "a radius > 0 m (0 joins cells only with link_image_neighbours)",
                cluster_radius_m);
  RequireOption(min_image_links >= 1, "min_image_links", "at least 1", min_image_links);
  RequireOption(fragment_voxels >= 0, "fragment_voxels", "a voxel count >= 0", fragment_voxels);
  RequireOption(std::isfinite(fragment_radius_m) && fragment_radius_m >= 0 &&
                    (fragment_voxels == 0 || fragment_radius_m > 0),
                "fragment_radius_m",
                "a radius > 0 m (with fragment_voxels > 0)",
                fragment_radius_m);
  RequireOption(
      std::isfinite(min_image_link_share) && min_image_link_share >= 0 && min_image_link_share <= 1,
      "min_image_link_share",
      "a share from 0 to 1",
      min_image_link_share);
  RequireOption(min_cluster_points >= 1, "min_cluster_points", "at least 1", min_cluster_points);
  RequireOption(pixel_stride >= 1, "pixel_stride", "at least 1", pixel_stride);
  RequireOption(std::isfinite(max_depth_step_m) && max_depth_step_m > 0,
                "max_depth_step_m",
                "a depth step > 0 m",
                max_depth_step_m);
  RequireOption(min_cell_readings >= 1, "min_cell_readings", "at least 1", min_cell_readings);
}

SegmentationOptions SceneSegmentation() {
  SegmentationOptions options;
  options.cluster_radius_m = 0;
  options.link_image_neighbours = true;
  options.fragment_voxels = 100;
  options.fragment_radius_m = 0.15;
  return options;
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
  cv::Mat camera_rays;                 // Per pixel (x/z, y/z) in the camera frame.
  RigidTransform vehicle_from_camera;  // The frame the rays below are aimed for.
  Eigen::Vector3f camera_vehicle;      // The camera centre in the vehicle frame.
  std::vector<float> directions;       // Per pixel the vehicle-frame ray per metre of depth (xyz).
  std::vector<uint8_t> floor_region;   // Per pixel: 1 when its ray should meet the floor region.

  segmentation::CellGrid grid;  // Reused from frame to frame; empty between frames.
  segmentation::ImageLinker linker;  // Only with options.link_image_neighbours.
  segmentation::LinkRule link_rule;

  // Calls visit(x, y, z, u, v, depth) for each kept reading; counts the plane check on the way.
  template <class Visit>
  void ForEachPoint(
      const cv::Mat& depth, size_t& valid, size_t& region, size_t& floor, Visit&& visit) const {
    const int stride = options.pixel_stride;
    const float ground = static_cast<float>(options.ground_threshold_m);
    const float top = static_cast<float>(options.max_height_m);
    const float range2 = static_cast<float>(options.max_range_m * options.max_range_m);
    const float near_plane = static_cast<float>(plane_check.near_plane_m);
    const float obstacle = static_cast<float>(plane_check.obstacle_height_m);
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
        if (floor_region[index] && z <= obstacle) {
          ++region;
          if (std::abs(z) <= near_plane) ++floor;
        }
        // Written so that a NaN (from a degenerate ray) fails the test and is dropped.
        if (!(z > ground && z <= top)) continue;
        if (!(x * x + y * y <= range2)) continue;
        visit(x, y, z, u, v, d);
      }
    }
  }

  // Turns every pixel's ray into `transform`'s vehicle frame and marks the floor region. Runs
  // once per frame for a moving floor, so it is float and asks RayHitsFloorRegion only about
  // rays that go down and pass near the region (a bounding test without a division first).
  void AimRays(const RigidTransform& transform) {
    vehicle_from_camera = transform;
    camera_vehicle = transform.translation.cast<float>();
    const Eigen::Matrix3f rotation = transform.rotation.cast<float>();
    const size_t pixels = static_cast<size_t>(width) * height;
    directions.resize(3 * pixels);
    floor_region.resize(pixels);
    const float cx = camera_vehicle.x(), cy = camera_vehicle.y(), cz = camera_vehicle.z();
    // Slack for the float test, so that RayHitsFloorRegion decides at the region's edges.
    const float near = static_cast<float>(plane_check.min_range_m) - 0.01f;
    const float far = static_cast<float>(plane_check.max_range_m) + 0.01f;
    const float side = static_cast<float>(plane_check.half_width_m) + 0.01f;
    for (int v = 0; v < height; ++v) {
      const cv::Vec2f* ray = camera_rays.ptr<cv::Vec2f>(v);
      float* direction = &directions[3 * static_cast<size_t>(v) * width];
      uint8_t* region = &floor_region[static_cast<size_t>(v) * width];
      for (int u = 0; u < width; ++u, direction += 3) {
        const Eigen::Vector3f d = rotation * Eigen::Vector3f(ray[u][0], ray[u][1], 1.0f);
        direction[0] = d.x();
        direction[1] = d.y();
        direction[2] = d.z();
        // The hit is c + (cz / -dz) d; scaled by -dz > 0 the bounds need no division.
        const float down = -d.z();
        const float along = cx * down + cz * d.x(), across = cy * down + cz * d.y();
        const bool maybe = down > 0 && cz > 0 && along >= near * down && along <= far * down &&
                           std::abs(across) <= side * down;
        const bool hits =
            maybe && RayHitsFloorRegion(transform.translation, d.cast<double>(), plane_check);
        region[u] = hits ? 1 : 0;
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
  s.camera_rays = calibration.depth.UndistortedRays();
  s.AimRays(calibration.vehicle_from_camera);
  s.grid = segmentation::CellGrid(options);
  s.linker = segmentation::ImageLinker(s.width, options.pixel_stride, options.max_depth_step_m);
  // A cell's edge at 1 m spans voxel * f pixels, of which every stride-th is read.
  const double focal = std::min(calibration.depth.fx, calibration.depth.fy);
  s.link_rule = {static_cast<double>(options.min_image_links),
                 options.min_image_link_share,
                 options.voxel_size_m * focal / options.pixel_stride,
                 static_cast<size_t>(options.fragment_voxels),
                 options.fragment_radius_m};
}

DepthSegmenter::~DepthSegmenter() = default;
DepthSegmenter::DepthSegmenter(DepthSegmenter&&) noexcept = default;
DepthSegmenter& DepthSegmenter::operator=(DepthSegmenter&&) noexcept = default;

const SegmentationOptions& DepthSegmenter::options() const { return state_->options; }

const RigidTransform& DepthSegmenter::vehicle_from_camera() const {
  return state_->vehicle_from_camera;
}

void DepthSegmenter::SetVehicleFrame(const RigidTransform& vehicle_from_camera) {
  vehicle_from_camera.Check("vehicle frame", "vehicle_from_camera");
  // Below 10 um and 1e-5 rad (0.05 mm at 5 m) a change moves no reading: keep the rays.
  constexpr double kSame = 1e-5;
  const RigidTransform& aimed = state_->vehicle_from_camera;
  if ((aimed.rotation - vehicle_from_camera.rotation).cwiseAbs().maxCoeff() <= kSame &&
      (aimed.translation - vehicle_from_camera.translation).cwiseAbs().maxCoeff() <= kSame) {
    return;
  }
  state_->AimRays(vehicle_from_camera);
}

std::vector<Eigen::Vector3f> DepthSegmenter::ObstaclePoints(const cv::Mat& depth) const {
  const State& s = *state_;
  CheckDepthFrame(depth, s.width, s.height, "depth frame");
  std::vector<Eigen::Vector3f> points;
  size_t valid = 0, region = 0, floor = 0;
  s.ForEachPoint(depth, valid, region, floor, [&](float x, float y, float z, int, int, float) {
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
  const bool link = s.options.link_image_neighbours;
  s.linker.StartFrame();
  s.ForEachPoint(depth,
                 stats.valid_readings,
                 region,
                 floor,
                 [&](float x, float y, float z, int u, int v, float d) {
                   ++stats.kept_points;
                   const uint32_t cell =
                       s.grid.Add(x, y, z, static_cast<uint16_t>(u), static_cast<uint16_t>(v), d);
                   if (link) s.linker.Add(u, v, d, cell, s.grid.image_links);
                 });
  result.plane_check = JudgePlaneCheck(region, floor, s.plane_check);
  stats.cells = s.grid.occupied.size();
  stats.noise_cells = segmentation::DropNoiseCells(s.grid, s.options.min_cell_readings);
  const segmentation::CellLabels labels =
      segmentation::LabelClusters(s.grid, s.options.cluster_radius_m, s.link_rule);
  segmentation::ReportClusters(
      segmentation::GatherClusters(s.grid, labels), s.options.min_cluster_points, result);
  // Every stride-th pixel was read: the skipped ones right of and below the last read one may
  // belong to the obstacle too.
  const cv::Rect image(0, 0, s.width, s.height);
  for (Cluster& cluster : result.clusters) {
    cv::Rect& pixels = cluster.depth_window.pixels;
    pixels = cv::Rect(pixels.x,
                      pixels.y,
                      pixels.width + s.options.pixel_stride - 1,
                      pixels.height + s.options.pixel_stride - 1) &
             image;
  }
  return result;
}

}  // namespace woc
