// What makes a run "partial" (exit status 3), one rule per summary, in one place each.
#include <gtest/gtest.h>

#include "woc/toolkit/dataset/dataset_build.h"
#include "woc/toolkit/detection/detection_run.h"
#include "woc/toolkit/experiments/reproduction.h"
#include "woc/toolkit/features/feature_extraction.h"
#include "woc/toolkit/features/model_fetch.h"

namespace woc {
namespace {

TEST(SummaryPartialTest, AFailedItemMakesARunPartial) {
  DatasetBuildSummary build;
  EXPECT_FALSE(build.partial());
  build.failures.emplace_back();
  EXPECT_TRUE(build.partial());

  DetectionSummary detection;
  EXPECT_FALSE(detection.partial());
  detection.failed_frames = 1;
  EXPECT_TRUE(detection.partial());

  FeatureExtractionSummary features;
  EXPECT_FALSE(features.partial());
  features.failures.emplace_back();
  EXPECT_TRUE(features.partial());

  ModelFetchSummary fetch;
  EXPECT_FALSE(fetch.partial());
  fetch.failed = 2;
  EXPECT_TRUE(fetch.partial());
}

TEST(SummaryPartialTest, AReproductionIsPartialWithoutItsAskedForTableThree) {
  ReproductionSummary summary;
  EXPECT_FALSE(summary.partial());
  summary.main.failed_images = 3;
  EXPECT_TRUE(summary.partial());
  summary.main.failed_images = 0;
  summary.options.validation_recording = "recordings/aisle3";
  EXPECT_TRUE(summary.partial()) << "a recording was given and no Table 3 came of it";
  summary.validation.emplace();
  EXPECT_FALSE(summary.partial());
}

}  // namespace
}  // namespace woc
