// Obstacles from a depth frame (the paper's Section 2.1): back-project the depth image, move the
// points into the vehicle frame, drop the floor and everything out of range, subsample with a
// voxel grid and group the rest into clusters by their distance on the floor plane. Each cluster's
// size is read off its oriented footprint (the minimum-area rectangle of its cells on the floor),
// so a turned pallet measures what it is.
//
// Clustering is done on floor-plane cells, not on single voxels: the voxel grid is stored as
// columns of voxel_size_m x voxel_size_m cells, each with its occupied height bins, point count
// and extent. Cells with very few readings are sensor noise and left out. Cells whose centres are
// closer than cluster_radius_m on the floor plane belong to the same cluster (a radius search over
// the cells with a nanoflann kd-tree). Because every voxel of a column shares the cell centre, this
// gives the same clusters as a radius search over the voxel centres' floor-plane coordinates, with
// a fraction of the queries and neighbours.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/geometry/footprint.h"
#include "woc/runtime/geometry/ground_plane.h"

namespace woc {

struct SegmentationOptions {
  double ground_threshold_m = 0.05;  // Points up to this height above the floor are floor.
  double max_range_m = 5.0;          // r_m: farther points (floor-plane distance) are dropped.
  double max_height_m = 3.0;         // Points above this height (ceiling, lights) are dropped.
  double voxel_size_m = 0.05;        // Edge of the voxel grid and of the floor-plane cells.
  double cluster_radius_m = 0.5;     // r_c: cells closer than this join one cluster.
  int min_cluster_points = 10;       // Clusters with fewer occupied voxels are dropped.
  int min_cell_readings = 5;         // Cells (voxel columns) with fewer readings are noise; an
                                     // object 5 m away gives ~25 per cell at pixel_stride 1.
  int pixel_stride = 1;              // Use every n-th pixel in both directions.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// One obstacle found in the depth image.
struct Cluster {
  Box3d box;                   // Extent of its depth points in the vehicle frame, metres.
  // The minimum-area rectangle on the floor, at any yaw, holding the outlines of its cells'
  // readings (octagons bounded by x, y, x + y and x - y): a fraction of a cell larger than the
  // readings' own rectangle.
  Footprint footprint;
  size_t point_count = 0;      // Occupied voxels (points after subsampling).
  size_t raw_point_count = 0;  // Depth readings that fell into those voxels.
  double distance_m = 0;       // Nearest floor-plane distance of a reading to the vehicle origin.
  double width_m = 0;          // The footprint's long side (the size filter's width).
  double height_m = 0;         // Top of the box above the floor (box.max.z).
};

struct SegmentationStats {
  size_t valid_readings = 0;  // Pixels with a non-zero depth.
  size_t kept_points = 0;     // Readings above the floor, within range and height.
  size_t voxels = 0;          // Occupied voxels.
  size_t cells = 0;           // Occupied floor-plane cells.
  size_t noise_cells = 0;     // Of those, cells left out for having too few readings.
  size_t clusters = 0;        // Clusters reported.
  size_t small_clusters = 0;  // Clusters dropped for having fewer than min_cluster_points.
};

struct SegmentationResult {
  std::vector<Cluster> clusters;  // Sorted by distance_m, nearest first.
  PlaneCheck plane_check;         // Whether the floor is still where the calibration says.
  SegmentationStats stats;
};

// Segments depth frames of one calibrated camera. Construction precomputes each pixel's ray in
// the vehicle frame; Segment reuses its buffers, so keep one segmenter per camera. Not
// thread-safe: use one per thread.
class DepthSegmenter {
 public:
  // Throws InputError when the calibration or the options are invalid.
  explicit DepthSegmenter(const Calibration& calibration,
                          SegmentationOptions options = {},
                          PlaneCheckOptions plane_check = {});
  ~DepthSegmenter();
  DepthSegmenter(DepthSegmenter&&) noexcept;
  DepthSegmenter& operator=(DepthSegmenter&&) noexcept;

  const SegmentationOptions& options() const;

  // Clusters of a depth frame: CV_16UC1 of the calibration's depth size, 0 = no reading, value /
  // depth_scale_per_m = depth in metres. Throws InputError naming the expected type or size.
  SegmentationResult Segment(const cv::Mat& depth);

  // The readings of a frame in the vehicle frame that Segment would cluster (above the floor,
  // within range and height), before subsampling; for baselines and visualisation.
  std::vector<Eigen::Vector3f> ObstaclePoints(const cv::Mat& depth) const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// Throws InputError when `depth` is not CV_16UC1 of width x height; `what` names the frame.
void CheckDepthFrame(const cv::Mat& depth, int width, int height, const std::string& what);

}  // namespace woc
