#include "woc/runtime/perception/pipeline.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/log.h"

namespace woc {
namespace {

using internal::Stopwatch;

constexpr double kPi = 3.14159265358979323846;

// Prefixes the option's record with its stage so a message reads "segmentation.max_range_m".
template <class Options>
void CheckStage(const Options& options, const std::string& stage) {
  try {
    options.Check();
  } catch (const InputError& error) {
    ErrorContext context = error.context();
    context.record = stage + (context.record.empty() ? "" : "." + context.record);
    throw InputError(error.reason(), context);
  }
}

}  // namespace

void PipelineOptions::Check() const {
  CheckStage(segmentation, "segmentation");
  CheckStage(plane_check, "plane_check");
  CheckStage(floor, "floor");
  CheckStage(roi, "roi");
  if (tracking) CheckStage(*tracking, "tracking");
  RequireOption(std::isfinite(frame_interval_s) && frame_interval_s > 0,
                "frame_interval_s",
                "a time > 0 s",
                frame_interval_s);
}

bool IsClassifiable(const Obstacle& obstacle) {
  return obstacle.roi.visible && !obstacle.roi.rect.empty() && !obstacle.candidate_classes.empty();
}

void CheckRgbFrame(const cv::Mat& rgb, int width, int height, const std::string& what) {
  if (rgb.empty() || rgb.type() != CV_8UC3) {
    std::string found = "an empty image";
    if (!rgb.empty()) {
      found = std::to_string(8 * static_cast<int>(rgb.elemSize1())) + "-bit with " +
              std::to_string(rgb.channels()) + " channel(s)";
    }
    throw InputError(ExpectedFound("an 8-bit BGR image (CV_8UC3)", found), {"", 0, what});
  }
  if (rgb.cols != width || rgb.rows != height) {
    throw InputError(ExpectedFound(std::to_string(width) + "x" + std::to_string(height) +
                                       " pixels (the calibration's RGB size)",
                                   std::to_string(rgb.cols) + "x" + std::to_string(rgb.rows)),
                     {"", 0, what});
  }
}

Pipeline::Pipeline(Calibration calibration, PipelineOptions options)
    : calibration_(std::move(calibration)),
      options_((options.Check(), std::move(options))),
      segmenter_(calibration_, options_.segmentation, options_.plane_check),
      floor_(calibration_, options_.floor, options_.plane_check) {
  if (options_.tracking) tracker_.emplace(*options_.tracking);
}

Pipeline::~Pipeline() = default;
Pipeline::Pipeline(Pipeline&&) noexcept = default;
Pipeline& Pipeline::operator=(Pipeline&&) noexcept = default;

void Pipeline::SetClassifier(std::shared_ptr<ObstacleClassifier> classifier) {
  classifier_ = std::move(classifier);
}

bool Pipeline::has_classifier() const { return classifier_ != nullptr; }
const Calibration& Pipeline::calibration() const { return calibration_; }
const PipelineOptions& Pipeline::options() const { return options_; }

void Pipeline::ResetTracking() {
  if (options_.tracking) tracker_.emplace(*options_.tracking);
  last_time_s_.reset();
  floor_.Reset();
}

FrameResult Pipeline::Process(const cv::Mat& rgb, const cv::Mat& depth) {
  const double time_s = last_time_s_ ? *last_time_s_ + options_.frame_interval_s : 0;
  return Process(rgb, depth, time_s, nullptr);
}

FrameResult Pipeline::Process(const cv::Mat& rgb,
                              const cv::Mat& depth,
                              double time_s,
                              const RigidTransform* world_from_vehicle) {
  return ProcessFrame(rgb, depth, time_s, world_from_vehicle, nullptr);
}

FrameResult Pipeline::ProcessWithCameraPose(const cv::Mat& rgb,
                                            const cv::Mat& depth,
                                            double time_s,
                                            const RigidTransform& world_from_camera) {
  return ProcessFrame(rgb, depth, time_s, nullptr, &world_from_camera);
}

FrameResult Pipeline::ProcessFrame(const cv::Mat& rgb,
                                   const cv::Mat& depth,
                                   double time_s,
                                   const RigidTransform* world_from_vehicle,
                                   const RigidTransform* world_from_camera) {
  CheckRgbFrame(rgb, calibration_.rgb.width, calibration_.rgb.height, "rgb frame");
  CheckDepthFrame(depth, calibration_.depth.width, calibration_.depth.height, "depth frame");
  FrameResult result;
  const Stopwatch frame_time;

  const FloorEstimate floor =
      world_from_camera ? floor_.Carry(*world_from_camera, depth) : floor_.Refit(depth);
  segmenter_.SetVehicleFrame(floor.vehicle_from_camera);
  SegmentationResult segmentation = segmenter_.Segment(depth);
  result.plane_check = segmentation.plane_check;
  result.plane_check.floor = floor.source;
  result.plane_check.plane = floor.plane;
  result.plane_check.vehicle_from_camera = floor.vehicle_from_camera;
  result.segmentation = segmentation.stats;
  result.timings.segmentation_ms = frame_time.Milliseconds();
  // Too few floor readings to judge is no sign of a wrong floor (a wall close ahead).
  if (result.plane_check.status == PlaneStatus::kMoved) {
    result.plane_check.floor = FloorSource::kLost;
    std::ostringstream message;
    message << "ground plane check: floor lost, " << ToString(floor.source) << " plane ("
            << result.plane_check.floor_points << " of " << result.plane_check.region_points
            << " floor-region readings on it): has the sensor moved? Re-run the teach-in "
               "(woc calibrate) if so";
    LogWarning(message.str());
  }
  if (world_from_camera) {
    result.world_from_vehicle = floor_.FloorWorldFromVehicle(*world_from_camera);
  } else if (world_from_vehicle) {
    result.world_from_vehicle = *world_from_vehicle;
  }

  const Stopwatch roi_time;
  // The boxes are in this frame's vehicle frame, which the floor may have moved.
  Calibration frame_calibration = calibration_;
  frame_calibration.vehicle_from_camera = floor.vehicle_from_camera;
  result.obstacles.reserve(segmentation.clusters.size());
  for (const Cluster& cluster : segmentation.clusters) {
    Obstacle obstacle;
    obstacle.cluster = cluster;
    obstacle.roi =
        options_.roi.from_depth_pixels
            ? ProjectDepthWindowToRgb(cluster.depth_window, frame_calibration, options_.roi)
            : ProjectBoxToRgb(cluster.box, frame_calibration, options_.roi);
    obstacle.candidate_classes =
        options_.size_table.CandidateClasses(cluster.width_m, cluster.height_m);
    result.obstacles.push_back(std::move(obstacle));
  }
  result.timings.roi_ms = roi_time.Milliseconds();

  if (tracker_) {
    ClassifyTracked(
        rgb, time_s, result.world_from_vehicle ? &*result.world_from_vehicle : nullptr, result);
  } else if (classifier_) {
    const Stopwatch classify_time;
    const ClassificationTimings timings = classifier_->Classify(rgb, result.obstacles);
    result.timings.feature_ms = timings.feature_ms;
    result.timings.decision_ms = timings.decision_ms;
    result.timings.classification_ms = classify_time.Milliseconds();
    result.classified_obstacles = static_cast<size_t>(
        std::count_if(result.obstacles.begin(), result.obstacles.end(), IsClassifiable));
  }
  result.timings.total_ms = frame_time.Milliseconds();
  return result;
}

void Pipeline::ClassifyTracked(const cv::Mat& rgb,
                               double time_s,
                               const RigidTransform* world_from_vehicle,
                               FrameResult& result) {
  const Stopwatch tracking_time;
  std::vector<Obstacle>& obstacles = result.obstacles;
  tracker_->Update(obstacles, time_s, world_from_vehicle);
  last_time_s_ = time_s;
  std::vector<size_t> chosen;
  if (classifier_) chosen = tracker_->SelectForClassification();
  double classification_ms = 0;
  if (!chosen.empty()) {
    // The classifier classifies every obstacle it is given, so it gets only the chosen ones.
    std::vector<Obstacle> subset;
    subset.reserve(chosen.size());
    for (const size_t i : chosen) subset.push_back(obstacles[i]);
    const Stopwatch classify_time;
    const ClassificationTimings timings = classifier_->Classify(rgb, subset);
    classification_ms = classify_time.Milliseconds();
    result.timings.feature_ms = timings.feature_ms;
    result.timings.decision_ms = timings.decision_ms;
    result.timings.classification_ms = classification_ms;
    for (size_t k = 0; k < chosen.size(); ++k) tracker_->AddClassification(chosen[k], subset[k]);
    result.classified_obstacles = chosen.size();
  }
  for (size_t i = 0; i < obstacles.size(); ++i) {
    const Track& track = tracker_->TrackOf(i);
    obstacles[i].track_id = track.id;
    if (track.classifications == 0) continue;
    obstacles[i].class_name = track.class_name;
    obstacles[i].scores = track.posterior;
  }
  result.tracks = tracker_->tracks();
  result.ended_tracks = tracker_->ended();
  result.timings.tracking_ms = tracking_time.Milliseconds() - classification_ms;
}

nlohmann::json ObstacleToJson(const Obstacle& obstacle) {
  const Cluster& c = obstacle.cluster;
  const Footprint& f = c.footprint;
  nlohmann::json scores = nlohmann::json::array();
  for (const ClassScore& score : obstacle.scores) {
    scores.push_back({{"class", score.class_name}, {"score", score.score}});
  }
  const cv::Rect& r = obstacle.roi.rect;
  nlohmann::json json = {{"box_m",
                          {{"min", {c.box.min.x(), c.box.min.y(), c.box.min.z()}},
                           {"max", {c.box.max.x(), c.box.max.y(), c.box.max.z()}}}},
                         {"point_count", c.point_count},
                         {"raw_point_count", c.raw_point_count},
                         {"distance_m", c.distance_m},
                         {"footprint",
                          {{"center_m", {f.center.x(), f.center.y()}},
                           {"long_side_m", f.long_side_m},
                           {"short_side_m", f.short_side_m},
                           {"yaw_deg", f.yaw_rad * 180 / kPi}}},
                         {"width_m", c.width_m},
                         {"height_m", c.height_m},
                         {"roi",
                          {{"x", r.x},
                           {"y", r.y},
                           {"width", r.width},
                           {"height", r.height},
                           {"visible", obstacle.roi.visible},
                           {"at_border", obstacle.roi.at_border},
                           {"behind_camera", obstacle.roi.behind_camera}}},
                         {"candidate_classes", obstacle.candidate_classes},
                         {"class", obstacle.class_name},
                         {"scores", scores}};
  if (obstacle.track_id != 0) json["track_id"] = obstacle.track_id;
  return json;
}

}  // namespace woc
