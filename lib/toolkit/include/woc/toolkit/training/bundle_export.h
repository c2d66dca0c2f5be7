// Writing trained models and vehicle bundles (model_bundle.h describes the format).
//
// A trained model (`woc train ... --out models/trained/NAME`) and a bundle (`woc export`) are
// the same format: manifest.json + weights.bin. The trained model also holds
// training_summary.json (the full TrainingSummary); its manifest's "training" record names the
// feature cache (path and SHA-256) and summarises the training; its feature.engine says which
// inference engine computed the cache's features (the cache's "engine" attribute). `woc export`
// loads and verifies a trained model, optionally replaces its size table, writes the bundle and
// verifies the copy.
//
// woc reproduce composes: TrainModelFromCache -> EvaluateModelOnCache (evaluation.h) ->
// WriteEvaluationReport (report.h).
#pragma once

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "woc/runtime/classification/model_bundle.h"
#include "woc/toolkit/support/progress.h"
#include "woc/toolkit/training/svm_training.h"

namespace woc {

constexpr const char* kTrainingSummaryFileName = "training_summary.json";

// The data a model was trained on.
struct DataSource {
  std::string path;    // The feature cache.
  std::string sha256;  // Its SHA-256.
  // The engine(s) that computed its features (FeatureCacheInfo::engine); nullopt = unknown.
  // The initialiser lets callers that know no engine leave it out of a {path, sha256} list.
  std::optional<std::string> engine = std::nullopt;
  // The int8 calibration of its features (FeatureSet::int8); nullopt for FP32 features.
  std::optional<Int8Calibration> int8 = std::nullopt;
};

// The manifest's "training" record: data (path, SHA-256, split, rows per class), the chosen C
// and CV accuracy per C, the options, and the woc build that trained.
nlohmann::json TrainingRecord(const TrainingSummary& summary, const DataSource& data);

// A bundle of a freshly trained classifier with the given features and size table; its
// feature_engine is data.engine.
ModelBundle MakeTrainedModel(const TrainedClassifier& trained, const FeatureIdentity& feature,
                             const DataSource& data, SizeTable size_table = SizeTable::PaperTable());

// Writes a bundle folder atomically: the files go into a temporary folder beside `folder`, are
// synced, and the temporary folder is renamed into place (swapped with an existing bundle, which
// is then removed), so readers see the old or the new bundle, never a mix. `extra_files` (name ->
// content) are written alongside. Throws InputError when the bundle does not serialise, IoError
// when `folder` exists but is not a bundle (no manifest.json: it is never replaced) or a file
// cannot be written.
void WriteModelBundle(const ModelBundle& bundle, const std::filesystem::path& folder,
                      const std::map<std::string, std::string>& extra_files = {});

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
// table and training_summary.json. Fails as those do, and with InputError before training when
// a class name or the feature identity is not valid UTF-8 (manifest.json must hold it exactly).
// Paths in the JSON files are written as Utf8ForJson (woc/runtime/base/json_input.h) gives them.
// `recipe` picks one recipe of a cache that holds several (recipe_set.h); "" for a cache of one.
TrainModelSummary TrainModelFromCache(const std::filesystem::path& cache,
                                      const std::filesystem::path& out,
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
                                              const std::filesystem::path& out,
                                              const TrainingOptions& options,
                                              ProgressReporter* progress = nullptr,
                                              const CancellationToken* cancel = nullptr);

struct ExportOptions {
  std::string size_table;  // JSON size table (SizeTable::ToJson form) to use; "" keeps the model's.

  // Throws UsageError when size_table names no readable file.
  void Check() const;
};

// What a verified bundle holds.
struct BundleDescription {
  std::filesystem::path folder;
  std::vector<std::string> classes;
  FeatureIdentity feature;
  std::optional<std::string> feature_engine;  // ModelBundle::feature_engine; nullopt = unknown.
  std::optional<Int8Calibration> feature_int8;  // ModelBundle::feature_int8; nullopt = FP32.
  std::string scheme;
  std::string normalization;
  bool probability = false;
  std::string weights_sha256;
  std::string created_by;                          // "version (commit)".
  std::vector<std::string> classes_without_size;   // Classes the size table has no range for.
  nlohmann::json size_table;
  nlohmann::json training;

  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

BundleDescription DescribeModelBundle(const ModelBundle& bundle, const std::filesystem::path& folder);

// Loads and verifies the model at `model`, writes it to `out` (WriteModelBundle) with the size
// table of options.size_table if given, and loads the copy back to verify it. Returns the copy's
// description. Fails as LoadModelBundle, LoadSizeTable and WriteModelBundle do.
BundleDescription ExportModelBundle(const std::filesystem::path& model,
                                    const std::filesystem::path& out, const ExportOptions& options);

// Loads and verifies a bundle (LoadModelBundle) and describes it.
BundleDescription CheckModelBundle(const std::filesystem::path& bundle);

}  // namespace woc
