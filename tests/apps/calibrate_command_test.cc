// `woc calibrate` run as the real binary on generated recordings whose calibration.json holds
// intrinsics only, and on the real recording when ../shared/realdata is there.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <vector>

#include "rendered_recording.h"
#include "test_support.h"

#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/synthetic/synthetic_scene.h"
#include "woc/toolkit/detection/recording.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

void AddScenery(SyntheticScene& scene, Eigen::Vector2d center, Eigen::Vector3d size) {
  SceneBox box;
  box.center_xy_m = center;
  box.size_m = size;
  scene.boxes.push_back(box);
}

// Two frames of `scene` seen from `truth`; calibration.json without the vehicle frame.
void WriteIntrinsicsOnlyRecording(const fs::path& folder,
                                  const SyntheticScene& scene,
                                  const Calibration& truth) {
  nlohmann::json json = truth.ToJson();
  json.erase("vehicle_from_camera");
  json.erase("ground_plane");
  testing::WriteRenderedRecording(folder, scene, truth, json, /*first_seed=*/3,
                                  /*first_timestamp_s=*/5);
}

// A wall ahead, a desk and a person hide most of the floor; the command prints the plane taken,
// the runner-up and why, and writes the vehicle frame and teach_in.json.
TEST(CalibrateCommandTest, WritesTheVehicleFrameFromIntrinsicsOnly) {
  testing::TemporaryDirectory dir;
  SyntheticScene scene;
  AddScenery(scene, Eigen::Vector2d(3.0, 0), Eigen::Vector3d(0.2, 12, 3));
  AddScenery(scene, Eigen::Vector2d(1.6, 0.3), Eigen::Vector3d(0.8, 1.4, 0.72));
  SceneBox person;
  person.center_xy_m = Eigen::Vector2d(2.0, -0.8);
  person.size_m = Eigen::Vector3d(0.3, 0.5, 1.7);
  scene.AddObject("human", person);
  const fs::path recording = dir / "room";
  WriteIntrinsicsOnlyRecording(recording, scene, MakeTruckCalibration(1.4, 25));

  // Before the teach-in the calibration has no vehicle frame, and detect says what to do.
  auto result = testing::RunWoc({"detect", recording.string(), "--out", (dir / "out").string()});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("vehicle_from_camera: expected a vehicle frame"), std::string::npos)
      << result.err;
  EXPECT_NE(result.err.find("found intrinsics only; run `woc calibrate` on the recording"),
            std::string::npos)
      << result.err;

  result = testing::RunWoc({"calibrate", recording.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("floor: plane "), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("runner-up: plane "), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("vehicle frame written in"), std::string::npos) << result.out;
  const Calibration taught = LoadCalibration(recording / "calibration.json");
  ASSERT_TRUE(taught.has_vehicle_frame);
  EXPECT_NEAR(taught.vehicle_from_camera.translation.z(), 1.4, 0.03);
  const auto summary = nlohmann::json::parse(ReadFile(recording / "teach_in.json"));
  ASSERT_GE(summary["floor_candidate"].get<int>(), 0) << summary.dump();
  EXPECT_GE(summary["candidates"].size(), 2u) << summary.dump();
  EXPECT_FALSE(summary["had_vehicle_frame"].get<bool>());
}

TEST(CalibrateCommandTest, RefusesAWallAndBadRanges) {
  testing::TemporaryDirectory dir;
  SyntheticScene scene;
  AddScenery(scene, Eigen::Vector2d(1.0, 0), Eigen::Vector3d(0.2, 12, 4));
  const fs::path recording = dir / "wall";
  WriteIntrinsicsOnlyRecording(recording, scene, MakeTruckCalibration(1.2, 0));
  const std::string before = ReadFile(recording / "calibration.json");
  auto result = testing::RunWoc({"calibrate", recording.string(), "-q"});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("teach-in found no floor, calibration.json is unchanged"),
            std::string::npos)
      << result.err;
  EXPECT_NE(result.err.find("a wall or surface facing the camera"), std::string::npos)
      << result.err;
  EXPECT_EQ(ReadFile(recording / "calibration.json"), before);

  result = testing::RunWoc({"calibrate", recording.string(), "--max-height", "0.2"});
  EXPECT_EQ(result.exit_code, 2) << result.err;  // A usage error, named by its option.
  EXPECT_NE(result.err.find("--max-height: expected a height above min_height_m, found 0.2"),
            std::string::npos)
      << result.err;
}

// The real recording, copied with its intrinsics-only calibration.json: the command finds a
// floor near the hand-fitted 1.51 m and 17.7 degrees down.
TEST(CalibrateCommandTest, FindsTheFloorOfTheRealRecording) {
  std::string why;
  const std::optional<fs::path> found = testing::RealRecordingDir(why);
  if (!found) GTEST_SKIP() << why;
  const fs::path& source = *found;
  testing::TemporaryDirectory dir;
  const fs::path copy = testing::CopyRecording(source, dir / "bonn-crowd");
  const auto result = testing::RunWoc({"calibrate", copy.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto summary = nlohmann::json::parse(ReadFile(copy / "teach_in.json"));
  EXPECT_NEAR(summary["camera_height_m"].get<double>(), 1.51, 0.10) << result.out;
  EXPECT_NEAR(summary["pitch_down_deg"].get<double>(), 17.7, 2.5) << result.out;
}

}  // namespace
}  // namespace woc
