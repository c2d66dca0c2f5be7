// `woc detect` as the real binary on recordings whose camera moves over the floor: a rendered one
// with exact poses, and the real bonn-crowd recording of ../shared (skipped without it).
#include <Eigen/Geometry>
#include <cmath>
#include <gtest/gtest.h>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <vector>

#include "rendered_recording.h"
#include "test_support.h"

#include "woc/runtime/geometry/camera.h"
#include "woc/synthetic/synthetic_scene.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr double kPi = 3.14159265358979323846;

// Where a hand-held camera is in frame i: its height, how far it looks down and its roll.
struct CameraPlace {
  double height_m;
  double pitch_down_deg;
  double roll_deg;
};

// Per frame at most 2.5 degrees and 4 cm from the one before (within the refit's bounds), and
// 4 degrees from frame 0 at most: the taught floor alone loses it.
const std::vector<CameraPlace> kPlaces = {
    {1.50, 20, 0}, {1.53, 22, 1}, {1.55, 24, 2}, {1.52, 22.5, 1}, {1.49, 21, -1}, {1.51, 19, 0}};

Calibration CameraAt(const CameraPlace& place, int frame) {
  Calibration calibration = MakeTruckCalibration(place.height_m, place.pitch_down_deg);
  RigidTransform& pose = calibration.vehicle_from_camera;
  pose.rotation =
      pose.rotation *
      Eigen::AngleAxisd(place.roll_deg * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  pose.translation = Eigen::Vector3d(0.1 * frame, 0.05 * frame, place.height_m);
  calibration.ground_plane = PlaneFromVehicleFrame(pose);
  return calibration;
}

// The recording of a person and a pallet seen by the moving camera, with its poses in a world
// whose y is up (not z), and calibration.json taught on frame 0.
void WriteMovingRecording(const fs::path& folder) {
  SyntheticScene scene;
  SceneBox person;
  person.center_xy_m = Eigen::Vector2d(3.0, 0.6);
  person.size_m = Eigen::Vector3d(0.3, 0.5, 1.75);
  scene.AddObject("human", person);
  SceneBox pallet;
  pallet.center_xy_m = Eigen::Vector2d(3.6, -0.9);
  pallet.size_m = Eigen::Vector3d(1.0, 1.2, 0.7);
  scene.AddObject("pallet", pallet);
  RigidTransform world_from_scene;
  world_from_scene.rotation =
      Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  world_from_scene.translation = Eigen::Vector3d(4, 1, -2);

  fs::create_directories(folder / "rgb");
  fs::create_directories(folder / "depth");
  std::vector<RecordingFrame> frames;
  std::vector<RecordingPose> poses;
  for (size_t i = 0; i < kPlaces.size(); ++i) {
    const Calibration camera = CameraAt(kPlaces[i], static_cast<int>(i));
    DepthNoiseModel noise;
    noise.seed = i + 1;
    const RenderedFrame frame = RenderScene(scene, camera, noise);
    RecordingFrame entry;
    entry.rgb_timestamp_s = 50 + 0.1 * static_cast<double>(i);
    entry.depth_timestamp_s = entry.rgb_timestamp_s;
    entry.rgb_path = "rgb/" + std::to_string(i) + ".png";
    entry.depth_path = "depth/" + std::to_string(i) + ".png";
    ASSERT_TRUE(cv::imwrite((folder / entry.rgb_path).string(), frame.rgb));
    ASSERT_TRUE(cv::imwrite((folder / entry.depth_path).string(), frame.depth));
    frames.push_back(entry);
    poses.push_back({entry.rgb_timestamp_s, world_from_scene * camera.vehicle_from_camera, 0});
  }
  WriteRecordingLists(folder, frames);
  WriteTrajectory(folder / "groundtruth.txt", poses);
  SaveCalibration(CameraAt(kPlaces[0], 0), folder / "calibration.json");
}

// Each frame's plane_check from woc detect's output folder, in frame order.
std::vector<nlohmann::json> PlaneChecks(const fs::path& out, size_t frames) {
  std::vector<nlohmann::json> checks;
  for (size_t i = 0; i < frames; ++i) {
    const auto frame =
        nlohmann::json::parse(ReadFile(out / "frames" / (std::to_string(i) + ".json")));
    checks.push_back(frame["plane_check"]);
  }
  return checks;
}

testing::ProcessResult Detect(const fs::path& recording,
                              const fs::path& out,
                              std::vector<std::string> extra = {}) {
  std::vector<std::string> args = {
      "detect", recording.string(), "--out", out.string(), "-q", "--no-crops", "--no-annotated"};
  args.insert(args.end(), extra.begin(), extra.end());
  return testing::RunWoc(args);
}

TEST(DetectFloorTest, PosesCarryTheFloorOfAMovingCameraIntoEveryFrame) {
  testing::TemporaryDirectory dir;
  const fs::path recording = dir / "recording";
  WriteMovingRecording(recording);
  const auto result = Detect(recording, dir / "out", {"--track"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(result.err.find("floor lost"), std::string::npos) << result.err;
  const auto checks = PlaneChecks(dir / "out", kPlaces.size());
  for (size_t i = 0; i < kPlaces.size(); ++i) {
    const nlohmann::json& check = checks[i];
    EXPECT_EQ(check["floor"], "carried_by_pose") << "frame " << i << ": " << check.dump();
    EXPECT_EQ(check["status"], "valid") << "frame " << i << ": " << check.dump();
    EXPECT_NEAR(check["plane"]["height_m"].get<double>(), kPlaces[i].height_m, 1e-4) << i;
    EXPECT_NEAR(check["plane"]["pitch_deg"].get<double>(), -kPlaces[i].pitch_down_deg, 0.01) << i;
    // The truck's pose is in the floor world: upright, on the floor, where the camera moved.
    const auto frame =
        nlohmann::json::parse(ReadFile(dir / "out" / "frames" / (std::to_string(i) + ".json")));
    const nlohmann::json& pose = frame["world_from_vehicle"];
    ASSERT_TRUE(pose.is_object()) << frame.dump();
    EXPECT_NEAR(pose["rotation"][2][2].get<double>(), 1.0, 1e-6) << i;
    EXPECT_NEAR(pose["translation_m"][2].get<double>(), 0.0, 1e-3) << i;
  }
  const auto summary = nlohmann::json::parse(ReadFile(dir / "out" / "summary.json"));
  EXPECT_EQ(summary["floor_frames"], nlohmann::json({{"carried_by_pose", kPlaces.size()}}));
  EXPECT_EQ(summary["plane_warnings"], 0);
  EXPECT_TRUE(summary["tracking"]["world_frame"].get<bool>()) << summary["tracking"].dump();
}

TEST(DetectFloorTest, WithoutPosesTheFloorIsRefittedAndTheTaughtOneAloneIsLost) {
  testing::TemporaryDirectory dir;
  const fs::path recording = dir / "recording";
  WriteMovingRecording(recording);
  auto result = Detect(recording, dir / "refit", {"--no-poses"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto refitted = PlaneChecks(dir / "refit", kPlaces.size());
  for (size_t i = 0; i < kPlaces.size(); ++i) {
    // Frame 0 is where the floor was taught: its refit lands on the taught plane and keeps it.
    EXPECT_EQ(refitted[i]["floor"], i == 0 ? "taught" : "refitted")
        << "frame " << i << ": " << refitted[i].dump();
    EXPECT_NEAR(refitted[i]["plane"]["height_m"].get<double>(), kPlaces[i].height_m, 0.02) << i;
    EXPECT_NEAR(refitted[i]["plane"]["pitch_deg"].get<double>(), -kPlaces[i].pitch_down_deg, 0.3)
        << i;
  }

  // The taught floor alone: frame 2 looks 4 degrees steeper than frame 0, and the floor is lost.
  result = Detect(recording, dir / "taught", {"--no-poses", "--no-floor-refit"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto taught = PlaneChecks(dir / "taught", kPlaces.size());
  EXPECT_EQ(taught[0]["floor"], "taught") << taught[0].dump();
  EXPECT_EQ(taught[2]["floor"], "lost") << taught[2].dump();
  EXPECT_NE(result.err.find("floor lost"), std::string::npos) << result.err;
  const auto summary = nlohmann::json::parse(ReadFile(dir / "taught" / "summary.json"));
  size_t counted = 0;
  for (const auto& [source, frames] : summary["floor_frames"].items()) {
    EXPECT_TRUE(source == "taught" || source == "lost") << source;
    counted += frames.get<size_t>();
  }
  EXPECT_EQ(counted, kPlaces.size());
  EXPECT_EQ(summary["plane_warnings"], summary["floor_frames"]["lost"]);
}

// bonn-crowd: a hand-held camera in a furnished lab (../shared/realdata/README.md). Taught on its
// first frames, the floor is found in at least 95 % of the frames, with or without its poses.
TEST(DetectFloorTest, TheFloorOfTheRealRecordingIsRarelyLost) {
  std::string why;
  const std::optional<fs::path> found = testing::RealRecordingDir(why);
  if (!found) GTEST_SKIP() << why;
  const fs::path& source = *found;
  testing::TemporaryDirectory dir;
  const fs::path recording = testing::CopyRecording(source, dir / "bonn");
  fs::copy_file(source / "groundtruth.txt", recording / "groundtruth.txt");
  auto result = testing::RunWoc({"calibrate", recording.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  for (const std::vector<std::string>& extra :
       {std::vector<std::string>{}, std::vector<std::string>{"--no-poses"}}) {
    const fs::path out = dir / ("out" + std::to_string(extra.size()));
    result = Detect(recording, out, extra);
    ASSERT_EQ(result.exit_code, 0) << result.err;
    const auto summary = nlohmann::json::parse(ReadFile(out / "summary.json"));
    const double frames = summary["frames"].get<double>();
    ASSERT_GT(frames, 0);
    const double lost = summary["floor_frames"].value("lost", 0);
    EXPECT_LE(lost / frames, 0.05)
        << (extra.empty() ? "with poses: " : "without poses: ") << summary["floor_frames"].dump();
  }
}

}  // namespace
}  // namespace woc
