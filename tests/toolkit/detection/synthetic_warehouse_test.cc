#include "woc/toolkit/detection/synthetic_warehouse.h"

#include <gtest/gtest.h>
#include <map>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

TEST(SyntheticWarehouseTest, WritesALoadableLabelledRecordingDeterministically) {
  testing::TemporaryDirectory dir;
  SynthOptions options;
  options.frames = 4;
  options.seed = 9;
  const SynthSummary first = WriteSyntheticWarehouse(dir / "a", options);
  const SynthSummary second = WriteSyntheticWarehouse(dir / "b", options);
  EXPECT_EQ(first.frames, 4);
  EXPECT_EQ(first.labels, second.labels);
  for (const char* file : {"recording/labels.json",
                           "recording/depth/00003.png",
                           "recording/rgb/00002.png",
                           "recording/calibration.json"}) {
    EXPECT_EQ(ReadFile(dir / "a" / file), ReadFile(dir / "b" / file)) << file;
  }
  options.seed = 10;
  WriteSyntheticWarehouse(dir / "c", options);
  EXPECT_NE(ReadFile(dir / "a" / "recording/labels.json"),
            ReadFile(dir / "c" / "recording/labels.json"));

  const Recording recording = Recording::Open(dir / "a" / "recording");
  ASSERT_EQ(recording.size(), 4u);
  ASSERT_TRUE(recording.has_labels());
  EXPECT_TRUE(recording.labels(0).empty());  // The teach-in frames.
  EXPECT_TRUE(recording.labels(1).empty());
  size_t labels = recording.labels(2).size() + recording.labels(3).size();
  size_t counted = 0;
  for (const auto& [name, count] : first.labels) counted += count;
  EXPECT_EQ(labels, counted);
  EXPECT_GE(labels, 2u);
  for (size_t i = 2; i < 4; ++i) {
    for (const LabelledObject& label : recording.labels(i)) {
      ASSERT_TRUE(label.box_vehicle.has_value());
      ASSERT_TRUE(label.box_rgb.has_value());
      EXPECT_GE(label.box_vehicle->min.z(), 0);
      EXPECT_GT(label.box_rgb->area(), 0);
    }
  }
  // Depth has readings lost at edges and on dark surfaces, and none beyond 16-bit range.
  const cv::Mat depth = recording.ReadDepth(2);
  EXPECT_GT(cv::countNonZero(depth == 0), 100);
  size_t crops = 0;
  for (const auto& [name, count] : first.crops) {
    crops += count;
    EXPECT_TRUE(std::filesystem::is_directory(dir / "a" / "crops" / name));
  }
  EXPECT_EQ(crops, counted);
}

TEST(SyntheticWarehouseTest, MotionIsOneDriveWithPosesAndObjectIds) {
  testing::TemporaryDirectory dir;
  SynthOptions options;
  options.motion = true;
  options.frames = 24;
  options.frame_rate_hz = 10;
  options.seed = 2;
  options.crops = false;
  const SynthSummary first = WriteSyntheticWarehouse(dir / "a", options);
  WriteSyntheticWarehouse(dir / "b", options);
  for (const char* file :
       {"recording/labels.json", "recording/groundtruth.txt", "recording/depth/00020.png"}) {
    EXPECT_EQ(ReadFile(dir / "a" / file), ReadFile(dir / "b" / file)) << file;
  }
  EXPECT_TRUE(first.motion);
  EXPECT_GE(first.truck_speed_mps, 1.0);
  EXPECT_LE(first.truck_speed_mps, 2.0);
  EXPECT_NE(first.BriefReport().find("drive at"), std::string::npos);

  const Recording recording = Recording::Open(dir / "a" / "recording");
  ASSERT_TRUE(recording.has_poses()) << recording.pose_note();
  ASSERT_TRUE(recording.labels_have_object_ids());
  // The truck stands through the two teach-in frames, then drives at the summary's speed; the
  // timestamps say when.
  for (size_t i = 0; i < recording.size(); ++i) {
    const double drive_s = i < 2 ? 0 : (static_cast<double>(i) - 2) / 10;
    EXPECT_NEAR(recording.frames()[i].rgb_timestamp_s, 1 + static_cast<double>(i) / 10, 1e-6);
    EXPECT_NEAR(
        recording.world_from_vehicle(i)->translation.x(), first.truck_speed_mps * drive_s, 1e-5);
  }
  // Seen from the world, a pallet stands still and nothing moves faster than 2 m/s: the poses
  // and the labels' vehicle-frame boxes agree, and each id is one object throughout.
  std::map<int64_t, std::pair<size_t, Eigen::Vector3d>> last_seen;
  size_t labels = 0;
  for (size_t i = 0; i < recording.size(); ++i) {
    for (const LabelledObject& label : recording.labels(i)) {
      ++labels;
      const Eigen::Vector3d center = *recording.world_from_vehicle(i) * label.box_vehicle->Center();
      const auto previous = last_seen.find(*label.object);
      if (previous != last_seen.end()) {
        const double seconds = static_cast<double>(i - previous->second.first) / 10;
        const double moved = (center - previous->second.second).head<2>().norm();
        if (label.class_name == "pallet") {
          EXPECT_LT(moved, 1e-4) << "pallet " << *label.object << " frame " << i;
        }
        EXPECT_LE(moved, 2.0 * seconds + 0.3) << "object " << *label.object << " frame " << i;
      }
      last_seen[*label.object] = {i, center};
    }
  }
  EXPECT_GE(last_seen.size(), 3u);
  EXPECT_GE(labels, 20u);

  // Without motion nothing of it is written.
  options.motion = false;
  WriteSyntheticWarehouse(dir / "c", options);
  EXPECT_FALSE(std::filesystem::exists(dir / "c" / "recording" / "groundtruth.txt"));
  EXPECT_EQ(ReadFile(dir / "c" / "recording" / "labels.json").find("\"object\""),
            std::string::npos);
  EXPECT_EQ(ReadFile(dir / "c" / "summary.json").find("motion"), std::string::npos);
}

TEST(SyntheticWarehouseTest, RefusesBadOptions) {
  SynthOptions options;
  options.frames = 0;
  try {
    options.Check();
    ADD_FAILURE();
  } catch (const InputError& error) {
    EXPECT_EQ(error.context().record, "frames");
  }
  options.frames = kMaxSynthFrames + 1;
  const std::string too_many = testing::ErrorMessage([&] { options.Check(); });
  EXPECT_NE(too_many.find("expected 1 to 100000"), std::string::npos) << too_many;
  options = {};
  options.min_distance_m = 6;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.edge_dropout = 1.5;
  EXPECT_THROW(options.Check(), InputError);
  options = {};
  options.min_speed_mps = 2.5;  // Above max_speed_mps.
  const std::string speeds = testing::ErrorMessage([&] { options.Check(); });
  EXPECT_NE(speeds.find("max_speed_mps"), std::string::npos) << speeds;
  options = {};
  options.frame_rate_hz = 0;
  EXPECT_THROW(options.Check(), InputError);
}

// The output-folder rule (output_folder.h): a rerun cleans only its own stale files; a folder
// of the user's is refused before a frame is rendered, and --force leaves its files alone.
TEST(SyntheticWarehouseTest, KeepsToItsOwnFilesInTheOutputFolder) {
  namespace fs = std::filesystem;
  testing::TemporaryDirectory dir;
  SynthOptions options;
  options.frames = 3;
  WriteSyntheticWarehouse(dir / "out", options);
  testing::WriteTextFile(dir / "out" / "recording" / "notes.txt", "mine");
  options.frames = 2;
  WriteSyntheticWarehouse(dir / "out", options);
  EXPECT_FALSE(fs::exists(dir / "out" / "recording" / "rgb" / "00002.png"));
  EXPECT_TRUE(fs::exists(dir / "out" / "recording" / "rgb" / "00001.png"));
  EXPECT_EQ(ReadFile(dir / "out" / "recording" / "notes.txt"), "mine");

  testing::WriteTextFile(dir / "home" / "thesis.tex", "precious");
  EXPECT_THROW(WriteSyntheticWarehouse(dir / "home", options), UsageError);
  EXPECT_FALSE(fs::exists(dir / "home" / "recording"));
  options.force = true;
  WriteSyntheticWarehouse(dir / "home", options);
  EXPECT_EQ(ReadFile(dir / "home" / "thesis.tex"), "precious");
  // Even with force, a file of the user's where synth writes one is refused up front.
  testing::WriteTextFile(dir / "other" / "summary.json", "the user's");
  EXPECT_THROW(WriteSyntheticWarehouse(dir / "other", options), UsageError);
  EXPECT_EQ(ReadFile(dir / "other" / "summary.json"), "the user's");
  EXPECT_FALSE(fs::exists(dir / "other" / "recording"));
}

}  // namespace
}  // namespace woc
