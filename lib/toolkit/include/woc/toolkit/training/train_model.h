// Training a model from feature caches: `woc train` and the training step of `woc reproduce`.
//
// woc reproduce composes: TrainModelFromCache -> EvaluateModelOnCache (evaluation.h) ->
// WriteEvaluationReport (report.h). The folder written is a trained model (bundle_export.h).
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "woc/toolkit/support/progress.h"
#include "woc/toolkit/training/bundle_export.h"
#include "woc/toolkit/training/svm_training.h"

namespace woc {

// Where TrainModelFromCache writes the model: a folder, and whether it may go beside files woc
// did not write there (they are kept).
struct ModelOutput {
  ModelOutput(std::filesystem::path folder, bool force = false)  // NOLINT: a path converts.
      : folder(std::move(folder)), force(force) {}
  std::filesystem::path folder;
  bool force = false;
};

// One cache considered by TrainModelSelectingFeatures.
struct FeatureCandidate {
  std::filesystem::path cache;
  FeatureIdentity identity;
  CrossValidationPoint cross_validation;  // At the C this cache's cross-validation chose.
};

struct TrainModelSummary {
  std::filesystem::path cache;
  std::string cache_sha256;
  std::filesystem::path model;
  TrainingSummary training;
  // The caches TrainModelSelectingFeatures compared, in the order given, and which one won;
  // empty after TrainModelFromCache.
  std::vector<FeatureCandidate> candidates;
  size_t chosen_candidate = 0;

  // The candidates' cross-validated figures, the chosen one marked; "" without candidates.
  std::string SelectionReport() const;
  nlohmann::json ToJson() const;
};

// LoadFeatureCache(cache) -> TrainLinearSvm -> WriteModelBundle(out) with the paper's size
// table and training_summary.json. The model folder is checked first, before the cache is read
// (output_folder.h: a folder of `woc train`, or out.force; never the cache's folder): UsageError
// otherwise. Fails as those do, and with InputError before training when
// a class name or the feature identity is not valid UTF-8 (manifest.json must hold it exactly).
// Paths in the JSON files are written as Utf8ForJson (woc/runtime/base/json_input.h) gives them.
// `recipe` picks one recipe of a cache that holds several (recipe_set.h); "" for a cache of one.
TrainModelSummary TrainModelFromCache(const std::filesystem::path& cache,
                                      const ModelOutput& out,
                                      const TrainingOptions& options,
                                      ProgressReporter* progress = nullptr,
                                      const CancellationToken* cancel = nullptr,
                                      const std::string& recipe = "");

// Chooses the features by cross-validation on the training split alone, then trains on them.
// The candidates are every cache given (the same images with other features, e.g. one per
// recipe) and every recipe of a cache that holds several (recipe_set.h). Each is cross-validated
// with `options` (the same folds, since they depend only on the rows, groups and seed); the one
// whose chosen C has the best balanced accuracy wins (ties: the earlier), and its model is
// written to `out` as TrainModelFromCache does. The test split is never read. Throws UsageError
// for fewer than two candidates or folds below 2, InputError when the candidates hold different
// training images (ids), and as TrainModelFromCache for each.
TrainModelSummary TrainModelSelectingFeatures(const std::vector<std::filesystem::path>& caches,
                                              const ModelOutput& out,
                                              const TrainingOptions& options,
                                              ProgressReporter* progress = nullptr,
                                              const CancellationToken* cancel = nullptr);

}  // namespace woc
