#include "woc/toolkit/detection/teach_in.h"

#include <cmath>
#include <functional>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <vector>

#include "error_message.h"
#include "rendered_recording.h"
#include "test_support.h"

#include "woc/synthetic/synthetic_scene.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// Two frames of `scene` seen by a camera posed as in `truth`, written as a recording whose
// calibration.json is `calibration_json`.
fs::path WriteRecording(const fs::path& folder,
                        const SyntheticScene& scene,
                        const Calibration& truth,
                        const nlohmann::json& calibration_json) {
  return testing::WriteRenderedRecording(folder, scene, truth, calibration_json,
                                         /*first_seed=*/1, /*first_timestamp_s=*/10);
}

// Two frames of floor with a pallet on it (its points are not on the floor, so a fit has fewer
// inliers than points), seen by a camera posed as in `truth`; calibration.json holds `guess`'s
// pose without a ground plane.
fs::path WriteFloorRecording(const fs::path& folder, const Calibration& truth, Calibration guess) {
  SyntheticScene scene;
  SceneBox pallet;
  pallet.center_xy_m = Eigen::Vector2d(2.5, 0);
  pallet.size_m = Eigen::Vector3d(1.0, 1.2, 0.7);
  scene.AddObject("pallet", pallet);
  guess.ground_plane.reset();
  return WriteRecording(folder, scene, truth, guess.ToJson());
}

// calibration.json as a user writes it before any teach-in: intrinsics, no vehicle frame.
nlohmann::json IntrinsicsOnly(const Calibration& calibration) {
  nlohmann::json json = calibration.ToJson();
  json.erase("vehicle_from_camera");
  json.erase("ground_plane");
  return json;
}

// Scenery: a box with no object, as walls and furniture are.
void AddScenery(SyntheticScene& scene, Eigen::Vector2d center, Eigen::Vector3d size) {
  SceneBox box;
  box.center_xy_m = center;
  box.size_m = size;
  scene.boxes.push_back(box);
}

// A furnished room seen from `truth`: a wall 3 m ahead filling the upper image, a side wall, a
// desk (top 0.75 m up) hiding the near floor, a person; no frame of empty floor.
SyntheticScene FurnishedRoom() {
  SyntheticScene scene;
  AddScenery(scene, Eigen::Vector2d(3.2, 0), Eigen::Vector3d(0.2, 12, 3));         // Wall ahead.
  AddScenery(scene, Eigen::Vector2d(1.5, 1.6), Eigen::Vector3d(4, 0.2, 3));        // Wall, left.
  AddScenery(scene, Eigen::Vector2d(1.7, -0.4), Eigen::Vector3d(0.9, 1.6, 0.75));  // Desk.
  SceneBox person;
  person.center_xy_m = Eigen::Vector2d(2.2, 0.7);
  person.size_m = Eigen::Vector3d(0.3, 0.5, 1.75);
  scene.AddObject("human", person);
  return scene;
}

// The camera 1.2 m up and pitched down 15 degrees, and calibration.json guessing that pose.
fs::path WriteFloorRecording(const fs::path& folder) {
  const Calibration truth = MakeTruckCalibration(1.2, 15);
  return WriteFloorRecording(folder, truth, truth);
}

TEST(TeachInTest, FitsTheFloorAndWritesIt) {
  testing::TemporaryDirectory dir;
  const fs::path calibration = WriteFloorRecording(dir / "recording");
  const TeachInSummary summary = TeachIn(dir / "recording", TeachInOptions());
  EXPECT_EQ(summary.frames, 2);
  EXPECT_GE(summary.fit.inliers, static_cast<size_t>(TeachInOptions().min_inliers));
  EXPECT_LT(summary.fit.inliers, summary.fit.points);
  EXPECT_NEAR(summary.camera_height_m, 1.2, 0.01);
  const Calibration taught = LoadCalibration(calibration);
  ASSERT_TRUE(taught.ground_plane.has_value());
  EXPECT_NEAR(taught.ground_plane->offset_m, 1.2, 0.01);
}

// A huge stride leaves a few readings, through which a plane always fits: refused, and the file
// is untouched.
TEST(TeachInTest, TooFewReadingsAreRefusedAndCalibrationIsUnchanged) {
  testing::TemporaryDirectory dir;
  const fs::path calibration = WriteFloorRecording(dir / "recording");
  const std::string before = ReadFile(calibration);
  TeachInOptions options;
  options.pixel_stride = 200;  // A dozen pixels of each frame, the lower ones on the floor.
  const std::string message = testing::ErrorMessage([&] { TeachIn(dir / "recording", options); });
  EXPECT_NE(message.find("recording: too few points to trust a floor plane, calibration.json is "
                         "unchanged (use a smaller --pixel-stride or more --frames): expected at "
                         "least 1000 inliers, found "),
            std::string::npos)
      << message;
  EXPECT_NE(message.find(" depth readings in all"), std::string::npos) << message;
  EXPECT_EQ(ReadFile(calibration), before);
}

// Enough readings, but the plane found is supported by fewer than the minimum.
TEST(TeachInTest, TooFewInliersAreRefusedAndCalibrationIsUnchanged) {
  testing::TemporaryDirectory dir;
  const fs::path calibration = WriteFloorRecording(dir / "recording");
  const TeachInSummary fitted = TeachIn(dir / "recording", TeachInOptions());
  const std::string before = ReadFile(calibration);
  TeachInOptions options;
  options.min_inliers = static_cast<int>(fitted.fit.inliers) + 1;
  ASSERT_LE(static_cast<size_t>(options.min_inliers), fitted.fit.points);
  const std::string message = testing::ErrorMessage([&] { TeachIn(dir / "recording", options); });
  EXPECT_NE(message.find("expected at least " + std::to_string(options.min_inliers) +
                         " inliers, found " + std::to_string(fitted.fit.inliers) + " of " +
                         std::to_string(fitted.fit.points) + " depth readings"),
            std::string::npos)
      << message;
  EXPECT_EQ(ReadFile(calibration), before);
}

TEST(TeachInTest, CheckRefusesOutOfRangeOptions) {
  TeachInOptions options;
  options.min_inliers = 2;
  EXPECT_EQ(testing::ErrorMessage([&] { options.Check(); }),
            "min_inliers: expected at least 3 (a plane needs 3 points), found 2");
  options = TeachInOptions();
  options.ransac.iterations = PlaneFitOptions::kMaxIterations + 1;
  EXPECT_EQ(testing::ErrorMessage([&] { options.Check(); }),
            "iterations: expected 1 to 100000, found 100001");
  options.ransac.iterations = 2000000000;
  EXPECT_EQ(testing::ErrorMessage([&] { options.Check(); }),
            "iterations: expected 1 to 100000, found 2000000000");
}

// The floor seen rolled by 10 degrees about the optical axis, from 0.9 m up and pitched down 30
// degrees, while calibration.json still guesses the level 1.2 m / 15 degree pose: the teach-in
// must find the tilted plane and the vehicle frame it defines, not keep the guess.
TEST(TeachInTest, FitsATiltedFloor) {
  testing::TemporaryDirectory dir;
  Calibration truth = MakeTruckCalibration(0.9, 30);
  constexpr double kDegree = 3.14159265358979323846 / 180;
  const double roll = 10 * kDegree;
  truth.vehicle_from_camera.rotation =
      truth.vehicle_from_camera.rotation *
      Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  truth.ground_plane = PlaneFromVehicleFrame(truth.vehicle_from_camera);
  const fs::path calibration =
      WriteFloorRecording(dir / "recording", truth, MakeTruckCalibration(1.2, 15));
  const TeachInSummary summary = TeachIn(dir / "recording", TeachInOptions());
  EXPECT_NEAR(summary.camera_height_m, 0.9, 0.01);
  EXPECT_NEAR(summary.pitch_down_deg, 30, 0.5);
  // The plane's normal in the camera frame leans sideways by the roll.
  EXPECT_GT(summary.fit.plane.normal.dot(truth.ground_plane->normal), std::cos(0.5 * kDegree))
      << summary.BriefReport();
  EXPECT_NEAR(
      std::abs(summary.fit.plane.normal.x()), std::sin(roll) * std::cos(30 * kDegree), 0.01);
  const Calibration taught = LoadCalibration(calibration);
  ASSERT_TRUE(taught.ground_plane.has_value());
  EXPECT_NEAR(taught.ground_plane->offset_m, 0.9, 0.01);
  EXPECT_LT((taught.vehicle_from_camera.rotation - truth.vehicle_from_camera.rotation)
                .cwiseAbs()
                .maxCoeff(),
            0.01)
      << "taught\n"
      << taught.vehicle_from_camera.rotation << "\ntruth\n"
      << truth.vehicle_from_camera.rotation;
  EXPECT_LT((taught.vehicle_from_camera.translation - truth.vehicle_from_camera.translation)
                .cwiseAbs()
                .maxCoeff(),
            0.01);
}

TEST(TeachInTest, FirstFrameBeyondTheRecordingIsRefused) {
  testing::TemporaryDirectory dir;
  const fs::path calibration = WriteFloorRecording(dir / "recording");
  const std::string before = ReadFile(calibration);
  TeachInOptions options;
  options.first_frame = 2;
  const std::string message = testing::ErrorMessage([&] { TeachIn(dir / "recording", options); });
  EXPECT_NE(message.find("first_frame: expected a first frame below the recording's 2 frames, "
                         "found 2"),
            std::string::npos)
      << message;
  EXPECT_EQ(ReadFile(calibration), before);
}

// A bad second frame stops the teach-in with the file and what was expected; the first frame's
// points are not enough to write half a result.
TEST(TeachInTest, BadDepthFramesAreRefusedAndCalibrationIsUnchanged) {
  struct Case {
    std::string name;
    std::function<void(const fs::path&)> write;  // Writes the bad depth/1.png.
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"colour image",
       [](const fs::path& path) {
         cv::imwrite(path.string(), cv::Mat(480, 640, CV_8UC3, cv::Scalar(1, 2, 3)));
       },
       "depth/1.png: expected a 16-bit single-channel depth image, found 8-bit with 3 "
       "channel(s), 640x480"},
      {"wrong size",
       [](const fs::path& path) {
         cv::imwrite(path.string(), cv::Mat(240, 320, CV_16UC1, cv::Scalar(1500)));
       },
       "depth/1.png: expected 640x480 (calibration.json depth size), found a 320x240 "},
      {"not an image",
       [](const fs::path& path) { WriteFileAtomically(path, "not a PNG file\n"); },
       "depth/1.png: expected an image file, found "},
  };
  for (const Case& bad : cases) {
    testing::TemporaryDirectory dir;
    const fs::path calibration = WriteFloorRecording(dir / "recording");
    const std::string before = ReadFile(calibration);
    bad.write(dir / "recording/depth/1.png");
    const std::string message =
        testing::ErrorMessage([&] { TeachIn(dir / "recording", TeachInOptions()); });
    EXPECT_NE(message.find(bad.expected), std::string::npos) << bad.name << ": " << message;
    EXPECT_EQ(ReadFile(calibration), before) << bad.name;
  }
}

// Frames without a usable reading: depth 0 everywhere (no return), or all farther than
// max_depth_m.
TEST(TeachInTest, FramesWithoutValidDepthAreRefused) {
  testing::TemporaryDirectory dir;
  const fs::path calibration = WriteFloorRecording(dir / "recording");
  const std::string before = ReadFile(calibration);
  TeachInOptions near_only;
  near_only.max_depth_m = 0.5;  // The camera is 1.2 m above the floor.
  std::string message = testing::ErrorMessage([&] { TeachIn(dir / "recording", near_only); });
  EXPECT_NE(message.find("recording: expected valid depth readings within 0.5 m, found none"),
            std::string::npos)
      << message;

  for (const char* name : {"depth/0.png", "depth/1.png"}) {
    cv::imwrite((dir / "recording" / name).string(), cv::Mat::zeros(480, 640, CV_16UC1));
  }
  message = testing::ErrorMessage([&] { TeachIn(dir / "recording", TeachInOptions()); });
  EXPECT_NE(message.find("recording: expected valid depth readings within 6 m, found none"),
            std::string::npos)
      << message;
  EXPECT_EQ(ReadFile(calibration), before);
}

// Plenty of readings, but scattered at random depths: no plane explains enough of them.
TEST(TeachInTest, ReadingsOnNoPlaneAreRefused) {
  testing::TemporaryDirectory dir;
  const fs::path calibration = WriteFloorRecording(dir / "recording");
  const std::string before = ReadFile(calibration);
  cv::RNG random(7);
  for (const char* name : {"depth/0.png", "depth/1.png"}) {
    cv::Mat depth(480, 640, CV_16UC1);
    random.fill(depth, cv::RNG::UNIFORM, 500, 5000);
    cv::imwrite((dir / "recording" / name).string(), depth);
  }
  const std::string message =
      testing::ErrorMessage([&] { TeachIn(dir / "recording", TeachInOptions()); });
  EXPECT_NE(message.find("recording: teach-in found no floor, calibration.json is unchanged: "
                         "expected a plane below the camera at a plausible height and pitch, "
                         "found no plane explaining 0.03 of the points"),
            std::string::npos)
      << message;
  EXPECT_EQ(ReadFile(calibration), before);
}

// The hand-held case from intrinsics only: 1.5 m up, pitched down 20 degrees and rolled 5,
// looking at a room where walls and a desk top are planes as large as the visible floor. The
// floor must be found and the vehicle frame written; the wall and the desk top must be among the
// planes rejected, each for its own reason.
TEST(TeachInTest, FindsTheFloorOfAFurnishedRoomFromIntrinsicsOnly) {
  testing::TemporaryDirectory dir;
  Calibration truth = MakeTruckCalibration(1.5, 20);
  constexpr double kDegree = 3.14159265358979323846 / 180;
  truth.vehicle_from_camera.rotation =
      truth.vehicle_from_camera.rotation *
      Eigen::AngleAxisd(5 * kDegree, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  truth.ground_plane = PlaneFromVehicleFrame(truth.vehicle_from_camera);
  const fs::path calibration =
      WriteRecording(dir / "recording", FurnishedRoom(), truth, IntrinsicsOnly(truth));
  const TeachInSummary summary = TeachIn(dir / "recording", TeachInOptions());
  const std::string report = summary.BriefReport();
  EXPECT_FALSE(summary.had_vehicle_frame);
  EXPECT_NEAR(summary.camera_height_m, 1.5, 0.03) << report;
  EXPECT_NEAR(summary.pitch_down_deg, 20, 1.0) << report;
  EXPECT_GT(summary.fit.plane.normal.dot(truth.ground_plane->normal), std::cos(1 * kDegree))
      << report;
  bool wall_rejected = false, desk_rejected = false;
  for (const FloorCandidate& candidate : summary.candidates) {
    wall_rejected |= candidate.rejection.find("facing the camera") != std::string::npos ||
                     candidate.rejection.find("side wall") != std::string::npos;
    if (candidate.rejection.find("desk top") != std::string::npos) {
      desk_rejected = true;
      EXPECT_NEAR(candidate.height_m, 1.5 - 0.75, 0.03) << report;
    }
  }
  EXPECT_TRUE(wall_rejected) << report;
  EXPECT_TRUE(desk_rejected) << report;
  EXPECT_NE(report.find("runner-up: plane "), std::string::npos) << report;
  const Calibration taught = LoadCalibration(calibration);
  ASSERT_TRUE(taught.has_vehicle_frame);
  EXPECT_LT((taught.vehicle_from_camera.rotation - truth.vehicle_from_camera.rotation)
                .cwiseAbs()
                .maxCoeff(),
            0.02)
      << report;
  EXPECT_NEAR(taught.vehicle_from_camera.translation.z(), 1.5, 0.03);
}

// A camera looking level at a wall 1 m away sees no floor: refused, naming the wall and why.
TEST(TeachInTest, OnlyAWallInViewIsRefused) {
  testing::TemporaryDirectory dir;
  const Calibration truth = MakeTruckCalibration(1.2, 0);
  SyntheticScene scene;
  AddScenery(scene, Eigen::Vector2d(1.1, 0), Eigen::Vector3d(0.2, 12, 4));
  const fs::path calibration =
      WriteRecording(dir / "recording", scene, truth, IntrinsicsOnly(truth));
  const std::string before = ReadFile(calibration);
  const std::string message =
      testing::ErrorMessage([&] { TeachIn(dir / "recording", TeachInOptions()); });
  EXPECT_NE(message.find("recording: teach-in found no floor, calibration.json is unchanged: "
                         "expected a plane below the camera at a plausible height and pitch, "
                         "found 1 plane(s), none a floor; the largest (share 1.000"),
            std::string::npos)
      << message;
  EXPECT_NE(message.find("is not, as the camera would look 90.0 deg down onto it (min_pitch_deg "
                         "-60): a wall or surface facing the camera"),
            std::string::npos)
      << message;
  EXPECT_EQ(ReadFile(calibration), before);
}

// The real recording from its own calibration.json (intrinsics only), copied so the original is
// not rewritten: the floor near what was fitted by hand on later frames (1.51 m, 17.7 degrees
// down; the hand-held camera moves, so a few cm and degrees apart).
TEST(TeachInTest, FindsTheFloorOfTheRealRecording) {
  std::string why;
  const std::optional<fs::path> found = testing::RealRecordingDir(why);
  if (!found) GTEST_SKIP() << why;
  const fs::path& source = *found;
  testing::TemporaryDirectory dir;
  const fs::path copy = testing::CopyRecording(source, dir / "bonn-crowd");
  const TeachInSummary summary = TeachIn(copy, TeachInOptions());
  const std::string report = summary.BriefReport();
  EXPECT_FALSE(summary.had_vehicle_frame);
  EXPECT_NEAR(summary.camera_height_m, 1.51, 0.10) << report;
  EXPECT_NEAR(summary.pitch_down_deg, 17.7, 2.5) << report;
  ASSERT_GE(summary.floor_candidate, 0);
  EXPECT_TRUE(LoadCalibration(copy / "calibration.json").has_vehicle_frame) << report;
}

}  // namespace
}  // namespace woc
