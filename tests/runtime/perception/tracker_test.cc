#include "woc/runtime/perception/tracker.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <gtest/gtest.h>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "woc/runtime/base/error.h"
#include "woc/runtime/perception/pipeline.h"

namespace woc {
namespace {

constexpr double kDt = 0.1;  // 10 frames per second.
constexpr double kPi = 3.14159265358979323846;

// A classifiable obstacle whose box is centred at (x, y) on the floor (vehicle frame).
Obstacle Detection(
    double x, double y, double length = 0.3, double width = 0.5, double height = 1.75) {
  Obstacle obstacle;
  obstacle.cluster.box.min = Eigen::Vector3d(x - length / 2, y - width / 2, 0);
  obstacle.cluster.box.max = Eigen::Vector3d(x + length / 2, y + width / 2, height);
  obstacle.cluster.width_m = std::max(length, width);
  obstacle.cluster.height_m = height;
  // The nearest point of the box to the vehicle origin on the floor plane.
  const Eigen::Vector2d nearest = Eigen::Vector2d::Zero()
                                      .cwiseMax(obstacle.cluster.box.min.head<2>())
                                      .cwiseMin(obstacle.cluster.box.max.head<2>());
  obstacle.cluster.distance_m = nearest.norm();
  obstacle.roi.visible = true;
  obstacle.roi.rect = cv::Rect(100, 100, 40, 120);
  obstacle.candidate_classes = {"human", "pallet"};
  return obstacle;
}

Obstacle Scored(std::vector<ClassScore> scores) {
  Obstacle classified;
  classified.class_name = scores.front().class_name;
  classified.scores = std::move(scores);
  return classified;
}

std::string MessageOf(const std::function<void()>& call) {
  try {
    call();
  } catch (const InputError& error) {
    return error.what();
  }
  ADD_FAILURE() << "no InputError";
  return "";
}

TEST(TrackerTest, TwoPeopleCrossingKeepTheirIds) {
  Tracker tracker;
  std::mt19937 random(7);
  std::normal_distribution<double> noise(0.0, 0.03);
  int64_t id_a = 0;
  int64_t id_b = 0;
  for (int frame = 0; frame < 40; ++frame) {
    // A walks to the left, B to the right, 0.4 m apart in x; their paths cross at frame 20.
    const double y = -2.4 + 1.2 * kDt * frame;
    std::vector<Obstacle> detections = {Detection(4.0 + noise(random), y + noise(random)),
                                        Detection(4.4 + noise(random), -y + noise(random))};
    const bool swapped = frame % 2 == 1;  // The segmentation's order says nothing about identity.
    if (swapped) std::swap(detections[0], detections[1]);
    tracker.Update(detections, frame * kDt);
    const int64_t a = tracker.TrackOf(swapped ? 1 : 0).id;
    const int64_t b = tracker.TrackOf(swapped ? 0 : 1).id;
    if (frame == 0) {
      id_a = a;
      id_b = b;
    }
    EXPECT_EQ(a, id_a) << "frame " << frame;
    EXPECT_EQ(b, id_b) << "frame " << frame;
  }
  EXPECT_NE(id_a, id_b);
  ASSERT_EQ(tracker.tracks().size(), 2u);
  for (const Track& track : tracker.tracks()) EXPECT_EQ(track.state, TrackState::kConfirmed);
  EXPECT_GT(tracker.tracks()[0].velocity_mps.y(), 1.0);   // A keeps walking left...
  EXPECT_LT(tracker.tracks()[1].velocity_mps.y(), -1.0);  // ...and B right.
}

// A person walks along y at 1 m/s and is hidden in frames [10, 10 + hidden).
std::vector<int64_t> IdsAroundAnOcclusion(int hidden,
                                          const TrackerOptions& options,
                                          std::vector<TrackState>* states,
                                          std::vector<Track>* ended) {
  Tracker tracker(options);
  std::vector<int64_t> ids;
  for (int frame = 0; frame < 10 + hidden + 5; ++frame) {
    const bool visible = frame < 10 || frame >= 10 + hidden;
    std::vector<Obstacle> detections;
    if (visible) detections.push_back(Detection(3.0, -1.0 + 1.0 * kDt * frame));
    tracker.Update(detections, frame * kDt);
    if (visible) ids.push_back(tracker.TrackOf(0).id);
    if (!visible && states != nullptr && !tracker.tracks().empty()) {
      states->push_back(tracker.tracks().front().state);
    }
    if (ended != nullptr)
      ended->insert(ended->end(), tracker.ended().begin(), tracker.ended().end());
  }
  return ids;
}

TEST(TrackerTest, AnOcclusionOfUpToMaxMissesFramesKeepsTheId) {
  TrackerOptions options;
  options.max_misses = 5;
  std::vector<TrackState> states;
  std::vector<Track> ended;
  const std::vector<int64_t> ids = IdsAroundAnOcclusion(5, options, &states, &ended);
  EXPECT_EQ(std::count(ids.begin(), ids.end(), ids.front()), static_cast<long>(ids.size()));
  EXPECT_EQ(states, std::vector<TrackState>(5, TrackState::kLost));
  EXPECT_TRUE(ended.empty());
}

TEST(TrackerTest, ALongerOcclusionGivesANewId) {
  TrackerOptions options;
  options.max_misses = 5;
  std::vector<Track> ended;
  const std::vector<int64_t> ids = IdsAroundAnOcclusion(6, options, nullptr, &ended);
  ASSERT_EQ(ids.size(), 15u);
  EXPECT_EQ(ids[9], 1);
  EXPECT_EQ(ids[10], 2);  // The first frame after the occlusion.
  ASSERT_EQ(ended.size(), 1u);
  EXPECT_EQ(ended[0].id, 1);
  EXPECT_EQ(ended[0].state, TrackState::kLost);
  EXPECT_EQ(ended[0].misses, 6);
  EXPECT_EQ(ended[0].hits, 10);
}

TEST(TrackerTest, NewObjectsGetNewIdsThatAreNeverReused) {
  TrackerOptions options;
  options.max_misses = 1;
  Tracker tracker(options);
  tracker.Update({Detection(3, 0)}, 0.0);
  tracker.Update({Detection(3, 0)}, 0.1);
  tracker.Update({Detection(3, 0)}, 0.2);
  EXPECT_EQ(tracker.TrackOf(0).state, TrackState::kConfirmed);
  tracker.Update({Detection(3, 0), Detection(2, 2, 1.0, 1.0, 0.6)}, 0.3);
  EXPECT_EQ(tracker.TrackOf(0).id, 1);
  EXPECT_EQ(tracker.TrackOf(1).id, 2);
  EXPECT_EQ(tracker.TrackOf(1).state, TrackState::kTentative);
  EXPECT_EQ(tracker.TrackOf(1).age_frames, 0);
  EXPECT_EQ(tracker.TrackOf(0).age_frames, 3);
  // Both vanish; the tentative one ends at once, the confirmed one after max_misses + 1 frames.
  tracker.Update({}, 0.4);
  ASSERT_EQ(tracker.ended().size(), 1u);
  EXPECT_EQ(tracker.ended()[0].id, 2);
  tracker.Update({}, 0.5);
  ASSERT_EQ(tracker.ended().size(), 1u);
  EXPECT_EQ(tracker.ended()[0].id, 1);
  EXPECT_TRUE(tracker.tracks().empty());
  tracker.Update({Detection(3, 0)}, 0.6);
  EXPECT_EQ(tracker.TrackOf(0).id, 3);
  EXPECT_EQ(tracker.TrackOf(0).first_seen_frame, 6);
  EXPECT_DOUBLE_EQ(tracker.TrackOf(0).first_seen_time_s, 0.6);
}

TEST(TrackerTest, DetectionsOutsideTheGatesStartTheirOwnTracks) {
  Tracker tracker;
  tracker.Update({Detection(3, 0)}, 0.0);
  // 1.5 m away (beyond max_distance_m), then the same place but a pallet-sized box.
  tracker.Update({Detection(3, 1.5)}, 0.1);
  EXPECT_EQ(tracker.TrackOf(0).id, 2);
  tracker.Update({Detection(3, 1.5, 1.2, 1.2, 0.6)}, 0.2);
  EXPECT_EQ(tracker.TrackOf(0).id, 3);
}

TEST(TrackerTest, RecoversAConstantVelocityFromNoisyBoxes) {
  // 1.2 m/s at 30 frames per second, box centres with 5 cm of noise per axis; the estimate after
  // 3 s, for several noise draws.
  const Eigen::Vector2d velocity = 1.2 * Eigen::Vector2d(std::cos(0.5), std::sin(0.5));
  const Eigen::Vector2d start(2.0, -1.5);
  const double dt = 1.0 / 30;
  double squared_error_sum = 0;
  const int runs = 20;
  for (int seed = 0; seed < runs; ++seed) {
    Tracker tracker;
    std::mt19937 random(1000 + seed);
    std::normal_distribution<double> noise(0.0, 0.05);
    for (int frame = 0; frame < 90; ++frame) {
      const Eigen::Vector2d truth = start + velocity * (frame * dt);
      tracker.Update({Detection(truth.x() + noise(random), truth.y() + noise(random))}, frame * dt);
      ASSERT_EQ(tracker.TrackOf(0).id, 1) << "seed " << seed << ", frame " << frame;
    }
    const double error = (tracker.TrackOf(0).velocity_mps - velocity).norm();
    EXPECT_LT(error, 0.1) << "seed " << seed;
    squared_error_sum += error * error;
  }
  EXPECT_LT(std::sqrt(squared_error_sum / runs), 0.05);
}

TEST(TrackerTest, OneMisScoredFrameDoesNotFlipAConfirmedClass) {
  TrackerOptions options;
  Tracker tracker(options);
  int frame = 0;
  auto step = [&](std::vector<ClassScore> scores) {
    tracker.Update({Detection(3, 0)}, frame++ * kDt);
    tracker.AddClassification(0, Scored(std::move(scores)));
    return tracker.TrackOf(0);
  };
  for (int i = 0; i < 6; ++i) step({{"human", 0.9}, {"pallet", 0.1}});
  EXPECT_EQ(tracker.TrackOf(0).class_name, "human");
  const Track bad = step({{"pallet", 0.99}, {"human", 0.01}});
  EXPECT_EQ(bad.class_name, "human");
  EXPECT_GE(bad.certainty, options.min_certainty);
  EXPECT_EQ(bad.classifications, 7);
  // When the object really is a pallet, a few frames that agree change the class.
  Track later = bad;
  for (int i = 0; i < 4; ++i) later = step({{"pallet", 0.95}, {"human", 0.05}});
  EXPECT_EQ(later.class_name, "pallet");
  ASSERT_EQ(later.posterior.size(), 2u);
  EXPECT_EQ(later.posterior[0].class_name, "pallet");
  EXPECT_NEAR(later.posterior[0].score + later.posterior[1].score, 1.0, 1e-12);
  EXPECT_DOUBLE_EQ(later.certainty, later.posterior[0].score);
}

TEST(TrackerTest, AnUncertainBeliefIsUnknown) {
  Tracker tracker;
  tracker.Update({Detection(3, 0)}, 0.0);
  EXPECT_EQ(tracker.TrackOf(0).class_name, "");  // Never classified.
  tracker.AddClassification(0, Scored({{"human", 0.55}, {"pallet", 0.45}}));
  EXPECT_EQ(tracker.TrackOf(0).class_name, "unknown");
  EXPECT_NEAR(tracker.TrackOf(0).certainty, 0.55, 1e-9);
  // A classifier's "unknown" without scores is no evidence either way.
  tracker.Update({Detection(3, 0), Detection(2, 2)}, 0.1);
  Obstacle unknown;
  unknown.class_name = "unknown";
  tracker.AddClassification(1, unknown);
  EXPECT_EQ(tracker.TrackOf(1).class_name, "unknown");
  EXPECT_EQ(tracker.TrackOf(1).certainty, 0);
  EXPECT_EQ(tracker.TrackOf(1).classifications, 1);
}

TEST(TrackerTest, DecisionValuesBecomeProbabilitiesBySoftmax) {
  TrackerOptions options;
  options.score_kind = ScoreKind::kDecisionValue;
  options.score_temperature = 0.25;
  Tracker tracker(options);
  tracker.Update({Detection(3, 0)}, 0.0);
  tracker.AddClassification(0, Scored({{"human", 1.0}, {"pallet", 0.0}}));  // Vote shares.
  // softmax(4, 0), with the pallet's 0.018 raised to min_probability.
  const double human = 1 / (1 + std::exp(-1.0 / 0.25));
  const double pallet = std::max(1 - human, options.min_probability);
  const double expected = human / (human + pallet);
  EXPECT_NEAR(tracker.TrackOf(0).certainty, expected, 1e-9);
  EXPECT_EQ(tracker.TrackOf(0).class_name, "human");
  // A class without scores counts as certain.
  tracker.Update({Detection(3, 0)}, 0.1);
  Obstacle decided;
  decided.class_name = "human";
  tracker.AddClassification(0, decided);
  EXPECT_GT(tracker.TrackOf(0).certainty, expected);
}

TEST(TrackerTest, PolicyClassifiesNewTracksThenPeriodicallyOrOnNeed) {
  TrackerOptions options;
  options.reclassify_every = 5;
  Tracker tracker(options);
  const std::vector<ClassScore> sure = {{"human", 0.98}, {"pallet", 0.02}};
  std::vector<int> classified_frames;
  for (int frame = 0; frame < 12; ++frame) {
    tracker.Update({Detection(3, 0)}, frame * kDt);
    for (const size_t i : tracker.SelectForClassification()) {
      tracker.AddClassification(i, Scored(sure));
      classified_frames.push_back(frame);
    }
  }
  EXPECT_EQ(classified_frames, (std::vector<int>{0, 5, 10}));
  EXPECT_EQ(tracker.TrackOf(0).last_classified_frame, 10);
  // The box grows from 0.5 m to 0.9 m wide: classify again at once, then not until needed.
  tracker.Update({Detection(3, 0, 0.3, 0.9)}, 1.2);
  EXPECT_EQ(tracker.SelectForClassification(), std::vector<size_t>{0});
  tracker.AddClassification(0, Scored(sure));
  tracker.Update({Detection(3, 0, 0.3, 0.9)}, 1.3);
  EXPECT_TRUE(tracker.SelectForClassification().empty());
  // A new track whose certainty stays below reclassify_below_certainty is classified again in
  // the next frame; an obstacle a classifier cannot classify is never chosen, new or not.
  Obstacle hidden = Detection(2, 2);
  hidden.roi.visible = false;
  const std::vector<Obstacle> three = {Detection(3, 0, 0.3, 0.9), Detection(1.5, -2), hidden};
  tracker.Update(three, 1.4);
  EXPECT_EQ(tracker.SelectForClassification(), std::vector<size_t>{1});
  tracker.AddClassification(1, Scored({{"human", 0.6}, {"pallet", 0.4}}));
  tracker.Update(three, 1.5);
  EXPECT_EQ(tracker.SelectForClassification(), std::vector<size_t>{1});
}

TEST(TrackerTest, ABudgetOfOneCropGoesToNewTracksFirstThenTheNearest) {
  TrackerOptions options;
  options.max_crops_per_frame = 1;
  options.crop_priority = CropPriority::kDistance;
  options.reclassify_every = 1;  // Every track wants a crop in every frame.
  Tracker tracker(options);
  const std::vector<ClassScore> sure = {{"human", 0.98}, {"pallet", 0.02}};
  std::vector<int64_t> chosen_ids;
  for (int frame = 0; frame < 5; ++frame) {
    std::vector<Obstacle> detections = {Detection(4, 1), Detection(2, -1)};
    if (frame >= 3) detections.push_back(Detection(6, 0));  // A new, far object.
    tracker.Update(detections, frame * kDt);
    const std::vector<size_t> chosen = tracker.SelectForClassification();
    ASSERT_EQ(chosen.size(), 1u) << "frame " << frame;
    chosen_ids.push_back(tracker.TrackOf(chosen[0]).id);
    tracker.AddClassification(chosen[0], Scored(sure));
  }
  // Track 2 (at 2 m) is new and nearest, then track 1 is the other new one, then the nearest
  // again, then the new far track 3, then the nearest.
  EXPECT_EQ(chosen_ids, (std::vector<int64_t>{2, 1, 2, 3, 2}));
}

TEST(TrackerTest, TimeToCollisionOfAnApproachingObject) {
  Tracker tracker;
  // Straight at the truck at 2 m/s, passing 1 m to its left; a second object walks away.
  for (int frame = 0; frame < 30; ++frame) {
    const double x = 10 - 2 * frame * kDt;
    tracker.Update({Detection(x, 1.0), Detection(1 + 0.5 * frame * kDt, -2)}, frame * kDt);
  }
  const Track& approaching = tracker.TrackOf(0);
  const double x = 10 - 2 * 29 * kDt;
  EXPECT_NEAR(approaching.time_to_collision_s, x / 2, 0.05 * x / 2);
  EXPECT_NEAR(approaching.closest_distance_m, 1.0, 0.1);
  EXPECT_NEAR(approaching.distance_m, std::hypot(x, 1.0), 0.05);
  const Track& leaving = tracker.TrackOf(1);
  EXPECT_EQ(leaving.time_to_collision_s, std::numeric_limits<double>::infinity());
  EXPECT_DOUBLE_EQ(leaving.closest_distance_m, leaving.distance_m);
  EXPECT_TRUE(TrackToJson(leaving)["time_to_collision_s"].is_null());
  EXPECT_NEAR(TrackToJson(approaching)["time_to_collision_s"].get<double>(),
              approaching.time_to_collision_s,
              1e-12);
}

TEST(TrackerTest, ABudgetByTimeToCollisionPrefersTheApproachingObject) {
  TrackerOptions options;
  options.max_crops_per_frame = 1;
  options.reclassify_every = 1;
  Tracker tracker(options);
  std::vector<int64_t> chosen_ids;
  for (int frame = 0; frame < 12; ++frame) {
    // A standing pallet at 2 m and a person coming from 5 m at 1.5 m/s.
    tracker.Update({Detection(2, -1, 1, 1, 0.6), Detection(5 - 1.5 * frame * kDt, 1)}, frame * kDt);
    const std::vector<size_t> chosen = tracker.SelectForClassification();
    ASSERT_EQ(chosen.size(), 1u);
    chosen_ids.push_back(tracker.TrackOf(chosen[0]).id);
    tracker.AddClassification(chosen[0], Scored({{"pallet", 0.98}, {"human", 0.02}}));
  }
  // Both new tracks first (the nearer pallet before the person, who is not yet known to move),
  // then the person every frame once its velocity is estimated.
  EXPECT_EQ(chosen_ids[0], 1);
  EXPECT_EQ(chosen_ids[1], 2);
  EXPECT_EQ(std::count(chosen_ids.begin() + 6, chosen_ids.end(), 2), 6);
}

// The truck drives along world x at 1.5 m/s while turning at 5 degrees per second; a pallet
// stands at world (8, 1).
struct MovingTruck {
  RigidTransform world_from_vehicle;
  Obstacle pallet;
};

MovingTruck TruckAt(int frame) {
  const double t = frame * kDt;
  const double yaw = 5 * kPi / 180 * t;
  MovingTruck truck;
  truck.world_from_vehicle.rotation =
      Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  truck.world_from_vehicle.translation = Eigen::Vector3d(1.5 * t, 0, 0);
  const Eigen::Vector3d in_vehicle = truck.world_from_vehicle.Inverse() * Eigen::Vector3d(8, 1, 0);
  truck.pallet = Detection(in_vehicle.x(), in_vehicle.y(), 1.0, 1.0, 0.6);
  return truck;
}

TEST(TrackerTest, AStaticObjectSeenFromAMovingTruckHasNoWorldVelocity) {
  Tracker tracker;
  for (int frame = 0; frame < 30; ++frame) {
    const MovingTruck truck = TruckAt(frame);
    tracker.Update({truck.pallet}, frame * kDt, &truck.world_from_vehicle);
  }
  const Track& pallet = tracker.TrackOf(0);
  EXPECT_TRUE(pallet.world_frame);
  EXPECT_LT(pallet.velocity_mps.norm(), 0.05);
  EXPECT_NEAR(pallet.position_m.x(), 8, 0.02);
  EXPECT_NEAR(pallet.position_m.y(), 1, 0.02);
  const MovingTruck last = TruckAt(29);
  EXPECT_NEAR(
      (pallet.position_vehicle_m - last.pallet.cluster.box.Center().head<2>()).norm(), 0, 0.02);
  // The truck closes in at 1.5 m/s along x, the pallet 1 m to the side of its path.
  const double ahead = 8 - 1.5 * 29 * kDt;
  EXPECT_NEAR(pallet.time_to_collision_s, ahead / 1.5, 0.1);
  EXPECT_NEAR(pallet.closest_distance_m, 1.0, 0.05);

  // Without poses the same pallet moves towards the truck in the vehicle frame.
  Tracker relative;
  for (int frame = 0; frame < 30; ++frame) {
    relative.Update({Detection(8 - 1.5 * frame * kDt, 1, 1, 1, 0.6)}, frame * kDt);
  }
  EXPECT_FALSE(relative.TrackOf(0).world_frame);
  EXPECT_NEAR(relative.TrackOf(0).velocity_mps.x(), -1.5, 0.05);
  EXPECT_NEAR(relative.TrackOf(0).time_to_collision_s, ahead / 1.5, 0.1);
}

TEST(TrackerTest, RefusesBadInputAndStaysAsItWas) {
  Tracker tracker;
  tracker.Update({Detection(3, 0)}, 1.0);
  tracker.Update({Detection(3, 0)}, 1.1);
  auto unchanged = [&] {
    EXPECT_EQ(tracker.frame_count(), 2);
    ASSERT_EQ(tracker.tracks().size(), 1u);
    EXPECT_EQ(tracker.tracks()[0].hits, 2);
  };
  std::string message = MessageOf([&] { tracker.Update({Detection(3, 0)}, 1.1); });
  EXPECT_NE(message.find("frame 2"), std::string::npos) << message;
  EXPECT_NE(message.find("after the previous frame's 1.1 s, found 1.1 s"), std::string::npos)
      << message;
  message = MessageOf([&] { tracker.Update({Detection(3, 0)}, 0.5); });
  EXPECT_NE(message.find("found 0.5 s"), std::string::npos) << message;
  message = MessageOf(
      [&] { tracker.Update({Detection(3, 0)}, std::numeric_limits<double>::quiet_NaN()); });
  EXPECT_NE(message.find("finite frame time"), std::string::npos) << message;
  Obstacle broken = Detection(3, 0);
  broken.cluster.box.min.x() = std::numeric_limits<double>::quiet_NaN();
  message = MessageOf([&] { tracker.Update({Detection(2, 2), broken}, 1.2); });
  EXPECT_NE(message.find("frame 2, detection 1"), std::string::npos) << message;
  EXPECT_NE(message.find("nan"), std::string::npos) << message;
  Obstacle inverted = Detection(3, 0);
  std::swap(inverted.cluster.box.min, inverted.cluster.box.max);
  message = MessageOf([&] { tracker.Update({inverted}, 1.2); });
  EXPECT_NE(message.find("min <= max"), std::string::npos) << message;
  const RigidTransform identity;
  message = MessageOf([&] { tracker.Update({Detection(3, 0)}, 1.2, &identity); });
  EXPECT_NE(message.find("expected no pose"), std::string::npos) << message;
  unchanged();

  message = MessageOf([&] { tracker.AddClassification(1, Scored({{"human", 1}})); });
  EXPECT_NE(message.find("below 1"), std::string::npos) << message;
  message = MessageOf([&] { tracker.AddClassification(0, Scored({{"human", 1.5}})); });
  EXPECT_NE(message.find("scores[0] (human)"), std::string::npos) << message;
  EXPECT_NE(message.find("decision_value"), std::string::npos) << message;
  message = MessageOf([&] {
    tracker.AddClassification(0, Scored({{"human", std::numeric_limits<double>::infinity()}}));
  });
  EXPECT_NE(message.find("a finite score"), std::string::npos) << message;
  EXPECT_EQ(tracker.tracks()[0].classifications, 0);
}

TEST(TrackerTest, RefusesPosesThatAreMissingTiltedOrNotRigid) {
  Tracker tracker;
  RigidTransform pose;
  tracker.Update({Detection(3, 0)}, 0.0, &pose);
  std::string message = MessageOf([&] { tracker.Update({Detection(3, 0)}, 0.1); });
  EXPECT_NE(message.find("expected a pose"), std::string::npos) << message;
  // A camera pose (z along the optical axis) instead of the vehicle's.
  RigidTransform camera;
  camera.rotation = Eigen::AngleAxisd(-kPi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  message = MessageOf([&] { tracker.Update({Detection(3, 0)}, 0.1, &camera); });
  EXPECT_NE(message.find("frame 1 pose"), std::string::npos) << message;
  EXPECT_NE(message.find("found 90 degrees"), std::string::npos) << message;
  RigidTransform scaled;
  scaled.rotation *= 2;
  message = MessageOf([&] { tracker.Update({Detection(3, 0)}, 0.1, &scaled); });
  EXPECT_NE(message.find("orthonormal"), std::string::npos) << message;
  EXPECT_EQ(tracker.frame_count(), 1);
}

TEST(TrackerTest, OptionChecksNameTheOption) {
  auto expect_refused = [](const std::string& name, auto change) {
    TrackerOptions options;
    change(options);
    try {
      Tracker tracker(options);
      ADD_FAILURE() << name << " accepted";
    } catch (const InputError& error) {
      EXPECT_EQ(error.context().record, name) << error.what();
    }
  };
  expect_refused("max_distance_m", [](TrackerOptions& o) { o.max_distance_m = 0; });
  expect_refused("gate_chi2", [](TrackerOptions& o) { o.gate_chi2 = -1; });
  expect_refused("max_size_ratio", [](TrackerOptions& o) { o.max_size_ratio = 0.5; });
  expect_refused("acceleration_sigma_mps2",
                 [](TrackerOptions& o) { o.acceleration_sigma_mps2 = std::nan(""); });
  expect_refused("measurement_sigma_m", [](TrackerOptions& o) { o.measurement_sigma_m = 0; });
  expect_refused("confirm_hits", [](TrackerOptions& o) { o.confirm_hits = 0; });
  expect_refused("max_misses", [](TrackerOptions& o) { o.max_misses = -1; });
  expect_refused("score_temperature", [](TrackerOptions& o) { o.score_temperature = 0; });
  expect_refused("min_probability", [](TrackerOptions& o) { o.min_probability = 0; });
  expect_refused("min_certainty", [](TrackerOptions& o) { o.min_certainty = 1.5; });
  expect_refused("reclassify_every", [](TrackerOptions& o) { o.reclassify_every = -1; });
  expect_refused("reclassify_size_ratio", [](TrackerOptions& o) { o.reclassify_size_ratio = 0.9; });
  expect_refused("max_crops_per_frame", [](TrackerOptions& o) { o.max_crops_per_frame = -2; });
  expect_refused("min_closing_speed_mps", [](TrackerOptions& o) { o.min_closing_speed_mps = -1; });
  // A clamp one frame can cross would let a single frame flip a settled class.
  expect_refused("max_evidence", [](TrackerOptions& o) {
    o.min_probability = 0.01;
    o.max_evidence = 4;  // log(100) = 4.6.
  });

  PipelineOptions pipeline;
  pipeline.tracking = TrackerOptions{};
  pipeline.tracking->max_misses = -1;
  try {
    pipeline.Check();
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_EQ(error.context().record, "tracking.max_misses") << error.what();
  }
}

TEST(TrackerTest, EnumerationsHaveNamesBothWays) {
  for (const TrackState state :
       {TrackState::kTentative, TrackState::kConfirmed, TrackState::kLost}) {
    EXPECT_EQ(ParseTrackState(ToString(state)), state);
  }
  EXPECT_EQ(ParseScoreKind("decision_value"), ScoreKind::kDecisionValue);
  EXPECT_EQ(ParseCropPriority(ToString(CropPriority::kDistance)), CropPriority::kDistance);
  const std::string message = MessageOf([] { ParseCropPriority("nearest"); });
  EXPECT_NE(message.find("time_to_collision | distance"), std::string::npos) << message;
}

TEST(TrackerTest, TrackToJsonHasTheTrackLife) {
  Tracker tracker;
  for (int frame = 0; frame < 3; ++frame) tracker.Update({Detection(3, 1)}, frame * kDt);
  tracker.AddClassification(0, Scored({{"human", 0.9}, {"pallet", 0.1}}));
  const nlohmann::json json = TrackToJson(tracker.TrackOf(0));
  EXPECT_EQ(json["id"], 1);
  EXPECT_EQ(json["state"], "confirmed");
  EXPECT_EQ(json["class"], "human");
  EXPECT_EQ(json["posterior"][0]["class"], "human");
  EXPECT_EQ(json["hits"], 3);
  EXPECT_EQ(json["age_frames"], 2);
  EXPECT_EQ(json["last_classified_frame"], 2);
  EXPECT_EQ(json["detection"], 0);
  EXPECT_NEAR(json["first_seen"]["distance_m"].get<double>(), std::hypot(2.85, 0.75), 1e-9);
  EXPECT_NEAR(json["position_m"][1].get<double>(), 1.0, 1e-9);
  EXPECT_EQ(json["size_m"].size(), 3u);
}

}  // namespace
}  // namespace woc
