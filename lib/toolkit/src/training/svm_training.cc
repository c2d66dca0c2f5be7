#include "woc/toolkit/training/svm_training.h"

// TrainLinearSvm's orchestration: the training rows, the folds, the cross-validation over the C
// grid, the final model and the summary. The solvers are in svm_solvers.cc, the folds in
// cross_validation_folds.cc and the Platt fit in platt_scaling.cc.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <set>
#include <sstream>
#include <unordered_map>

#include "woc/internal/json_object_reader.h"
#include "woc/internal/parallel.h"
#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/threading.h"

namespace woc {
namespace {

using internal::Stopwatch;

constexpr internal::EnumNames<SvmTrainer, 2> kTrainerNames{
    {{SvmTrainer::kLibsvm, "libsvm"}, {SvmTrainer::kOpencv, "opencv"}}};
constexpr internal::EnumNames<ClassWeighting, 2> kWeightingNames{
    {{ClassWeighting::kNone, "none"}, {ClassWeighting::kBalanced, "balanced"}}};
constexpr internal::EnumNames<CvMetric, 2> kMetricNames{
    {{CvMetric::kAccuracy, "accuracy"}, {CvMetric::kBalancedAccuracy, "balanced_accuracy"}}};

std::string FormatC(double c) {
  std::ostringstream out;
  out << std::setprecision(6) << c;
  return out.str();
}

double Accuracy(const std::vector<int>& truth, const std::vector<int>& predicted) {
  if (truth.empty()) return 0;
  size_t correct = 0;
  for (size_t i = 0; i < truth.size(); ++i) correct += truth[i] == predicted[i];
  return static_cast<double>(correct) / truth.size();
}

double BalancedAccuracy(const std::vector<int>& truth,
                        const std::vector<int>& predicted,
                        int num_classes) {
  std::vector<double> correct(num_classes, 0), total(num_classes, 0);
  for (size_t i = 0; i < truth.size(); ++i) {
    total[truth[i]] += 1;
    correct[truth[i]] += truth[i] == predicted[i];
  }
  double sum = 0;
  int present = 0;
  for (int c = 0; c < num_classes; ++c) {
    if (total[c] > 0) {
      sum += correct[c] / total[c];
      ++present;
    }
  }
  return present > 0 ? sum / present : 0;
}

cv::Mat SelectRows(const cv::Mat& features, const std::vector<int>& indices) {
  cv::Mat selected(static_cast<int>(indices.size()), features.cols, CV_32F);
  for (size_t i = 0; i < indices.size(); ++i) {
    features.row(indices[i]).copyTo(selected.row(static_cast<int>(i)));
  }
  return selected;
}
}  // namespace

std::string_view ToString(SvmTrainer trainer) { return kTrainerNames.Name(trainer); }

SvmTrainer ParseSvmTrainer(std::string_view text) { return kTrainerNames.Parse(text, "a trainer"); }

std::string_view ToString(ClassWeighting weighting) { return kWeightingNames.Name(weighting); }

ClassWeighting ParseClassWeighting(std::string_view text) {
  return kWeightingNames.Parse(text, "class weights");
}

std::string_view ToString(CvMetric metric) { return kMetricNames.Name(metric); }

CvMetric ParseCvMetric(std::string_view text) { return kMetricNames.Parse(text, "a CV metric"); }

void TrainingOptions::Check() const {
  if (c_grid.empty()) throw UsageError(ExpectedFound("at least one C value (c_grid)", "none"));
  std::set<double> seen;
  for (const double c : c_grid) {
    if (!std::isfinite(c) || c <= 0) {
      throw UsageError(ExpectedFound("C values > 0 (c_grid)", FormatC(c)));
    }
    if (!seen.insert(c).second) throw UsageError("c_grid lists C = " + FormatC(c) + " twice");
  }
  if (folds < 0 || folds == 1 || folds > 1000) {
    throw UsageError(
        ExpectedFound("folds 0 (no cross-validation) or 2..1000", std::to_string(folds)));
  }
  if (folds == 0 && c_grid.size() != 1) {
    throw UsageError(ExpectedFound("one C value when folds is 0 (nothing to choose between)",
                                   std::to_string(c_grid.size()) + " values"));
  }
  if (folds == 0 && probability) {
    throw UsageError(
        "probability needs cross-validation (folds >= 2): the Platt sigmoids are "
        "fitted to out-of-fold decision values");
  }
  if (threads < 0)
    throw UsageError(ExpectedFound("threads >= 0 (0 = all cores)", std::to_string(threads)));
  if (!(tolerance > 0) || !std::isfinite(tolerance)) {
    throw UsageError(ExpectedFound("tolerance > 0", FormatC(tolerance)));
  }
  if (!(cache_mb >= 1) || !std::isfinite(cache_mb)) {
    throw UsageError(ExpectedFound("cache_mb >= 1", FormatC(cache_mb)));
  }
  if (split.empty()) throw UsageError(ExpectedFound("a split name (e.g. train)", "\"\""));
}

nlohmann::json TrainingOptions::ToJson() const {
  return {{"trainer", ToString(trainer)},
          {"scheme", ToString(scheme)},
          {"normalization", ToString(normalization)},
          {"c_grid", c_grid},
          {"folds", folds},
          {"class_weights", ToString(class_weights)},
          {"cv_metric", ToString(cv_metric)},
          {"seed", seed},
          {"threads", threads},
          {"probability", probability},
          {"tolerance", tolerance},
          {"cache_mb", cache_mb},
          {"split", Utf8ForJson(split)},
          {"augment", ToString(augment)}};
}
namespace {

// One TrainLinearSvm call: the training rows, the cross-validation slots and the summary.
class SvmTraining {
 public:
  // `given_folds`, when not null, replaces the folds TrainLinearSvm would deal.
  SvmTraining(const FeatureSet& set,
              const TrainingOptions& options,
              const std::string& source,
              ProgressReporter* progress,
              const CancellationToken* cancel,
              const FoldAssignment* given_folds = nullptr)
      : set_(set),
        options_(options),
        source_(source),
        progress_(progress),
        cancel_(cancel),
        given_folds_(given_folds),
        k_(static_cast<int>(set.class_names.size())) {}

  TrainedClassifier Run() {
    const Stopwatch total;
    ReadTrainingRows();
    if (options_.folds >= 2) AssignFolds();
    threads_ = ResolveThreadCount(options_.threads);
    summary_.threads_used = threads_;
    problems_ = LinearClassifier::BinaryProblems(options_.scheme, k_);

    // Cross-validation: every (C, fold) pair is one task writing its own slot.
    const size_t grid = options_.c_grid.size();
    const size_t folds = static_cast<size_t>(std::max(options_.folds, 1));
    predictions_.assign(grid, std::vector<int>(rows_.size(), -1));
    out_of_fold_.assign(grid, Eigen::MatrixXd(rows_.size(), problems_.size()));
    task_seconds_.assign(grid, std::vector<double>(folds, 0.0));
    fold_accuracy_.assign(grid, std::vector<double>(folds, 0.0));
    fold_balanced_accuracy_.assign(grid, std::vector<double>(folds, 0.0));
    double chosen_c = options_.c_grid.front();
    if (options_.folds >= 2) {
      CrossValidate();
      chosen_c = ChooseC(chosen_c);
    }
    summary_.chosen_c = chosen_c;

    LinearClassifier model = TrainFinalModel(chosen_c);
    summary_.total_seconds = total.Seconds();
    return {std::move(model), std::move(summary_)};
  }

  // The folds Run() would use (options.folds >= 2).
  FoldAssignment Folds() {
    if (options_.folds < 2) {
      throw UsageError(
          ExpectedFound("folds >= 2 for a fold assignment", std::to_string(options_.folds)));
    }
    ReadTrainingRows();
    AssignFolds();
    FoldAssignment folds;
    for (const int row : rows_) folds.ids.push_back(set_.rows[static_cast<size_t>(row)].id);
    folds.fold = fold_of_;
    folds.folds = options_.folds;
    folds.groups = summary_.cv_groups;
    return folds;
  }

 private:
  void ReadTrainingRows() {
    options_.Check();
    CheckFeatureSet(set_, source_);
    CheckClassCount();
    SelectSplitRows();
    CountRowsPerClass();
  }

  void CheckClassCount() const {
    if (k_ < 2) {
      throw InputError(
          ExpectedFound("at least 2 classes to train a classifier",
                        std::to_string(k_) + (k_ == 1 ? " ('" + set_.class_names[0] + "')" : "")),
          {source_});
    }
  }

  // The rows of the training split, their features and labels; derived rows apart.
  void SelectSplitRows() {
    std::vector<int> derived;
    for (size_t i = 0; i < set_.rows.size(); ++i) {
      const FeatureRow& row = set_.rows[i];
      if (row.split != options_.split) continue;
      (row.augmentation.empty() ? rows_ : derived).push_back(static_cast<int>(i));
    }
    if (rows_.empty()) {
      throw InputError(ExpectedFound("rows of split '" + options_.split + "'",
                                     "none (splits present: " + DescribeSplits(set_) + ")"),
                       {source_});
    }
    features_ = SelectRows(set_.features, rows_);
    for (const int row : rows_) {
      labels_.push_back(set_.rows[row].label);
      groups_.push_back(set_.rows[row].group);
    }
    SelectDerivedRows(derived);
  }

  // The derived rows of options.augment whose original is a training row, each tied to it;
  // the rest are counted as unused.
  void SelectDerivedRows(const std::vector<int>& derived) {
    std::unordered_map<std::string, int> position;  // Of each training row in rows_.
    for (size_t i = 0; i < rows_.size(); ++i) {
      position.emplace(set_.rows[static_cast<size_t>(rows_[i])].id, static_cast<int>(i));
    }
    const std::string wanted(ToString(options_.augment));
    std::vector<int> used;
    for (const int r : derived) {
      const FeatureRow& row = set_.rows[static_cast<size_t>(r)];
      if (options_.augment == Augmentation::kNone || row.augmentation != wanted) {
        ++summary_.augmented_rows_unused;
        continue;
      }
      const std::string original = OriginalImageId(row.id, row.augmentation);
      if (original.empty()) {
        throw InputError(ExpectedFound("the id of a '" + wanted + "' row to end in \"#" + wanted +
                                           "\" after its original's",
                                       "'" + row.id + "'"),
                         {source_, 0, "row '" + row.id + "'"});
      }
      const auto it = position.find(original);
      if (it == position.end()) {
        ++summary_.augmented_rows_unused;
        continue;
      }
      const int original_label = labels_[static_cast<size_t>(it->second)];
      if (original_label != row.label) {
        throw InputError(
            ExpectedFound("the class of its original '" + original + "' ('" +
                              set_.class_names[static_cast<size_t>(original_label)] + "')",
                          "'" + set_.class_names[static_cast<size_t>(row.label)] + "'"),
            {source_, 0, "row '" + row.id + "'"});
      }
      used.push_back(r);
      derived_original_.push_back(it->second);
      derived_labels_.push_back(row.label);
    }
    derived_features_ = SelectRows(set_.features, used);
    summary_.augmented_rows = static_cast<int64_t>(used.size());
  }

  // What a model is trained on without `fold` (-1: nothing held out): the training rows outside
  // it, then the derived rows whose original is outside it.
  std::pair<cv::Mat, std::vector<int>> TrainingPart(int fold) const {
    std::vector<int> index, derived_index;
    for (size_t i = 0; i < rows_.size(); ++i) {
      if (fold < 0 || fold_of_[i] != fold) index.push_back(static_cast<int>(i));
    }
    for (size_t j = 0; j < derived_original_.size(); ++j) {
      const size_t original = static_cast<size_t>(derived_original_[j]);
      if (fold < 0 || fold_of_[original] != fold) derived_index.push_back(static_cast<int>(j));
    }
    std::vector<int> labels;
    for (const int i : index) labels.push_back(labels_[static_cast<size_t>(i)]);
    if (derived_index.empty()) return {SelectRows(features_, index), labels};
    for (const int j : derived_index) labels.push_back(derived_labels_[static_cast<size_t>(j)]);
    cv::Mat features;
    cv::vconcat(
        SelectRows(features_, index), SelectRows(derived_features_, derived_index), features);
    return {features, labels};
  }

  void CountRowsPerClass() {
    summary_.options = options_;
    summary_.class_names = set_.class_names;
    summary_.rows = static_cast<int64_t>(rows_.size());
    summary_.dimension = set_.features.cols;
    summary_.rows_per_class.assign(k_, 0);
    for (const int label : labels_) ++summary_.rows_per_class[label];
    for (int c = 0; c < k_; ++c) {
      const std::string& name = set_.class_names[c];
      if (summary_.rows_per_class[c] == 0) {
        throw InputError("class '" + name + "' has no rows in split '" + options_.split +
                             "': every class needs training examples",
                         {source_, 0, "class '" + name + "'"});
      }
      if (options_.folds > 0 && summary_.rows_per_class[c] < options_.folds) {
        throw InputError(
            ExpectedFound("at least " + std::to_string(options_.folds) + " rows per class for " +
                              std::to_string(options_.folds) + "-fold cross-validation",
                          std::to_string(summary_.rows_per_class[c]) + " rows of '" + name + "'"),
            {source_, 0, "class '" + name + "'"});
      }
    }
  }

  // The given folds, checked, or folds dealt by group when any training row has a group, else
  // by row; either way every fold must leave rows of each class to train on.
  void AssignFolds() {
    if (given_folds_ != nullptr) {
      CheckGivenFolds(*given_folds_);
      fold_of_ = given_folds_->fold;
      summary_.cv_groups = given_folds_->groups;
    } else if (const int64_t groups = CountFoldGroups(groups_); groups > 0) {
      CheckGroupsPerClass();
      fold_of_ = StratifiedGroupFolds(labels_, groups_, k_, options_.folds, options_.seed);
      summary_.cv_groups = groups;
    } else {
      fold_of_ = StratifiedFolds(labels_, k_, options_.folds, options_.seed);
    }
    summary_.fold_rows.assign(static_cast<size_t>(options_.folds), 0);
    for (const int f : fold_of_) ++summary_.fold_rows[static_cast<size_t>(f)];
    CheckEveryFoldTrainsEveryClass();
  }

  void CheckGroupsPerClass() const {
    const std::vector<int64_t> groups = GroupsPerClass(labels_, groups_, k_);
    for (int c = 0; c < k_; ++c) {
      if (groups[c] >= options_.folds) continue;
      const std::string& name = set_.class_names[c];
      throw InputError(
          ExpectedFound("at least " + std::to_string(options_.folds) + " groups (source photos) " +
                            "per class for " + std::to_string(options_.folds) +
                            "-fold cross-validation by group",
                        std::to_string(groups[c]) + " groups of '" + name + "' (" +
                            std::to_string(summary_.rows_per_class[c]) +
                            " rows); use fewer folds or more photos"),
          {source_, 0, "class '" + name + "'"});
    }
  }

  void CheckGivenFolds(const FoldAssignment& given) const {
    if (given.folds != options_.folds) {
      throw InputError(ExpectedFound("a fold assignment of " + std::to_string(options_.folds) +
                                         " folds (the training options')",
                                     std::to_string(given.folds) + " folds"),
                       {source_});
    }
    if (given.ids.size() != rows_.size() || given.fold.size() != rows_.size()) {
      throw InputError(ExpectedFound("a fold assignment of the " + std::to_string(rows_.size()) +
                                         " rows of split '" + options_.split + "'",
                                     std::to_string(given.ids.size()) + " ids and " +
                                         std::to_string(given.fold.size()) + " folds"),
                       {source_});
    }
    std::vector<int64_t> fold_rows(static_cast<size_t>(given.folds), 0);
    for (size_t i = 0; i < rows_.size(); ++i) {
      const std::string& id = set_.rows[static_cast<size_t>(rows_[i])].id;
      if (given.ids[i] != id) {
        throw InputError(
            ExpectedFound("the fold assignment's row " + std::to_string(i) + " to be '" + id + "'",
                          "'" + given.ids[i] + "' (folds made for other rows?)"),
            {source_, 0, "row '" + id + "'"});
      }
      if (given.fold[i] < 0 || given.fold[i] >= given.folds) {
        throw InputError(ExpectedFound("a fold in 0.." + std::to_string(given.folds - 1),
                                       std::to_string(given.fold[i])),
                         {source_, 0, "row '" + id + "'"});
      }
      ++fold_rows[static_cast<size_t>(given.fold[i])];
    }
    for (size_t f = 0; f < fold_rows.size(); ++f) {
      if (fold_rows[f] == 0) {
        throw InputError(ExpectedFound("rows in every fold", "none in fold " + std::to_string(f)),
                         {source_});
      }
    }
  }

  // A fold holding all rows of a class would train a model without it.
  void CheckEveryFoldTrainsEveryClass() const {
    std::vector<std::vector<int64_t>> counts(static_cast<size_t>(options_.folds),
                                             std::vector<int64_t>(k_, 0));
    for (size_t i = 0; i < labels_.size(); ++i) {
      ++counts[static_cast<size_t>(fold_of_[i])][labels_[i]];
    }
    for (size_t f = 0; f < counts.size(); ++f) {
      for (int c = 0; c < k_; ++c) {
        if (counts[f][c] < summary_.rows_per_class[c]) continue;
        const std::string& name = set_.class_names[c];
        throw InputError(ExpectedFound("rows of every class outside each fold to train on",
                                       "all " + std::to_string(counts[f][c]) + " rows of '" + name +
                                           "' in fold " + std::to_string(f)),
                         {source_, 0, "class '" + name + "'"});
      }
    }
  }

  void CrossValidate() {
    const int folds = options_.folds;
    const size_t grid = options_.c_grid.size();
    const std::vector<int>& fold_of = fold_of_;
    // Larger C trains longer: start those first so the pool ends together.
    std::vector<size_t> c_order(grid);
    for (size_t g = 0; g < grid; ++g) c_order[g] = g;
    std::sort(c_order.begin(), c_order.end(), [&](size_t a, size_t b) {
      return options_.c_grid[a] > options_.c_grid[b];
    });
    const size_t tasks = grid * folds;
    if (progress_ != nullptr) progress_->Start("cross-validation", tasks);
    const Stopwatch cross_validation;
    internal::ParallelFor(
        tasks,
        threads_,
        [&](size_t task) {
          TrainAndTestFold(c_order[task / folds], static_cast<int>(task % folds), fold_of);
          if (progress_ != nullptr) progress_->Advance();
        },
        [this] { return cancel_ != nullptr && cancel_->IsCancelled(); });
    if (cancel_ != nullptr) cancel_->ThrowIfCancelled("nothing is written until training ends");
    if (progress_ != nullptr) progress_->Finish();
    summary_.cross_validation_seconds = cross_validation.Seconds();
  }

  // Trains at the g-th C without `fold` and fills the slots of that fold's rows (original rows
  // only: derived rows are never held out).
  void TrainAndTestFold(size_t g, int fold, const std::vector<int>& fold_of) {
    std::vector<int> test_index;
    for (size_t i = 0; i < rows_.size(); ++i) {
      if (fold_of[i] == fold) test_index.push_back(static_cast<int>(i));
    }
    std::vector<int> test_labels;
    for (const int i : test_index) test_labels.push_back(labels_[i]);
    const auto [train_features, train_labels] = TrainingPart(fold);
    const Stopwatch task_time;
    const LinearClassifier model = TrainLinearSvmAtC(
        train_features, train_labels, set_.class_names, options_.c_grid[g], options_);
    task_seconds_[g][fold] = task_time.Seconds();
    const cv::Mat test = SelectRows(features_, test_index);
    const Eigen::MatrixXd decisions = model.DecisionValues(test);
    const std::vector<int> predicted = model.PredictClasses(test);
    for (size_t t = 0; t < test_index.size(); ++t) {
      predictions_[g][test_index[t]] = predicted[t];
      out_of_fold_[g].row(test_index[t]) = decisions.row(static_cast<Eigen::Index>(t));
    }
    fold_accuracy_[g][fold] = Accuracy(test_labels, predicted);
    fold_balanced_accuracy_[g][fold] = BalancedAccuracy(test_labels, predicted, k_);
  }

  // Records each C's cross-validation point and returns the best C (the smallest on a tie).
  double ChooseC(double chosen_c) {
    double best = -1;
    for (size_t g = 0; g < options_.c_grid.size(); ++g) {
      CrossValidationPoint point;
      point.c = options_.c_grid[g];
      point.accuracy = Accuracy(labels_, predictions_[g]);
      point.balanced_accuracy = BalancedAccuracy(labels_, predictions_[g], k_);
      point.fold_accuracy = fold_accuracy_[g];
      point.fold_balanced_accuracy = fold_balanced_accuracy_[g];
      for (const double s : task_seconds_[g]) point.train_seconds += s;
      const double score =
          options_.cv_metric == CvMetric::kAccuracy ? point.accuracy : point.balanced_accuracy;
      if (score > best || (score == best && point.c < chosen_c)) {
        best = score;
        chosen_c = point.c;
      }
      summary_.cross_validation.push_back(std::move(point));
    }
    return chosen_c;
  }

  // Final model on all training rows.
  LinearClassifier TrainFinalModel(double chosen_c) {
    if (progress_ != nullptr) progress_->Start("final training", 1);
    const Stopwatch final_training;
    const auto [features, labels] = TrainingPart(-1);
    LinearClassifier model = TrainLinearSvmAtC(
        features, labels, set_.class_names, chosen_c, options_, &summary_.support_vectors);
    if (options_.probability) {
      model = LinearClassifier(model.class_names(),
                               model.scheme(),
                               model.normalizer(),
                               model.weights(),
                               model.bias(),
                               FitSigmoids(chosen_c));
    }
    summary_.final_training_seconds = final_training.Seconds();
    if (progress_ != nullptr) {
      progress_->Advance();
      progress_->Finish();
    }
    return model;
  }

  // One Platt sigmoid per binary problem, fitted to the out-of-fold decision values at chosen_c.
  std::vector<PlattSigmoid> FitSigmoids(double chosen_c) const {
    const size_t g = static_cast<size_t>(
        std::find(options_.c_grid.begin(), options_.c_grid.end(), chosen_c) -
        options_.c_grid.begin());
    std::vector<PlattSigmoid> sigmoids;
    for (size_t p = 0; p < problems_.size(); ++p) {
      std::vector<double> decisions;
      std::vector<char> positive;
      for (size_t i = 0; i < rows_.size(); ++i) {
        const bool in_pair = problems_[p].negative < 0 || labels_[i] == problems_[p].positive ||
                             labels_[i] == problems_[p].negative;
        if (!in_pair) continue;
        decisions.push_back(
            out_of_fold_[g](static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(p)));
        positive.push_back(labels_[i] == problems_[p].positive);
      }
      sigmoids.push_back(FitPlattSigmoid(decisions, positive));
    }
    return sigmoids;
  }

  const FeatureSet& set_;
  const TrainingOptions& options_;
  const std::string& source_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  const FoldAssignment* given_folds_;
  const int k_;  // Classes.
  int threads_ = 1;
  std::vector<BinaryProblem> problems_;
  TrainingSummary summary_;

  std::vector<int> rows_;  // Rows of set_ in the training split.
  cv::Mat features_;       // Their features, labels and groups.
  std::vector<int> labels_;
  std::vector<std::string> groups_;
  std::vector<int> fold_of_;  // Fold of each training row (with folds >= 2).
  // Derived rows trained on (options.augment): their features and labels, and the position in
  // rows_ of each one's original.
  cv::Mat derived_features_;
  std::vector<int> derived_labels_;
  std::vector<int> derived_original_;

  // Per C of the grid: out-of-fold predictions and decision values per training row, and per
  // fold the training time and accuracy.
  std::vector<std::vector<int>> predictions_;
  std::vector<Eigen::MatrixXd> out_of_fold_;
  std::vector<std::vector<double>> task_seconds_;
  std::vector<std::vector<double>> fold_accuracy_;
  std::vector<std::vector<double>> fold_balanced_accuracy_;
};

}  // namespace

TrainedClassifier TrainLinearSvm(const FeatureSet& set,
                                 const TrainingOptions& options,
                                 const std::string& source,
                                 ProgressReporter* progress,
                                 const CancellationToken* cancel) {
  return SvmTraining(set, options, source, progress, cancel).Run();
}

FoldAssignment CrossValidationFolds(const FeatureSet& set,
                                    const TrainingOptions& options,
                                    const std::string& source) {
  return SvmTraining(set, options, source, nullptr, nullptr).Folds();
}

TrainedClassifier TrainLinearSvmWithFolds(const FeatureSet& set,
                                          const TrainingOptions& options,
                                          const FoldAssignment& folds,
                                          const std::string& source,
                                          ProgressReporter* progress,
                                          const CancellationToken* cancel) {
  if (options.folds < 2) {
    throw UsageError(
        ExpectedFound("folds >= 2 to train with a fold assignment", std::to_string(options.folds)));
  }
  return SvmTraining(set, options, source, progress, cancel, &folds).Run();
}

std::string TrainingSummary::BriefReport() const {
  std::ostringstream out;
  out << "trained " << ToString(options.scheme) << " linear SVMs (" << ToString(options.trainer)
      << ", " << ToString(options.normalization) << " features, " << dimension << "-d) on " << rows
      << " rows:";
  for (size_t c = 0; c < class_names.size(); ++c) {
    out << (c ? ", " : " ") << class_names[c] << " " << rows_per_class[c];
  }
  out << "\n";
  if (augmented_rows > 0) {
    out << "  + " << augmented_rows << " " << ToString(options.augment)
        << " rows (derived from training rows) in every training fold and the final model; "
           "never held out\n";
  }
  if (augmented_rows_unused > 0) {
    out << "  " << augmented_rows_unused << " derived rows of split '" << options.split
        << "' not trained on ("
        << (options.augment == Augmentation::kNone
                ? std::string("train with --augment to use them")
                : "not of --augment " + std::string(ToString(options.augment)) +
                      ", or without their original")
        << ")\n";
  }
  if (!cross_validation.empty()) {
    out << options.folds << "-fold cross-validation "
        << (cv_groups > 0 ? "by group (" + std::to_string(cv_groups) + " groups; " : "by row (")
        << "seed " << options.seed << ", " << threads_used
        << (threads_used == 1 ? " thread, " : " threads, ") << std::fixed << std::setprecision(1)
        << cross_validation_seconds << " s):\n";
    out << "         C   accuracy   balanced\n";
    for (const CrossValidationPoint& point : cross_validation) {
      out << std::setw(10) << FormatC(point.c) << "   " << std::setprecision(4) << point.accuracy
          << "     " << point.balanced_accuracy << (point.c == chosen_c ? "   <- chosen" : "")
          << "\n";
    }
  }
  out << std::defaultfloat << "C = " << FormatC(chosen_c) << ", " << support_vectors
      << " support vectors, final training " << std::fixed << std::setprecision(1)
      << final_training_seconds << " s" << (options.probability ? ", with Platt sigmoids" : "")
      << "\n";
  return out.str();
}

nlohmann::json TrainingSummary::ToJson() const {
  nlohmann::json classes = nlohmann::json::array();
  nlohmann::json per_class = nlohmann::json::object();
  for (size_t c = 0; c < class_names.size(); ++c) {
    classes.push_back(Utf8ForJson(class_names[c]));
    per_class[Utf8ForJson(class_names[c])] = rows_per_class[c];
  }
  nlohmann::json cv = nlohmann::json::array();
  for (const CrossValidationPoint& point : cross_validation) {
    cv.push_back({{"c", point.c},
                  {"accuracy", point.accuracy},
                  {"balanced_accuracy", point.balanced_accuracy},
                  {"fold_accuracy", point.fold_accuracy},
                  {"fold_balanced_accuracy", point.fold_balanced_accuracy},
                  {"train_seconds", point.train_seconds}});
  }
  return {{"options", options.ToJson()},
          {"classes", classes},
          {"rows", rows},
          {"rows_per_class", per_class},
          {"augmented_rows", augmented_rows},
          {"augmented_rows_unused", augmented_rows_unused},
          {"dimension", dimension},
          {"threads_used", threads_used},
          {"cross_validation", cv},
          {"folds_by",
           cross_validation.empty() ? nlohmann::json()
                                    : nlohmann::json(cv_groups > 0 ? "group" : "row")},
          {"cv_groups", cv_groups},
          {"fold_rows", fold_rows},
          {"chosen_c", chosen_c},
          {"support_vectors", support_vectors},
          {"cross_validation_seconds", cross_validation_seconds},
          {"final_training_seconds", final_training_seconds},
          {"total_seconds", total_seconds}};
}

}  // namespace woc
