// The pieces of `woc demo` (woc/toolkit/experiments/demo.h) called directly: option checks, the choice of
// features, and a small run whose dataset and demo.json agree with its summary. The binary's
// test (tests/apps/demo_reproduce_command_test) compares the demo's tables with the steps run by
// hand.
#include "woc/toolkit/experiments/demo.h"

#include <filesystem>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <string>

#include "error_message.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

size_t CountFiles(const fs::path& folder) {
  size_t count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(folder)) {
    if (entry.is_regular_file()) ++count;
  }
  return count;
}

size_t TotalCrops(const SynthSummary& summary) {
  size_t total = 0;
  for (const auto& [class_name, crops] : summary.crops) total += crops;
  return total;
}

TEST(DemoTest, CheckNamesTheBadOption) {
  const auto refusal = [](auto change) { return testing::CheckRefusal(DemoOptions(), change); };
  EXPECT_EQ(refusal([](DemoOptions&) {}), "(accepted)");
  EXPECT_EQ(refusal([](DemoOptions& o) { o.out_dir.clear(); }),
            "expected an output folder, found none");
  EXPECT_EQ(refusal([](DemoOptions& o) { o.train_frames = 3; }),
            "train_frames: expected at least 4 frames, found 3");
  EXPECT_EQ(refusal([](DemoOptions& o) { o.test_frames = 0; }),
            "test_frames: expected at least 4 frames, found 0");
  EXPECT_EQ(refusal([](DemoOptions& o) { o.validation_frames = -1; }),
            "validation_frames: expected at least 4 frames, found -1");
  EXPECT_EQ(refusal([](DemoOptions& o) { o.threads = -1; }), "expected threads >= 0, found -1");
}

// RunDemo checks its options before it renders or writes anything.
TEST(DemoTest, RunRefusesBadOptionsBeforeWriting) {
  testing::TemporaryDirectory dir;
  DemoOptions options;
  options.out_dir = dir / "demo";
  options.train_frames = 2;
  EXPECT_EQ(testing::ErrorMessage([&] { RunDemo(options); }),
            "train_frames: expected at least 4 frames, found 2");
  EXPECT_FALSE(fs::exists(options.out_dir));
}

TEST(DemoTest, ChoosesTheAskedForModelThenACnnThenHog) {
  testing::TemporaryDirectory dir;
  fs::create_directories(dir / "empty");
  std::string why;
  EXPECT_EQ(ChooseDemoFeatureModel("hog", {dir / "empty"}, std::nullopt, &why), "hog");
  EXPECT_EQ(why, "asked for");

  EXPECT_EQ(ChooseDemoFeatureModel("", {dir / "empty"}, std::nullopt, &why), "hog");
  EXPECT_EQ(why, "no CNN weights found for caffenet or tiny-darknet: see 'woc model check NAME'");

  // caffenet is still missing, so the next CNN in line is taken.
  testing::WriteTinyModel(dir / "models", testing::TinyNetwork::Random(3), "tiny-darknet");
  EXPECT_EQ(ChooseDemoFeatureModel("", {dir / "models"}, std::nullopt, &why), "tiny-darknet");
  EXPECT_EQ(why, "its model files were found");
}

// A small run with HOG: the dataset holds exactly the crops the summary counts, demo.json is the
// summary, and the reproduction ran on that dataset and the validation recording.
TEST(DemoTest, SmallRunWritesWhatItsSummarySays) {
  testing::TemporaryDirectory dir;
  DemoOptions options;
  options.out_dir = dir / "demo";
  options.feature_model = "hog";
  options.train_frames = 30;
  options.test_frames = 12;
  options.validation_frames = 10;
  options.threads = 2;
  const DemoSummary summary = RunDemo(options);
  EXPECT_EQ(summary.feature_model, "hog");
  EXPECT_EQ(summary.model_choice, "asked for");
  EXPECT_EQ(summary.train.frames, 30);
  EXPECT_EQ(summary.test.frames, 12);
  EXPECT_EQ(summary.validation.frames, 10);
  for (const char* class_name : {"forklift", "pallet", "human"}) {
    EXPECT_GE(summary.train.crops.count(class_name), 1u) << class_name;
  }
  EXPECT_EQ(CountFiles(options.out_dir / "dataset" / "train"), TotalCrops(summary.train));
  EXPECT_EQ(CountFiles(options.out_dir / "dataset" / "test"), TotalCrops(summary.test));
  EXPECT_TRUE(summary.reproduction.validated);
  EXPECT_EQ(summary.reproduction.options.dataset, options.out_dir / "dataset");
  EXPECT_EQ(summary.reproduction.options.validation_recording,
            options.out_dir / "synth" / "validation" / "recording");
  const nlohmann::json written = nlohmann::json::parse(ReadFile(options.out_dir / "demo.json"));
  EXPECT_EQ(written, summary.ToJson());
  const std::string report = summary.BriefReport();
  EXPECT_NE(report.find("demo: features hog (asked for)\n"), std::string::npos) << report;
  EXPECT_NE(report.find(std::to_string(TotalCrops(summary.train)) + " training crops, " +
                        std::to_string(TotalCrops(summary.test)) +
                        " test crops, a validation recording of 10 frames\n"),
            std::string::npos)
      << report;
}

}  // namespace
}  // namespace woc
