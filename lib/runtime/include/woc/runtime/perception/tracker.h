// Follows obstacles from frame to frame: who is who (ids), where each one is going (a
// constant-velocity Kalman filter on the floor plane), what it is (a class belief fused over the
// frames in which it was classified) and which ones the CNN should look at this frame.
//
//   Tracker tracker(options);
//   for each frame:
//     tracker.Update(obstacles, time_s, &world_from_vehicle);   // or nullptr without poses
//     for (size_t i : tracker.SelectForClassification()) ...    // classify these obstacles only
//     tracker.AddClassification(i, classified_obstacle);        // fuse each result
//     std::vector<Track> tracks = tracker.tracks();
//
// Frames. With a pose per frame (world_from_vehicle, the truck's odometry; the world's x-y plane
// must be the floor, z up) the tracks live in the world frame, so a standing pallet has no
// velocity while the truck drives past. Without poses they live in the vehicle frame (x forward,
// y left): velocities are then relative to the truck. A tracker uses poses in every frame or in
// none.
//
// Association. Each detection (the floor-plane centre of its box) joins at most one track and
// each track takes at most one detection. A pair is allowed when the detection lies within
// max_distance_m of the track's predicted position, within the chi-square gate gate_chi2 of the
// filter's innovation, and its width and height are each within a factor max_size_ratio of the
// track's last box. Among the allowed pairings the tracker takes the one with the most pairs and
// then the least summed distance (a global assignment, not nearest first).
//
// Life cycle. An unpaired detection starts a tentative track. A tentative track is confirmed
// after confirm_hits frames in a row with a detection; a tentative track that misses a frame is
// dropped (noise clusters do not linger). A confirmed track that misses a frame is lost: it
// coasts on its prediction and becomes confirmed again when a detection joins it, or ends after
// more than max_misses frames in a row without one. Ids count up from 1 and are never reused.
//
// Class belief. Each classification of a track's obstacle gives one probability per class:
// the scores themselves for ScoreKind::kProbability (Platt probabilities, in [0, 1]), or
// softmax(score / score_temperature) over the scored classes for ScoreKind::kDecisionValue (vote
// shares or SVM decision values). A class the track has seen before but this classification does
// not score counts as probability 0. Every probability is raised to at least min_probability and
// its logarithm added to the class's evidence; the evidence is kept relative to the leading class
// (the leader at 0) and clamped to [-max_evidence, 0], so a class can always come back, but one
// classification moves the gap between two classes by at most log(1 / min_probability), which
// Check() requires to be less than max_evidence: once many frames agree (the gap is at the
// clamp), one bad frame cannot flip the class. The posterior is the softmax of the evidence; the
// track's class is its most likely class when that class's posterior (the certainty) is at least
// min_certainty, else "unknown". A classification without scores adds no evidence when its
// class is "" or "unknown" (a classifier that found no class fits), and counts as probability 1
// for its class otherwise (a classifier that reports only its decision).
//
// Classification policy. A tracked obstacle that can be classified (IsClassifiable) is chosen
// when its track has never been classified, when reclassify_every frames have passed since its
// last classification, when its certainty is below reclassify_below_certainty, or when its width
// or height changed by more than a factor reclassify_size_ratio since then. With a budget
// (max_crops_per_frame > 0) never-classified tracks go first, then by crop_priority: the
// shortest time to collision first (ties and tracks not approaching by distance), or the nearest
// obstacle (Cluster::distance_m) first.
//
// Time to collision. For each track the truck's and the track's floor-plane motion are taken as
// constant: the relative position p = track - truck and velocity v = track velocity - truck
// velocity (with poses the truck's velocity comes from its last two poses; without, the truck is
// the origin and v is the track's velocity). When the track approaches faster than
// min_closing_speed_mps (-p.v / |p| above it), time_to_collision_s = -p.v / |v|^2 is the time of
// the closest approach of the track's centre to the truck's origin and closest_distance_m the
// distance then; otherwise time_to_collision_s is +infinity and closest_distance_m the current
// distance. The truck's footprint and the object's extent are left to the planner.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/perception/obstacle.h"

namespace woc {

enum class TrackState { kTentative, kConfirmed, kLost };

// "tentative", "confirmed", "lost".
std::string_view ToString(TrackState state);
// Parses ToString's form; throws InputError listing the valid values.
TrackState ParseTrackState(std::string_view text);

// What ClassScore::score means, so that the tracker can turn it into a probability.
enum class ScoreKind {
  kProbability,    // A probability in [0, 1]: a bundle with Platt sigmoids.
  kDecisionValue,  // Any number, larger = more likely: vote shares or decision values.
};

// "probability", "decision_value".
std::string_view ToString(ScoreKind kind);
// Parses ToString's form; throws InputError listing the valid values.
ScoreKind ParseScoreKind(std::string_view text);

// Which tracks a limited crop budget goes to after the never-classified ones.
enum class CropPriority { kTimeToCollision, kDistance };

// "time_to_collision", "distance".
std::string_view ToString(CropPriority priority);
// Parses ToString's form; throws InputError listing the valid values.
CropPriority ParseCropPriority(std::string_view text);

struct TrackerOptions {
  // Association.
  double max_distance_m = 1.0;  // A detection farther from a track's prediction cannot join it.
  double gate_chi2 = 13.8;      // Innovation gate (squared Mahalanobis distance; 13.8 keeps
                                // 99.9 % of true pairs with 2 degrees of freedom); 0 = off.
  double max_size_ratio = 2.0;  // Width and height may each change by this factor per frame.
  // Motion model: constant velocity driven by white-noise acceleration.
  double acceleration_sigma_mps2 = 1.0;   // Standard deviation of unmodelled acceleration.
  double measurement_sigma_m = 0.1;       // Of a box centre on the floor plane, per axis.
  double initial_velocity_sigma_mps = 2;  // Of a new track's velocity (which starts at 0).
  // Life cycle.
  int confirm_hits = 3;  // Frames in a row with a detection until a track is confirmed.
  int max_misses = 5;    // Frames in a row a confirmed track may miss before it ends.
  // Class belief.
  ScoreKind score_kind = ScoreKind::kProbability;  // What the classifier's scores are
                                                   // (MakeBundlePipeline sets the bundle's).
  double score_temperature = 0.25;                 // kDecisionValue: softmax(score / temperature).
  double min_probability = 0.02;  // Each class probability is raised to at least this.
  double max_evidence = 8;        // Clamp of a class's log evidence behind the leader (nats).
  double min_certainty = 0.6;     // A track's class is "unknown" below this posterior.
  // Classification policy.
  int reclassify_every = 10;                // Frames between classifications; 0 = only on need.
  double reclassify_below_certainty = 0.8;  // Classify again while the certainty is below.
  double reclassify_size_ratio = 1.5;       // ...or when width or height changed by this factor.
  int max_crops_per_frame = 0;              // Classifications per frame; 0 = no limit.
  CropPriority crop_priority = CropPriority::kTimeToCollision;  // Order after new tracks.
  double min_closing_speed_mps = 0.1;  // Slower approaches count as not approaching.

  // Throws InputError naming the option when a value is out of range, or when max_evidence is
  // not above log(1 / min_probability) (then one frame could flip a settled class).
  void Check() const;
};

// One track as it stands after a frame. "Track frame" is the world frame with poses and the
// vehicle frame without (Track::world_frame).
struct Track {
  int64_t id = 0;  // 1, 2, ... in order of creation; never reused by a Tracker.
  TrackState state = TrackState::kTentative;
  bool world_frame = false;  // Positions and velocities are in the world frame (poses given).

  // The fused class: "" before the first classification, "unknown" below min_certainty.
  std::string class_name;
  double certainty = 0;               // Posterior of the most likely class; 0 without evidence.
  std::vector<ClassScore> posterior;  // Per class the fused probability, most likely first.

  // Floor-plane state from the Kalman filter, in the track frame.
  Eigen::Vector2d position_m = Eigen::Vector2d::Zero();  // Centre of the box.
  Eigen::Vector2d velocity_mps = Eigen::Vector2d::Zero();
  // The same in this frame's vehicle frame: the position relative to the truck and the
  // velocity in the vehicle's axes (not relative to the truck), e.g. for drawing.
  Eigen::Vector2d position_vehicle_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d velocity_vehicle_mps = Eigen::Vector2d::Zero();

  // The last box that joined the track (vehicle frame at that time).
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();  // Box extent along x, y, z.
  double width_m = 0;  // As Cluster::width_m and height_m (the size filter's measures).
  double height_m = 0;
  int64_t detection = -1;  // Index of the obstacle that joined it this frame; -1 when missed.

  int64_t first_seen_frame = 0;  // Tracker frame (0, 1, ...) in which the track started.
  double first_seen_time_s = 0;
  Eigen::Vector2d first_seen_position_m = Eigen::Vector2d::Zero();  // Track frame.
  double first_seen_distance_m = 0;    // Cluster::distance_m of its first detection (nearest
                                       // reading to the truck), the range it was detected at.
  int64_t age_frames = 0;              // Frames since first seen: 0 in that frame.
  int hits = 0;                        // Frames with a detection.
  int misses = 0;                      // Frames in a row without one, up to now.
  int classifications = 0;             // Classifications fused (with or without scores).
  int64_t last_classified_frame = -1;  // Tracker frame of the last one; -1 for none.

  double distance_m = 0;           // Floor-plane distance of the track's centre to the truck now.
  double time_to_collision_s = 0;  // Until the closest approach; +infinity when not approaching.
  double closest_distance_m = 0;   // Centre to truck at the closest approach.
};

// {"id", "state", "world_frame", "class", "certainty", "posterior": [{"class", "probability"}],
// "position_m": [x, y], "velocity_mps", "speed_mps", "position_vehicle_m",
// "velocity_vehicle_mps", "size_m": [x, y, z], "width_m", "height_m", "detection",
// "first_seen": {"frame", "time_s", "position_m", "distance_m"}, "age_frames", "hits",
// "misses", "classifications", "last_classified_frame", "distance_m", "time_to_collision_s"
// (null when not approaching), "closest_distance_m"}.
nlohmann::json TrackToJson(const Track& track);

// Threads: not thread-safe (the tracks are its state); one tracker per camera, used from one
// thread at a time. Trackers share nothing, so several may run at once on different threads.
class Tracker {
 public:
  // Throws InputError naming the option when the options fail Check().
  explicit Tracker(TrackerOptions options = {});
  ~Tracker();
  Tracker(Tracker&&) noexcept;
  Tracker& operator=(Tracker&&) noexcept;

  const TrackerOptions& options() const;

  // One frame's detections at time `time_s` (seconds, any origin) with the truck's pose, or
  // nullptr without poses: predicts every track to this time, pairs detections with tracks,
  // updates the paired tracks, starts a track for each unpaired detection and lets the unpaired
  // tracks coast or end (see the top of this file). Every detection gets a track.
  //
  // Throws InputError, and leaves the tracker as it was, when time_s is not finite or not after
  // the previous frame's (the message names both times), when a detection's box is not finite
  // or its min exceeds its max ("detection i"), when a pose is given in some frames only, or
  // when a pose is not rigid or tilts the vehicle's up axis more than 15 degrees from the
  // world's z axis.
  void Update(const std::vector<Obstacle>& detections,
              double time_s,
              const RigidTransform* world_from_vehicle = nullptr);

  // The detections of the last Update (indices into its vector) that the classification
  // policy wants classified now, most urgent first, at most max_crops_per_frame of them.
  // Only classifiable detections (IsClassifiable) are chosen.
  std::vector<size_t> SelectForClassification() const;

  // Fuses a classification of detection `detection` of the last Update, its class_name and
  // scores as an ObstacleClassifier leaves them, into the detection's track. Throws InputError
  // for an index that is not a detection of the last Update, a score that is not finite, or,
  // with ScoreKind::kProbability, a score outside [0, 1] (the message suggests
  // decision_value).
  void AddClassification(size_t detection, const Obstacle& classified);

  // The tracks after the last Update and its classifications (tentative, confirmed and lost),
  // in id order.
  std::vector<Track> tracks() const;
  // The tracks the last Update ended: as the frame before reported them, with the state, misses
  // and detection (-1) of the frame that ended them.
  const std::vector<Track>& ended() const;
  // The track detection `detection` of the last Update joined or started; the index must be
  // below that frame's detection count (WOC_CHECK).
  const Track& TrackOf(size_t detection) const;

  // Frames updated so far; the last Update was frame frame_count() - 1.
  int64_t frame_count() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace woc
