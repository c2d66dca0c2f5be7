#include "woc/toolkit/detection/tracking_metrics.h"

#include <gtest/gtest.h>

#include "error_message.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// One frame written as: labelled objects (id, class, distance), reported tracks (id, class) and
// which object each track matched (object id, track id).
struct Pair {
  int64_t object;
  int64_t track;
};

TrackingFrame Frame(int64_t index,
                    std::vector<TrackedLabel> labels,
                    std::vector<TrackHypothesis> hypotheses,
                    const std::vector<Pair>& pairs) {
  TrackingFrame frame;
  frame.frame = index;
  frame.labels = std::move(labels);
  frame.hypotheses = std::move(hypotheses);
  for (const Pair& pair : pairs) {
    LabelTrackMatch match;
    for (size_t l = 0; l < frame.labels.size(); ++l) {
      if (frame.labels[l].object == pair.object) match.label = l;
    }
    for (size_t h = 0; h < frame.hypotheses.size(); ++h) {
      if (frame.hypotheses[h].track == pair.track) match.hypothesis = h;
    }
    frame.matches.push_back(match);
  }
  return frame;
}

TrackedLabel Label(int64_t object, const std::string& class_name = "human", double d = 3) {
  return {object, class_name, d};
}

TrackHypothesis Hyp(int64_t track, const std::string& class_name = "human") {
  return {track, class_name};
}

// Expects the identity counts of `frames`, and an IDF1 that is worked out by hand in the test.
IdentityScores ExpectIdentity(
    const std::vector<TrackingFrame>& frames, size_t idtp, size_t idfn, size_t idfp, double idf1) {
  const IdentityScores identity = ComputeIdentityScores(frames);
  EXPECT_EQ(identity.idtp, idtp);
  EXPECT_EQ(identity.idfn, idfn);
  EXPECT_EQ(identity.idfp, idfp);
  EXPECT_DOUBLE_EQ(identity.idf1, idf1);
  return identity;
}

TEST(TrackingMetricsTest, PerfectTracksScoreOne) {
  std::vector<TrackingFrame> frames;
  for (int i = 0; i < 5; ++i) {
    frames.push_back(
        Frame(i, {Label(1), Label(2, "pallet")}, {Hyp(10), Hyp(11, "pallet")}, {{1, 10}, {2, 11}}));
  }
  const ClearMot mot = ComputeClearMot(frames);
  EXPECT_EQ(mot.labels, 10u);
  EXPECT_EQ(mot.matches, 10u);
  EXPECT_EQ(mot.misses, 0u);
  EXPECT_EQ(mot.false_positives, 0u);
  EXPECT_EQ(mot.id_switches, 0u);
  EXPECT_EQ(mot.fragmentations, 0u);
  EXPECT_DOUBLE_EQ(mot.mota, 1.0);
  const IdentityScores identity = ComputeIdentityScores(frames);
  EXPECT_EQ(identity.idtp, 10u);
  EXPECT_DOUBLE_EQ(identity.idf1, 1.0);
  const auto shares = ComputeClassShares(frames);
  EXPECT_DOUBLE_EQ(shares.at("human").share, 1.0);
  EXPECT_EQ(shares.at("pallet").matched_frames, 5u);
}

TEST(TrackingMetricsTest, OneIdSwitchIsCountedOnce) {
  // Object 1 is followed by track 1 for three frames, then by track 2 for three.
  std::vector<TrackingFrame> frames;
  for (int i = 0; i < 6; ++i) {
    const int64_t track = i < 3 ? 1 : 2;
    frames.push_back(Frame(i, {Label(1)}, {Hyp(track)}, {{1, track}}));
  }
  const ClearMot mot = ComputeClearMot(frames);
  EXPECT_EQ(mot.id_switches, 1u);
  EXPECT_EQ(mot.fragmentations, 0u);
  EXPECT_DOUBLE_EQ(mot.mota, 1.0 - 1.0 / 6);
  // By hand: object 1 pairs with track 1 (or 2) for 3 frames; the other 3 are IDFN and IDFP.
  ExpectIdentity(frames, 3u, 3u, 3u, 0.5);
}

TEST(TrackingMetricsTest, AMissFragmentsButAHiddenFrameDoesNot) {
  // Frames 0-5: matched, matched, missed (labelled, no track), matched, not labelled (hidden),
  // matched.
  std::vector<TrackingFrame> frames = {
      Frame(0, {Label(1)}, {Hyp(4)}, {{1, 4}}),
      Frame(1, {Label(1)}, {Hyp(4)}, {{1, 4}}),
      Frame(2, {Label(1)}, {}, {}),
      Frame(3, {Label(1)}, {Hyp(4)}, {{1, 4}}),
      Frame(4, {}, {}, {}),
      Frame(5, {Label(1)}, {Hyp(4)}, {{1, 4}}),
  };
  const ClearMot mot = ComputeClearMot(frames);
  EXPECT_EQ(mot.labels, 5u);
  EXPECT_EQ(mot.misses, 1u);
  EXPECT_EQ(mot.fragmentations, 1u);
  EXPECT_EQ(mot.id_switches, 0u);
  EXPECT_DOUBLE_EQ(mot.mota, 1.0 - 1.0 / 5);
  ExpectIdentity(frames, 4u, 1u, 0u, 8.0 / 9);
}

TEST(TrackingMetricsTest, AFalseTrackCountsAsFalsePositives) {
  std::vector<TrackingFrame> frames;
  for (int i = 0; i < 4; ++i) {
    std::vector<TrackHypothesis> hypotheses = {Hyp(1)};
    if (i >= 2) hypotheses.push_back(Hyp(9, "pallet"));  // Nothing is there.
    frames.push_back(Frame(i, {Label(5)}, hypotheses, {{5, 1}}));
  }
  const ClearMot mot = ComputeClearMot(frames);
  EXPECT_EQ(mot.false_positives, 2u);
  EXPECT_EQ(mot.misses, 0u);
  EXPECT_DOUBLE_EQ(mot.mota, 0.5);
  const IdentityScores identity = ExpectIdentity(frames, 4u, 0u, 2u, 8.0 / 10);
  EXPECT_DOUBLE_EQ(identity.idp, 4.0 / 6);
  EXPECT_DOUBLE_EQ(identity.idr, 1.0);
}

TEST(TrackingMetricsTest, IdentityPairsMaximiseMatchedFramesNotPairs) {
  // Object A with track X in frames 0-4, then A with Y and B with X in frames 5-6. Pairing
  // A-Y and B-X pairs both objects (4 frames); A-X alone keeps 5 frames and is the IDF1 one.
  std::vector<TrackingFrame> frames;
  for (int i = 0; i < 5; ++i) frames.push_back(Frame(i, {Label(1)}, {Hyp(100)}, {{1, 100}}));
  for (int i = 5; i < 7; ++i) {
    frames.push_back(Frame(i, {Label(1), Label(2)}, {Hyp(100), Hyp(200)}, {{1, 200}, {2, 100}}));
  }
  // 9 labels, 9 hypotheses.
  ExpectIdentity(frames, 5u, 4u, 4u, 10.0 / 18);
  EXPECT_EQ(ComputeClearMot(frames).id_switches, 1u);  // A: X -> Y; B's first match is none.
}

TEST(TrackingMetricsTest, RangesAreTheFirstMatchAndTheFirstRightClass) {
  std::vector<TrackingFrame> frames = {
      Frame(10, {Label(3, "human", 6.0)}, {}, {}),                  // Seen, not tracked.
      Frame(11, {Label(3, "human", 5.5)}, {Hyp(1, "")}, {{3, 1}}),  // Tracked, no class.
      Frame(12, {Label(3, "human", 5.0)}, {Hyp(1, "pallet")}, {{3, 1}}),
      Frame(13, {Label(3, "human", 4.5)}, {Hyp(1, "human")}, {{3, 1}}),
      Frame(14, {Label(3, "human", 4.0)}, {Hyp(1, "human")}, {{3, 1}}),
      Frame(15, {Label(8, "pallet", 4.0)}, {}, {}),  // Never tracked.
  };
  const std::vector<ObjectRange> ranges = ComputeObjectRanges(frames);
  ASSERT_EQ(ranges.size(), 2u);
  EXPECT_EQ(ranges[0].object, 3);
  EXPECT_EQ(ranges[0].labelled_frames, 5u);
  EXPECT_EQ(ranges[0].matched_frames, 4u);
  EXPECT_EQ(ranges[0].first_labelled_distance_m, 6.0);
  EXPECT_EQ(ranges[0].first_detected_frame, 11);
  EXPECT_EQ(ranges[0].first_detected_distance_m, 5.5);
  EXPECT_EQ(ranges[0].first_correct_frame, 13);
  EXPECT_EQ(ranges[0].first_correct_distance_m, 4.5);
  EXPECT_FALSE(ranges[1].first_detected_frame.has_value());
  EXPECT_FALSE(ranges[1].first_correct_distance_m.has_value());
  const auto shares = ComputeClassShares(frames);
  EXPECT_EQ(shares.at("human").matched_frames, 4u);
  EXPECT_EQ(shares.at("human").correct_frames, 2u);
  EXPECT_DOUBLE_EQ(shares.at("human").share, 0.5);
  EXPECT_EQ(shares.count("pallet"), 0u);  // Never matched: no share.
}

TEST(TrackingMetricsTest, WithoutObjectIdsOnlyTheClassSharesAreComputed) {
  TrackingFrame frame = Frame(0, {Label(1)}, {Hyp(1)}, {{1, 1}});
  frame.labels[0].object.reset();
  const TrackingEvaluation evaluation = EvaluateTracking({frame}, "labels.json has no ids");
  EXPECT_FALSE(evaluation.has_object_ids);
  EXPECT_EQ(evaluation.note, "labels.json has no ids");
  EXPECT_FALSE(evaluation.clear_mot.has_value());
  EXPECT_FALSE(evaluation.identity.has_value());
  EXPECT_TRUE(evaluation.objects.empty());
  EXPECT_DOUBLE_EQ(evaluation.per_class.at("human").share, 1.0);
  const nlohmann::json json = evaluation.ToJson();
  EXPECT_TRUE(json["clear_mot"].is_null());
  EXPECT_EQ(json["per_class"]["human"]["matched_frames"], 1);
  // The functions that need ids say which frame and label lacks one.
  const std::string message = testing::ErrorMessage([&] { ComputeClearMot({frame}); });
  EXPECT_NE(message.find("frame 0: label 0 has no object id"), std::string::npos) << message;

  const TrackingEvaluation with_ids =
      EvaluateTracking({Frame(0, {Label(1)}, {Hyp(1)}, {{1, 1}})}, "unused");
  EXPECT_TRUE(with_ids.has_object_ids);
  EXPECT_EQ(with_ids.note, "");
  EXPECT_DOUBLE_EQ(with_ids.clear_mot->mota, 1.0);
  EXPECT_EQ(with_ids.ToJson()["objects"][0]["first_detected_distance_m"], 3.0);
}

TEST(TrackingMetricsTest, BadMatchesAndIdsAreRefusedNamingTheFrame) {
  TrackingFrame out_of_range = Frame(3, {Label(1)}, {Hyp(1)}, {});
  out_of_range.matches.push_back({0, 5});
  std::string message = testing::ErrorMessage([&] { ComputeClassShares({out_of_range}); });
  EXPECT_NE(message.find("frame 3: expected matches within 1 label(s) and 1 hypothesis(es)"),
            std::string::npos)
      << message;
  TrackingFrame twice = Frame(4, {Label(1), Label(2)}, {Hyp(1)}, {{1, 1}, {2, 1}});
  message = testing::ErrorMessage([&] { ComputeClearMot({twice}); });
  EXPECT_NE(message.find("frame 4: expected one-to-one matches"), std::string::npos) << message;
  const TrackingFrame same_object = Frame(5, {Label(1), Label(1)}, {}, {});
  message = testing::ErrorMessage([&] { ComputeIdentityScores({same_object}); });
  EXPECT_NE(message.find("frame 5: object 1 is labelled twice"), std::string::npos) << message;
  const TrackingFrame same_track = Frame(6, {}, {Hyp(2), Hyp(2)}, {});
  EXPECT_THROW(ComputeObjectRanges({same_track}), InputError);
  // Nothing at all: nothing missed, nothing false.
  EXPECT_DOUBLE_EQ(ComputeClearMot({}).mota, 1.0);
  EXPECT_DOUBLE_EQ(ComputeIdentityScores({}).idf1, 1.0);
}

}  // namespace
}  // namespace woc
