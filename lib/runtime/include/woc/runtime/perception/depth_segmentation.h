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
#include "woc/runtime/geometry/roi.h"

namespace woc {

struct SegmentationOptions {
  double ground_threshold_m = 0.05;  // Points up to this height above the floor are floor.
  double max_range_m = 5.0;          // r_m: farther points (floor-plane distance) are dropped.
  double max_height_m = 3.0;         // Points above this height (ceiling, lights) are dropped.
  double voxel_size_m = 0.05;        // Edge of the voxel grid and of the floor-plane cells.
  double cluster_radius_m = 0.5;     // r_c: cells closer than this join one cluster (0: none).
  // Also join cells whose readings touch in the depth image with a depth step of at most
  // max_depth_step_m * max(1, depth^2), where at least min_image_links pixel pairs and
  // min_image_link_share of the pixels along a cell's edge at their depth join them (ImageLinker
  // and LinkRule in depth_segmentation_phases.h). With cluster_radius_m 0 an object is what is
  // one surface in the depth image, so a jump in depth (a person in front of a desk or a wall)
  // parts two objects that touch on the floor: see SceneSegmentation.
  bool link_image_neighbours = false;
  double max_depth_step_m = 0.02;  // At 1 m; grows with the square of the depth.
  int min_image_links = 3;
  double min_image_link_share = 1.0;
  // After that, a cluster of fewer than fragment_voxels voxels (0: none; an arm parted from its
  // body by a jump in depth, a stray piece of a desk) joins the one larger cluster with a cell
  // nearest to one of its cells within fragment_radius_m on the floor, never two of them.
  int fragment_voxels = 0;
  double fragment_radius_m = 0.15;
  int min_cluster_points = 10;       // Clusters with fewer occupied voxels are dropped.
  int min_cell_readings = 5;         // Cells (voxel columns) with fewer readings are noise; an
                                     // object 5 m away gives ~25 per cell at pixel_stride 1.
  int pixel_stride = 1;              // Use every n-th pixel in both directions.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// The paper's segmentation is SegmentationOptions{}: clusters by distance on the floor plane
// (r_c = 0.5 m). In a real room that joins people with each other, with desks and with walls
// (woc found 11 % of the people in the bonn-crowd recording with it). This is the segmentation
// for such scenes: cells joined only where their readings are one surface in the depth image,
// small fragments given to their nearest larger neighbour (85 % there; use it with
// RoiOptions::from_depth_pixels). It also parts furniture into pieces that the size filter may
// pass, so it is not yet the default.
SegmentationOptions SceneSegmentation();

// One obstacle found in the depth image.
struct Cluster {
  Box3d box;                   // Extent of its depth points in the vehicle frame, metres.
  // The minimum-area rectangle on the floor, at any yaw, holding the outlines of its cells'
  // readings (octagons bounded by x, y, x + y and x - y): a fraction of a cell larger than the
  // readings' own rectangle.
  Footprint footprint;
  // Its readings' window in the depth image (widened by pixel_stride - 1 to the right and
  // below, so that skipped pixels count) and their depth range: the pipeline's RGB window.
  DepthWindow depth_window;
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
// the calibration's vehicle frame, SetVehicleFrame turns them into another one (a floor that
// moved); Segment reuses its buffers, so keep one segmenter per camera. Not thread-safe: use one
// per thread.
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

  // The vehicle frame the next Segment uses: the calibration's until SetVehicleFrame.
  const RigidTransform& vehicle_from_camera() const;
  // Segment (and ObstaclePoints) from now on in this vehicle frame (its z = 0 the floor), with
  // the plane check's floor region in it. Recomputes every pixel's ray (about as long as a
  // Segment) unless the frame is within 1e-5 (metres, rotation entries) of the current one.
  // Throws InputError when the transform is not a rotation and translation (RigidTransform::Check).
  void SetVehicleFrame(const RigidTransform& vehicle_from_camera);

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
