#include "woc/toolkit/detection/recording.h"

#include <Eigen/Geometry>
#include <cmath>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "image_bombs.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

Calibration SmallCalibration() {
  Calibration calibration;
  CameraIntrinsics camera{50, 50, 31.5, 23.5, 64, 48, {}};
  calibration.depth = camera;
  calibration.rgb = camera;
  calibration.depth_scale_per_m = 5000;
  return calibration;
}

// A TUM folder: frames at 0.0, 0.1, 0.2 ... s; depth 5 ms after each RGB frame.
void WriteRecording(const fs::path& folder, int frames) {
  fs::create_directories(folder / "rgb");
  fs::create_directories(folder / "depth");
  testing::WriteTextFile(folder / "calibration.json", SmallCalibration().ToJson().dump(2));
  std::string rgb_list = "# color images\n# timestamp filename\n";
  std::string depth_list = "# depth maps\n# timestamp filename\n";
  for (int i = 0; i < frames; ++i) {
    const std::string name = std::to_string(i) + ".png";
    cv::imwrite((folder / "rgb" / name).string(),
                cv::Mat(48, 64, CV_8UC3, cv::Scalar(i, 2 * i, 3)));
    cv::imwrite((folder / "depth" / name).string(),
                cv::Mat(48, 64, CV_16UC1, cv::Scalar(5000 + 100 * i)));
    rgb_list += std::to_string(1000 + 0.1 * i) + " rgb/" + name + "\n";
    depth_list += std::to_string(1000.005 + 0.1 * i) + " depth/" + name + "\n";
  }
  testing::WriteTextFile(folder / "rgb.txt", rgb_list);
  testing::WriteTextFile(folder / "depth.txt", depth_list);
}

// Expects Recording::Open (or `read`, when given) to throw InputError whose message names
// `file` (and `line` when > 0) and contains `text`.
template <class Action>
void ExpectInputError(Action&& action,
                      const std::string& file,
                      int64_t line,
                      const std::string& text) {
  try {
    action();
    ADD_FAILURE() << "no error; expected " << text;
  } catch (const InputError& error) {
    const std::string what = error.what();
    EXPECT_NE(what.find(file), std::string::npos) << what;
    if (line > 0) {
      EXPECT_EQ(error.context().line, line) << what;
    }
    EXPECT_NE(what.find(text), std::string::npos) << what;
  }
}

TEST(RecordingTest, PairsRgbAndDepthByNearestTimestamp) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 4);
  const Recording recording = Recording::Open(dir.path());
  ASSERT_EQ(recording.size(), 4u);
  EXPECT_EQ(recording.unpaired_rgb_frames(), 0u);
  EXPECT_EQ(recording.frames()[2].rgb_path, "rgb/2.png");
  EXPECT_EQ(recording.frames()[2].depth_path, "depth/2.png");
  EXPECT_EQ(recording.frames()[2].depth_line, 5);  // Two comment lines, then frames 0, 1, 2.
  EXPECT_FALSE(recording.has_labels());
  const cv::Mat depth = recording.ReadDepth(3);
  EXPECT_EQ(depth.type(), CV_16UC1);
  EXPECT_EQ(depth.at<uint16_t>(0, 0), 5300);
  EXPECT_EQ(recording.ReadRgb(1).at<cv::Vec3b>(0, 0), cv::Vec3b(1, 2, 3));
  EXPECT_EQ(recording.calibration().depth_scale_per_m, 5000);

  // With a tolerance below the 5 ms offset nothing pairs.
  RecordingOptions strict;
  strict.max_time_difference_s = 0.001;
  const Recording none = Recording::Open(dir.path(), strict);
  EXPECT_EQ(none.size(), 0u);
  EXPECT_EQ(none.unpaired_rgb_frames(), 4u);
}

TEST(RecordingTest, UsesAssociationsAndLabels) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 3);
  testing::WriteTextFile(dir / "associations.txt",
                         "# rgb depth\n1000.2 rgb/2.png 1000.0 depth/0.png\n"
                         "1000.3 rgb/0.png 1000.1 depth/1.png\n");
  testing::WriteTextFile(dir / "labels.json", R"({"frames": [
      {"rgb": "rgb/0.png", "objects": [{"class": "human", "box_rgb": [10, 5, 20, 30]},
          {"class": "pallet", "box_vehicle_m": {"min": [2, -0.5, 0], "max": [3, 0.5, 0.6]}}]}]})");
  const Recording recording = Recording::Open(dir.path());
  ASSERT_EQ(recording.size(), 2u);
  EXPECT_EQ(recording.frames()[0].depth_path, "depth/0.png");
  EXPECT_EQ(recording.frames()[0].rgb_path, "rgb/2.png");
  ASSERT_TRUE(recording.has_labels());
  EXPECT_TRUE(recording.labels(0).empty());
  ASSERT_EQ(recording.labels(1).size(), 2u);
  EXPECT_EQ(recording.labels(1)[0].class_name, "human");
  EXPECT_EQ(recording.labels(1)[0].box_rgb->width, 20);
  EXPECT_EQ(recording.labels(1)[1].box_vehicle->max.z(), 0.6);

  // The labels round-trip through LabelsToJson.
  std::vector<std::vector<LabelledObject>> labels = {recording.labels(0), recording.labels(1)};
  testing::WriteTextFile(dir / "labels.json", LabelsToJson(recording.frames(), labels).dump());
  const Recording again = Recording::Open(dir.path());
  ASSERT_EQ(again.labels(1).size(), 2u);
  EXPECT_EQ(again.labels(1)[1].box_vehicle->min.x(), 2);
}

TEST(RecordingTest, BadListsNameFileAndLine) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 3);
  const fs::path folder = dir.path();
  auto open = [&] { Recording::Open(folder); };

  testing::WriteTextFile(dir / "depth.txt", "# d\n1000.005 depth/0.png\n1000.105\n");
  ExpectInputError(open, "depth.txt", 3, "\"timestamp path\"");
  testing::WriteTextFile(dir / "depth.txt", "1000.005 depth/0.png\nabc depth/1.png\n");
  ExpectInputError(open, "depth.txt", 2, "timestamp");
  testing::WriteTextFile(dir / "depth.txt", "1000.105 depth/1.png\n1000.005 depth/0.png\n");
  ExpectInputError(open, "depth.txt", 2, "increasing order");
  testing::WriteTextFile(dir / "depth.txt", "1000.005 depth/0.png\n1000.105 depth/9.png\n");
  ExpectInputError(open, "depth.txt", 2, "depth/9.png");
  testing::WriteTextFile(dir / "depth.txt", "1000.005 depth/0.png\n");
  fs::remove(dir / "rgb" / "0.png");
  ExpectInputError(open, "rgb.txt", 3, "rgb/0.png");  // After two comment lines.
  testing::WriteTextFile(dir / "associations.txt", "1000.0 rgb/1.png 1000.0\n");
  ExpectInputError(open, "associations.txt", 1, "rgb_timestamp");
  fs::remove(dir / "associations.txt");
  fs::remove(dir / "calibration.json");
  EXPECT_THROW(open(), IoError);
  EXPECT_THROW(Recording::Open(dir / "absent"), IoError);
}

TEST(RecordingTest, BadImagesNameTheListLineAndImage) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 3);
  cv::imwrite((dir / "depth" / "1.png").string(), cv::Mat(48, 64, CV_8UC1, cv::Scalar(7)));
  cv::imwrite((dir / "depth" / "2.png").string(), cv::Mat(24, 32, CV_16UC1, cv::Scalar(7)));
  cv::imwrite((dir / "rgb" / "2.png").string(), cv::Mat(48, 60, CV_8UC3, cv::Scalar(7)));
  const Recording recording = Recording::Open(dir.path());
  ExpectInputError([&] { recording.ReadDepth(1); }, "depth.txt", 4, "16-bit");
  ExpectInputError([&] { recording.ReadDepth(2); }, "depth.txt", 5, "64x48");
  ExpectInputError([&] { recording.ReadRgb(2); }, "rgb.txt", 5, "60x48");
  testing::WriteTextFile(dir / "depth" / "0.png", "not a png");
  ExpectInputError([&] { recording.ReadDepth(0); }, "depth.txt", 3, "expected an image file");
  fs::remove(dir / "depth" / "0.png");
  EXPECT_THROW(recording.ReadDepth(0), IoError);
}

TEST(RecordingTest, FramesAreRefusedFromTheirHeaderBeforeDecoding) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 3);
  // 2.7 GB (RGB) and 1.8 GB (depth) decoded; the files are a few dozen bytes.
  testing::WriteTextFile(dir / "rgb" / "0.png", testing::PngBomb(30000, 30000));
  testing::WriteTextFile(dir / "depth" / "1.png", testing::PngBomb(30000, 30000));
  // Within the pixel limit but not the calibration's size: refused before decoding too (the
  // data of this file is too short to decode at all).
  testing::WriteTextFile(dir / "rgb" / "2.png", testing::JpegBomb(4000, 3000));
  const Recording recording = Recording::Open(dir.path());
  const std::string over_limit =
      "image is 30000x30000 (900 Mpx), above the limit of 64 Mpx (--max-pixels)";
  ExpectInputError([&] { recording.ReadRgb(0); }, "rgb.txt", 3, over_limit);
  ExpectInputError([&] { recording.ReadDepth(1); }, "depth.txt", 4, over_limit);
  ExpectInputError([&] { recording.ReadRgb(2); },
                   "rgb.txt",
                   5,
                   "expected 64x48 (calibration.json rgb size), found a 4000x3000 jpeg image");
  EXPECT_EQ(recording.ReadDepth(2).cols, 64);

  RecordingOptions strict;
  strict.max_frame_pixels = 64 * 48 - 1;
  const Recording small = Recording::Open(dir.path(), strict);
  ExpectInputError([&] { small.ReadDepth(2); }, "depth.txt", 5, "above the limit");
  strict.max_frame_pixels = 0;
  EXPECT_THROW(Recording::Open(dir.path(), strict), InputError);
}

TEST(RecordingTest, BadLabelsNameTheKey) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 2);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"frames": [{"rgb": "rgb/7.png", "objects": []}]})", "frames[0].rgb"},
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [{"box_rgb": [1, 2, 3, 4]}]}]})",
       "frames[0].objects[0]"},
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [{"class": "human"}]}]})",
       "frames[0].objects[0]"},
      {R"({"frames": [{"rgb": "rgb/1.png", "objects": [{"class": "human", "box_rgb": [1, 2, 0, 4]}]}]})",
       "frames[0].objects[0].box_rgb"},
      {R"({"frames": [{"rgb": "rgb/1.png", "objects": [{"class": "pallet",
          "box_vehicle_m": {"min": [1, 1, 1], "max": [0, 2, 2]}}]}]})",
       "frames[0].objects[0].box_vehicle_m"},
      {R"([])", "labels.json"},
      // Regression: nlohmann throws out_of_range (not parse_error) for 1e999.
      {R"({"frames": [{"rgb": "rgb/1.png", "objects": [{"class": "human", "box_rgb": [1, 2, 1e999, 4]}]}]})",
       "not valid JSON"},
  };
  for (const auto& [content, key] : cases) {
    testing::WriteTextFile(dir / "labels.json", content);
    ExpectInputError([&] { Recording::Open(dir.path()); }, "labels.json", 0, key);
  }
}

TEST(RecordingTest, ParsersReadTextAsOpenReadsFiles) {
  const std::vector<RecordingListEntry> list =
      ParseTimestampList("# c\r\n1.5 rgb/a.png\r\n\n  2.25\trgb/b.png  \n", "rgb.txt");
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[1].timestamp_s, 2.25);
  EXPECT_EQ(list[1].path, "rgb/b.png");
  EXPECT_EQ(list[1].line, 4);
  ExpectInputError([] { ParseTimestampList("1 a.png\n1 b.png\n", "rgb.txt"); },
                   "rgb.txt",
                   2,
                   "increasing order");
  ExpectInputError(
      [] { ParseTimestampList("1e999 a.png\n", "rgb.txt"); }, "rgb.txt", 1, "timestamp");

  const std::vector<RecordingAssociation> pairs =
      ParseAssociations("1 rgb/a.png 1.01 depth/a.png\n2 rgb/b.png 1.9 depth/b.png\n", "a.txt");
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[1].depth.timestamp_s, 1.9);
  EXPECT_EQ(pairs[1].depth.path, "depth/b.png");
  ExpectInputError(
      [] { ParseAssociations("1 rgb/a.png nan depth/a.png\n", "a.txt"); }, "a.txt", 1, "timestamp");

  std::vector<RecordingFrame> frames(2);
  frames[0].rgb_path = "rgb/a.png";
  frames[1].rgb_path = "rgb/b.png";
  const auto labels = ParseLabels(
      R"({"frames": [{"rgb": "rgb/b.png", "objects": [{"class": "human", "box_rgb": [1, 2, 3, 4]}]}]})",
      "labels.json",
      frames);
  ASSERT_EQ(labels.size(), 2u);
  EXPECT_TRUE(labels[0].empty());
  ASSERT_EQ(labels[1].size(), 1u);
  EXPECT_EQ(labels[1][0].box_rgb->height, 4);
}

// calibration.json of a camera 1 m above the floor looking along the vehicle's x axis.
Calibration TruckCalibration() {
  Calibration calibration = SmallCalibration();
  calibration.vehicle_from_camera.rotation << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  calibration.vehicle_from_camera.translation = Eigen::Vector3d(0, 0, 1.0);
  return calibration;
}

// groundtruth.txt at 100 Hz from `from_s` to `to_s`: the truck at x = 2 (t - 1000) m, turned
// by 0.1 rad, seen as the camera's poses.
std::string TruckTrajectory(const Calibration& calibration, double from_s, double to_s) {
  std::vector<RecordingPose> poses;
  for (double t = from_s; t <= to_s + 1e-9; t += 0.01) {
    RigidTransform world_from_vehicle;
    world_from_vehicle.rotation = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitZ()).matrix();
    world_from_vehicle.translation = Eigen::Vector3d(2 * (t - 1000), 0.5, 0);
    poses.push_back({t, world_from_vehicle * calibration.vehicle_from_camera, 0});
  }
  testing::TemporaryDirectory dir;
  WriteTrajectory(dir / "groundtruth.txt", poses);
  return ReadFile(dir / "groundtruth.txt");
}

TEST(RecordingTest, ReadsCameraPosesAsTruckPosesMatchedByTimestamp) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 3);  // Frames at 1000.0, 1000.1, 1000.2 s.
  const Calibration calibration = TruckCalibration();
  SaveCalibration(calibration, dir / "calibration.json");
  testing::WriteTextFile(dir / "groundtruth.txt", TruckTrajectory(calibration, 999.95, 1000.25));
  const Recording recording = Recording::Open(dir.path());
  ASSERT_TRUE(recording.has_poses()) << recording.pose_note();
  EXPECT_EQ(recording.pose_note(), "");
  const RigidTransform* pose = recording.world_from_vehicle(1);
  ASSERT_NE(pose, nullptr);
  EXPECT_NEAR(pose->translation.x(), 0.2, 1e-5);
  EXPECT_NEAR(pose->translation.y(), 0.5, 1e-5);
  EXPECT_NEAR(pose->translation.z(), 0.0, 1e-5);
  EXPECT_NEAR(std::atan2(pose->rotation(1, 0), pose->rotation(0, 0)), 0.1, 1e-6);
  EXPECT_NEAR(pose->rotation(2, 2), 1.0, 1e-9);  // Up is up.
  // The camera pose as the file has it: 1 m above the truck.
  EXPECT_NEAR(recording.world_from_camera(2)->translation.z(), 1.0, 1e-5);
}

TEST(RecordingTest, PosesThatDoNotFitTheFramesAreLeftOutWithANote) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 3);
  const Calibration calibration = TruckCalibration();
  SaveCalibration(calibration, dir / "calibration.json");
  // Poses for the first two frames only.
  testing::WriteTextFile(dir / "groundtruth.txt", TruckTrajectory(calibration, 999.95, 1000.15));
  Recording recording = Recording::Open(dir.path());
  EXPECT_FALSE(recording.has_poses());
  EXPECT_EQ(recording.world_from_vehicle(0), nullptr);
  EXPECT_EQ(recording.size(), 3u);  // The frames are all there.
  EXPECT_NE(recording.pose_note().find("groundtruth.txt: no pose within 0.02 s of frame 2 "
                                       "(rgb/2.png, t = 1000.2 s; nearest: line 23"),
            std::string::npos)
      << recording.pose_note();
  // Camera poses whose world is not floor-aligned for this calibration (its extrinsics differ
  // from the trajectory's, so the truck would lean 90 degrees in the file's world) are kept: the
  // truck's poses are given in the floor world, whose z is the floor's normal.
  SaveCalibration(SmallCalibration(), dir / "calibration.json");
  testing::WriteTextFile(dir / "groundtruth.txt", TruckTrajectory(calibration, 999.95, 1000.25));
  recording = Recording::Open(dir.path());
  ASSERT_TRUE(recording.has_poses()) << recording.pose_note();
  EXPECT_EQ(recording.pose_note(), "");
  // The floor world is anchored at frame 0, where this calibration's floor is its z = 0.
  EXPECT_NEAR(recording.world_from_vehicle(0)->rotation(2, 2), 1.0, 1e-9);
  EXPECT_NEAR(recording.world_from_vehicle(0)->translation.z(), 0.0, 1e-6);
  // A file without poses.
  testing::WriteTextFile(dir / "groundtruth.txt", "# nothing\n");
  EXPECT_EQ(Recording::Open(dir.path()).pose_note(),
            (dir / "groundtruth.txt").string() + ": no poses");
}

TEST(RecordingTest, BadTrajectoryLinesNameFileAndLine) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 2);
  struct Case {
    std::string content;
    int64_t line;
    std::string text;
  };
  const std::vector<Case> cases = {
      {"# t x y z qx qy qz qw\n1000 0 0 1 0 0 0\n",
       2,
       "\"timestamp tx ty tz qx qy qz qw\", found 7"},
      {"1000 0 0 1 0 0 0 1\n1000.1 0 0 1 0 0 0 2\n", 2, "expected a unit quaternion qx qy qz qw"},
      {"1000 0 nan 1 0 0 0 1\n", 1, "expected a translation in metres, found 'nan'"},
      {"1000 0 0 1 0 0 0 inf\n", 1, "expected a quaternion component, found 'inf'"},
      {"1000 0 0 -inf 0 0 0 1\n", 1, "expected a translation in metres, found '-inf'"},
      {"1e400 0 0 1 0 0 0 1\n", 1, "expected a timestamp in seconds, found '1e400'"},
      {"1000.1 0 0 1 0 0 0 1\n1000 0 0 1 0 0 0 1\n", 2, "increasing order"},
      // A comment only where a line starts: one after the values is a ninth field.
      {"1000 0 0 1 0 0 0 1 # note\n", 1, "found 10 fields"},
      // A very long line is one line with too many fields, not a crash or a hang.
      {"# c\n1000" + std::string(1 << 20, ' ') + "0 0 1 0 0 0 1 2\n", 2, "found 9 fields"},
      {"1000 0 0 " + std::string(1 << 20, '1') + " 0 0 0 1\n", 1, "a translation in metres"},
      // Issue 21: a pose 1e308 m away was accepted (and made 14 tracks of 5).
      {"1000 1e308 0 1 0 0 0 1\n", 1, "expected tx within +-10000 m, found 1e+308"},
      {"1000 0 0 1 0 0 0 1\n1001 0 0 -10000.5 0 0 0 1\n", 2, "expected tz within +-10000 m"},
      {"1000 0 0 1 0 0 0 0\n", 1, "expected a unit quaternion qx qy qz qw, found one of norm 0"},
  };
  for (const Case& bad : cases) {
    testing::WriteTextFile(dir / "groundtruth.txt", bad.content);
    ExpectInputError([&] { Recording::Open(dir.path()); }, "groundtruth.txt", bad.line, bad.text);
  }
  // The bound itself is a place.
  EXPECT_EQ(ParseTrajectory("1 10000 -10000 1 0 0 0 1\n", "groundtruth.txt").size(), 1u);
  // A quaternion within 1 % of unit length is normalised.
  const std::vector<RecordingPose> poses =
      ParseTrajectory("1 1 2 3 0 0 0.7071 0.7071\n", "groundtruth.txt");
  ASSERT_EQ(poses.size(), 1u);
  EXPECT_NEAR(poses[0].world_from_camera.rotation(1, 0), 1.0, 1e-9);
  EXPECT_NO_THROW(poses[0].world_from_camera.Check("test", "pose"));
}

TEST(RecordingTest, TrajectoriesAreReadWithinASizeLimit) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 2);
  // A sparse file: its size alone must refuse it, before a byte is read.
  testing::WriteTextFile(dir / "groundtruth.txt", "1000 0 0 1 0 0 0 1\n");
  fs::resize_file(dir / "groundtruth.txt", kMaxRecordingTextBytes + 1);
  ExpectInputError([&] { Recording::Open(dir.path()); },
                   "groundtruth.txt",
                   0,
                   "a file of at most " + std::to_string(kMaxRecordingTextBytes) + " bytes");
  // Long trajectories within the limit are read whole, with each line's number kept.
  std::string text = "# t x y z qx qy qz qw\n";
  const int64_t count = 1'000'000;
  for (int64_t i = 0; i < count; ++i) text += std::to_string(i) + " 0 0 1 0 0 0 1\n";
  const std::vector<RecordingPose> poses = ParseTrajectory(text, "groundtruth.txt");
  ASSERT_EQ(poses.size(), static_cast<size_t>(count));
  EXPECT_EQ(poses.back().line, count + 1);
  EXPECT_EQ(poses.back().timestamp_s, static_cast<double>(count - 1));
  // Huge but finite timestamps are kept as they are.
  const std::vector<RecordingPose> late =
      ParseTrajectory("1e300 0 0 1 0 0 0 1\n1.7e308 0 0 1 0 0 0 1\n", "groundtruth.txt");
  ASSERT_EQ(late.size(), 2u);
  EXPECT_EQ(late[1].timestamp_s, 1.7e308);
}

TEST(RecordingTest, LabelsCarryObjectIds) {
  testing::TemporaryDirectory dir;
  WriteRecording(dir.path(), 2);
  testing::WriteTextFile(dir / "labels.json", R"({"frames": [
      {"rgb": "rgb/0.png", "objects": [{"class": "human", "box_rgb": [1, 2, 3, 4], "object": 7},
                                       {"class": "pallet", "box_rgb": [9, 2, 3, 4], "object": 0}]},
      {"rgb": "rgb/1.png", "objects": [{"class": "human", "box_rgb": [2, 2, 3, 4], "object": 7}]}]})");
  Recording recording = Recording::Open(dir.path());
  EXPECT_TRUE(recording.labels_have_object_ids());
  EXPECT_EQ(recording.labels(0)[0].object, 7);
  EXPECT_EQ(recording.labels(0)[1].object, 0);
  // They round-trip through LabelsToJson.
  testing::WriteTextFile(
      dir / "labels.json",
      LabelsToJson(recording.frames(), {recording.labels(0), recording.labels(1)}).dump());
  EXPECT_EQ(Recording::Open(dir.path()).labels(1)[0].object, 7);

  // Without ids the labels are still read; only the count says so.
  testing::WriteTextFile(dir / "labels.json", R"({"frames": [
      {"rgb": "rgb/0.png", "objects": [{"class": "human", "box_rgb": [1, 2, 3, 4]},
                                       {"class": "pallet", "box_rgb": [9, 2, 3, 4], "object": 1}]}]})");
  recording = Recording::Open(dir.path());
  EXPECT_FALSE(recording.labels_have_object_ids());
  EXPECT_EQ(recording.labels_without_object_id(), 1u);
  EXPECT_FALSE(recording.labels(0)[0].object.has_value());
  // The largest id fits.
  testing::WriteTextFile(dir / "labels.json", R"({"frames": [{"rgb": "rgb/0.png", "objects": [
      {"class": "human", "box_rgb": [1, 2, 3, 4], "object": 9223372036854775807}]}]})");
  EXPECT_EQ(Recording::Open(dir.path()).labels(0)[0].object, INT64_MAX);

  const std::vector<std::pair<std::string, std::string>> bad = {
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [
          {"class": "human", "box_rgb": [1, 2, 3, 4], "object": -1}]}]})",
       "frames[0].objects[0].object: expected an object id (an integer >= 0)"},
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [
          {"class": "human", "box_rgb": [1, 2, 3, 4], "object": 1.5}]}]})",
       "frames[0].objects[0].object"},
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [
          {"class": "human", "box_rgb": [1, 2, 3, 4], "object": 9223372036854775808}]}]})",
       "frames[0].objects[0].object: expected an object id that fits 64 bits"},
      // Beyond uint64 the JSON parser gives a double: not an integer.
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [
          {"class": "human", "box_rgb": [1, 2, 3, 4], "object": 18446744073709551616}]}]})",
       "frames[0].objects[0].object: expected an object id (an integer >= 0)"},
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [
          {"class": "human", "box_rgb": [1, 2, 3, 4], "object": -9223372036854775808}]}]})",
       "frames[0].objects[0].object: expected an object id (an integer >= 0)"},
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [
          {"class": "human", "box_rgb": [1, 2, 3, 4], "object": "7"}]}]})",
       "frames[0].objects[0].object: expected an object id (an integer >= 0)"},
      {R"({"frames": [{"rgb": "rgb/0.png", "objects": [
          {"class": "human", "box_rgb": [1, 2, 3, 4], "object": 3},
          {"class": "pallet", "box_rgb": [5, 2, 3, 4], "object": 3}]}]})",
       "frames[0].objects[1].object: expected each object id once per frame, found object 3 "
       "again"},
  };
  for (const auto& [content, text] : bad) {
    testing::WriteTextFile(dir / "labels.json", content);
    ExpectInputError([&] { Recording::Open(dir.path()); }, "labels.json", 0, text);
  }
}

TEST(RecordingTest, SaveCalibrationWritesACheckedFile) {
  testing::TemporaryDirectory dir;
  Calibration calibration = SmallCalibration();
  SaveCalibration(calibration, dir / "calibration.json");
  EXPECT_EQ(LoadCalibration(dir / "calibration.json").depth.width, 64);
  calibration.depth.fx = -1;
  EXPECT_THROW(SaveCalibration(calibration, dir / "calibration.json"), InputError);
  EXPECT_EQ(LoadCalibration(dir / "calibration.json").depth.fx, 50);  // Unchanged.
}

}  // namespace
}  // namespace woc
