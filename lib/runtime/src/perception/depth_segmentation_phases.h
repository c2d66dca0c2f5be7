// The phases of DepthSegmenter::Segment after the readings are in the vehicle frame: bin them into
// floor-plane cells (CellGrid::Add), drop the noise cells, label the cells by cluster, gather each
// cluster's cells and report the clusters that are large enough. They are apart so that each can
// be tested on its own; this header is private to the runtime (tests name it from src/).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <opencv2/core.hpp>
#include <utility>
#include <vector>

#include "woc/runtime/perception/depth_segmentation.h"

namespace woc::segmentation {

// One floor-plane column of the voxel grid.
struct Cell {
  uint32_t count = 0;  // Readings in the cell; 0 = untouched this frame.
  // Extent in x, y and along the diagonals (x + y and x - y): an octagon around the readings,
  // which is what a turned edge needs (a box's corners stick out by up to half a cell across an
  // edge at 45 deg). Lows and highs are side by side so that Add updates each four in one go.
  float min_x = 0, min_y = 0, min_sum = 0, min_difference = 0;
  float max_x = 0, max_y = 0, max_sum = 0, max_difference = 0;
  float min_z = 0, max_z = 0;
  float min_distance2 = 0;  // Smallest squared floor-plane distance of a reading.
  // The depth-image pixels and depths of its readings, for the obstacle's own RGB window.
  uint16_t min_u = 0, min_v = 0, max_u = 0, max_v = 0;
  float min_depth = 0, max_depth = 0;
  int label = -1;  // Its cluster, set by GatherClusters.

  // Appends the 8 vertices of the octagon above (repeats possible) to `out`.
  void AppendOutline(std::vector<cv::Point2f>& out) const;
};
// Add reads the four lows and the four highs as one array each.
static_assert(offsetof(Cell, min_difference) == offsetof(Cell, min_x) + 3 * sizeof(float));
static_assert(offsetof(Cell, max_difference) == offsetof(Cell, max_x) + 3 * sizeof(float));

// The voxel grid as floor-plane cells centred on the vehicle origin, each with its occupied height
// bins. It is reused from frame to frame: GatherClusters and DropNoiseCells empty every cell they
// let go of, so the grid is empty again after each frame and only touched cells cost time.
struct CellGrid {
  CellGrid() = default;
  // Sized for readings within max_range_m and up to max_height_m (SegmentationOptions::Check
  // bounds the cell count).
  explicit CellGrid(const SegmentationOptions& options);

  // Adds one reading (metres, vehicle frame, above the floor and within range and height) seen
  // at depth-image pixel (u, v) at depth `depth` (metres along the optical axis; u and v fit 16
  // bits since CameraIntrinsics::Check bounds the image side). Inline: it runs once per kept
  // pixel.
  // Returns the cell's index.
  uint32_t Add(float x, float y, float z, uint16_t u, uint16_t v, float depth) {
    const int ix =
        std::min(static_cast<int>((x + half_extent) * inverse_voxel), cells_per_side - 1);
    const int iy =
        std::min(static_cast<int>((y + half_extent) * inverse_voxel), cells_per_side - 1);
    const uint32_t index = static_cast<uint32_t>(iy) * cells_per_side + ix;
    Cell& cell = cells[index];
    const float distance2 = x * x + y * y;
    const float sum = x + y, difference = x - y;
    if (cell.count == 0) {
      occupied.push_back(index);
      cell = Cell{0,
                  x,
                  y,
                  sum,
                  difference,
                  x,
                  y,
                  sum,
                  difference,
                  z,
                  z,
                  distance2,
                  u,
                  v,
                  u,
                  v,
                  depth,
                  depth};
    } else {
      const Eigen::Array4f reading(x, y, sum, difference);
      Eigen::Map<Eigen::Array4f> lows(&cell.min_x), highs(&cell.max_x);
      lows = lows.min(reading);
      highs = highs.max(reading);
      cell.min_z = std::min(cell.min_z, z);
      cell.max_z = std::max(cell.max_z, z);
      cell.min_distance2 = std::min(cell.min_distance2, distance2);
      cell.min_u = std::min(cell.min_u, u);
      cell.max_u = std::max(cell.max_u, u);
      cell.min_v = std::min(cell.min_v, v);
      cell.max_v = std::max(cell.max_v, v);
      cell.min_depth = std::min(cell.min_depth, depth);
      cell.max_depth = std::max(cell.max_depth, depth);
    }
    ++cell.count;
    const int bin = std::min(static_cast<int>(z * inverse_voxel), z_bins - 1);
    bins[static_cast<size_t>(index) * words_per_cell + bin / 64] |= uint64_t{1} << (bin % 64);
    return index;
  }

  // The floor-plane centre (x, y) of cell `index`, metres.
  float CentreX(uint32_t index) const;
  float CentreY(uint32_t index) const;
  // Occupied height bins (voxels) of cell `index`.
  size_t Voxels(uint32_t index) const;
  // Empties cell `index` (readings and bins); it stays in `occupied` until the caller drops it.
  void Empty(uint32_t index);

  int cells_per_side = 0;
  int z_bins = 0;
  int words_per_cell = 0;
  float voxel = 0;
  float inverse_voxel = 0;
  float half_extent = 0;           // Distance from the grid's edge to the vehicle origin.
  std::vector<Cell> cells;         // Row-major, cells_per_side x cells_per_side.
  std::vector<uint64_t> bins;      // Occupied height bins, words_per_cell per cell.
  std::vector<uint32_t> occupied;  // Cells with readings, in the order of their first reading.
  // Pairs of cells whose readings touch in the depth image (ImageLinker); cleared by
  // GatherClusters.
  std::vector<std::pair<uint32_t, uint32_t>> image_links;
};

// Finds the cells that belong together because their readings touch in the depth image: two
// neighbouring kept pixels (right and below, at the pixel stride) whose depths differ by at most
// max_depth_step_m * max(1, depth^2) are one surface, since a sensor's depth resolution falls
// with the square of the depth. A person in front of a wall or a desk is a jump in depth there,
// however close the two are on the floor.
class ImageLinker {
 public:
  ImageLinker() = default;
  ImageLinker(int width, int stride, double max_depth_step_m);

  // Forgets the previous frame.
  void StartFrame();
  // One kept reading at pixel (u, v) in cell `cell`; readings come in row-major order. Appends
  // a link to `links` for each neighbour in another cell that it touches.
  void Add(
      int u, int v, float depth, uint32_t cell, std::vector<std::pair<uint32_t, uint32_t>>& links) {
    if (last_v_ == v && last_u_ == u - stride_) Link(last_depth_, last_cell_, depth, cell, links);
    const size_t column = static_cast<size_t>(u / stride_);
    if (row_of_[column] == v - stride_) {
      Link(depth_of_[column], cell_of_[column], depth, cell, links);
    }
    last_u_ = u;
    last_v_ = v;
    last_depth_ = depth;
    last_cell_ = cell;
    row_of_[column] = v;
    depth_of_[column] = depth;
    cell_of_[column] = cell;
  }

 private:
  void Link(float depth_a,
            uint32_t cell_a,
            float depth_b,
            uint32_t cell_b,
            std::vector<std::pair<uint32_t, uint32_t>>& links) const {
    if (cell_a == cell_b) return;
    const float square = std::max(1.0f, depth_b * depth_b);
    if (std::abs(depth_a - depth_b) > max_step_ * square) return;
    if (!links.empty() && links.back() == std::make_pair(cell_a, cell_b)) return;
    links.emplace_back(cell_a, cell_b);
  }

  int stride_ = 1;
  float max_step_ = 0;
  int last_u_ = -1, last_v_ = -1;
  float last_depth_ = 0;
  uint32_t last_cell_ = 0;
  // Per column (u / stride) of the image: the row, depth and cell of its last kept reading.
  std::vector<int> row_of_;
  std::vector<float> depth_of_;
  std::vector<uint32_t> cell_of_;
};

// Empties and forgets the occupied cells with fewer than min_cell_readings readings (sensor noise)
// and returns how many there were; the others keep their order.
size_t DropNoiseCells(CellGrid& grid, int min_cell_readings);

// How many image links two cells need to be one surface: at least min_links, and at least
// `share` of the pixels along a cell's edge at the cells' depth (edge_pixels_at_1m / depth), since
// a near surface gives many links per cell boundary and a far one few.
// Sets of fewer than fragment_voxels voxels after that (0: none) join the nearest larger set
// within fragment_radius_m on the floor, one set each (JoinFragments).
struct LinkRule {
  double min_links = 1;
  double share = 0;
  double edge_pixels_at_1m = 0;
  size_t fragment_voxels = 0;
  double fragment_radius_m = 0;

  double Needed(const Cell& a, const Cell& b) const;
};

// Cluster labels of the occupied cells: cells whose centres are closer than cluster_radius_m on
// the floor plane (none when it is 0) share a label, and so do two cells joined by the image
// links `rule` asks for (grid.image_links; links to cells dropped as noise are ignored: stray
// readings at depth edges must not bridge two objects). Labels count from 0 in the order of each
// cluster's first cell.
struct CellLabels {
  std::vector<int> of_cell;  // Per entry of grid.occupied.
  int cluster_count = 0;
};
CellLabels LabelClusters(const CellGrid& grid, double cluster_radius_m, const LinkRule& rule = {});

// One cluster per label with its box, footprint, voxel and reading counts and distance_m (width_m
// and height_m are left to ReportClusters). The footprint is fitted to each cell's outline (at
// most 8 points per cell rather than every reading). Empties the grid for the next frame.
std::vector<Cluster> GatherClusters(CellGrid& grid, const CellLabels& labels);

// Adds to `result` the clusters with at least min_cluster_points voxels, with their width and
// height, nearest first, and fills the voxel and cluster counts of its stats.
void ReportClusters(std::vector<Cluster> clusters,
                    int min_cluster_points,
                    SegmentationResult& result);

}  // namespace woc::segmentation
