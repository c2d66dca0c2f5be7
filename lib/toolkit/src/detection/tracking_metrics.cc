#include "woc/toolkit/detection/tracking_metrics.h"

#include <Eigen/Core>
#include <algorithm>
#include <set>
#include <utility>

#include "woc/internal/assignment.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"

namespace woc {
namespace {

double Ratio(size_t numerator, size_t denominator, double if_empty) {
  return denominator == 0 ? if_empty
                          : static_cast<double>(numerator) / static_cast<double>(denominator);
}

[[noreturn]] void Refuse(const TrackingFrame& frame, const std::string& what) {
  throw InputError("frame " + std::to_string(frame.frame) + ": " + what);
}

// Per label the hypothesis it is matched to (-1 for none), after checking the matches.
std::vector<int64_t> HypothesisOfLabel(const TrackingFrame& frame) {
  std::vector<int64_t> of_label(frame.labels.size(), -1);
  std::vector<bool> taken(frame.hypotheses.size(), false);
  for (const LabelTrackMatch& match : frame.matches) {
    if (match.label >= frame.labels.size() || match.hypothesis >= frame.hypotheses.size()) {
      Refuse(
          frame,
          ExpectedFound("matches within " + std::to_string(frame.labels.size()) + " label(s) and " +
                            std::to_string(frame.hypotheses.size()) + " hypothesis(es)",
                        "label " + std::to_string(match.label) + " with hypothesis " +
                            std::to_string(match.hypothesis)));
    }
    if (of_label[match.label] >= 0 || taken[match.hypothesis]) {
      Refuse(frame,
             ExpectedFound("one-to-one matches",
                           "label " + std::to_string(match.label) + " or hypothesis " +
                               std::to_string(match.hypothesis) + " matched twice"));
    }
    of_label[match.label] = static_cast<int64_t>(match.hypothesis);
    taken[match.hypothesis] = true;
  }
  return of_label;
}

// Every label has an object id, and ids and track ids are unique within the frame.
void CheckIds(const TrackingFrame& frame) {
  std::set<int64_t> objects, tracks;
  for (size_t l = 0; l < frame.labels.size(); ++l) {
    const std::optional<int64_t>& object = frame.labels[l].object;
    if (!object) Refuse(frame, "label " + std::to_string(l) + " has no object id");
    if (!objects.insert(*object).second) {
      Refuse(frame, "object " + std::to_string(*object) + " is labelled twice");
    }
  }
  for (const TrackHypothesis& hypothesis : frame.hypotheses) {
    if (!tracks.insert(hypothesis.track).second) {
      Refuse(frame, "track " + std::to_string(hypothesis.track) + " is reported twice");
    }
  }
}

nlohmann::json Optional(const std::optional<double>& value) {
  return value ? nlohmann::json(*value) : nlohmann::json(nullptr);
}

nlohmann::json Optional(const std::optional<int64_t>& value) {
  return value ? nlohmann::json(*value) : nlohmann::json(nullptr);
}

}  // namespace

ClearMot ComputeClearMot(const std::vector<TrackingFrame>& frames) {
  ClearMot mot;
  std::map<int64_t, int64_t> last_track;  // Object -> track of its last match.
  std::set<int64_t> interrupted;          // Objects labelled but unmatched since their last match.
  for (const TrackingFrame& frame : frames) {
    CheckIds(frame);
    const std::vector<int64_t> hypothesis_of = HypothesisOfLabel(frame);
    mot.labels += frame.labels.size();
    mot.hypotheses += frame.hypotheses.size();
    mot.matches += frame.matches.size();
    for (size_t l = 0; l < frame.labels.size(); ++l) {
      const int64_t object = *frame.labels[l].object;
      const auto last = last_track.find(object);
      if (hypothesis_of[l] < 0) {
        if (last != last_track.end()) interrupted.insert(object);
        continue;
      }
      const int64_t track = frame.hypotheses[static_cast<size_t>(hypothesis_of[l])].track;
      if (last != last_track.end() && last->second != track) ++mot.id_switches;
      if (interrupted.erase(object) > 0) ++mot.fragmentations;
      last_track[object] = track;
    }
  }
  mot.misses = mot.labels - mot.matches;
  mot.false_positives = mot.hypotheses - mot.matches;
  mot.mota = mot.labels == 0
                 ? 1.0
                 : 1.0 - static_cast<double>(mot.misses + mot.false_positives + mot.id_switches) /
                             static_cast<double>(mot.labels);
  return mot;
}

IdentityScores ComputeIdentityScores(const std::vector<TrackingFrame>& frames) {
  std::map<int64_t, int> object_index, track_index;
  std::map<std::pair<int, int>, size_t> together;  // (object, track) -> frames matched.
  size_t labels = 0, hypotheses = 0;
  for (const TrackingFrame& frame : frames) {
    CheckIds(frame);
    const std::vector<int64_t> hypothesis_of = HypothesisOfLabel(frame);
    labels += frame.labels.size();
    hypotheses += frame.hypotheses.size();
    for (size_t l = 0; l < frame.labels.size(); ++l) {
      if (hypothesis_of[l] < 0) continue;
      const int64_t object = *frame.labels[l].object;
      const int64_t track = frame.hypotheses[static_cast<size_t>(hypothesis_of[l])].track;
      const int o =
          object_index.emplace(object, static_cast<int>(object_index.size())).first->second;
      const int t = track_index.emplace(track, static_cast<int>(track_index.size())).first->second;
      ++together[{o, t}];
    }
  }
  // Pairs never matched cost 0 rather than being forbidden: the solver takes the most pairs
  // first, which must not win over the most frames.
  Eigen::MatrixXd cost = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(object_index.size()),
                                               static_cast<Eigen::Index>(track_index.size()));
  for (const auto& [pair, count] : together) {
    cost(pair.first, pair.second) = -static_cast<double>(count);
  }
  const internal::Assignment assignment = internal::SolveAssignment(cost);
  IdentityScores scores;
  for (size_t o = 0; o < assignment.column_of_row.size(); ++o) {
    const int t = assignment.column_of_row[o];
    if (t < 0) continue;
    const auto found = together.find({static_cast<int>(o), t});
    if (found != together.end()) scores.idtp += found->second;
  }
  scores.idfn = labels - scores.idtp;
  scores.idfp = hypotheses - scores.idtp;
  scores.idf1 = Ratio(2 * scores.idtp, 2 * scores.idtp + scores.idfp + scores.idfn, 1.0);
  scores.idp = Ratio(scores.idtp, scores.idtp + scores.idfp, 1.0);
  scores.idr = Ratio(scores.idtp, scores.idtp + scores.idfn, 1.0);
  return scores;
}

std::vector<ObjectRange> ComputeObjectRanges(const std::vector<TrackingFrame>& frames) {
  std::map<int64_t, ObjectRange> ranges;
  for (const TrackingFrame& frame : frames) {
    CheckIds(frame);
    const std::vector<int64_t> hypothesis_of = HypothesisOfLabel(frame);
    for (size_t l = 0; l < frame.labels.size(); ++l) {
      const TrackedLabel& label = frame.labels[l];
      auto [entry, added] = ranges.try_emplace(*label.object);
      ObjectRange& range = entry->second;
      if (added) {
        range.object = *label.object;
        range.class_name = label.class_name;
        range.first_labelled_frame = frame.frame;
        range.first_labelled_distance_m = label.distance_m;
      }
      ++range.labelled_frames;
      if (hypothesis_of[l] < 0) continue;
      ++range.matched_frames;
      if (!range.first_detected_frame) {
        range.first_detected_frame = frame.frame;
        range.first_detected_distance_m = label.distance_m;
      }
      const TrackHypothesis& track = frame.hypotheses[static_cast<size_t>(hypothesis_of[l])];
      if (!range.first_correct_frame && track.class_name == label.class_name) {
        range.first_correct_frame = frame.frame;
        range.first_correct_distance_m = label.distance_m;
      }
    }
  }
  std::vector<ObjectRange> list;
  for (auto& [object, range] : ranges) list.push_back(std::move(range));
  return list;
}

std::map<std::string, ClassShare> ComputeClassShares(const std::vector<TrackingFrame>& frames) {
  std::map<std::string, ClassShare> shares;
  for (const TrackingFrame& frame : frames) {
    const std::vector<int64_t> hypothesis_of = HypothesisOfLabel(frame);
    for (size_t l = 0; l < frame.labels.size(); ++l) {
      if (hypothesis_of[l] < 0) continue;
      const TrackedLabel& label = frame.labels[l];
      ClassShare& share = shares[label.class_name];
      ++share.matched_frames;
      if (frame.hypotheses[static_cast<size_t>(hypothesis_of[l])].class_name == label.class_name) {
        ++share.correct_frames;
      }
    }
  }
  for (auto& [name, share] : shares) {
    share.share = Ratio(share.correct_frames, share.matched_frames, 0.0);
  }
  return shares;
}

TrackingEvaluation EvaluateTracking(const std::vector<TrackingFrame>& frames,
                                    const std::string& note_without_ids) {
  TrackingEvaluation evaluation;
  evaluation.per_class = ComputeClassShares(frames);
  evaluation.has_object_ids = std::all_of(frames.begin(), frames.end(), [](const auto& frame) {
    return std::all_of(frame.labels.begin(), frame.labels.end(), [](const TrackedLabel& label) {
      return label.object.has_value();
    });
  });
  if (!evaluation.has_object_ids) {
    evaluation.note = note_without_ids;
    return evaluation;
  }
  evaluation.clear_mot = ComputeClearMot(frames);
  evaluation.identity = ComputeIdentityScores(frames);
  evaluation.objects = ComputeObjectRanges(frames);
  return evaluation;
}

nlohmann::json TrackingEvaluation::ToJson() const {
  nlohmann::json json = {{"has_object_ids", has_object_ids}, {"note", note}};
  json["clear_mot"] = nullptr;
  if (clear_mot) {
    const ClearMot& m = *clear_mot;
    json["clear_mot"] = {{"labels", m.labels},
                         {"hypotheses", m.hypotheses},
                         {"matches", m.matches},
                         {"misses", m.misses},
                         {"false_positives", m.false_positives},
                         {"id_switches", m.id_switches},
                         {"fragmentations", m.fragmentations},
                         {"mota", m.mota}};
  }
  json["identity"] = nullptr;
  if (identity) {
    const IdentityScores& s = *identity;
    json["identity"] = {{"idtp", s.idtp},
                        {"idfp", s.idfp},
                        {"idfn", s.idfn},
                        {"idf1", s.idf1},
                        {"idp", s.idp},
                        {"idr", s.idr}};
  }
  nlohmann::json objects_json = nlohmann::json::array();
  for (const ObjectRange& r : objects) {
    objects_json.push_back({{"object", r.object},
                            {"class", Utf8ForJson(r.class_name)},
                            {"labelled_frames", r.labelled_frames},
                            {"matched_frames", r.matched_frames},
                            {"first_labelled_frame", r.first_labelled_frame},
                            {"first_labelled_distance_m", r.first_labelled_distance_m},
                            {"first_detected_frame", Optional(r.first_detected_frame)},
                            {"first_detected_distance_m", Optional(r.first_detected_distance_m)},
                            {"first_correct_frame", Optional(r.first_correct_frame)},
                            {"first_correct_distance_m", Optional(r.first_correct_distance_m)}});
  }
  json["objects"] = std::move(objects_json);
  nlohmann::json per_class_json = nlohmann::json::object();
  for (const auto& [name, share] : per_class) {
    per_class_json[Utf8ForJson(name)] = {{"matched_frames", share.matched_frames},
                                         {"correct_frames", share.correct_frames},
                                         {"share", share.share}};
  }
  json["per_class"] = std::move(per_class_json);
  return json;
}

}  // namespace woc
