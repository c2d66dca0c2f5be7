// From a model bundle to a running pipeline in one call. The bundle decides what it was trained
// for: the size table (the pipeline's size filter and the classifier's size prior), the kind of
// its scores (what the tracker fuses), the features (network, recipe, preprocessing, int8
// ranges). The truck decides the rest: segmentation, plane check, ROIs, tracking on or off and
// its tuning, threads, and optionally the inference engine.
//
//   BundlePipelineOptions options;
//   options.pipeline.segmentation.max_range_m = 6;   // The truck's choices...
//   options.pipeline.tracking = TrackerOptions();    // ...tracking on...
//   options.classifier.threads = 2;                  // ...the extractor's threads.
//   Pipeline pipeline =
//       MakeBundlePipeline("bundle/", LoadCalibration("calibration.json"), options);
//   FrameResult result = pipeline.Process(rgb, depth, time_s, &world_from_vehicle);
//
// A pipeline wired by hand (Pipeline + SetClassifier) keeps PipelineOptions' defaults: the
// paper's size table, so the classes a bundle adds never reach its classifier, and tracking that
// takes the scores for Platt probabilities, which one-vs-rest decision values are not (the
// tracker throws) and one-vs-one vote shares are not either (they are fused as if they were).
#pragma once

#include <filesystem>
#include <memory>

#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/runtime/perception/pipeline.h"

namespace woc {

struct BundlePipelineOptions {
  // The truck's choices: segmentation, plane check, ROIs, tracking (on when set; its score_kind
  // is replaced by the bundle's) and the frame interval. Leave size_table at its default, the
  // paper's table, which the bundle's replaces; a size table of the truck's own goes to
  // classifier.size_table, so that the classifier's size prior uses it too.
  PipelineOptions pipeline;
  // Where the network's files are, threads, engine override, batch size, a size table in place
  // of the bundle's, the minimum Platt probability.
  BundleClassifierOptions classifier;
};

// Loads the bundle's classifier (BundleObstacleClassifier::Load with options.classifier) and
// returns a pipeline that runs it, wired as the second overload wires it. Fails as those two do.
Pipeline MakeBundlePipeline(const std::filesystem::path& bundle_folder,
                            Calibration calibration,
                            const BundlePipelineOptions& options = {});

// The same with a classifier already loaded, e.g. to report its engine. `pipeline`'s size_table
// becomes the classifier's and, with tracking, its score_kind the classifier's score_kind().
// Throws InputError when pipeline.size_table is neither the default (the paper's table) nor the
// classifier's, and as Pipeline's constructor does for a bad calibration or options.
Pipeline MakeBundlePipeline(std::shared_ptr<BundleObstacleClassifier> classifier,
                            Calibration calibration,
                            PipelineOptions pipeline);

}  // namespace woc
