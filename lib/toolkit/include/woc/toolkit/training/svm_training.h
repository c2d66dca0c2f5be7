// Training the linear SVMs: C chosen by stratified k-fold cross-validation over a grid, then a
// final training on all training rows with the best C, collapsed to one weight vector and bias
// per binary classifier (w = sum_i alpha_i y_i x_i) so the truck evaluates dot products only.
//
// Folds by group: when any training row has a group (FeatureRow::group, the source photo), the
// folds are dealt by group (StratifiedGroupFolds), so crops of one photo, and a crop and its
// mirror image, are never on both sides of a fold: testing on a near-copy of a training crop
// would flatter the score. Without groups the folds are dealt by row (StratifiedFolds).
//
// Derived rows (FeatureRow::augmentation, e.g. the mirror images of `woc features --augment
// flip`) are trained on only when options.augment names their augmentation, and then only as
// training rows: the folds are dealt over the dataset's own rows, each derived row follows its
// original into the training part of every fold its original is not held out in, and a
// held-out fold is scored on original rows alone (a mirror image scored beside its original
// would count one crop twice). The final model trains on both. Without options.augment the
// derived rows are ignored, so a cache with them trains exactly as one without.
//
// Two solvers give the same model format: libsvm's C-SVC (the paper's, the default) and
// OpenCV's cv::ml::SVM. Both are single-threaded; the cross-validation runs its folds x grid
// points as independent tasks on a pool of threads. Results are the same for any thread count:
// folds come from the seed alone and every task writes only its own slot.
//
// Platt sigmoids (probability-like scores), when asked, are fitted per binary classifier to the
// out-of-fold decision values of the chosen C, with libsvm's algorithm (Lin, Lin and Weng 2007)
// and target smoothing; libsvm does the same with an inner 5-fold CV, which would cost five more
// trainings here.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "woc/runtime/classification/linear_classifier.h"
#include "woc/toolkit/dataset/image_dataset.h"
// The folds (StratifiedFolds, StratifiedGroupFolds) and the Platt fit, which TrainLinearSvm uses.
#include "woc/toolkit/features/feature_set.h"
#include "woc/toolkit/support/progress.h"
#include "woc/toolkit/training/cross_validation_folds.h"
#include "woc/toolkit/training/platt_scaling.h"

namespace woc {

enum class SvmTrainer { kLibsvm, kOpencv };
std::string_view ToString(SvmTrainer trainer);  // "libsvm", "opencv"
SvmTrainer ParseSvmTrainer(std::string_view text);

enum class ClassWeighting { kNone, kBalanced };
std::string_view ToString(ClassWeighting weighting);  // "none", "balanced"
ClassWeighting ParseClassWeighting(std::string_view text);

enum class CvMetric { kAccuracy, kBalancedAccuracy };
std::string_view ToString(CvMetric metric);  // "accuracy", "balanced_accuracy"
CvMetric ParseCvMetric(std::string_view text);

struct TrainingOptions {
  SvmTrainer trainer = SvmTrainer::kLibsvm;                  // SVM solver.
  ClassifierScheme scheme = ClassifierScheme::kOneVsOne;     // Binary decomposition.
  FeatureNormalization normalization = FeatureNormalization::kStandardize;  // Fitted on train.
  std::vector<double> c_grid = {1e-4, 1e-3, 1e-2, 1e-1, 1, 10, 100};  // C values tried.
  int folds = 5;  // Stratified CV folds (by group when rows have groups); 0 = no CV (one C).
  ClassWeighting class_weights = ClassWeighting::kNone;  // "balanced": C * n / (K * n_class).
  CvMetric cv_metric = CvMetric::kAccuracy;  // What the best C maximises (ties: smaller C).
  uint64_t seed = 1;                     // Seed of the fold assignment.
  int threads = 0;                       // Parallel CV tasks; 0 = all cores.
  bool probability = false;              // Fit Platt sigmoids (needs folds >= 2).
  double tolerance = 1e-3;               // Solver stopping tolerance (libsvm eps).
  double cache_mb = 100;                 // libsvm kernel cache per running training, in MB.
  std::string split = "train";           // Rows of this split are trained on.
  // Derived rows of this augmentation (image_dataset.h) join the training rows (see the top).
  Augmentation augment = Augmentation::kNone;

  // Throws UsageError naming the option: empty or non-positive or repeated C values, folds 1 or
  // negative, folds 0 with several C values or with probability, bad threads/tolerance/cache,
  // empty split.
  void Check() const;
  nlohmann::json ToJson() const;
};

// Cross-validation result of one C value.
struct CrossValidationPoint {
  double c = 0;
  double accuracy = 0;           // Out-of-fold predictions correct / rows, pooled over folds.
  double balanced_accuracy = 0;  // Mean over classes of out-of-fold recall.
  std::vector<double> fold_accuracy;  // Accuracy on each held-out fold.
  // Balanced accuracy on each held-out fold (over the classes present in the fold): with
  // fold_accuracy, what a mean and standard deviation over folds are computed from.
  std::vector<double> fold_balanced_accuracy;
  double train_seconds = 0;      // Solver time summed over the folds.
};

// Which held-out fold each training row is in.
struct FoldAssignment {
  // Ids of the rows of the training split, in the set's order; derived rows are never among
  // them (each is in its original's fold).
  std::vector<std::string> ids;
  std::vector<int> fold;         // fold[i] in 0 .. folds-1 is the fold of ids[i].
  int folds = 0;
  // Groups the rows were dealt by (each row of group "" counting as one); 0 = dealt by row.
  int64_t groups = 0;

  bool by_group() const { return groups > 0; }
};

struct TrainingSummary {
  TrainingOptions options;
  std::vector<std::string> class_names;
  std::vector<int64_t> rows_per_class;  // Training rows per class (derived rows not counted).
  int64_t rows = 0;                     // Training rows (derived rows not counted).
  // Derived rows of options.augment added to the training folds and the final model.
  int64_t augmented_rows = 0;
  // Derived rows of the split not trained on: another augmentation than options.augment (any,
  // without it), or an original that is not a training row (its image failed).
  int64_t augmented_rows_unused = 0;
  int dimension = 0;
  int threads_used = 1;
  std::vector<CrossValidationPoint> cross_validation;  // Empty with folds 0.
  int64_t cv_groups = 0;           // Groups the folds were dealt by; 0 = by row (or no CV).
  std::vector<int64_t> fold_rows;  // Rows in each fold; empty with folds 0.
  double chosen_c = 0;
  int support_vectors = 0;  // Support vectors of the final model: distinct ones over all pairs
                            // (one-vs-one), the most of any one binary (one-vs-rest).
  double cross_validation_seconds = 0;  // Wall time.
  double final_training_seconds = 0;    // Wall time, including the Platt fit.
  double total_seconds = 0;

  // A few lines: rows per class, the derived rows added or left unused (when there are any),
  // how the folds were dealt (by group or by row), CV accuracy per C (the chosen one marked),
  // the chosen C.
  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

struct TrainedClassifier {
  LinearClassifier classifier;
  TrainingSummary summary;
};

// Trains on the rows of `set` whose split is options.split. `source` names the data in error
// messages (e.g. the cache path). Throws UsageError for bad options and InputError naming the
// source (and row or class) for: an inconsistent set (CheckFeatureSet: NaN, dimension mismatch,
// bad label), fewer than two classes, no rows in the split (listing the splits present), a class
// without training rows, a class with fewer rows than folds, and, when folds are dealt by group,
// a class with fewer groups than folds; and, with options.augment, for a derived row whose id
// does not end in "#<augmentation>" or whose class is not its original's. Throws CancelledError
// when `cancel` fires. `progress` gets one item per CV task and one for the final training.
TrainedClassifier TrainLinearSvm(const FeatureSet& set, const TrainingOptions& options,
                                 const std::string& source = "feature set",
                                 ProgressReporter* progress = nullptr,
                                 const CancellationToken* cancel = nullptr);

// The folds TrainLinearSvm deals for `set` and `options` (options.folds >= 2): the rows of
// options.split, by group when any of them has one. Throws what TrainLinearSvm throws for the
// set and its training rows, and UsageError for folds 0.
FoldAssignment CrossValidationFolds(const FeatureSet& set,
                                    const TrainingOptions& options,
                                    const std::string& source = "feature set");

// TrainLinearSvm with the folds given instead of dealt, e.g. the same folds for the caches of
// several feature recipes of one dataset, so that their cross-validation points are paired.
// `folds` must name the rows of options.split in order (ids) and have folds.folds ==
// options.folds, every fold holding a row; the group-count check is the caller's, the summary's
// cv_groups is folds.groups. Throws InputError naming the source for folds of other rows, a fold
// outside 0 .. folds-1 or an empty fold, and a class without rows in some fold's training part;
// else as TrainLinearSvm.
TrainedClassifier TrainLinearSvmWithFolds(const FeatureSet& set,
                                          const TrainingOptions& options,
                                          const FoldAssignment& folds,
                                          const std::string& source = "feature set",
                                          ProgressReporter* progress = nullptr,
                                          const CancellationToken* cancel = nullptr);

// One solver run at a fixed C on raw feature rows (normalisation fitted on them; no CV, no
// Platt). `labels` index `class_names`; every class must have rows. The building block of
// TrainLinearSvm, public for tests and benchmarks. `support_vectors`, when given, receives the
// number of support vectors as TrainingSummary::support_vectors counts them.
LinearClassifier TrainLinearSvmAtC(const cv::Mat& features, const std::vector<int>& labels,
                                   const std::vector<std::string>& class_names, double c,
                                   const TrainingOptions& options, int* support_vectors = nullptr);

}  // namespace woc
