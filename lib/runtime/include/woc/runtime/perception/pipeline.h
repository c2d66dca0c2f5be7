// The one call a truck makes per frame: RGB + depth in, obstacles out.
//
//   depth -> DepthSegmenter (clusters, plane check) -> ProjectBoxToRgb (ROIs) -> SizeTable
//   (candidate classes) -> [Tracker, when tracking is on: ids, motion, which obstacles to
//   classify] -> [ObstacleClassifier, when one is set: class and scores]
//
// Segmentation never depends on the classifier: a Pipeline without one reports every obstacle
// with its box, ROI and candidate classes, and an empty class.
//
// With tracking (PipelineOptions::tracking), each frame's obstacles go through a Tracker first
// and only the obstacles its classification policy picks are given to the classifier (in a
// vector of just those; the results are copied back and fused into their tracks). Every tracked
// obstacle then carries its track's id, fused class and posterior, also in frames in which it
// was not classified itself. Without tracking the output is what it was before tracking existed.
#pragma once

#include <cstddef>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/geometry/ground_plane.h"
#include "woc/runtime/geometry/roi.h"
#include "woc/runtime/perception/depth_segmentation.h"
#include "woc/runtime/perception/floor_tracking.h"
#include "woc/runtime/perception/obstacle.h"
#include "woc/runtime/perception/size_filter.h"
#include "woc/runtime/perception/tracker.h"

namespace woc {

// Where a classification step spent its time, for the paper's Table 4.
struct ClassificationTimings {
  double feature_ms = 0;   // Cropping and feature extraction (the CNN).
  double decision_ms = 0;  // The linear SVMs and the size prior.
};

// The classification step the Pipeline runs after segmentation, e.g. CNN features + linear SVMs
// from a model bundle (BundleObstacleClassifier). Implementations set class_name and scores of
// the obstacles they can classify (IsClassifiable: visible ROI, at least one candidate class)
// and leave the rest untouched.
class ObstacleClassifier {
 public:
  virtual ~ObstacleClassifier() = default;
  // `rgb` is the frame's 8-bit BGR image; ROIs refer to it. Not called concurrently: a pipeline
  // calls it from its own thread, so an implementation need not be thread-safe, but one
  // instance must not be given to two pipelines that run at the same time.
  virtual ClassificationTimings Classify(const cv::Mat& rgb, std::vector<Obstacle>& obstacles) = 0;
};

struct PipelineOptions {
  SegmentationOptions segmentation;                // Floor removal, range, voxels, clustering.
  PlaneCheckOptions plane_check;                   // Per-frame check that the floor is valid.
  FloorTrackingOptions floor;                      // The floor of each frame (refit, bounds).
  RoiOptions roi;                                  // Projection of boxes into the RGB image.
  SizeTable size_table = SizeTable::PaperTable();  // Table 1 of the paper, or the user's.
  std::optional<TrackerOptions> tracking;          // Tracking on with these options; off unset.
  double frame_interval_s = 1.0 / 30;              // With tracking: the time between frames
                                                   // the two-argument Process assumes.

  // Throws InputError naming the stage and option when a value is out of range.
  void Check() const;
};

struct FrameTimings {
  double segmentation_ms = 0;    // Depth to clusters, including the plane check.
  double roi_ms = 0;             // Projection and size filter.
  double classification_ms = 0;  // The classifier, 0 without one...
  double feature_ms = 0;         // ...of which feature extraction, as the classifier reports...
  double decision_ms = 0;        // ...and the SVM decisions.
  double tracking_ms = 0;        // Association, classification policy and fusion; 0 without.
  double total_ms = 0;
};

struct FrameResult {
  std::vector<Obstacle> obstacles;  // Nearest first.
  // The floor the frame used and its check; floor == kLost: warn that the sensor may have moved.
  PlaneCheck plane_check;
  SegmentationStats segmentation;
  FrameTimings timings;
  // Obstacles given to the classifier in this frame (the CNN crops): without tracking every
  // classifiable one (IsClassifiable), with tracking those the tracker chose; 0 without a
  // classifier.
  size_t classified_obstacles = 0;
  std::vector<Track> tracks;        // With tracking: the tracks after this frame, in id order.
  std::vector<Track> ended_tracks;  // With tracking: the tracks this frame ended.
  // The truck's pose the frame had: given to Process, or computed by ProcessWithCameraPose in
  // the floor world (floor_tracking.h); unset without one.
  std::optional<RigidTransform> world_from_vehicle;
};

// Threads: a Pipeline is not thread-safe (its segmenter, floor, tracker and classifier keep
// per-frame state): run one pipeline per camera, each on its own thread, and call its methods
// from that thread only. Pipelines on different threads share nothing unless given the same
// classifier: give each its own ObstacleClassifier (e.g. a BundleObstacleClassifier with its own
// extractor); what they may share is a loaded bundle's Classifier, which is read-only.
class Pipeline {
 public:
  // Throws InputError when the calibration or options are invalid.
  explicit Pipeline(Calibration calibration, PipelineOptions options = {});
  ~Pipeline();
  Pipeline(Pipeline&&) noexcept;
  Pipeline& operator=(Pipeline&&) noexcept;

  // Plugs in (or with nullptr removes) the classification step. The options stay as they are:
  // for a model bundle use MakeBundlePipeline (classification/bundle_pipeline.h), which also
  // gives the pipeline the bundle's size table and, with tracking, the kind of its scores.
  void SetClassifier(std::shared_ptr<ObstacleClassifier> classifier);
  bool has_classifier() const;

  const Calibration& calibration() const;
  const PipelineOptions& options() const;

  // One frame: `rgb` 8-bit BGR (CV_8UC3) of the calibration's RGB size, `depth` CV_16UC1 of its
  // depth size. Throws InputError naming the frame and what was expected otherwise. Without a
  // camera pose the floor is refitted from the previous frame's (FloorTracker::Refit; the taught
  // one with options().floor.refit off). Logs a warning when the floor is lost (the plane check
  // finds the plane used is not the floor). With tracking, the frame's time is the previous
  // frame's plus options().frame_interval_s (0 for the first frame), without a pose.
  FrameResult Process(const cv::Mat& rgb, const cv::Mat& depth);
  // The same at time `time_s` (seconds, increasing from frame to frame) with the truck's pose
  // (nullptr without poses; give one in every frame or in none), as Tracker::Update takes them
  // and fails on them (InputError). Without tracking, time and pose are not used.
  FrameResult Process(const cv::Mat& rgb,
                      const cv::Mat& depth,
                      double time_s,
                      const RigidTransform* world_from_vehicle = nullptr);
  // The same with the depth camera's pose instead of the truck's (world_from_camera, as
  // groundtruth.txt gives it; give one in every frame): the taught floor is carried into the
  // frame (FloorTracker::Carry, anchored by the first frame after construction or
  // ResetTracking) and the tracker gets the truck's pose from this frame's vehicle frame, in the
  // floor world, whose z is the floor's normal whatever the pose world's axes are.
  FrameResult ProcessWithCameraPose(const cv::Mat& rgb,
                                    const cv::Mat& depth,
                                    double time_s,
                                    const RigidTransform& world_from_camera);

  // With tracking: forgets every track (a new recording starts); ids start again at 1. Also
  // forgets the floor's anchor and its previous plane.
  void ResetTracking();

 private:
  FrameResult ProcessFrame(const cv::Mat& rgb,
                           const cv::Mat& depth,
                           double time_s,
                           const RigidTransform* world_from_vehicle,
                           const RigidTransform* world_from_camera);
  // Tracking, the classification of the obstacles it picks and their fused classes.
  void ClassifyTracked(const cv::Mat& rgb,
                       double time_s,
                       const RigidTransform* world_from_vehicle,
                       FrameResult& result);

  Calibration calibration_;
  PipelineOptions options_;
  DepthSegmenter segmenter_;
  FloorTracker floor_;
  std::shared_ptr<ObstacleClassifier> classifier_;
  std::optional<Tracker> tracker_;
  std::optional<double> last_time_s_;
};

// Throws InputError when `rgb` is not CV_8UC3 of width x height; `what` names the frame.
void CheckRgbFrame(const cv::Mat& rgb, int width, int height, const std::string& what);

// The JSON form of one obstacle: box_m {min, max}, point_count, raw_point_count, distance_m,
// footprint {center_m [x, y], long_side_m, short_side_m, yaw_deg (of the long side from vehicle
// x, in (-90, 90])}, width_m, height_m, roi {x, y, width, height, visible, at_border,
// behind_camera}, candidate_classes, class, scores, and with tracking track_id.
nlohmann::json ObstacleToJson(const Obstacle& obstacle);

}  // namespace woc
