#include "woc/toolkit/teach_in.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "error_message.h"
#include "test_support.h"

#include "woc/toolkit/atomic_file.h"
#include "woc/toolkit/recording.h"
#include "woc/toolkit/synthetic_scene.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// Two frames of floor with a pallet on it (its points are not on the floor, so a fit has fewer
// inliers than points), camera 1.2 m up and pitched down 15 degrees; calibration.json holds
// the pose without a ground plane.
fs::path WriteFloorRecording(const fs::path& folder) {
  const Calibration truth = MakeTruckCalibration(1.2, 15);
  SyntheticScene scene;
  SceneBox pallet;
  pallet.center_xy_m = Eigen::Vector2d(2.5, 0);
  pallet.size_m = Eigen::Vector3d(1.0, 1.2, 0.7);
  scene.AddObject("pallet", pallet);
  std::vector<RecordingFrame> frames;
  fs::create_directories(folder / "rgb");
  fs::create_directories(folder / "depth");
  for (int i = 0; i < 2; ++i) {
    DepthNoiseModel noise;
    noise.seed = static_cast<uint64_t>(i + 1);
    const RenderedFrame frame = RenderScene(scene, truth, noise);
    RecordingFrame entry;
    entry.rgb_timestamp_s = 10 + 0.1 * i;
    entry.depth_timestamp_s = entry.rgb_timestamp_s;
    entry.rgb_path = "rgb/" + std::to_string(i) + ".png";
    entry.depth_path = "depth/" + std::to_string(i) + ".png";
    cv::imwrite((folder / entry.rgb_path).string(), frame.rgb);
    cv::imwrite((folder / entry.depth_path).string(), frame.depth);
    frames.push_back(entry);
  }
  WriteRecordingLists(folder, frames);
  Calibration guess = truth;
  guess.ground_plane.reset();
  SaveCalibration(guess, folder / "calibration.json");
  return folder / "calibration.json";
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

}  // namespace
}  // namespace woc
