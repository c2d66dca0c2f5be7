#include "woc/toolkit/detection/detection_run.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/names.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/classification/bundle_pipeline.h"
#include "woc/toolkit/detection/detection_html.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr double kNoDistance = std::numeric_limits<double>::quiet_NaN();

double Ratio(size_t numerator, size_t denominator) {
  return denominator == 0 ? 0.0 : static_cast<double>(numerator) / static_cast<double>(denominator);
}

// Returns the PNG's bytes, so callers can hash what is on disk.
std::string WritePng(const fs::path& path, const cv::Mat& image) {
  std::vector<uchar> buffer;
  if (!cv::imencode(".png", image, buffer)) throw IoError("cannot encode PNG", {path.string()});
  std::string bytes(reinterpret_cast<const char*>(buffer.data()), buffer.size());
  WriteFileAtomically(path, bytes);
  return bytes;
}

// In UTF-8, because it names files that frame JSON and crops/index.jsonl refer to.
std::string Stem(const std::string& rgb_path) {
  return Utf8ForJson(fs::path(rgb_path).stem().string());
}

std::string Join(const std::vector<std::string>& words, const std::string& separator) {
  std::string text;
  for (const std::string& word : words) text += (text.empty() ? "" : separator) + word;
  return text;
}

// The RGB pixel a vehicle-frame point projects to; nullopt behind the camera.
std::optional<cv::Point> ProjectToRgb(const Eigen::Vector3d& point_vehicle,
                                      const Calibration& calibration) {
  const Eigen::Vector3d point_rgb =
      calibration.rgb_from_depth * (calibration.vehicle_from_camera.Inverse() * point_vehicle);
  const std::optional<Eigen::Vector2d> pixel = calibration.rgb.Project(point_rgb);
  if (!pixel || !pixel->allFinite() || pixel->cwiseAbs().maxCoeff() > 1e5) return std::nullopt;
  return cv::Point(static_cast<int>(std::lround(pixel->x())),
                   static_cast<int>(std::lround(pixel->y())));
}

// Each tracked obstacle's velocity as an arrow on the floor from its box centre to where it
// will be in 1 s.
void DrawVelocityArrows(cv::Mat& image,
                        const std::vector<Obstacle>& obstacles,
                        const std::vector<Track>& tracks,
                        const Calibration& calibration) {
  for (const Obstacle& obstacle : obstacles) {
    if (obstacle.track_id == 0 || !obstacle.roi.visible) continue;
    const auto track = std::find_if(
        tracks.begin(), tracks.end(), [&](const Track& t) { return t.id == obstacle.track_id; });
    if (track == tracks.end()) continue;
    const Box3d& box = obstacle.cluster.box;
    const Eigen::Vector3d from(box.Center().x(), box.Center().y(), box.min.z());
    const Eigen::Vector3d to =
        from + Eigen::Vector3d(track->velocity_vehicle_mps.x(), track->velocity_vehicle_mps.y(), 0);
    const std::optional<cv::Point> a = ProjectToRgb(from, calibration);
    const std::optional<cv::Point> b = ProjectToRgb(to, calibration);
    if (!a || !b) continue;
    cv::arrowedLine(image, *a, *b, cv::Scalar(255, 0, 255), 2, cv::LINE_AA, 0, 0.2);
  }
}

cv::Mat Annotate(const cv::Mat& rgb,
                 const std::vector<Obstacle>& obstacles,
                 const std::vector<cv::Rect2d>& label_windows,
                 const PlaneCheck& plane_check,
                 const std::vector<Track>& tracks,
                 const Calibration& calibration) {
  cv::Mat image = rgb.clone();
  DrawVelocityArrows(image, obstacles, tracks, calibration);
  for (const cv::Rect2d& window : label_windows) {
    cv::rectangle(image, cv::Rect(window), cv::Scalar(255, 200, 0), 1, cv::LINE_AA);
  }
  for (const Obstacle& obstacle : obstacles) {
    if (!obstacle.roi.visible) continue;
    const bool has_class = !obstacle.class_name.empty();
    const bool has_candidates = !obstacle.candidate_classes.empty();
    const cv::Scalar colour = has_class        ? cv::Scalar(0, 220, 0)
                              : has_candidates ? cv::Scalar(0, 200, 255)
                                               : cv::Scalar(0, 0, 255);
    cv::rectangle(image, obstacle.roi.rect, colour, 2, cv::LINE_AA);
    std::ostringstream text;
    if (obstacle.track_id != 0) text << '#' << obstacle.track_id << ' ';
    text << std::fixed << std::setprecision(1) << obstacle.cluster.distance_m << " m ";
    if (has_class) {
      text << obstacle.class_name;
    } else {
      text << (has_candidates ? Join(obstacle.candidate_classes, "/") : "no class fits");
    }
    const cv::Point origin(obstacle.roi.rect.x + 2, std::max(12, obstacle.roi.rect.y - 4));
    cv::putText(image,
                text.str(),
                origin,
                cv::FONT_HERSHEY_SIMPLEX,
                0.45,
                cv::Scalar(0, 0, 0),
                3,
                cv::LINE_AA);
    cv::putText(image, text.str(), origin, cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv::LINE_AA);
  }
  if (plane_check.status != PlaneStatus::kValid) {
    cv::putText(image,
                "ground plane: " + std::string(ToString(plane_check.status)),
                cv::Point(8, image.rows - 10),
                cv::FONT_HERSHEY_SIMPLEX,
                0.6,
                cv::Scalar(0, 0, 255),
                2,
                cv::LINE_AA);
  }
  return image;
}

std::string Distance(const std::optional<double>& distance_m) {
  if (!distance_m) return "never";
  if (std::isnan(*distance_m)) return "an unknown distance";  // A label without a 3-D box.
  std::ostringstream text;
  text << std::fixed << std::setprecision(1) << *distance_m << " m";
  return text.str();
}

// The tracking lines of DetectionSummary::BriefReport.
std::string TrackingReport(const TrackingRunSummary& t) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(2);
  out << "tracking in the " << (t.world_frame ? "world" : "vehicle") << " frame";
  if (!t.pose_note.empty()) out << " (" << t.pose_note << ")";
  out << ": " << t.tracks << " track(s), " << t.confirmed_tracks << " confirmed; ";
  if (t.crops_without_tracking == 0) {
    out << "no CNN crops (no classifier, or nothing to classify)";
  } else {
    out << "CNN crops " << t.crops_per_frame << " per frame (" << t.crops << "), without tracking "
        << t.crops_per_frame_without_tracking << " (" << t.crops_without_tracking << ")";
  }
  if (t.crops > 0) {
    out << ": " << static_cast<double>(t.crops_without_tracking) / static_cast<double>(t.crops)
        << "x fewer";
  }
  out << "\n";
  if (!t.evaluated) return out.str();
  const TrackingEvaluation& e = t.evaluation;
  if (e.clear_mot && e.identity) {
    const ClearMot& m = *e.clear_mot;
    out << "  tracks against labels: MOTA " << m.mota << " (" << m.labels << " labels: " << m.misses
        << " missed, " << m.false_positives << " false positive(s), " << m.id_switches
        << " id switch(es), " << m.fragmentations << " fragmentation(s)), IDF1 " << e.identity->idf1
        << "\n";
  } else {
    out << "  MOTA, IDF1 and ranges skipped: " << e.note << "\n";
  }
  const bool classified = t.crops > 0;  // Without, every class share would read 0.
  for (const auto& [name, share] : e.per_class) {
    if (!classified) break;
    out << "  " << name << ": right class in " << share.share << " of the frames a track matched ("
        << share.correct_frames << "/" << share.matched_frames << ")\n";
  }
  for (const ObjectRange& r : e.objects) {
    out << "  object " << r.object << " (" << r.class_name << "): first detected at "
        << Distance(r.first_detected_distance_m);
    if (classified) {
      out << ", first classified correctly at " << Distance(r.first_correct_distance_m);
    }
    out << " (labelled from " << Distance(r.first_labelled_distance_m) << ")\n";
  }
  return out.str();
}

nlohmann::json PlaneCheckToJson(const PlaneCheck& check) {
  const GroundPlane& plane = check.plane;
  const PlaneAttitude attitude = AttitudeOf(plane);
  return {{"status", std::string(ToString(check.status))},
          {"floor", std::string(ToString(check.floor))},
          {"plane",
           {{"normal", {plane.normal.x(), plane.normal.y(), plane.normal.z()}},
            {"offset_m", plane.offset_m},
            {"height_m", attitude.height_m},
            {"pitch_deg", attitude.pitch_deg},
            {"roll_deg", attitude.roll_deg}}},
          {"region_points", check.region_points},
          {"floor_points", check.floor_points},
          {"floor_share", check.floor_share}};
}

}  // namespace

void DetectionOptions::Check() const {
  pipeline.Check();
  if (!(match_iou > 0 && match_iou <= 1)) {
    throw InputError(ExpectedFound("an IoU in (0, 1]", NumberText(match_iou)),
                     {"", 0, "match_iou"});
  }
  if (max_frames < 0) {
    throw InputError(ExpectedFound("a frame count >= 0", std::to_string(max_frames)),
                     {"", 0, "max_frames"});
  }
}

BoxErrors CompareWithLabelBox(const Box3d& label_box, const Cluster& obstacle) {
  const Box3d& found = obstacle.box;
  const auto larger_extent = [](const Box3d& box) {
    return std::max(box.Size().x(), box.Size().y());
  };
  BoxErrors errors;
  errors.center_m = (label_box.Center() - found.Center()).head<2>().norm();
  errors.width_m = std::abs(larger_extent(label_box) - larger_extent(found));
  errors.height_m = std::abs(label_box.max.z() - obstacle.height_m);
  return errors;
}

double RectIou(const cv::Rect2d& a, const cv::Rect2d& b) {
  if (a.area() <= 0 || b.area() <= 0) return 0;
  const double intersection = (a & b).area();
  return intersection / (a.area() + b.area() - intersection);
}

cv::Rect2d LabelWindow(const LabelledObject& label, const Calibration& calibration) {
  if (label.box_rgb) return *label.box_rgb;
  if (label.box_vehicle) {
    const Roi roi = ProjectBoxToRgb(*label.box_vehicle, calibration);
    return roi.visible ? cv::Rect2d(roi.rect) : cv::Rect2d();
  }
  return {};
}

std::vector<DetectionMatch> MatchDetections(const std::vector<LabelledObject>& labels,
                                            const std::vector<Obstacle>& obstacles,
                                            const Calibration& calibration,
                                            double min_iou) {
  std::vector<DetectionMatch> pairs;
  for (size_t l = 0; l < labels.size(); ++l) {
    const cv::Rect2d window = LabelWindow(labels[l], calibration);
    for (size_t o = 0; o < obstacles.size(); ++o) {
      if (!obstacles[o].roi.visible) continue;
      const double iou = RectIou(window, cv::Rect2d(obstacles[o].roi.rect));
      if (iou >= min_iou) pairs.push_back({l, o, iou});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const DetectionMatch& a, const DetectionMatch& b) {
    return a.iou != b.iou ? a.iou > b.iou
                          : (a.label != b.label ? a.label < b.label : a.obstacle < b.obstacle);
  });
  std::vector<bool> label_used(labels.size(), false);
  std::vector<bool> obstacle_used(obstacles.size(), false);
  std::vector<DetectionMatch> matches;
  for (const DetectionMatch& pair : pairs) {
    if (label_used[pair.label] || obstacle_used[pair.obstacle]) continue;
    label_used[pair.label] = true;
    obstacle_used[pair.obstacle] = true;
    matches.push_back(pair);
  }
  return matches;
}

std::string DetectionSummary::BriefReport() const {
  std::ostringstream out;
  out << std::fixed << std::setprecision(2);
  out << "detect: " << frames << " frame(s), " << obstacles << " obstacle(s) ("
      << obstacles_with_candidates << " fitting a class), " << crops << " crop(s); "
      << failed_frames << " frame(s) failed; plane warnings in " << plane_warning_frames.size()
      << " frame(s)\n";
  out << "floor:";
  for (const auto& [source, count] : floor_frames) out << " " << source << " " << count;
  out << " (frames)\n";
  const FrameTimings& t = mean_timings;
  out << "time per frame: segmentation " << t.segmentation_ms << " ms, ROIs " << t.roi_ms
      << " ms, features " << t.feature_ms << " ms, SVMs " << t.decision_ms << " ms";
  if (tracking) out << ", tracker " << t.tracking_ms << " ms";
  out << ", total " << t.total_ms << " ms (95th percentile " << p95_total_ms << " ms)\n";
  if (!features.empty()) {
    out << "classified with features " << features << ", "
        << (engine.empty() ? std::string("no inference engine") : "engine " + engine);
    if (!engine_note.empty()) out << " (oneDNN cannot run it: " << engine_note << ")";
    out << "\n";
  }
  for (const auto& [reason, count] : failures)
    out << "  failed: " << count << " x " << reason << "\n";
  if (evaluated) {
    const DetectionEvaluation& e = evaluation;
    out << "against labels: recall " << e.recall << " (" << e.matched << "/" << e.labels
        << "), precision " << e.precision << " (" << e.matched << "/" << e.detections << "), "
        << e.unmatched_labels << " missed, " << e.unmatched_detections
        << " unmatched detection(s), mean IoU " << e.mean_iou << "\n";
    for (const auto& [name, c] : e.per_class) {
      out << "  " << name << ": recall " << c.recall << " (" << c.matched_labels << "/" << c.labels
          << "), size-filter precision " << c.precision << " (" << c.matched_candidates << "/"
          << c.candidates << ")";
      if (c.classified > 0) {
        out << ", classified correctly " << c.classification_accuracy << " ("
            << c.correctly_classified << "/" << c.classified << ")";
      }
      out << "\n";
    }
    if (!validation_index.empty()) {
      out << "labelled crops (validation split): " << validation_index
          << " (woc features reads it)\n";
    }
    if (e.matches_3d > 0) {
      out << "  3-D boxes: centre error " << e.mean_center_error_m << " m, width error "
          << e.mean_width_error_m << " m, height error " << e.mean_height_error_m << " m ("
          << e.matches_3d << " matches)\n";
    }
  }
  if (tracking) out << TrackingReport(*tracking);
  out << "written to " << out_dir << "\n";
  return out.str();
}

nlohmann::json DetectionSummary::ToJson() const {
  // Failure reasons quote file names from the recording's lists.
  nlohmann::json failure_counts = nlohmann::json::object();
  for (const auto& [reason, count] : failures) failure_counts[Utf8ForJson(reason)] = count;
  nlohmann::json json = {{"recording", Utf8ForJson(recording)},
                         {"out_dir", Utf8ForJson(out_dir)},
                         {"frames", frames},
                         {"failed_frames", failed_frames},
                         {"failures", failure_counts},
                         {"obstacles", obstacles},
                         {"obstacles_with_candidates", obstacles_with_candidates},
                         {"crops", crops},
                         {"plane_warnings", plane_warning_frames.size()},
                         {"plane_warning_frames", plane_warning_frames},
                         {"floor_frames", floor_frames},
                         {"mean_timings_ms",
                          {{"segmentation", mean_timings.segmentation_ms},
                           {"roi", mean_timings.roi_ms},
                           {"classification", mean_timings.classification_ms},
                           {"features", mean_timings.feature_ms},
                           {"decision", mean_timings.decision_ms},
                           {"tracking", mean_timings.tracking_ms},
                           {"total", mean_timings.total_ms}}},
                         {"p95_total_ms", p95_total_ms},
                         {"features", Utf8ForJson(features)},
                         {"model", Utf8ForJson(model)},
                         {"engine", engine},
                         {"engine_note", Utf8ForJson(engine_note)},
                         {"validation_index", Utf8ForJson(validation_index)},
                         {"video",
                          {{"file", Utf8ForJson(video.file)},
                           {"frames", video.frames},
                           {"fps", video.fps},
                           {"bytes", video.bytes},
                           {"seconds", video.seconds}}},
                         {"tracks_plot", Utf8ForJson(tracks_plot)},
                         {"seconds", seconds},
                         {"evaluated", evaluated}};
  if (evaluated) {
    const DetectionEvaluation& e = evaluation;
    nlohmann::json per_class = nlohmann::json::object();
    for (const auto& [name, c] : e.per_class) {
      per_class[Utf8ForJson(name)] = {{"labels", c.labels},
                                      {"matched_labels", c.matched_labels},
                                      {"recall", c.recall},
                                      {"candidates", c.candidates},
                                      {"matched_candidates", c.matched_candidates},
                                      {"precision", c.precision},
                                      {"classified", c.classified},
                                      {"correctly_classified", c.correctly_classified},
                                      {"classification_accuracy", c.classification_accuracy}};
    }
    json["evaluation"] = {{"labels", e.labels},
                          {"detections", e.detections},
                          {"matched", e.matched},
                          {"unmatched_labels", e.unmatched_labels},
                          {"unmatched_detections", e.unmatched_detections},
                          {"recall", e.recall},
                          {"precision", e.precision},
                          {"mean_iou", e.mean_iou},
                          {"per_class", per_class},
                          {"matches_3d", e.matches_3d},
                          {"mean_center_error_m", e.mean_center_error_m},
                          {"mean_width_error_m", e.mean_width_error_m},
                          {"mean_height_error_m", e.mean_height_error_m}};
  }
  json["tracking"] = tracking ? tracking->ToJson() : nlohmann::json(nullptr);
  return json;
}

nlohmann::json TrackLife::ToJson() const {
  const auto sighting = [](const Sighting& s) {
    return nlohmann::json{{"frame", s.frame},
                          {"time_s", s.time_s},
                          {"position_m", {s.position_m.x(), s.position_m.y()}},
                          {"distance_m", s.distance_m}};
  };
  nlohmann::json changes = nlohmann::json::array();
  for (const ClassChange& change : classes) {
    changes.push_back({{"frame", change.frame},
                       {"class", Utf8ForJson(change.class_name)},
                       {"certainty", change.certainty}});
  }
  nlohmann::json objects = nlohmann::json::object();
  for (const auto& [object, frames] : matched_objects) objects[std::to_string(object)] = frames;
  return {{"id", id},
          {"world_frame", world_frame},
          {"confirmed", confirmed},
          {"first_seen", sighting(first_seen)},
          {"last_seen", sighting(last_seen)},
          {"class", Utf8ForJson(class_name)},
          {"certainty", certainty},
          {"class_changes", std::move(changes)},
          {"hits", hits},
          {"missed_frames", missed_frames},
          {"classifications", classifications},
          {"mean_velocity_mps", {mean_velocity_mps.x(), mean_velocity_mps.y()}},
          {"mean_speed_mps", mean_velocity_mps.norm()},
          {"velocity_frames", velocity_frames},
          {"ended_frame", ended_frame ? nlohmann::json(*ended_frame) : nlohmann::json(nullptr)},
          {"matched_objects", std::move(objects)}};
}

nlohmann::json TrackingRunSummary::ToJson() const {
  return {{"world_frame", world_frame},
          {"pose_note", Utf8ForJson(pose_note)},
          {"score_kind", score_kind},
          {"tracks", tracks},
          {"confirmed_tracks", confirmed_tracks},
          {"crops", crops},
          {"crops_without_tracking", crops_without_tracking},
          {"crops_per_frame", crops_per_frame},
          {"crops_per_frame_without_tracking", crops_per_frame_without_tracking},
          {"tracks_file", Utf8ForJson(tracks_file)},
          {"evaluation", evaluated ? evaluation.ToJson() : nlohmann::json(nullptr)}};
}

namespace {

// Nearest floor-plane distance of a box's footprint to the vehicle origin.
double FootprintDistance(const Box3d& box) {
  const double dx = std::max({box.min.x(), 0.0, -box.max.x()});
  const double dy = std::max({box.min.y(), 0.0, -box.max.y()});
  return std::hypot(dx, dy);
}

// 95th percentile by nearest rank; 0 for no values.
double Percentile95(std::vector<double> values) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  const size_t rank = static_cast<size_t>(std::ceil(0.95 * static_cast<double>(values.size())));
  return values[std::max<size_t>(rank, 1) - 1];
}

// The run's pipeline: with a bundle's classifier wired as a truck wires it (size table, score
// kind from the bundle), else segmentation only.
Pipeline PipelineFor(const Calibration& calibration,
                     const DetectionOptions& options,
                     std::shared_ptr<BundleObstacleClassifier> classifier) {
  if (classifier == nullptr) return Pipeline(calibration, options.pipeline);
  return MakeBundlePipeline(std::move(classifier), calibration, options.pipeline);
}

// Each track's life over the run, for tracks.json.
class TrackBook {
 public:
  // Recording frame `frame` is about to go to the tracker at `time_s`. Tracks name frames by
  // their time: a frame that fails after the tracker took it (in the classifier) still counts.
  void Expect(int64_t frame, double time_s) { frame_at_.emplace(time_s, frame); }

  // The tracks after recording frame `frame` at `time_s`.
  void Add(int64_t frame, double time_s, const FrameResult& result) {
    ++frames_;
    for (const Track& track : result.tracks) {
      auto [entry, added] = lives_.try_emplace(track.id);
      TrackLife& life = entry->second;
      if (added) {
        const auto first = frame_at_.find(track.first_seen_time_s);
        life.id = track.id;
        life.world_frame = track.world_frame;
        life.first_seen = {first != frame_at_.end() ? first->second : frame,
                           track.first_seen_time_s,
                           track.first_seen_position_m,
                           track.first_seen_distance_m};
      }
      if (track.detection >= 0) {
        const Obstacle& obstacle = result.obstacles.at(static_cast<size_t>(track.detection));
        life.last_seen = {frame, time_s, track.position_m, obstacle.cluster.distance_m};
      }
      life.confirmed = life.confirmed || track.state == TrackState::kConfirmed;
      if (track.state == TrackState::kConfirmed) {
        // Eigen leaves a default-constructed vector uninitialised.
        velocity_sum_.try_emplace(track.id, Eigen::Vector2d::Zero()).first->second +=
            track.velocity_mps;
        ++life.velocity_frames;
      }
      if (life.classes.empty() ? !track.class_name.empty()
                               : life.classes.back().class_name != track.class_name) {
        life.classes.push_back({frame, track.class_name, track.certainty});
      }
      life.class_name = track.class_name;
      life.certainty = track.certainty;
      life.hits = track.hits;
      life.missed_frames = static_cast<int>(track.age_frames + 1 - track.hits);
      life.classifications = track.classifications;
    }
    for (const Track& track : result.ended_tracks) {
      const auto found = lives_.find(track.id);
      if (found != lives_.end()) found->second.ended_frame = frame;
    }
  }

  void AddMatch(int64_t track, int64_t object) { ++lives_[track].matched_objects[object]; }

  size_t tracks() const { return lives_.size(); }
  size_t confirmed() const {
    return static_cast<size_t>(std::count_if(
        lives_.begin(), lives_.end(), [](const auto& entry) { return entry.second.confirmed; }));
  }

  nlohmann::json ToJson() {
    nlohmann::json list = nlohmann::json::array();
    for (auto& [id, life] : lives_) {
      if (life.velocity_frames > 0) {
        life.mean_velocity_mps = velocity_sum_.at(id) / static_cast<double>(life.velocity_frames);
      }
      list.push_back(life.ToJson());
    }
    return {{"frames", frames_}, {"tracks", std::move(list)}};
  }

 private:
  std::map<int64_t, TrackLife> lives_;
  std::map<int64_t, Eigen::Vector2d> velocity_sum_;
  std::map<double, int64_t> frame_at_;  // Recording frame by its time.
  size_t frames_ = 0;                   // Frames added.
};

// One RunDetection call: the pipeline, the running sums over frames and the summary.
class DetectionRun {
 public:
  DetectionRun(const Recording& recording,
               OutputFolder& out,
               const DetectionOptions& options,
               std::shared_ptr<BundleObstacleClassifier> classifier,
               ProgressReporter* progress,
               const CancellationToken* cancel)
      : recording_(recording),
        out_(out),
        options_(options),
        progress_(progress),
        cancel_(cancel),
        calibration_(recording.calibration()),
        pipeline_(PipelineFor(calibration_, options, classifier)) {
    if (classifier != nullptr) {
      summary_.features = ToString(classifier->classifier().feature_identity());
      summary_.model = options.model_folder;
      summary_.engine = classifier->engine();
      summary_.engine_note = classifier->engine_note();
    }
    has_classifier_ = classifier != nullptr;
    summary_.recording = recording.folder().string();
    summary_.out_dir = out.given_path().string();
    summary_.evaluated = recording.has_labels();
    if (pipeline_.options().tracking) StartTracking();
  }

  DetectionSummary Run() {
    size_t count = recording_.size();
    if (options_.max_frames > 0) count = std::min(count, static_cast<size_t>(options_.max_frames));
    if (progress_) progress_->Start("detect frames", count);
    if (options_.write_annotated && options_.write_video) StartVideo(count);
    for (size_t i = 0; i < count; ++i) {
      if (cancel_) {
        cancel_->ThrowIfCancelled(std::to_string(summary_.frames) + " finished frames are written");
      }
      ProcessFrame(i);
      if (progress_) progress_->Advance();
    }
    if (progress_) progress_->Finish();

    AverageTimings();
    summary_.p95_total_ms = Percentile95(frame_total_ms_);
    if (summary_.tracking) FinishTracking();
    FinishPictures();
    if (summary_.evaluated && options_.write_crops) {
      summary_.validation_index = out_.Claim("crops/index.jsonl").string();
      WriteFileAtomically(summary_.validation_index, validation_index_);
    }
    if (summary_.evaluated) FinishEvaluation();
    summary_.seconds = elapsed_.Seconds();
    WriteFileAtomically(out_.Claim("summary.json"), summary_.ToJson().dump(2) + "\n");
    const DetectionHtmlSummary page = WriteDetectionHtml(
        summary_, out_.path(), annotated_, [this](const std::string& r) { return out_.Claim(r); });
    LogInfo("detect: report.html: " + std::to_string(page.thumbnails) + " thumbnails, " +
            std::to_string(page.bytes) + " bytes in " + std::to_string(page.seconds) + " s");
    out_.Finish();
    return std::move(summary_);
  }

 private:
  void ProcessFrame(size_t i) {
    cv::Mat rgb, depth;
    FrameResult result;
    try {
      rgb = recording_.ReadRgb(i);
      depth = recording_.ReadDepth(i);
      if (summary_.tracking) track_book_.Expect(static_cast<int64_t>(i), TimeOf(i));
      result = UsesPoses() ? pipeline_.ProcessWithCameraPose(
                                 rgb, depth, TimeOf(i), *recording_.world_from_camera(i))
                           : pipeline_.Process(rgb, depth, TimeOf(i), nullptr);
    } catch (const Error& error) {
      // The summary counts reasons; the log says which file and list line to look at.
      LogWarning("frame " + std::to_string(i) + " skipped: " + error.what());
      ++summary_.failed_frames;
      ++summary_.failures[error.reason()];
      return;
    }
    ++summary_.frames;
    AddTimings(result.timings);
    frame_total_ms_.push_back(result.timings.total_ms);
    if (summary_.tracking) track_book_.Add(static_cast<int64_t>(i), TimeOf(i), result);
    if (summary_.tracking) track_plot_.Add(TimeOf(i), result);
    ++summary_.floor_frames[std::string(ToString(result.plane_check.floor))];
    if (result.plane_check.floor == FloorSource::kLost) summary_.plane_warning_frames.push_back(i);
    summary_.obstacles += result.obstacles.size();

    // Labels and matches of this frame.
    const std::vector<LabelledObject>& labels = recording_.labels(i);
    std::vector<cv::Rect2d> label_windows;
    for (const LabelledObject& label : labels)
      label_windows.push_back(LabelWindow(label, calibration_));
    std::vector<int> matched_label(result.obstacles.size(), -1);
    nlohmann::json matches_json = nlohmann::json::array();
    if (summary_.evaluated) matches_json = EvaluateFrame(labels, result.obstacles, matched_label);

    const RecordingFrame& frame = recording_.frames()[i];
    const std::string stem = Stem(frame.rgb_path);
    nlohmann::json frame_json =
        FrameToJson(i, frame, result, ObstaclesToJson(i, stem, rgb, result, labels, matched_label));
    if (summary_.evaluated) frame_json["matches"] = matches_json;
    if (summary_.tracking) {
      AddTrackingToFrame(i, result, frame_json);
      if (summary_.evaluated) EvaluateTracks(i, labels, result);
    }
    WriteFileAtomically(out_.Claim("frames/" + stem + ".json"), frame_json.dump(2) + "\n");
    if (options_.write_annotated) {
      annotated_.push_back("annotated/" + stem + ".png");
      const cv::Mat annotated = Annotate(
          rgb, result.obstacles, label_windows, result.plane_check, result.tracks, calibration_);
      WritePng(out_.Claim(annotated_.back()), annotated);
      if (video_) video_->Add(annotated);
    }
  }

  double TimeOf(size_t i) const { return recording_.frames()[i].rgb_timestamp_s; }

  // The video plays at the recording's own rate, taken from the frames this run processes.
  void StartVideo(size_t count) {
    std::vector<double> times_s;
    for (size_t i = 0; i < count; ++i) times_s.push_back(TimeOf(i));
    video_.emplace(out_.Claim("annotated.avi"), MedianFrameRate(times_s));
  }

  // annotated.avi into place, and with tracking tracks_topdown.png.
  void FinishPictures() {
    if (video_) {
      summary_.video = video_->Finish();
      std::error_code error;
      // No frame was annotated: an earlier run's video of this folder would show another run.
      if (summary_.video.file.empty()) fs::remove(out_.path() / "annotated.avi", error);
      LogInfo("detect: annotated.avi: " + std::to_string(summary_.video.frames) + " frames, " +
              std::to_string(summary_.video.bytes) + " bytes in " +
              std::to_string(summary_.video.seconds) + " s");
    }
    if (summary_.tracking) {
      const fs::path plot = out_.Claim("tracks_topdown.png");
      WritePng(plot, DrawTopDownPlot(track_plot_));
      summary_.tracks_plot = plot.string();
    }
  }

  // The camera poses carry the floor into each frame and place the truck for tracking.
  bool UsesPoses() const { return options_.use_poses && recording_.has_poses(); }

  void StartTracking() {
    TrackingRunSummary& tracking = summary_.tracking.emplace();
    tracking.world_frame = UsesPoses();
    tracking.pose_note = recording_.pose_note();
    if (recording_.has_poses() && !options_.use_poses) tracking.pose_note = "poses not used";
    if (!tracking.world_frame && tracking.pose_note.empty()) {
      tracking.pose_note = "no groundtruth.txt";
    }
    if (!recording_.pose_note().empty()) {
      LogWarning("tracking in the vehicle frame: " + recording_.pose_note());
    }
    tracking.score_kind = std::string(ToString(pipeline_.options().tracking->score_kind));
  }

  // The frame's tracks, crops and pose into its JSON, and the crop counts into the summary.
  void AddTrackingToFrame(size_t i, const FrameResult& result, nlohmann::json& frame_json) {
    TrackingRunSummary& tracking = *summary_.tracking;
    const size_t classifiable =
        has_classifier_ ? static_cast<size_t>(std::count_if(
                              result.obstacles.begin(), result.obstacles.end(), IsClassifiable))
                        : 0;
    tracking.crops += result.classified_obstacles;
    tracking.crops_without_tracking += classifiable;
    nlohmann::json tracks = nlohmann::json::array(), ended = nlohmann::json::array();
    for (const Track& track : result.tracks) tracks.push_back(TrackToJson(track));
    for (const Track& track : result.ended_tracks) ended.push_back(TrackToJson(track));
    frame_json["time_s"] = TimeOf(i);
    frame_json["world_from_vehicle"] =
        result.world_from_vehicle ? result.world_from_vehicle->ToJson() : nlohmann::json(nullptr);
    frame_json["classified_obstacles"] = result.classified_obstacles;
    frame_json["classifiable_obstacles"] = classifiable;
    frame_json["tracks"] = std::move(tracks);
    frame_json["ended_tracks"] = std::move(ended);
  }

  // The frame as tracking_metrics takes it: labels against the obstacles of confirmed tracks.
  void EvaluateTracks(size_t i,
                      const std::vector<LabelledObject>& labels,
                      const FrameResult& result) {
    TrackingFrame frame;
    frame.frame = static_cast<int64_t>(i);
    std::vector<Obstacle> reported;
    for (const Obstacle& obstacle : result.obstacles) {
      const auto track = std::find_if(result.tracks.begin(),
                                      result.tracks.end(),
                                      [&](const Track& t) { return t.id == obstacle.track_id; });
      if (track == result.tracks.end() || track->state != TrackState::kConfirmed) continue;
      reported.push_back(obstacle);
      frame.hypotheses.push_back({track->id, track->class_name});
    }
    for (const DetectionMatch& match :
         MatchDetections(labels, reported, calibration_, options_.match_iou)) {
      frame.matches.push_back({match.label, match.obstacle});
      if (labels[match.label].object) {
        track_book_.AddMatch(frame.hypotheses[match.obstacle].track, *labels[match.label].object);
      }
    }
    for (size_t l = 0; l < labels.size(); ++l) {
      TrackedLabel label{labels[l].object, labels[l].class_name, kNoDistance};
      if (labels[l].box_vehicle) label.distance_m = FootprintDistance(*labels[l].box_vehicle);
      frame.labels.push_back(label);
    }
    // Without a 3-D box a label is as far as the obstacle that matched it.
    for (const LabelTrackMatch& match : frame.matches) {
      double& distance = frame.labels[match.label].distance_m;
      if (std::isnan(distance)) distance = reported[match.hypothesis].cluster.distance_m;
    }
    tracking_frames_.push_back(std::move(frame));
  }

  void FinishTracking() {
    TrackingRunSummary& tracking = *summary_.tracking;
    const double frames = static_cast<double>(std::max<size_t>(summary_.frames, 1));
    tracking.crops_per_frame = static_cast<double>(tracking.crops) / frames;
    tracking.crops_per_frame_without_tracking =
        static_cast<double>(tracking.crops_without_tracking) / frames;
    tracking.tracks = track_book_.tracks();
    tracking.confirmed_tracks = track_book_.confirmed();
    tracking.evaluated = summary_.evaluated;
    if (summary_.evaluated) {
      const std::string note =
          "labels.json: " + std::to_string(recording_.labels_without_object_id()) +
          " label(s) without an \"object\" id";
      tracking.evaluation = EvaluateTracking(tracking_frames_, note);
    }
    const fs::path tracks_file = out_.Claim("tracks.json");
    WriteFileAtomically(tracks_file, track_book_.ToJson().dump(2) + "\n");
    tracking.tracks_file = tracks_file.string();
  }

  void AddTimings(const FrameTimings& timings) {
    ++timed_frames_;
    timing_sums_.segmentation_ms += timings.segmentation_ms;
    timing_sums_.roi_ms += timings.roi_ms;
    timing_sums_.classification_ms += timings.classification_ms;
    timing_sums_.feature_ms += timings.feature_ms;
    timing_sums_.decision_ms += timings.decision_ms;
    timing_sums_.tracking_ms += timings.tracking_ms;
    timing_sums_.total_ms += timings.total_ms;
  }

  // Counts a frame's labels, detections and matches; returns the matches as JSON and sets
  // matched_label[obstacle] to the label each matched obstacle has.
  nlohmann::json EvaluateFrame(const std::vector<LabelledObject>& labels,
                               const std::vector<Obstacle>& obstacles,
                               std::vector<int>& matched_label) {
    DetectionEvaluation& evaluation = summary_.evaluation;
    const std::vector<DetectionMatch> matches =
        MatchDetections(labels, obstacles, calibration_, options_.match_iou);
    evaluation.labels += labels.size();
    for (const LabelledObject& label : labels) ++evaluation.per_class[label.class_name].labels;
    for (const Obstacle& obstacle : obstacles) {
      if (!obstacle.roi.visible) continue;
      ++evaluation.detections;
      for (const std::string& name : obstacle.candidate_classes) {
        ++evaluation.per_class[name].candidates;
      }
    }
    nlohmann::json matches_json = nlohmann::json::array();
    for (const DetectionMatch& match : matches) {
      matched_label[match.obstacle] = static_cast<int>(match.label);
      const LabelledObject& label = labels[match.label];
      CountMatch(match, label, obstacles[match.obstacle]);
      matches_json.push_back({{"label", match.label},
                              {"obstacle", match.obstacle},
                              {"class", label.class_name},
                              {"iou", match.iou}});
    }
    return matches_json;
  }

  void CountMatch(const DetectionMatch& match,
                  const LabelledObject& label,
                  const Obstacle& obstacle) {
    DetectionEvaluation& evaluation = summary_.evaluation;
    ClassDetection& per_class = evaluation.per_class[label.class_name];
    ++per_class.matched_labels;
    const auto& candidates = obstacle.candidate_classes;
    if (std::find(candidates.begin(), candidates.end(), label.class_name) != candidates.end()) {
      ++per_class.matched_candidates;
    }
    if (!obstacle.class_name.empty()) {
      ++per_class.classified;
      if (obstacle.class_name == label.class_name) ++per_class.correctly_classified;
    }
    ++evaluation.matched;
    iou_sum_ += match.iou;
    if (label.box_vehicle) {
      const BoxErrors errors = CompareWithLabelBox(*label.box_vehicle, obstacle.cluster);
      center_error_sum_ += errors.center_m;
      width_error_sum_ += errors.width_m;
      height_error_sum_ += errors.height_m;
      ++evaluation.matches_3d;
    }
  }

  // The obstacles of frame i as JSON, writing the crops of those the camera sees.
  nlohmann::json ObstaclesToJson(size_t i,
                                 const std::string& stem,
                                 const cv::Mat& rgb,
                                 const FrameResult& result,
                                 const std::vector<LabelledObject>& labels,
                                 const std::vector<int>& matched_label) {
    nlohmann::json obstacles_json = nlohmann::json::array();
    for (size_t k = 0; k < result.obstacles.size(); ++k) {
      const Obstacle& obstacle = result.obstacles[k];
      if (!obstacle.candidate_classes.empty()) ++summary_.obstacles_with_candidates;
      nlohmann::json entry = ObstacleToJson(obstacle);
      if (options_.write_crops && obstacle.roi.visible) {
        const LabelledObject* label =
            matched_label[k] >= 0 ? &labels[static_cast<size_t>(matched_label[k])] : nullptr;
        entry["crop"] = WriteCrop(i, stem + "_" + std::to_string(k), rgb, obstacle, label);
      }
      obstacles_json.push_back(std::move(entry));
    }
    return obstacles_json;
  }

  // Writes crops/<class>/<name>.png and returns that path; the crop of an obstacle matched to a
  // label also goes into the validation index.
  std::string WriteCrop(size_t i,
                        const std::string& name,
                        const cv::Mat& rgb,
                        const Obstacle& obstacle,
                        const LabelledObject* label) {
    const std::string folder = label != nullptr ? label->class_name : "unlabelled";
    // LoadRecording checks label classes; this also covers labels made in memory.
    RequireSafeName(folder, "a label class name", {"labels", 0, "frame " + std::to_string(i)});
    const fs::path crop = fs::path("crops") / folder / (name + ".png");
    const std::string png = WritePng(out_.Claim(crop.generic_string()), rgb(obstacle.roi.rect));
    if (label != nullptr) {
      const nlohmann::json record = {{"id", name},
                                     {"class", folder},
                                     {"split", kValidationSplit},
                                     {"path", folder + "/" + name + ".png"},
                                     {"sha256", Sha256Hex(png)},
                                     {"frame", i},
                                     {"distance_m", obstacle.cluster.distance_m}};
      validation_index_ += record.dump() + "\n";
    }
    ++summary_.crops;
    return crop.string();
  }

  static nlohmann::json FrameToJson(size_t i,
                                    const RecordingFrame& frame,
                                    const FrameResult& result,
                                    nlohmann::json obstacles_json) {
    return {{"frame", i},
            {"rgb", Utf8ForJson(frame.rgb_path)},
            {"depth", Utf8ForJson(frame.depth_path)},
            {"rgb_timestamp_s", frame.rgb_timestamp_s},
            {"plane_check", PlaneCheckToJson(result.plane_check)},
            {"timings_ms",
             {{"segmentation", result.timings.segmentation_ms},
              {"roi", result.timings.roi_ms},
              {"classification", result.timings.classification_ms},
              {"features", result.timings.feature_ms},
              {"decision", result.timings.decision_ms},
              {"tracking", result.timings.tracking_ms},
              {"total", result.timings.total_ms}}},
            {"obstacles", std::move(obstacles_json)}};
  }

  void AverageTimings() {
    if (timed_frames_ == 0) return;
    const double n = static_cast<double>(timed_frames_);
    summary_.mean_timings.segmentation_ms = timing_sums_.segmentation_ms / n;
    summary_.mean_timings.roi_ms = timing_sums_.roi_ms / n;
    summary_.mean_timings.classification_ms = timing_sums_.classification_ms / n;
    summary_.mean_timings.feature_ms = timing_sums_.feature_ms / n;
    summary_.mean_timings.decision_ms = timing_sums_.decision_ms / n;
    summary_.mean_timings.tracking_ms = timing_sums_.tracking_ms / n;
    summary_.mean_timings.total_ms = timing_sums_.total_ms / n;
  }

  // Recall, precision and the mean errors from the counts and sums of all frames.
  void FinishEvaluation() {
    DetectionEvaluation& evaluation = summary_.evaluation;
    evaluation.unmatched_labels = evaluation.labels - evaluation.matched;
    evaluation.unmatched_detections = evaluation.detections - evaluation.matched;
    evaluation.recall = Ratio(evaluation.matched, evaluation.labels);
    evaluation.precision = Ratio(evaluation.matched, evaluation.detections);
    evaluation.mean_iou =
        evaluation.matched > 0 ? iou_sum_ / static_cast<double>(evaluation.matched) : 0;
    for (auto& [name, c] : evaluation.per_class) {
      c.recall = Ratio(c.matched_labels, c.labels);
      c.precision = Ratio(c.matched_candidates, c.candidates);
      c.classification_accuracy = Ratio(c.correctly_classified, c.classified);
    }
    if (evaluation.matches_3d > 0) {
      const double n = static_cast<double>(evaluation.matches_3d);
      evaluation.mean_center_error_m = center_error_sum_ / n;
      evaluation.mean_width_error_m = width_error_sum_ / n;
      evaluation.mean_height_error_m = height_error_sum_ / n;
    }
  }

  const Recording& recording_;
  OutputFolder& out_;
  std::vector<std::string> annotated_;  // The annotated frames written, for report.html.
  const DetectionOptions& options_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  const internal::Stopwatch elapsed_;
  const Calibration& calibration_;
  Pipeline pipeline_;
  DetectionSummary summary_;

  // Sums over the processed frames (timings) and the matched labels (IoU, 3D errors).
  FrameTimings timing_sums_;
  size_t timed_frames_ = 0;
  double iou_sum_ = 0;
  double center_error_sum_ = 0, width_error_sum_ = 0, height_error_sum_ = 0;
  std::string validation_index_;  // index.jsonl lines of the labelled crops.
  std::vector<double> frame_total_ms_;
  bool has_classifier_ = false;
  // With tracking.
  TrackBook track_book_;
  std::vector<TrackingFrame> tracking_frames_;  // With labels.
  TrackPlot track_plot_;                        // For tracks_topdown.png.
  std::optional<AnnotatedVideo> video_;         // annotated.avi, while it is written.
};

}  // namespace

DetectionSummary RunDetection(const Recording& recording,
                              const fs::path& out_dir,
                              const DetectionOptions& options,
                              std::shared_ptr<BundleObstacleClassifier> classifier,
                              ProgressReporter* progress,
                              const CancellationToken* cancel) {
  OutputFolder out(out_dir, DetectionFolderOptions(recording.folder(), options));
  return RunDetection(recording, out, options, std::move(classifier), progress, cancel);
}

DetectionSummary RunDetection(const Recording& recording,
                              OutputFolder& out,
                              const DetectionOptions& options,
                              std::shared_ptr<BundleObstacleClassifier> classifier,
                              ProgressReporter* progress,
                              const CancellationToken* cancel) {
  options.Check();
  return DetectionRun(recording, out, options, std::move(classifier), progress, cancel).Run();
}

OutputFolderOptions DetectionFolderOptions(const fs::path& recording,
                                           const DetectionOptions& options,
                                           std::vector<OutputFolderInput> inputs) {
  OutputFolderOptions where;
  where.command = "detect";
  where.force = options.force;
  where.expected_files = {"summary.json"};
  where.inputs = std::move(inputs);
  where.inputs.push_back({recording});
  return where;
}

}  // namespace woc
