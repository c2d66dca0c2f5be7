// `woc demo`: the whole system end to end on data it makes itself, offline, in a few minutes.
//
//   synthetic warehouse (woc synth), three seeds: training crops, test crops, and a labelled
//   validation recording -> dataset out_dir/dataset/{train,test}/<class>/ -> RunReproduction
//   (features, training, Table 2, detection with the trained model, Table 3, Table 4)
//
// Features: the first of caffenet and tiny-darknet whose model files are found in the search
// path, else HOG (which needs no weights); `feature_model` picks one explicitly. The tables
// stand beside the paper's figures for their layout only: synthetic crops are not the paper's
// data, and the README of the reports says so.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/features/model_description.h"
#include "woc/toolkit/detection/synthetic_warehouse.h"
#include "woc/toolkit/experiments/reproduction.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

struct DemoOptions {
  std::filesystem::path out_dir = "woc-demo";  // Everything goes here.
  bool force = false;  // Write beside files woc did not write in out_dir (kept).
  std::string
      feature_model;  // "" = caffenet, then tiny-darknet if their files are there, else hog.
  std::vector<std::filesystem::path> model_search_path;  // Where model descriptions are.
  // Inference engine of the CNN (ReproductionOptions::engine); unset = the description's.
  std::optional<InferenceEngine> engine;
  int train_frames = 120;      // Synthetic frames whose object crops are the training split.
  int test_frames = 60;        // ... the test split.
  int validation_frames = 40;  // Frames of the labelled validation recording.
  uint64_t seed = 1;           // Seeds seed, seed + 1, seed + 2 for the three parts.
  int threads = 0;             // 0 = all cores.

  // Throws UsageError naming the option for frame counts below 4 or negative threads.
  void Check() const;
};

struct DemoSummary {
  std::filesystem::path out_dir;
  std::string feature_model;  // The features used.
  std::string model_choice;   // Why: found, asked for, or what was missing.
  SynthSummary train;
  SynthSummary test;
  SynthSummary validation;
  ReproductionSummary reproduction;
  double seconds = 0;

  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// The feature model the demo uses: `requested` when not empty, else the first of caffenet and
// tiny-darknet that loads from the search path on `engine` (unset = the description's), else
// "hog". `why` says what was found or missing.
std::string ChooseDemoFeatureModel(const std::string& requested,
                                   const std::vector<std::filesystem::path>& model_search_path,
                                   std::optional<InferenceEngine> engine,
                                   std::string* why);

// Runs the demo (see the top of this file) and writes out_dir/demo.json. Cross-validation uses
// fewer folds when a class has fewer than 5 training crops. Throws UsageError when a class has
// fewer than 2 (too few training frames); otherwise fails as WriteSyntheticWarehouse and
// RunReproduction do.
DemoSummary RunDemo(const DemoOptions& options,
                    ProgressReporter* progress = nullptr,
                    const CancellationToken* cancel = nullptr);

}  // namespace woc
