// Evaluating a classifier on labelled features: the confusion matrix (rows = truth, columns =
// prediction), per-class accuracy exactly as the paper's "Acc" column (correct / row total),
// precision, recall, F1, overall and balanced accuracy, each accuracy with a percentile
// bootstrap confidence interval (rows resampled with replacement, seeded).
//
// woc eval and woc reproduce compose: LoadModelBundle + LoadFeatureCache -> EvaluateModel ->
// WriteEvaluationReport (report.h); EvaluateModelOnCache does all but the writing.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "woc/runtime/classification/model_bundle.h"
#include "woc/toolkit/features/feature_set.h"

namespace woc {

struct EvaluationOptions {
  std::string split = "test";     // Rows of this split are evaluated.
  int bootstrap_resamples = 1000;  // Resamples for the confidence intervals; 0 = none.
  double confidence = 0.95;        // Level of the intervals.
  uint64_t seed = 1;               // Seed of the resampling.

  // Throws UsageError: empty split, resamples < 0 or > 1e6, confidence outside (0, 1).
  void Check() const;
  nlohmann::json ToJson() const;
};

// A percentile bootstrap interval; both ends are NaN when it could not be computed (no
// resamples, or the class never occurred in a resample).
struct ConfidenceInterval {
  double low = 0;
  double high = 0;
};

struct ClassMetrics {
  std::string class_name;
  int64_t support = 0;    // Rows whose truth is this class (the row total).
  int64_t predicted = 0;  // Rows predicted as this class (the column total).
  int64_t correct = 0;
  double accuracy = 0;    // The paper's Acc: correct / support (= recall); 0 without support.
  double precision = 0;   // correct / predicted; 0 when never predicted.
  double recall = 0;      // correct / support.
  double f1 = 0;          // Harmonic mean of precision and recall; 0 when both are 0.
  ConfidenceInterval accuracy_interval;
};

struct EvaluationResult {
  EvaluationOptions options;
  std::vector<std::string> class_names;
  // K rows (truth) x K+1 columns (prediction; the last counts "unknown", i.e. no class fit).
  std::vector<std::vector<int64_t>> confusion;
  std::vector<ClassMetrics> classes;
  int64_t rows = 0;
  int64_t unknown = 0;             // Rows predicted as unknown.
  double accuracy = 0;             // Correct / rows.
  ConfidenceInterval accuracy_interval;
  double balanced_accuracy = 0;    // Mean per-class accuracy over classes with support.
  ConfidenceInterval balanced_accuracy_interval;

  // The confusion matrix as an aligned text table with per-class accuracy and the totals.
  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// Metrics of predictions against the truth. `truth[i]` indexes class_names; `predicted[i]` too,
// or is -1 for unknown. Throws InputError for different lengths or an index out of range.
EvaluationResult EvaluatePredictions(const std::vector<std::string>& class_names,
                                     const std::vector<int>& truth,
                                     const std::vector<int>& predicted,
                                     const EvaluationOptions& options = {});

// One evaluated row.
struct RowPrediction {
  std::string id;
  int truth = -1;       // Model class index.
  int predicted = -1;   // Model class index, -1 for unknown.
  std::vector<double> scores;  // Per model class: probabilities when the model has them, votes
                               // (one-vs-one) or decision values (one-vs-rest) otherwise.
};

// Where evaluated data came from and what evaluated it, for every file of a report.
struct EvaluationProvenance {
  std::string data_path;       // The feature cache.
  std::string data_sha256;     // Its SHA-256.
  std::string split;           // The split evaluated.
  std::string model_path;      // The trained model or bundle folder.
  std::string model_sha256;    // SHA-256 of its weights file.
  std::string model_commit;    // woc commit that wrote the model.
  std::string feature;         // ToString(FeatureIdentity).
  std::string woc_version;     // This run's woc.
  std::string woc_commit;
};

struct ModelEvaluation {
  EvaluationResult result;
  std::vector<RowPrediction> rows;
  EvaluationProvenance provenance;
};

// Classifies the rows of `set` in options.split with the bundle's classifier (no size prior:
// a cache holds no object sizes) and evaluates them. Rows are matched to the model's classes by
// name. `source` names the data in errors. Throws UsageError for bad options; InputError naming
// the source when the set's feature identity differs from the bundle's (each differing field),
// a class of the set is unknown to the model, the set is inconsistent, or the split has no rows
// (listing the splits present). Provenance gets the model's side filled; the caller adds the
// data's path and SHA-256.
ModelEvaluation EvaluateModel(const ModelBundle& bundle, const FeatureSet& set,
                              const EvaluationOptions& options, const std::string& source);

// LoadModelBundle(model) + LoadFeatureCache(cache) + EvaluateModel, with the provenance filled
// (cache SHA-256 included). From a cache of several recipes (recipe_set.h) the model's recipe is
// taken.
ModelEvaluation EvaluateModelOnCache(const std::filesystem::path& model,
                                     const std::filesystem::path& cache,
                                     const EvaluationOptions& options);

// McNemar's test of two classifiers on the same rows: only the rows where exactly one of them is
// right carry information about which is better.
struct PairedComparison {
  int64_t rows = 0;           // Rows both evaluations have (matched by row id).
  int64_t only_first = 0;     // Right by the first, wrong by the second (b).
  int64_t only_second = 0;    // Wrong by the first, right by the second (c).
  // Two-sided exact p-value: twice the binomial(b + c, 1/2) tail at min(b, c), at most 1; 1 when
  // b + c = 0 (no evidence either way). Exact rather than the chi-square approximation because
  // b + c is often small here (a few dozen discordant crops).
  double p_value = 1;

  nlohmann::json ToJson() const;
};

// Pairs the rows of two evaluations by id (an id in one only is skipped) and counts where they
// disagree on being right. Throws InputError when no id is shared or the two have different
// class lists (then "right" would mean different things).
PairedComparison CompareEvaluations(const ModelEvaluation& first, const ModelEvaluation& second);

// The two-sided exact McNemar p-value for b and c discordant rows (see PairedComparison).
double McNemarExactPValue(int64_t only_first, int64_t only_second);

}  // namespace woc
