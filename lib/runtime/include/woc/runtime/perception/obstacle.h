// One obstacle of a frame, as the Pipeline reports it and the Tracker and the ObstacleClassifier
// take it: its box from the depth segmentation, its window in the RGB image, the classes its size
// allows and, once classified, its class and scores.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "woc/runtime/geometry/roi.h"
#include "woc/runtime/perception/depth_segmentation.h"

namespace woc {

struct ClassScore {
  std::string class_name;
  double score = 0;  // The classifier's decision value or vote share (or a probability, for a
                     // bundle with Platt sigmoids and for a track's fused posterior); larger =
                     // more likely.
};

struct Obstacle {
  Cluster cluster;  // 3-D box in the vehicle frame, point counts, distance, width, height.
  Roi roi;          // Window in the RGB image and its border / behind-camera flags.
  std::vector<std::string> candidate_classes;  // Classes of the size table its size fits.
  // Filled by the classification step; empty without one, or when the ROI is not visible or
  // no class fits its size. With tracking, the class and scores are the track's fused belief
  // (Track::class_name and Track::posterior), also in frames where the obstacle itself was not
  // classified.
  std::string class_name;
  std::vector<ClassScore> scores;
  int64_t track_id = 0;  // With tracking, the id of the obstacle's track; 0 without tracking.
};

// Whether a classification step can classify the obstacle: its ROI is visible and not empty and
// its size fits at least one class. These are the obstacles an ObstacleClassifier classifies.
bool IsClassifiable(const Obstacle& obstacle);

}  // namespace woc
