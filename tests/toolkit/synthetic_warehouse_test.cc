#include "woc/toolkit/synthetic_warehouse.h"

#include <gtest/gtest.h>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/error.h"
#include "woc/toolkit/atomic_file.h"
#include "woc/toolkit/recording.h"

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
}

}  // namespace
}  // namespace woc
