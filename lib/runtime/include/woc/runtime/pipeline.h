// The one call a truck makes per frame: RGB + depth in, obstacles out.
//
//   depth -> DepthSegmenter (clusters, plane check) -> ProjectBoxToRgb (ROIs) -> SizeTable
//   (candidate classes) -> [ObstacleClassifier, when one is set: class and scores]
//
// Segmentation never depends on the classifier: a Pipeline without one reports every obstacle
// with its box, ROI and candidate classes, and an empty class.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "woc/runtime/camera.h"
#include "woc/runtime/depth_segmentation.h"
#include "woc/runtime/ground_plane.h"
#include "woc/runtime/roi.h"
#include "woc/runtime/size_filter.h"

namespace woc {

struct ClassScore {
  std::string class_name;
  double score = 0;  // The classifier's decision value or vote share; larger = more likely.
};

struct Obstacle {
  Cluster cluster;  // 3-D box in the vehicle frame, point counts, distance, width, height.
  Roi roi;          // Window in the RGB image and its border / behind-camera flags.
  std::vector<std::string> candidate_classes;  // Classes of the size table its size fits.
  // Filled by the classification step; empty without one, or when the ROI is not visible or
  // no class fits its size.
  std::string class_name;
  std::vector<ClassScore> scores;
};

// Where a classification step spent its time, for the paper's Table 4.
struct ClassificationTimings {
  double feature_ms = 0;   // Cropping and feature extraction (the CNN).
  double decision_ms = 0;  // The linear SVMs and the size prior.
};

// The classification step the Pipeline runs after segmentation, e.g. CNN features + linear SVMs
// from a model bundle (BundleObstacleClassifier). Implementations set class_name and scores of
// the obstacles they can classify (visible ROI, at least one candidate class) and leave the rest
// untouched.
class ObstacleClassifier {
 public:
  virtual ~ObstacleClassifier() = default;
  // `rgb` is the frame's 8-bit BGR image; ROIs refer to it. Not called concurrently.
  virtual ClassificationTimings Classify(const cv::Mat& rgb, std::vector<Obstacle>& obstacles) = 0;
};

struct PipelineOptions {
  SegmentationOptions segmentation;                // Floor removal, range, voxels, clustering.
  PlaneCheckOptions plane_check;                   // Per-frame check that the floor is valid.
  RoiOptions roi;                                  // Projection of boxes into the RGB image.
  SizeTable size_table = SizeTable::PaperTable();  // Table 1 of the paper, or the user's.

  // Throws InputError naming the stage and option when a value is out of range.
  void Check() const;
};

struct FrameTimings {
  double segmentation_ms = 0;    // Depth to clusters, including the plane check.
  double roi_ms = 0;             // Projection and size filter.
  double classification_ms = 0;  // The classifier, 0 without one...
  double feature_ms = 0;         // ...of which feature extraction, as the classifier reports...
  double decision_ms = 0;        // ...and the SVM decisions.
  double total_ms = 0;
};

struct FrameResult {
  std::vector<Obstacle> obstacles;  // Nearest first.
  PlaneCheck plane_check;           // status != kValid: warn that the sensor may have moved.
  SegmentationStats segmentation;
  FrameTimings timings;
};

class Pipeline {
 public:
  // Throws InputError when the calibration or options are invalid.
  explicit Pipeline(Calibration calibration, PipelineOptions options = {});
  ~Pipeline();
  Pipeline(Pipeline&&) noexcept;
  Pipeline& operator=(Pipeline&&) noexcept;

  // Plugs in (or with nullptr removes) the classification step.
  void SetClassifier(std::shared_ptr<ObstacleClassifier> classifier);
  bool has_classifier() const;

  const Calibration& calibration() const;
  const PipelineOptions& options() const;

  // One frame: `rgb` 8-bit BGR (CV_8UC3) of the calibration's RGB size, `depth` CV_16UC1 of its
  // depth size. Throws InputError naming the frame and what was expected otherwise. Logs a
  // warning when the plane check fails.
  FrameResult Process(const cv::Mat& rgb, const cv::Mat& depth);

 private:
  Calibration calibration_;
  PipelineOptions options_;
  DepthSegmenter segmenter_;
  std::shared_ptr<ObstacleClassifier> classifier_;
};

// Throws InputError when `rgb` is not CV_8UC3 of width x height; `what` names the frame.
void CheckRgbFrame(const cv::Mat& rgb, int width, int height, const std::string& what);

// The JSON form of one obstacle: box_m {min, max}, point_count, raw_point_count, distance_m,
// width_m, height_m, roi {x, y, width, height, visible, at_border, behind_camera},
// candidate_classes, class, scores.
nlohmann::json ObstacleToJson(const Obstacle& obstacle);

}  // namespace woc
