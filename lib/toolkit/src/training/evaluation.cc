#include "woc/toolkit/training/evaluation.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <random>
#include <sstream>

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/classification/classifier.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/features/recipe_set.h"

namespace woc {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double Ratio(int64_t numerator, int64_t denominator) {
  return denominator > 0 ? static_cast<double>(numerator) / static_cast<double>(denominator) : 0.0;
}

// The point metrics of one (possibly resampled) set of rows.
struct Counts {
  std::vector<int64_t> support, correct;
  int64_t rows = 0, total_correct = 0;
};

Counts Count(const std::vector<int>& truth,
             const std::vector<int>& predicted,
             const std::vector<size_t>& sample,
             int k) {
  Counts counts;
  counts.support.assign(k, 0);
  counts.correct.assign(k, 0);
  for (const size_t i : sample) {
    ++counts.support[truth[i]];
    const bool right = truth[i] == predicted[i];
    counts.correct[truth[i]] += right;
    counts.total_correct += right;
    ++counts.rows;
  }
  return counts;
}

double BalancedAccuracy(const Counts& counts) {
  double sum = 0;
  int present = 0;
  for (size_t c = 0; c < counts.support.size(); ++c) {
    if (counts.support[c] > 0) {
      sum += Ratio(counts.correct[c], counts.support[c]);
      ++present;
    }
  }
  return present > 0 ? sum / present : 0.0;
}

// Percentile interval of a sample, using linear interpolation between order statistics.
ConfidenceInterval Percentiles(std::vector<double> values, double confidence) {
  values.erase(std::remove_if(values.begin(), values.end(), [](double v) { return std::isnan(v); }),
               values.end());
  if (values.empty()) return {kNaN, kNaN};
  std::sort(values.begin(), values.end());
  const auto quantile = [&](double q) {
    const double position = q * static_cast<double>(values.size() - 1);
    const size_t below = static_cast<size_t>(std::floor(position));
    const size_t above = std::min(below + 1, values.size() - 1);
    const double fraction = position - static_cast<double>(below);
    return values[below] * (1 - fraction) + values[above] * fraction;
  };
  const double tail = (1 - confidence) / 2;
  return {quantile(tail), quantile(1 - tail)};
}

nlohmann::json IntervalJson(const ConfidenceInterval& interval) {
  if (std::isnan(interval.low) || std::isnan(interval.high)) return nullptr;
  return {interval.low, interval.high};
}

}  // namespace

void EvaluationOptions::Check() const {
  if (split.empty()) throw UsageError(ExpectedFound("a split name (e.g. test)", "\"\""));
  if (bootstrap_resamples < 0 || bootstrap_resamples > 1000000) {
    throw UsageError(
        ExpectedFound("bootstrap_resamples in 0..1000000", std::to_string(bootstrap_resamples)));
  }
  if (!(confidence > 0 && confidence < 1)) {
    throw UsageError(ExpectedFound("confidence in (0, 1)", NumberText(confidence)));
  }
}

nlohmann::json EvaluationOptions::ToJson() const {
  return {{"split", Utf8ForJson(split)},
          {"bootstrap_resamples", bootstrap_resamples},
          {"confidence", confidence},
          {"seed", seed}};
}

EvaluationResult EvaluatePredictions(const std::vector<std::string>& class_names,
                                     const std::vector<int>& truth,
                                     const std::vector<int>& predicted,
                                     const EvaluationOptions& options) {
  options.Check();
  const int k = static_cast<int>(class_names.size());
  if (truth.size() != predicted.size()) {
    throw InputError(ExpectedFound(std::to_string(truth.size()) + " predictions (one per row)",
                                   std::to_string(predicted.size())));
  }
  for (size_t i = 0; i < truth.size(); ++i) {
    if (truth[i] < 0 || truth[i] >= k || predicted[i] < -1 || predicted[i] >= k) {
      throw InputError(ExpectedFound("class indices below " + std::to_string(k),
                                     "truth " + std::to_string(truth[i]) + ", prediction " +
                                         std::to_string(predicted[i])),
                       {"", 0, "row " + std::to_string(i)});
    }
  }
  EvaluationResult result;
  result.options = options;
  result.class_names = class_names;
  result.rows = static_cast<int64_t>(truth.size());
  result.confusion.assign(k, std::vector<int64_t>(k + 1, 0));
  for (size_t i = 0; i < truth.size(); ++i) {
    ++result.confusion[truth[i]][predicted[i] < 0 ? k : predicted[i]];
    result.unknown += predicted[i] < 0;
  }
  std::vector<size_t> all(truth.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = i;
  const Counts counts = Count(truth, predicted, all, k);
  for (int c = 0; c < k; ++c) {
    ClassMetrics metrics;
    metrics.class_name = class_names[c];
    metrics.support = counts.support[c];
    metrics.correct = counts.correct[c];
    for (int t = 0; t < k; ++t) metrics.predicted += result.confusion[t][c];
    metrics.accuracy = Ratio(metrics.correct, metrics.support);
    metrics.recall = metrics.accuracy;
    metrics.precision = Ratio(metrics.correct, metrics.predicted);
    metrics.f1 = metrics.precision + metrics.recall > 0
                     ? 2 * metrics.precision * metrics.recall / (metrics.precision + metrics.recall)
                     : 0.0;
    metrics.accuracy_interval = {kNaN, kNaN};
    result.classes.push_back(metrics);
  }
  result.accuracy = Ratio(counts.total_correct, counts.rows);
  result.balanced_accuracy = BalancedAccuracy(counts);
  result.accuracy_interval = {kNaN, kNaN};
  result.balanced_accuracy_interval = {kNaN, kNaN};

  if (options.bootstrap_resamples > 0 && !truth.empty()) {
    std::mt19937_64 rng(options.seed);
    const size_t n = truth.size();
    std::vector<double> overall, balanced;
    std::vector<std::vector<double>> per_class(k);
    std::vector<size_t> sample(n);
    for (int b = 0; b < options.bootstrap_resamples; ++b) {
      // rng() % n: portable across standard libraries (unlike the distributions); the bias is
      // below n / 2^64.
      for (size_t i = 0; i < n; ++i) sample[i] = static_cast<size_t>(rng() % n);
      const Counts resampled = Count(truth, predicted, sample, k);
      overall.push_back(Ratio(resampled.total_correct, resampled.rows));
      balanced.push_back(BalancedAccuracy(resampled));
      for (int c = 0; c < k; ++c) {
        per_class[c].push_back(
            resampled.support[c] > 0 ? Ratio(resampled.correct[c], resampled.support[c]) : kNaN);
      }
    }
    result.accuracy_interval = Percentiles(overall, options.confidence);
    result.balanced_accuracy_interval = Percentiles(balanced, options.confidence);
    for (int c = 0; c < k; ++c) {
      result.classes[c].accuracy_interval = Percentiles(per_class[c], options.confidence);
    }
  }
  return result;
}

std::string EvaluationResult::BriefReport() const {
  const int k = static_cast<int>(class_names.size());
  size_t width = std::string("unknown").size();
  for (const std::string& name : class_names) width = std::max(width, name.size());
  width += 2;
  std::ostringstream out;
  out << "confusion matrix (rows = truth, columns = prediction), " << rows << " rows of split '"
      << options.split << "':\n";
  out << std::setw(static_cast<int>(width)) << "";
  for (const std::string& name : class_names) out << std::setw(static_cast<int>(width)) << name;
  if (unknown > 0) out << std::setw(static_cast<int>(width)) << "unknown";
  out << std::setw(10) << "Acc"
      << "\n";
  for (int t = 0; t < k; ++t) {
    out << std::setw(static_cast<int>(width)) << class_names[t];
    for (int p = 0; p < k; ++p) out << std::setw(static_cast<int>(width)) << confusion[t][p];
    if (unknown > 0) out << std::setw(static_cast<int>(width)) << confusion[t][k];
    out << std::setw(10) << std::fixed << std::setprecision(3) << classes[t].accuracy << "\n";
  }
  out << std::fixed << std::setprecision(3) << "overall accuracy " << accuracy;
  if (!std::isnan(accuracy_interval.low)) {
    out << " [" << accuracy_interval.low << ", " << accuracy_interval.high << "]";
  }
  out << ", balanced accuracy " << balanced_accuracy;
  if (!std::isnan(balanced_accuracy_interval.low)) {
    out << " [" << balanced_accuracy_interval.low << ", " << balanced_accuracy_interval.high << "]";
  }
  if (!std::isnan(accuracy_interval.low)) {
    out << " (" << std::setprecision(0) << options.confidence * 100 << " % bootstrap intervals)";
  }
  out << "\n";
  return out.str();
}

nlohmann::json EvaluationResult::ToJson() const {
  nlohmann::json per_class = nlohmann::json::array();
  for (const ClassMetrics& m : classes) {
    per_class.push_back({{"class", m.class_name},
                         {"support", m.support},
                         {"predicted", m.predicted},
                         {"correct", m.correct},
                         {"accuracy", m.accuracy},
                         {"accuracy_interval", IntervalJson(m.accuracy_interval)},
                         {"precision", m.precision},
                         {"recall", m.recall},
                         {"f1", m.f1}});
  }
  std::vector<std::string> columns = class_names;
  columns.push_back("unknown");
  return {{"options", options.ToJson()},
          {"classes", class_names},
          {"confusion_rows", class_names},
          {"confusion_columns", columns},
          {"confusion", confusion},
          {"rows", rows},
          {"unknown", unknown},
          {"accuracy", accuracy},
          {"accuracy_interval", IntervalJson(accuracy_interval)},
          {"balanced_accuracy", balanced_accuracy},
          {"balanced_accuracy_interval", IntervalJson(balanced_accuracy_interval)},
          {"per_class", per_class}};
}

ModelEvaluation EvaluateModel(const ModelBundle& bundle,
                              const FeatureSet& set,
                              const EvaluationOptions& options,
                              const std::string& source) {
  options.Check();
  const std::string mismatch = DescribeIdentityMismatch(bundle.feature, set.identity);
  if (!mismatch.empty()) {
    throw InputError("these features are not the ones the model was trained on (" +
                         ToString(bundle.feature) + " vs " + ToString(set.identity) +
                         "): " + mismatch,
                     {source});
  }
  CheckFeatureSet(set, source);
  const LinearClassifier& classifier = bundle.classifier;
  std::vector<int> to_model(set.class_names.size(), -1);
  for (size_t c = 0; c < set.class_names.size(); ++c) {
    to_model[c] = classifier.ClassIndex(set.class_names[c]);
  }
  std::vector<int> rows;
  size_t derived_skipped = 0;
  for (size_t i = 0; i < set.rows.size(); ++i) {
    if (set.rows[i].split != options.split) continue;
    // A mirror image beside its original would count one crop twice.
    if (!set.rows[i].augmentation.empty()) {
      ++derived_skipped;
      continue;
    }
    if (to_model[set.rows[i].label] < 0) {
      std::string known;
      for (const std::string& name : classifier.class_names())
        known += (known.empty() ? "" : ", ") + name;
      throw InputError("class '" + set.class_names[set.rows[i].label] +
                           "' is not one of the model's classes (" + known + ")",
                       {source, 0, "row '" + set.rows[i].id + "'"});
    }
    rows.push_back(static_cast<int>(i));
  }
  if (derived_skipped > 0) {
    LogInfo("evaluation: skipped " + std::to_string(derived_skipped) +
            " derived rows (--augment) of split '" + options.split + "' in " + source +
            "; only the dataset's own images are scored");
  }
  if (rows.empty()) {
    throw InputError(ExpectedFound("rows of split '" + options.split + "'",
                                   "none (splits present: " + DescribeSplits(set) + ")"),
                     {source});
  }
  cv::Mat features(static_cast<int>(rows.size()), set.features.cols, CV_32F);
  for (size_t i = 0; i < rows.size(); ++i) {
    set.features.row(rows[i]).copyTo(features.row(static_cast<int>(i)));
  }
  const std::vector<LinearPrediction> predictions = classifier.PredictBatch(features);
  ModelEvaluation evaluation;
  std::vector<int> truth, predicted;
  for (size_t i = 0; i < rows.size(); ++i) {
    const LinearPrediction& p = predictions[i];
    RowPrediction row;
    row.id = set.rows[rows[i]].id;
    row.truth = to_model[set.rows[rows[i]].label];
    row.predicted = p.class_index;
    if (!p.probabilities.empty()) {
      row.scores = p.probabilities;
    } else if (classifier.scheme() == ClassifierScheme::kOneVsOne) {
      row.scores.assign(p.votes.begin(), p.votes.end());
    } else {
      row.scores = p.decision_values;
    }
    truth.push_back(row.truth);
    predicted.push_back(row.predicted);
    evaluation.rows.push_back(std::move(row));
  }
  evaluation.result = EvaluatePredictions(classifier.class_names(), truth, predicted, options);
  const BuildInfo& build = GetBuildInfo();
  evaluation.provenance.split = options.split;
  evaluation.provenance.model_sha256 = bundle.weights_sha256;
  evaluation.provenance.model_commit = bundle.created_by_commit;
  evaluation.provenance.feature = ToString(bundle.feature);
  evaluation.provenance.woc_version = build.version;
  evaluation.provenance.woc_commit = build.git_commit;
  return evaluation;
}

ModelEvaluation EvaluateModelOnCache(const std::filesystem::path& model,
                                     const std::filesystem::path& cache,
                                     const EvaluationOptions& options) {
  options.Check();
  const ModelBundle bundle = LoadModelBundle(model);
  FeatureSet set = LoadFeatureCache(cache);
  // A cache of several recipes (recipe_set.h) is evaluated on the one the model was trained on.
  if (std::optional<FeatureSet> part = SelectRecipeByIdentity(set, bundle.feature, cache.string())) {
    set = std::move(*part);
  }
  ModelEvaluation evaluation = EvaluateModel(bundle, set, options, cache.string());
  evaluation.provenance.model_path = model.string();
  evaluation.provenance.data_path = cache.string();
  evaluation.provenance.data_sha256 = Sha256OfFile(cache);
  return evaluation;
}

double McNemarExactPValue(int64_t only_first, int64_t only_second) {
  WOC_CHECK(only_first >= 0 && only_second >= 0, "discordant counts cannot be negative");
  const int64_t n = only_first + only_second;
  if (n == 0) return 1;
  const int64_t k = std::min(only_first, only_second);
  // P(X <= k) for X ~ Binomial(n, 1/2), summed in log space: n can be in the thousands, where
  // 2^-n underflows long before the sum is small.
  const double log_half_n = static_cast<double>(n) * std::log(0.5);
  const double log_n_factorial = std::lgamma(static_cast<double>(n) + 1);
  double tail = 0;
  for (int64_t i = 0; i <= k; ++i) {
    const double log_choose = log_n_factorial - std::lgamma(static_cast<double>(i) + 1) -
                              std::lgamma(static_cast<double>(n - i) + 1);
    tail += std::exp(log_choose + log_half_n);
  }
  return std::min(1.0, 2 * tail);
}

PairedComparison CompareEvaluations(const ModelEvaluation& first, const ModelEvaluation& second) {
  if (first.result.class_names != second.result.class_names) {
    throw InputError(ExpectedFound("two evaluations of the same classes",
                                   std::to_string(first.result.class_names.size()) + " and " +
                                       std::to_string(second.result.class_names.size()) +
                                       " classes that differ"));
  }
  std::map<std::string, bool> first_right;
  for (const RowPrediction& row : first.rows) first_right[row.id] = row.predicted == row.truth;
  PairedComparison comparison;
  for (const RowPrediction& row : second.rows) {
    const auto it = first_right.find(row.id);
    if (it == first_right.end()) continue;
    ++comparison.rows;
    const bool second_right = row.predicted == row.truth;
    if (it->second && !second_right) ++comparison.only_first;
    if (!it->second && second_right) ++comparison.only_second;
  }
  if (comparison.rows == 0) {
    throw InputError(ExpectedFound("two evaluations of the same rows (ids)",
                                   std::to_string(first.rows.size()) + " and " +
                                       std::to_string(second.rows.size()) +
                                       " rows with no id in common"));
  }
  comparison.p_value = McNemarExactPValue(comparison.only_first, comparison.only_second);
  return comparison;
}

nlohmann::json PairedComparison::ToJson() const {
  return {{"rows", rows},
          {"only_first_right", only_first},
          {"only_second_right", only_second},
          {"mcnemar_exact_p", p_value}};
}

}  // namespace woc
