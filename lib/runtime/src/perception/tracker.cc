#include "woc/runtime/perception/tracker.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "woc/internal/assignment.h"
#include "woc/internal/json_object_reader.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

using internal::EnumNames;

constexpr EnumNames<TrackState, 3> kStateNames{{{TrackState::kTentative, "tentative"},
                                                {TrackState::kConfirmed, "confirmed"},
                                                {TrackState::kLost, "lost"}}};
constexpr EnumNames<ScoreKind, 2> kScoreKindNames{
    {{ScoreKind::kProbability, "probability"}, {ScoreKind::kDecisionValue, "decision_value"}}};
constexpr EnumNames<CropPriority, 2> kPriorityNames{
    {{CropPriority::kTimeToCollision, "time_to_collision"}, {CropPriority::kDistance, "distance"}}};

constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr double kMaxPoseTiltDeg = 15;
constexpr double kPi = 3.14159265358979323846;
// Sizes are compared as ratios; below this a few voxels of noise would look like a large change.
constexpr double kMinComparedSizeM = 0.1;

using Vector4 = Eigen::Matrix<double, 4, 1>;
using Matrix4 = Eigen::Matrix<double, 4, 4>;

// The floor-plane part of a pose: heading and position. Tracks live on the floor, so a slightly
// tilted pose must not move a box centre by its height times the tilt.
struct FloorPose {
  Eigen::Matrix2d rotation = Eigen::Matrix2d::Identity();
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();
};

FloorPose FloorPoseOf(const RigidTransform* world_from_vehicle) {
  FloorPose pose;
  if (world_from_vehicle == nullptr) return pose;
  const Eigen::Matrix3d& r = world_from_vehicle->rotation;
  const double yaw = std::atan2(r(1, 0), r(0, 0));
  pose.rotation << std::cos(yaw), -std::sin(yaw), std::sin(yaw), std::cos(yaw);
  pose.translation = world_from_vehicle->translation.head<2>();
  return pose;
}

double SizeRatio(double a, double b) {
  const double x = std::max(a, kMinComparedSizeM);
  const double y = std::max(b, kMinComparedSizeM);
  return std::max(x, y) / std::min(x, y);
}

bool SizeChanged(double width_a, double height_a, double width_b, double height_b, double ratio) {
  return SizeRatio(width_a, width_b) > ratio || SizeRatio(height_a, height_b) > ratio;
}

std::string Seconds(double time_s) { return NumberText(time_s) + " s"; }

std::string VectorText(const Eigen::Vector3d& v) {
  return "(" + NumberText(v.x()) + ", " + NumberText(v.y()) + ", " + NumberText(v.z()) + ")";
}

nlohmann::json Json2(const Eigen::Vector2d& v) { return {v.x(), v.y()}; }

// The class of a track from its belief (see "Class belief" in tracker.h).
void SetClass(Track& track,
              const std::vector<std::pair<std::string, double>>& evidence,
              double min_certainty) {
  track.posterior.clear();
  track.certainty = 0;
  track.class_name = track.classifications == 0 ? "" : "unknown";
  if (evidence.empty()) return;
  double sum = 0;
  for (const auto& entry : evidence) sum += std::exp(entry.second);
  for (const auto& [name, log_evidence] : evidence) {
    track.posterior.push_back({name, std::exp(log_evidence) / sum});
  }
  std::sort(track.posterior.begin(), track.posterior.end(), [](const auto& a, const auto& b) {
    return a.score != b.score ? a.score > b.score : a.class_name < b.class_name;
  });
  track.certainty = track.posterior.front().score;
  if (track.certainty >= min_certainty) track.class_name = track.posterior.front().class_name;
}

// Adds one classification's probabilities (one per score) to a track's class evidence.
void Fuse(const std::vector<ClassScore>& scores,
          const std::vector<double>& probabilities,
          const TrackerOptions& options,
          std::vector<std::pair<std::string, double>>& evidence) {
  // A class new to a track with evidence was not scored before, as if with probability 0.
  const double entry = evidence.empty() ? 0 : -options.max_evidence;
  for (const ClassScore& score : scores) {
    const bool known = std::any_of(evidence.begin(), evidence.end(), [&](const auto& e) {
      return e.first == score.class_name;
    });
    if (!known) evidence.emplace_back(score.class_name, entry);
  }
  if (probabilities.empty()) return;
  double leader = -kInfinity;
  for (auto& [name, log_evidence] : evidence) {
    double p = 0;
    for (size_t i = 0; i < scores.size(); ++i) {
      if (scores[i].class_name == name) p = probabilities[i];
    }
    log_evidence += std::log(std::max(p, options.min_probability));
    leader = std::max(leader, log_evidence);
  }
  for (auto& e : evidence) e.second = std::max(e.second - leader, -options.max_evidence);
}

// A track with its filter and its class evidence.
struct FilteredTrack {
  Track track;
  Vector4 state = Vector4::Zero();  // x, y, vx, vy in the track frame.
  Matrix4 covariance = Matrix4::Identity();
  std::vector<std::pair<std::string, double>> evidence;  // Class, log evidence (leader = 0).
  double classified_width_m = 0;                         // Size at the last classification.
  double classified_height_m = 0;
};

// What the last Update knows about each of its detections (its size is its track's width_m and
// height_m).
struct FrameDetection {
  int64_t track_id = 0;
  bool classifiable = false;
  double distance_m = 0;
};

}  // namespace

std::string_view ToString(TrackState state) { return kStateNames.Name(state); }
TrackState ParseTrackState(std::string_view text) {
  return kStateNames.Parse(text, "a track state");
}
std::string_view ToString(ScoreKind kind) { return kScoreKindNames.Name(kind); }
ScoreKind ParseScoreKind(std::string_view text) {
  return kScoreKindNames.Parse(text, "a score kind");
}
std::string_view ToString(CropPriority priority) { return kPriorityNames.Name(priority); }
CropPriority ParseCropPriority(std::string_view text) {
  return kPriorityNames.Parse(text, "a crop priority");
}

void TrackerOptions::Check() const {
  auto positive = [](double value) { return std::isfinite(value) && value > 0; };
  RequireOption(positive(max_distance_m), "max_distance_m", "a distance > 0 m", max_distance_m);
  RequireOption(std::isfinite(gate_chi2) && gate_chi2 >= 0,
                "gate_chi2",
                "a squared Mahalanobis distance >= 0 (0 = off)",
                gate_chi2);
  RequireOption(std::isfinite(max_size_ratio) && max_size_ratio >= 1,
                "max_size_ratio",
                "a ratio >= 1",
                max_size_ratio);
  RequireOption(std::isfinite(acceleration_sigma_mps2) && acceleration_sigma_mps2 >= 0,
                "acceleration_sigma_mps2",
                "an acceleration >= 0 m/s^2",
                acceleration_sigma_mps2);
  RequireOption(positive(measurement_sigma_m),
                "measurement_sigma_m",
                "a standard deviation > 0 m",
                measurement_sigma_m);
  RequireOption(positive(initial_velocity_sigma_mps),
                "initial_velocity_sigma_mps",
                "a standard deviation > 0 m/s",
                initial_velocity_sigma_mps);
  RequireOption(confirm_hits >= 1, "confirm_hits", "at least 1", confirm_hits);
  RequireOption(max_misses >= 0, "max_misses", "at least 0", max_misses);
  RequireOption(
      positive(score_temperature), "score_temperature", "a temperature > 0", score_temperature);
  RequireOption(std::isfinite(min_probability) && min_probability > 0 && min_probability < 1,
                "min_probability",
                "a probability in (0, 1)",
                min_probability);
  const double one_frame = std::log(1 / min_probability);
  RequireOption(
      std::isfinite(max_evidence) && max_evidence > one_frame,
      "max_evidence",
      "more than one frame can add, log(1 / min_probability) = " + NumberText(one_frame) + " nats",
      max_evidence);
  RequireOption(std::isfinite(min_certainty) && min_certainty >= 0 && min_certainty <= 1,
                "min_certainty",
                "a probability in [0, 1]",
                min_certainty);
  RequireOption(
      reclassify_every >= 0, "reclassify_every", "at least 0 (0 = off)", reclassify_every);
  RequireOption(std::isfinite(reclassify_below_certainty) && reclassify_below_certainty >= 0 &&
                    reclassify_below_certainty <= 1,
                "reclassify_below_certainty",
                "a probability in [0, 1]",
                reclassify_below_certainty);
  RequireOption(std::isfinite(reclassify_size_ratio) && reclassify_size_ratio >= 1,
                "reclassify_size_ratio",
                "a ratio >= 1",
                reclassify_size_ratio);
  RequireOption(max_crops_per_frame >= 0,
                "max_crops_per_frame",
                "at least 0 (0 = no limit)",
                max_crops_per_frame);
  RequireOption(std::isfinite(min_closing_speed_mps) && min_closing_speed_mps >= 0,
                "min_closing_speed_mps",
                "a speed >= 0 m/s",
                min_closing_speed_mps);
}

nlohmann::json TrackToJson(const Track& track) {
  nlohmann::json posterior = nlohmann::json::array();
  for (const ClassScore& entry : track.posterior) {
    posterior.push_back({{"class", entry.class_name}, {"probability", entry.score}});
  }
  const nlohmann::json ttc = std::isfinite(track.time_to_collision_s)
                                 ? nlohmann::json(track.time_to_collision_s)
                                 : nlohmann::json(nullptr);
  return {{"id", track.id},
          {"state", ToString(track.state)},
          {"world_frame", track.world_frame},
          {"class", track.class_name},
          {"certainty", track.certainty},
          {"posterior", posterior},
          {"position_m", Json2(track.position_m)},
          {"velocity_mps", Json2(track.velocity_mps)},
          {"speed_mps", track.velocity_mps.norm()},
          {"position_vehicle_m", Json2(track.position_vehicle_m)},
          {"velocity_vehicle_mps", Json2(track.velocity_vehicle_mps)},
          {"size_m", {track.size_m.x(), track.size_m.y(), track.size_m.z()}},
          {"width_m", track.width_m},
          {"height_m", track.height_m},
          {"detection", track.detection},
          {"first_seen",
           {{"frame", track.first_seen_frame},
            {"time_s", track.first_seen_time_s},
            {"position_m", Json2(track.first_seen_position_m)},
            {"distance_m", track.first_seen_distance_m}}},
          {"age_frames", track.age_frames},
          {"hits", track.hits},
          {"misses", track.misses},
          {"classifications", track.classifications},
          {"last_classified_frame", track.last_classified_frame},
          {"distance_m", track.distance_m},
          {"time_to_collision_s", ttc},
          {"closest_distance_m", track.closest_distance_m}};
}

struct Tracker::State {
  TrackerOptions options;
  std::vector<FilteredTrack> tracks;  // In id order.
  std::vector<Track> ended;
  std::vector<FrameDetection> frame_detections;  // Of the last Update.
  int64_t frames = 0;
  int64_t next_id = 1;
  double last_time_s = 0;
  bool posed = false;  // Valid once frames > 0.
  FloorPose last_pose;

  void CheckFrame(const std::vector<Obstacle>& detections,
                  double time_s,
                  const RigidTransform* world_from_vehicle) const;
  void Predict(FilteredTrack& track, double dt) const;
  Eigen::MatrixXd Costs(const std::vector<Eigen::Vector2d>& centres,
                        const std::vector<Obstacle>& detections) const;
  void Correct(FilteredTrack& track, const Eigen::Vector2d& centre) const;
  FilteredTrack Start(const Eigen::Vector2d& centre, const Obstacle& detection, double time_s);
  void SetMotion(Track& track, const FloorPose& pose, const Eigen::Vector2d& truck_velocity) const;
  // Corrects the paired tracks, lets the others coast or end and starts the new ones.
  void Advance(const internal::Assignment& pairs,
               const std::vector<Eigen::Vector2d>& centres,
               const std::vector<Obstacle>& detections,
               double time_s);
  // The tracks' outputs for this frame and what it knows about each detection.
  void Publish(const std::vector<Obstacle>& detections,
               const FloorPose& pose,
               const Eigen::Vector2d& truck_velocity);
  size_t IndexOf(int64_t id) const;
  bool WantsClassification(const FilteredTrack& filtered) const;
  std::vector<double> Probabilities(const std::vector<ClassScore>& scores, size_t detection) const;
};

void Tracker::State::CheckFrame(const std::vector<Obstacle>& detections,
                                double time_s,
                                const RigidTransform* world_from_vehicle) const {
  const std::string frame = "frame " + std::to_string(frames);
  if (!std::isfinite(time_s)) {
    throw InputError(ExpectedFound("a finite frame time in seconds", NumberText(time_s)),
                     {"", 0, frame});
  }
  if (frames > 0 && !(time_s > last_time_s)) {
    throw InputError(
        ExpectedFound("a frame time after the previous frame's " + Seconds(last_time_s),
                      Seconds(time_s)),
        {"", 0, frame});
  }
  if (frames > 0 && posed != (world_from_vehicle != nullptr)) {
    throw InputError(posed ? ExpectedFound("a pose, as in every frame before", "none")
                           : ExpectedFound("no pose, as in every frame before", "one"),
                     {"", 0, frame});
  }
  if (world_from_vehicle != nullptr) {
    world_from_vehicle->Check("", frame + " pose");
    const double cosine = std::clamp(world_from_vehicle->rotation(2, 2), -1.0, 1.0);
    const double tilt_deg = std::acos(cosine) * 180 / kPi;
    if (tilt_deg > kMaxPoseTiltDeg) {
      throw InputError(
          ExpectedFound("a vehicle-to-world pose with the vehicle's up axis within " +
                            NumberText(kMaxPoseTiltDeg) +
                            " degrees of the world's z axis (the floor as the world's x-y plane)",
                        NumberText(tilt_deg) + " degrees"),
          {"", 0, frame + " pose"});
    }
  }
  for (size_t i = 0; i < detections.size(); ++i) {
    const Cluster& c = detections[i].cluster;
    const bool finite = c.box.min.allFinite() && c.box.max.allFinite() &&
                        std::isfinite(c.width_m) && std::isfinite(c.height_m) &&
                        std::isfinite(c.distance_m);
    if (!finite || (c.box.min.array() > c.box.max.array()).any()) {
      throw InputError(
          ExpectedFound("a box of finite numbers with min <= max",
                        "min " + VectorText(c.box.min) + ", max " + VectorText(c.box.max) +
                            ", width " + NumberText(c.width_m) + " m, height " +
                            NumberText(c.height_m) + " m, distance " + NumberText(c.distance_m) +
                            " m"),
          {"", 0, frame + ", detection " + std::to_string(i)});
    }
  }
}

void Tracker::State::Predict(FilteredTrack& track, double dt) const {
  if (dt <= 0) return;
  Matrix4 transition = Matrix4::Identity();
  transition(0, 2) = transition(1, 3) = dt;
  // Discrete white-noise acceleration: per axis q * [dt^4/4, dt^3/2; dt^3/2, dt^2].
  const double q = options.acceleration_sigma_mps2 * options.acceleration_sigma_mps2;
  Matrix4 noise = Matrix4::Zero();
  noise(0, 0) = noise(1, 1) = q * dt * dt * dt * dt / 4;
  noise(0, 2) = noise(2, 0) = noise(1, 3) = noise(3, 1) = q * dt * dt * dt / 2;
  noise(2, 2) = noise(3, 3) = q * dt * dt;
  track.state = transition * track.state;
  track.covariance = transition * track.covariance * transition.transpose() + noise;
}

Eigen::MatrixXd Tracker::State::Costs(const std::vector<Eigen::Vector2d>& centres,
                                      const std::vector<Obstacle>& detections) const {
  const double r = options.measurement_sigma_m * options.measurement_sigma_m;
  Eigen::MatrixXd costs(static_cast<Eigen::Index>(tracks.size()),
                        static_cast<Eigen::Index>(detections.size()));
  for (size_t t = 0; t < tracks.size(); ++t) {
    const FilteredTrack& track = tracks[t];
    const Eigen::Matrix2d innovation_inverse =
        (track.covariance.topLeftCorner<2, 2>() + r * Eigen::Matrix2d::Identity()).inverse();
    for (size_t d = 0; d < detections.size(); ++d) {
      const Eigen::Vector2d innovation = centres[d] - track.state.head<2>();
      const double distance = innovation.norm();
      const bool gated = distance > options.max_distance_m ||
                         (options.gate_chi2 > 0 &&
                          innovation.dot(innovation_inverse * innovation) > options.gate_chi2) ||
                         SizeChanged(track.track.width_m,
                                     track.track.height_m,
                                     detections[d].cluster.width_m,
                                     detections[d].cluster.height_m,
                                     options.max_size_ratio);
      costs(static_cast<Eigen::Index>(t), static_cast<Eigen::Index>(d)) =
          gated ? kInfinity : distance;
    }
  }
  return costs;
}

void Tracker::State::Correct(FilteredTrack& track, const Eigen::Vector2d& centre) const {
  const double r = options.measurement_sigma_m * options.measurement_sigma_m;
  const Eigen::Matrix2d innovation_covariance =
      track.covariance.topLeftCorner<2, 2>() + r * Eigen::Matrix2d::Identity();
  const Eigen::Matrix<double, 4, 2> gain =
      track.covariance.leftCols<2>() * innovation_covariance.inverse();
  track.state += gain * (centre - track.state.head<2>());
  // Joseph form: stays symmetric and positive definite despite rounding.
  Eigen::Matrix<double, 2, 4> observation = Eigen::Matrix<double, 2, 4>::Zero();
  observation(0, 0) = observation(1, 1) = 1;
  const Matrix4 keep = Matrix4::Identity() - gain * observation;
  track.covariance = keep * track.covariance * keep.transpose() + r * gain * gain.transpose();
}

FilteredTrack Tracker::State::Start(const Eigen::Vector2d& centre,
                                    const Obstacle& detection,
                                    double time_s) {
  FilteredTrack started;
  started.state << centre.x(), centre.y(), 0, 0;
  const double r = options.measurement_sigma_m * options.measurement_sigma_m;
  const double v = options.initial_velocity_sigma_mps * options.initial_velocity_sigma_mps;
  started.covariance.diagonal() << r, r, v, v;
  Track& track = started.track;
  track.id = next_id++;
  track.world_frame = posed;
  track.first_seen_frame = frames;
  track.first_seen_time_s = time_s;
  track.first_seen_position_m = centre;
  track.first_seen_distance_m = detection.cluster.distance_m;
  return started;
}

void Tracker::State::SetMotion(Track& track,
                               const FloorPose& pose,
                               const Eigen::Vector2d& truck_velocity) const {
  const Eigen::Vector2d relative = track.position_m - pose.translation;
  const Eigen::Vector2d relative_velocity = track.velocity_mps - truck_velocity;
  track.position_vehicle_m = pose.rotation.transpose() * relative;
  track.velocity_vehicle_mps = pose.rotation.transpose() * track.velocity_mps;
  track.distance_m = relative.norm();
  track.time_to_collision_s = kInfinity;
  track.closest_distance_m = track.distance_m;
  if (track.distance_m == 0) {
    track.time_to_collision_s = 0;
    return;
  }
  const double approach = -relative.dot(relative_velocity);
  if (approach / track.distance_m <= options.min_closing_speed_mps) return;
  const double t = approach / relative_velocity.squaredNorm();
  track.time_to_collision_s = t;
  track.closest_distance_m = (relative + t * relative_velocity).norm();
}

size_t Tracker::State::IndexOf(int64_t id) const {
  const auto found =
      std::lower_bound(tracks.begin(), tracks.end(), id, [](const FilteredTrack& t, int64_t v) {
        return t.track.id < v;
      });
  WOC_CHECK(found != tracks.end() && found->track.id == id, "a detection's track is missing");
  return static_cast<size_t>(found - tracks.begin());
}

Tracker::Tracker(TrackerOptions options) : state_(std::make_unique<State>()) {
  options.Check();
  state_->options = std::move(options);
}

Tracker::~Tracker() = default;
Tracker::Tracker(Tracker&&) noexcept = default;
Tracker& Tracker::operator=(Tracker&&) noexcept = default;

const TrackerOptions& Tracker::options() const { return state_->options; }
int64_t Tracker::frame_count() const { return state_->frames; }
const std::vector<Track>& Tracker::ended() const { return state_->ended; }

std::vector<Track> Tracker::tracks() const {
  std::vector<Track> result;
  result.reserve(state_->tracks.size());
  for (const FilteredTrack& track : state_->tracks) result.push_back(track.track);
  return result;
}

const Track& Tracker::TrackOf(size_t detection) const {
  WOC_CHECK(detection < state_->frame_detections.size(),
            "TrackOf: not a detection of the last frame");
  return state_->tracks[state_->IndexOf(state_->frame_detections[detection].track_id)].track;
}

void Tracker::State::Advance(const internal::Assignment& pairs,
                             const std::vector<Eigen::Vector2d>& centres,
                             const std::vector<Obstacle>& detections,
                             double time_s) {
  ended.clear();
  std::vector<FilteredTrack> kept;
  kept.reserve(tracks.size() + detections.size());
  for (size_t t = 0; t < tracks.size(); ++t) {
    FilteredTrack& filtered = tracks[t];
    Track& track = filtered.track;
    const int d = pairs.column_of_row[t];
    track.detection = d;
    if (d >= 0) {
      Correct(filtered, centres[static_cast<size_t>(d)]);
      ++track.hits;
      track.misses = 0;
      if (track.state == TrackState::kLost || track.hits >= options.confirm_hits) {
        track.state = TrackState::kConfirmed;
      }
    } else {
      ++track.misses;
      const bool ends = track.state == TrackState::kTentative || track.misses > options.max_misses;
      if (track.state == TrackState::kConfirmed) track.state = TrackState::kLost;
      if (ends) {
        ended.push_back(track);
        continue;
      }
    }
    kept.push_back(std::move(filtered));
  }
  for (size_t d = 0; d < detections.size(); ++d) {
    if (pairs.row_of_column[d] >= 0) continue;
    kept.push_back(Start(centres[d], detections[d], time_s));
    Track& track = kept.back().track;
    track.detection = static_cast<int64_t>(d);
    track.hits = 1;
    if (track.hits >= options.confirm_hits) track.state = TrackState::kConfirmed;
  }
  tracks = std::move(kept);
}

void Tracker::State::Publish(const std::vector<Obstacle>& detections,
                             const FloorPose& pose,
                             const Eigen::Vector2d& truck_velocity) {
  frame_detections.assign(detections.size(), FrameDetection{});
  for (FilteredTrack& filtered : tracks) {
    Track& track = filtered.track;
    track.position_m = filtered.state.head<2>();
    track.velocity_mps = filtered.state.tail<2>();
    track.age_frames = frames - track.first_seen_frame;
    SetMotion(track, pose, truck_velocity);
    if (track.detection < 0) continue;
    const Obstacle& detection = detections[static_cast<size_t>(track.detection)];
    track.size_m = detection.cluster.box.Size();
    track.width_m = detection.cluster.width_m;
    track.height_m = detection.cluster.height_m;
    FrameDetection& entry = frame_detections[static_cast<size_t>(track.detection)];
    entry.track_id = track.id;
    entry.classifiable = IsClassifiable(detection);
    entry.distance_m = detection.cluster.distance_m;
  }
}

void Tracker::Update(const std::vector<Obstacle>& detections,
                     double time_s,
                     const RigidTransform* world_from_vehicle) {
  State& s = *state_;
  s.CheckFrame(detections, time_s, world_from_vehicle);
  s.posed = world_from_vehicle != nullptr;
  const double dt = s.frames > 0 ? time_s - s.last_time_s : 0;
  const FloorPose pose = FloorPoseOf(world_from_vehicle);
  std::vector<Eigen::Vector2d> centres;
  centres.reserve(detections.size());
  for (const Obstacle& detection : detections) {
    centres.push_back(pose.rotation * detection.cluster.box.Center().head<2>() + pose.translation);
  }
  for (FilteredTrack& track : s.tracks) s.Predict(track, dt);
  s.Advance(internal::SolveAssignment(s.Costs(centres, detections)), centres, detections, time_s);
  // The truck's velocity from its last two poses (none before the second posed frame).
  Eigen::Vector2d truck_velocity = Eigen::Vector2d::Zero();
  if (s.posed && s.frames > 0 && dt > 0) {
    truck_velocity = (pose.translation - s.last_pose.translation) / dt;
  }
  s.Publish(detections, pose, truck_velocity);
  s.frames += 1;
  s.last_time_s = time_s;
  s.last_pose = pose;
}

bool Tracker::State::WantsClassification(const FilteredTrack& filtered) const {
  const Track& track = filtered.track;
  if (track.classifications == 0) return true;
  const int64_t frame = frames - 1;
  if (options.reclassify_every > 0 &&
      frame - track.last_classified_frame >= options.reclassify_every) {
    return true;
  }
  // Only evidence can make a track certain; one the classifier could not score waits for the
  // periodic turn instead of taking a crop every frame.
  if (!filtered.evidence.empty() && track.certainty < options.reclassify_below_certainty) {
    return true;
  }
  return SizeChanged(track.width_m,
                     track.height_m,
                     filtered.classified_width_m,
                     filtered.classified_height_m,
                     options.reclassify_size_ratio);
}

std::vector<size_t> Tracker::SelectForClassification() const {
  const State& s = *state_;
  struct Candidate {
    size_t detection;
    bool never_classified;
    double time_to_collision_s;
    double distance_m;
  };
  std::vector<Candidate> candidates;
  for (size_t d = 0; d < s.frame_detections.size(); ++d) {
    const FrameDetection& detection = s.frame_detections[d];
    if (!detection.classifiable) continue;
    const FilteredTrack& filtered = s.tracks[s.IndexOf(detection.track_id)];
    if (!s.WantsClassification(filtered)) continue;
    const Track& track = filtered.track;
    candidates.push_back(
        {d, track.classifications == 0, track.time_to_collision_s, detection.distance_m});
  }
  const bool by_ttc = s.options.crop_priority == CropPriority::kTimeToCollision;
  std::stable_sort(
      candidates.begin(), candidates.end(), [&](const Candidate& a, const Candidate& b) {
        if (a.never_classified != b.never_classified) return a.never_classified;
        if (by_ttc && a.time_to_collision_s != b.time_to_collision_s) {
          return a.time_to_collision_s < b.time_to_collision_s;
        }
        return a.distance_m < b.distance_m;
      });
  const size_t budget = static_cast<size_t>(s.options.max_crops_per_frame);
  if (budget > 0 && candidates.size() > budget) candidates.resize(budget);
  std::vector<size_t> chosen;
  chosen.reserve(candidates.size());
  for (const Candidate& candidate : candidates) chosen.push_back(candidate.detection);
  return chosen;
}

std::vector<double> Tracker::State::Probabilities(const std::vector<ClassScore>& scores,
                                                  size_t detection) const {
  std::vector<double> probabilities;
  probabilities.reserve(scores.size());
  for (size_t i = 0; i < scores.size(); ++i) {
    const ClassScore& score = scores[i];
    // Built only on failure: this runs for every classification of every frame.
    auto fail = [&](const std::string& message) {
      throw InputError(message,
                       {"",
                        0,
                        "detection " + std::to_string(detection) + ", scores[" + std::to_string(i) +
                            "] (" + score.class_name + ")"});
    };
    if (!std::isfinite(score.score)) {
      fail(ExpectedFound("a finite score", NumberText(score.score)));
    }
    if (options.score_kind == ScoreKind::kProbability && (score.score < 0 || score.score > 1)) {
      fail(
          ExpectedFound("a probability in [0, 1] (score_kind probability; use "
                        "decision_value for vote shares or decision values)",
                        NumberText(score.score)));
    }
    for (size_t j = 0; j < i; ++j) {
      if (scores[j].class_name == score.class_name) {
        fail(ExpectedFound("each class scored once", "it again"));
      }
    }
    probabilities.push_back(score.score);
  }
  if (options.score_kind == ScoreKind::kDecisionValue && !probabilities.empty()) {
    const double top = *std::max_element(probabilities.begin(), probabilities.end());
    double sum = 0;
    for (double& p : probabilities) sum += (p = std::exp((p - top) / options.score_temperature));
    for (double& p : probabilities) p /= sum;
  }
  return probabilities;
}

void Tracker::AddClassification(size_t detection, const Obstacle& classified) {
  State& s = *state_;
  if (detection >= s.frame_detections.size()) {
    throw InputError(ExpectedFound("the index of a detection of the last frame (below " +
                                       std::to_string(s.frame_detections.size()) + ")",
                                   std::to_string(detection)),
                     {"", 0, "frame " + std::to_string(s.frames - 1)});
  }
  // A class without scores (a classifier that reports only its decision) is certain of it.
  const bool decision_only = classified.scores.empty() && !classified.class_name.empty() &&
                             classified.class_name != "unknown";
  const std::vector<ClassScore> decided =
      decision_only ? std::vector<ClassScore>{{classified.class_name, 1.0}}
                    : std::vector<ClassScore>{};
  const std::vector<ClassScore>& scores = decision_only ? decided : classified.scores;
  const std::vector<double> probabilities = s.Probabilities(scores, detection);
  FilteredTrack& filtered = s.tracks[s.IndexOf(s.frame_detections[detection].track_id)];
  filtered.track.classifications += 1;
  filtered.track.last_classified_frame = s.frames - 1;
  filtered.classified_width_m = filtered.track.width_m;
  filtered.classified_height_m = filtered.track.height_m;

  Fuse(scores, probabilities, s.options, filtered.evidence);
  SetClass(filtered.track, filtered.evidence, s.options.min_certainty);
}

}  // namespace woc
