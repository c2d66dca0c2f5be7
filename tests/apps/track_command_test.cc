// `woc synth --motion`, `woc calibrate`, `woc train` and `woc detect --track` as the real binary:
// tracking classifies far fewer crops, keeps the classes right and reports the ranges; bad
// input gives a message, never a crash.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "test_support.h"

#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

Json ReadJson(const fs::path& path) { return Json::parse(ReadFile(path)); }

// A model bundle trained on HOG features of the static warehouse's crops (woc synth, seed 11).
fs::path TrainModel(const fs::path& dir) {
  auto result =
      testing::RunWoc({"synth", "--out", (dir / "train").string(), "--frames", "40", "--seed", "11", "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  const fs::path dataset = dir / "dataset";
  fs::create_directories(dataset);
  fs::copy(dir / "train" / "crops", dataset / "train", fs::copy_options::recursive);
  const std::string cache = (dir / "cache.h5").string();
  result = testing::RunWoc({"features", dataset.string(), "--model", "hog", "--out", cache, "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  const fs::path model = dir / "model";
  result = testing::RunWoc({"train", cache, "--out", model.string(), "--probability", "--folds", "3", "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  return model;
}

// A drive of `frames` frames at 10 Hz (woc synth --motion), its ground plane taught in.
fs::path MakeDrive(const fs::path& dir, int frames, int seed) {
  auto result = testing::RunWoc({"synth",
                     "--motion",
                     "--out",
                     dir.string(),
                     "--frames",
                     std::to_string(frames),
                     "--fps",
                     "10",
                     "--seed",
                     std::to_string(seed),
                     "--no-crops",
                     "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("drive at"), std::string::npos) << result.out;
  const fs::path recording = dir / "recording";
  result = testing::RunWoc({"calibrate", recording.string(), "--frames", "2", "-q"});
  EXPECT_EQ(result.exit_code, 0) << result.err;
  return recording;
}

TEST(TrackCommandTest, TrackingClassifiesFewerCropsAndKeepsTheClasses) {
  testing::TemporaryDirectory dir;
  const fs::path model = TrainModel(dir.path());
  const fs::path recording = MakeDrive(dir / "drive", 60, 4);
  // Occluded objects keep their full box in the labels; a lower IoU still finds them.
  const std::vector<std::string> common = {"--model", model.string(), "--match-iou", "0.3", "-q"};
  std::vector<std::string> plain = {"detect",
                                    recording.string(),
                                    "--out",
                                    (dir / "plain").string(),
                                    "--no-crops",
                                    "--no-annotated"};
  plain.insert(plain.end(), common.begin(), common.end());
  auto result = testing::RunWoc(plain);
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  std::vector<std::string> tracked = {
      "detect", recording.string(), "--out", (dir / "tracked").string(), "--track"};
  tracked.insert(tracked.end(), common.begin(), common.end());
  result = testing::RunWoc(tracked);
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_NE(result.out.find("tracking in the world frame"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("MOTA"), std::string::npos) << result.out;

  const Json untracked = ReadJson(dir / "plain" / "summary.json");
  const Json summary = ReadJson(dir / "tracked" / "summary.json");
  const Json& tracking = summary["tracking"];
  ASSERT_TRUE(tracking.is_object()) << summary.dump(2);
  EXPECT_TRUE(tracking["world_frame"].get<bool>());
  EXPECT_EQ(tracking["score_kind"], "probability");  // Trained with --probability.
  // The crops a run without tracking classifies are those the untracked run did classify.
  size_t untracked_crops = 0;
  for (const auto& entry : fs::directory_iterator(dir / "plain" / "frames")) {
    const Json frame = ReadJson(entry.path());
    for (const Json& obstacle : frame["obstacles"]) {
      if (!obstacle["class"].get<std::string>().empty()) ++untracked_crops;
    }
  }
  const size_t crops = tracking["crops"].get<size_t>();
  const size_t without = tracking["crops_without_tracking"].get<size_t>();
  EXPECT_EQ(without, untracked_crops);
  EXPECT_GT(crops, 0u);
  EXPECT_GE(without, 3 * crops) << tracking.dump(2);

  // Per class the tracks are right at least as often as the frames alone: of the frames in
  // which a detection matched an object of the class, the share in which it had that class (a
  // detection whose size fits no class has none in either run).
  const Json& evaluation = tracking["evaluation"];
  ASSERT_TRUE(evaluation["has_object_ids"].get<bool>()) << evaluation.dump(2);
  for (const auto& [name, share] : evaluation["per_class"].items()) {
    const Json& alone = untracked["evaluation"]["per_class"][name];
    ASSERT_GT(share["matched_frames"].get<size_t>(), 0u) << name;
    const double per_frame =
        alone["correctly_classified"].get<double>() / alone["matched_labels"].get<double>();
    EXPECT_GE(share["share"].get<double>(), per_frame)
        << name << ": " << share.dump() << " vs " << alone.dump();
  }
  // Every labelled object was detected by a confirmed track, at a range.
  ASSERT_GE(evaluation["objects"].size(), 3u);
  for (const Json& object : evaluation["objects"]) {
    ASSERT_TRUE(object["first_detected_distance_m"].is_number()) << object.dump();
    EXPECT_GT(object["first_detected_distance_m"].get<double>(), 1.0) << object.dump();
    EXPECT_LE(object["first_detected_distance_m"].get<double>(), 5.0) << object.dump();
  }
  const Json& mot = evaluation["clear_mot"];
  EXPECT_GT(mot["mota"].get<double>(), 0.5) << mot.dump();
  EXPECT_GT(evaluation["identity"]["idf1"].get<double>(), 0.5) << evaluation["identity"].dump();
  EXPECT_GT(summary["p95_total_ms"].get<double>(), 0.0);

  // tracks.json: each track's life; the frames and pictures carry the tracks.
  const Json tracks = ReadJson(dir / "tracked" / "tracks.json");
  EXPECT_EQ(tracks["frames"], 60);
  ASSERT_GE(tracks["tracks"].size(), 3u);
  size_t confirmed = 0;
  for (const Json& track : tracks["tracks"]) {
    EXPECT_GE(track["hits"].get<int>(), 1);
    EXPECT_LE(track["first_seen"]["frame"].get<int>(), track["last_seen"]["frame"].get<int>());
    if (track["confirmed"].get<bool>()) {
      ++confirmed;
      EXPECT_TRUE(track["mean_speed_mps"].is_number()) << track.dump();
      EXPECT_LT(track["mean_speed_mps"].get<double>(), 4.0) << track.dump();
    }
  }
  EXPECT_EQ(confirmed, tracking["confirmed_tracks"].get<size_t>());
  const Json frame = ReadJson(dir / "tracked" / "frames" / "00030.json");
  ASSERT_TRUE(frame["tracks"].is_array());
  ASSERT_TRUE(frame["world_from_vehicle"].is_object());
  for (const Json& obstacle : frame["obstacles"]) EXPECT_GT(obstacle["track_id"].get<int>(), 0);
  EXPECT_TRUE(fs::exists(dir / "tracked" / "annotated" / "00030.png"));
}

TEST(TrackCommandTest, BadInputGivesAMessageOrTracksWithoutTheMissingPart) {
  testing::TemporaryDirectory dir;
  const fs::path recording = MakeDrive(dir / "drive", 8, 3);
  const auto detect = [&](const std::string& out, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {
        "detect", recording.string(), "--out", (dir / out).string(), "--track", "--no-crops"};
    args.insert(args.end(), extra.begin(), extra.end());
    return testing::RunWoc(args);
  };

  // Poses for fewer frames than the recording has: tracking in the vehicle frame, and why.
  const std::string trajectory = ReadFile(recording / "groundtruth.txt");
  std::string shorter = trajectory.substr(0, trajectory.find("1.500000"));  // Frames 0-4.
  testing::WriteTextFile(recording / "groundtruth.txt", shorter);
  auto result = detect("short");
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_NE(result.err.find("tracking in the vehicle frame"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("no pose within 0.02 s of frame 5 (rgb/00005.png"), std::string::npos)
      << result.err;
  Json summary = ReadJson(dir / "short" / "summary.json");
  EXPECT_FALSE(summary["tracking"]["world_frame"].get<bool>());
  // A malformed line stops the run with the file and line.
  testing::WriteTextFile(recording / "groundtruth.txt", trajectory + "2.0 1 2 3\n");
  result = detect("malformed");
  EXPECT_EQ(result.exit_code, 1) << result.out;
  EXPECT_NE(result.err.find("groundtruth.txt:11: expected \"timestamp tx ty tz qx qy qz qw\""),
            std::string::npos)
      << result.err;
  testing::WriteTextFile(recording / "groundtruth.txt", trajectory);

  // Labels without object ids: tracking runs, the metrics that need ids are skipped.
  Json labels = ReadJson(recording / "labels.json");
  for (Json& frame : labels["frames"]) {
    for (Json& object : frame["objects"]) object.erase("object");
  }
  testing::WriteTextFile(recording / "labels.json", labels.dump());
  result = detect("no_ids");
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_NE(result.out.find("MOTA, IDF1 and ranges skipped: labels.json:"), std::string::npos)
      << result.out;
  summary = ReadJson(dir / "no_ids" / "summary.json");
  const Json& evaluation = summary["tracking"]["evaluation"];
  EXPECT_FALSE(evaluation["has_object_ids"].get<bool>());
  EXPECT_TRUE(evaluation["clear_mot"].is_null());
  EXPECT_TRUE(summary["tracking"]["world_frame"].get<bool>());

  // Tracking options without --track are a usage error.
  result = testing::RunWoc({"detect", recording.string(), "--out", (dir / "x").string(), "--max-misses", "3"});
  EXPECT_EQ(result.exit_code, 2) << result.out;
  EXPECT_NE(result.err.find("--max-misses needs --track"), std::string::npos) << result.err;

  // A recording of one frame: one set of tentative tracks, nothing to fail on.
  result = testing::RunWoc({"synth",
                "--motion",
                "--out",
                (dir / "one").string(),
                "--frames",
                "1",
                "--empty-frames",
                "0",
                "--no-crops",
                "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  result = testing::RunWoc({"detect",
                (dir / "one" / "recording").string(),
                "--out",
                (dir / "one_out").string(),
                "--track",
                "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  const Json tracks = ReadJson(dir / "one_out" / "tracks.json");
  EXPECT_EQ(tracks["frames"], 1);
  for (const Json& track : tracks["tracks"]) EXPECT_FALSE(track["confirmed"].get<bool>());
}

}  // namespace
}  // namespace woc
