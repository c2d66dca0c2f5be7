// `woc detect`: the runtime pipeline over a recording, with files a person can look at and, when
// the recording has labels.json, detection recall and precision against the labels.
//
// Output folder:
//   frames/<stem>.json      obstacles of each frame (ObstacleToJson) and its plane check: the
//                           floor used ("floor": taught, carried_by_pose, refitted or lost;
//                           "plane": normal, offset_m, height_m, pitch_deg, roll_deg in the
//                           camera frame) and how the readings agreed with it
//   annotated/<stem>.png    the RGB image with each ROI, its candidate classes and distance
//   crops/<class>/<stem>_<k>.png  ROI crops; <class> is the matched label's class with labels,
//                           else "unlabelled"
//   crops/index.jsonl       with labels: a dataset index of the matched crops, split
//                           "validation" (id, class, split, path, sha256, frame, distance_m), so
//                           `woc features OUT/crops` + `woc eval --split validation` give Table 3
//   summary.json            DetectionSummary::ToJson
//   report.html, report-thumbs/frames/  the run as a page to look at (detection_html.h)
//   annotated.avi           the annotated frames as a Motion-JPEG video at the recording's
//                           median frame rate (drive_pictures.h); not with --no-video or
//                           --no-annotated
//   tracks_topdown.png      with tracking: the confirmed tracks on the floor from above
//   tracks.json             with tracking: {"frames": frames tracked, "tracks": [each track's
//                           life (TrackLife::ToJson), in id order]}
//
// Tracking (DetectionOptions::pipeline.tracking set, `woc detect --track`): each frame goes to
// the pipeline at its RGB timestamp with the truck's pose when the recording has poses
// (recording.h; the pipeline places the truck in the floor world from each frame's carried
// floor; otherwise, or with use_poses off, the tracks live in the vehicle frame and the summary
// says why). The frame JSON then adds "tracks" and "ended_tracks" (TrackToJson), the
// obstacles their "track_id", and the annotated image each track's id, class and a velocity
// arrow (where it will be in 1 s). With a classifier the pipeline is MakeBundlePipeline's: the
// size table and the tracker's score kind are the bundle's, as on the truck.
// Against labels the summary adds the tracking metrics of tracking_metrics.h; the per-frame
// matching is MatchDetections between the labels and the obstacles of confirmed tracks.
// <stem> is the RGB image's file name without extension, made UTF-8 by Utf8ForJson (a byte that
// is not UTF-8 becomes the text \xHH) so that the JSON files can name it. Paths and messages in
// the JSON files are written the same way.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/perception/pipeline.h"
#include "woc/toolkit/detection/drive_pictures.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/detection/tracking_metrics.h"
#include "woc/toolkit/support/output_folder.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

// The split of the labelled crops that `woc detect` writes: the paper's warehouse validation.
constexpr const char* kValidationSplit = "validation";

struct DetectionOptions {
  PipelineOptions pipeline;     // Segmentation, plane check, ROIs, size table (without a
                                // classifier; with one the bundle's) and tracking.
  double match_iou = 0.5;       // Smallest ROI IoU at which a detection matches a label.
  bool write_annotated = true;  // Write annotated/<stem>.png.
  bool write_video = true;      // With write_annotated: annotated.avi (drive_pictures.h).
  bool write_crops = true;      // Write crops/<class>/<stem>_<k>.png.
  int max_frames = 0;           // Process at most this many frames; 0 = all.
  bool use_poses = true;        // With poses: carry the floor by them and track in the world.
  bool force = false;           // Write beside files woc did not write in the output folder (kept).
  std::string model_folder;     // The classifier's bundle folder, named in the summary and page.

  // Throws InputError naming the option when a value is out of range.
  void Check() const;
};

// Detection counts of one class against the labels.
struct ClassDetection {
  size_t labels = 0;              // Labelled objects of the class.
  size_t matched_labels = 0;      // Of those, matched by a detection.
  size_t candidates = 0;          // Detections whose candidate classes include the class.
  size_t matched_candidates = 0;  // Of those, matched to a label of the class.
  double recall = 0;              // matched_labels / labels.
  double precision = 0;           // matched_candidates / candidates: the size filter's precision.
  // With a classifier: matched detections of the class that got a class, and of those the ones
  // classified as the label says.
  size_t classified = 0;
  size_t correctly_classified = 0;
  double classification_accuracy = 0;  // correctly_classified / classified.
};

struct DetectionEvaluation {
  size_t labels = 0;
  size_t detections = 0;        // Detections with a visible ROI.
  size_t matched = 0;           // One-to-one matches with IoU >= match_iou.
  size_t unmatched_labels = 0;  // Missed objects.
  size_t unmatched_detections = 0;
  double recall = 0;     // matched / labels.
  double precision = 0;  // matched / detections.
  double mean_iou = 0;   // Over matches.
  std::map<std::string, ClassDetection> per_class;
  // For matched labels with a 3-D box: the means of CompareWithLabelBox, metres.
  size_t matches_3d = 0;
  double mean_center_error_m = 0;
  double mean_width_error_m = 0;
  double mean_height_error_m = 0;
};

// One track over a recording, for tracks.json. Frames are the recording's frame indices.
struct TrackLife {
  struct Sighting {
    int64_t frame = 0;
    double time_s = 0;
    Eigen::Vector2d position_m = Eigen::Vector2d::Zero();  // Track frame (Track::world_frame).
    double distance_m = 0;                                 // Floor-plane distance to the truck.
  };
  struct ClassChange {
    int64_t frame = 0;
    std::string class_name;
    double certainty = 0;
  };
  int64_t id = 0;
  bool world_frame = false;
  bool confirmed = false;            // Was confirmed at some frame.
  Sighting first_seen;               // Its first detection; distance_m is Cluster::distance_m then.
  Sighting last_seen;                // Its last detection.
  std::vector<ClassChange> classes;  // The fused class each time it changed, from the start.
  std::string class_name;            // The last fused class and its certainty.
  double certainty = 0;
  int hits = 0;             // Frames with a detection.
  int missed_frames = 0;    // Frames it lived through without one.
  int classifications = 0;  // CNN crops spent on it.
  Eigen::Vector2d mean_velocity_mps = Eigen::Vector2d::Zero();  // Over its confirmed frames.
  int velocity_frames = 0;                                      // The frames averaged.
  std::optional<int64_t> ended_frame;  // The frame that ended it; unset when alive at the end.
  std::map<int64_t, size_t> matched_objects;  // Labelled object id -> frames matched to it.

  // {"id", "world_frame", "confirmed", "first_seen" and "last_seen": {"frame", "time_s",
  // "position_m": [x, y], "distance_m"}, "class", "certainty", "class_changes": [{"frame",
  // "class", "certainty"}], "hits", "missed_frames", "classifications", "mean_velocity_mps":
  // [x, y], "mean_speed_mps", "velocity_frames", "ended_frame" (null while alive),
  // "matched_objects": {"<object id>": frames}}.
  nlohmann::json ToJson() const;
};

// What tracking did over a run, with the crops it saved.
struct TrackingRunSummary {
  bool world_frame = false;  // Tracks in the world frame (the recording's poses).
  std::string pose_note;     // Why not, when the recording has groundtruth.txt or poses were off.
  std::string score_kind;    // ToString(ScoreKind) the tracker fused.
  size_t tracks = 0;         // Tracks started.
  size_t confirmed_tracks = 0;
  // CNN crops: those the tracker let the classifier classify, and those a run without tracking
  // classifies (the classifiable obstacles, IsClassifiable) in the same frames. Both 0 without
  // a classifier.
  size_t crops = 0;
  size_t crops_without_tracking = 0;
  double crops_per_frame = 0;
  double crops_per_frame_without_tracking = 0;
  std::string tracks_file;  // tracks.json.
  bool evaluated = false;   // Labels were there: `evaluation` holds the tracking metrics.
  TrackingEvaluation evaluation;

  nlohmann::json ToJson() const;
};

struct DetectionSummary {
  std::string recording;
  std::string out_dir;
  size_t frames = 0;                       // Frames processed.
  size_t failed_frames = 0;                // Frames that could not be read or processed.
  std::map<std::string, size_t> failures;  // Failure reason -> frames.
  size_t obstacles = 0;
  size_t obstacles_with_candidates = 0;
  size_t crops = 0;
  std::vector<size_t> plane_warning_frames;  // Frames whose floor was lost (the warnings).
  // Frames per floor used (ToString(FloorSource): taught, carried_by_pose, refitted, lost).
  std::map<std::string, size_t> floor_frames;
  FrameTimings mean_timings;  // Per stage, averaged over the processed frames.
  double p95_total_ms = 0;    // 95th percentile of the frames' total time (nearest rank).
  // With a BundleObstacleClassifier: its features (ToString(FeatureIdentity)), the inference
  // engine that computed them ("opencv" or "onednn"; "" for HOG) and, when the engine was left
  // to "auto" and OpenCV runs a network oneDNN cannot, why. All "" without a classifier.
  std::string features;
  std::string model;  // DetectionOptions::model_folder: the bundle that classified; "" without.
  std::string engine;
  std::string engine_note;
  std::string validation_index;  // crops/index.jsonl when written (labels and crops), else "".
  VideoSummary video;            // annotated.avi; video.file "" when not written.
  std::string tracks_plot;       // tracks_topdown.png when written (with tracking), else "".
  bool evaluated = false;        // labels.json was present.
  DetectionEvaluation evaluation;
  std::optional<TrackingRunSummary> tracking;  // With tracking.
  double seconds = 0;

  // Some frames could not be read or processed (exit status 3).
  bool partial() const { return failed_frames > 0; }
  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// How far an obstacle's box is from a label's 3-D box, metres: the floor-plane distance between
// the centres of their axis-aligned boxes, and the absolute differences of their larger
// horizontal extents and of their tops. A label's box is axis-aligned and has no yaw, so the
// width compares it with the obstacle's axis-aligned box, not with its footprint: a turned
// pallet's label spans 1.41 m at 45 deg, and so does the box of its readings.
struct BoxErrors {
  double center_m = 0;
  double width_m = 0;
  double height_m = 0;
};
BoxErrors CompareWithLabelBox(const Box3d& label_box, const Cluster& obstacle);

// IoU of two rectangles (0 when either is empty).
double RectIou(const cv::Rect2d& a, const cv::Rect2d& b);

// The label's window in the RGB image: box_rgb, or the projection of box_vehicle.
cv::Rect2d LabelWindow(const LabelledObject& label, const Calibration& calibration);

// One-to-one matches (label index, obstacle index, IoU) with IoU >= min_iou, greedily by IoU.
// Obstacles without a visible ROI never match.
struct DetectionMatch {
  size_t label = 0;
  size_t obstacle = 0;
  double iou = 0;
};
std::vector<DetectionMatch> MatchDetections(const std::vector<LabelledObject>& labels,
                                            const std::vector<Obstacle>& obstacles,
                                            const Calibration& calibration,
                                            double min_iou);

// Runs the pipeline (with `classifier` when given, wired by MakeBundlePipeline, so
// options.pipeline.size_table stays at its default) over the recording and writes the output
// folder described above; summary.json last. A frame that fails is counted with its reason and
// skipped. Throws for a bad recording or options, IoError when the output cannot be written, and
// CancelledError (finished frames kept) when cancelled. The output folder follows
// output_folder.h (command "detect"): a rerun replaces its own files and removes the ones it no
// longer writes (frames past a smaller --max-frames, crops of obstacles no longer found); the
// user's files stay. Throws UsageError before any frame when the folder may not be written.
DetectionSummary RunDetection(const Recording& recording,
                              OutputFolder& out,
                              const DetectionOptions& options,
                              std::shared_ptr<BundleObstacleClassifier> classifier = nullptr,
                              ProgressReporter* progress = nullptr,
                              const CancellationToken* cancel = nullptr);

// How RunDetection opens its output folder: command "detect", summary.json expected, never the
// recording folder or one of `inputs` (e.g. the model bundle), options.force.
OutputFolderOptions DetectionFolderOptions(const std::filesystem::path& recording,
                                           const DetectionOptions& options,
                                           std::vector<OutputFolderInput> inputs = {});

// The same, opening `out_dir` with DetectionFolderOptions(recording.folder(), options).
DetectionSummary RunDetection(const Recording& recording,
                              const std::filesystem::path& out_dir,
                              const DetectionOptions& options,
                              std::shared_ptr<BundleObstacleClassifier> classifier = nullptr,
                              ProgressReporter* progress = nullptr,
                              const CancellationToken* cancel = nullptr);

}  // namespace woc
