// How well tracks follow labelled objects over a recording: CLEAR-MOT (MOTA with its misses,
// false positives, id switches and fragmentations), the identity scores (IDF1 from IDTP, IDFP
// and IDFN), per object the range at which it was first detected and first classified
// correctly, and per class the share of matched frames in which the track's class was right.
//
// The caller does the per-frame matching (woc detect matches labels to the obstacles of
// confirmed tracks by ROI IoU, MatchDetections) and hands each frame over as labelled objects,
// hypotheses (the confirmed tracks reported in that frame) and their one-to-one matches; these
// functions only count. A label's `object` is its id across frames; a hypothesis' `track` its
// track's. Everything here is a pure function of the frames.
//
// Definitions, with g = labels, m = matches, over all frames:
//   misses = g - m; false positives = hypotheses - m;
//   id switch: a match of object o to track h where o's previous match (in any earlier frame)
//     was to another track;
//   fragmentation: a match of object o after one or more frames in which o was labelled but
//     not matched, o having been matched before (frames in which o is not labelled, e.g.
//     hidden, do not interrupt it);
//   MOTA = 1 - (misses + false positives + id switches) / g (1 when g = 0; may be negative).
//   Identity scores (Ristani et al. 2016): objects and tracks are paired one to one for the
//     whole recording so that the frames in which a pair is matched (IDTP) are the most;
//     IDFN = g - IDTP, IDFP = hypotheses - IDTP, IDF1 = 2 IDTP / (2 IDTP + IDFP + IDFN). The
//     per-frame matches stand for the distance gate of the original definition.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace woc {

// A labelled object in one frame.
struct TrackedLabel {
  std::optional<int64_t> object;  // Its id across frames; unset when the label has none.
  std::string class_name;
  double distance_m = 0;  // From the truck in this frame (floor plane), for the ranges.
};

// A track reported in one frame (a confirmed track with a detection).
struct TrackHypothesis {
  int64_t track = 0;
  std::string class_name;  // The track's fused class then ("" or "unknown" when none).
};

// Label `label` and hypothesis `hypothesis` (indices into the frame's vectors) are the same.
struct LabelTrackMatch {
  size_t label = 0;
  size_t hypothesis = 0;
};

struct TrackingFrame {
  int64_t frame = 0;  // The recording's frame index, reported in ObjectRange.
  std::vector<TrackedLabel> labels;
  std::vector<TrackHypothesis> hypotheses;
  std::vector<LabelTrackMatch> matches;  // One to one.
};

struct ClearMot {
  size_t labels = 0;  // g.
  size_t hypotheses = 0;
  size_t matches = 0;
  size_t misses = 0;
  size_t false_positives = 0;
  size_t id_switches = 0;
  size_t fragmentations = 0;
  double mota = 1;
};

struct IdentityScores {
  size_t idtp = 0;
  size_t idfp = 0;
  size_t idfn = 0;
  double idf1 = 1;  // 1 when there are neither labels nor hypotheses.
  double idp = 1;   // IDTP / (IDTP + IDFP).
  double idr = 1;   // IDTP / (IDTP + IDFN).
};

// When an object was first detected and first classified correctly.
struct ObjectRange {
  int64_t object = 0;
  std::string class_name;  // Of its first label.
  size_t labelled_frames = 0;
  size_t matched_frames = 0;
  int64_t first_labelled_frame = 0;
  double first_labelled_distance_m = 0;
  // The first frame in which a track matched it, and its distance then; unset when never.
  std::optional<int64_t> first_detected_frame;
  std::optional<double> first_detected_distance_m;
  // The first frame in which a matched track had the label's class; unset when never.
  std::optional<int64_t> first_correct_frame;
  std::optional<double> first_correct_distance_m;
};

// Of the frames in which a track matched an object of a class, those in which the track's class
// was the object's.
struct ClassShare {
  size_t matched_frames = 0;
  size_t correct_frames = 0;
  double share = 0;  // correct_frames / matched_frames; 0 without matched frames.
};

// Throws InputError ("frame F: ...") when a match's index is out of range, a label or a
// hypothesis is matched twice, or (for the functions that need ids) a label has no object id
// or an object id or track id appears twice in one frame.
ClearMot ComputeClearMot(const std::vector<TrackingFrame>& frames);
IdentityScores ComputeIdentityScores(const std::vector<TrackingFrame>& frames);
// Per object, in id order.
std::vector<ObjectRange> ComputeObjectRanges(const std::vector<TrackingFrame>& frames);
// Per label class; needs no object ids.
std::map<std::string, ClassShare> ComputeClassShares(const std::vector<TrackingFrame>& frames);

// All of the above; the parts that need object ids only when every label has one.
struct TrackingEvaluation {
  bool has_object_ids = false;
  std::string note;  // Why the parts that need ids are missing; "" when they are there.
  std::optional<ClearMot> clear_mot;
  std::optional<IdentityScores> identity;
  std::vector<ObjectRange> objects;
  std::map<std::string, ClassShare> per_class;

  // {"has_object_ids", "note", "clear_mot": {...} | null, "identity": {...} | null,
  //  "objects": [...], "per_class": {...}}; distances and frames that are unset are null.
  nlohmann::json ToJson() const;
};

// `note_without_ids` is the note when some label has no id, e.g. which file lacks them.
TrackingEvaluation EvaluateTracking(const std::vector<TrackingFrame>& frames,
                                    const std::string& note_without_ids);

}  // namespace woc
