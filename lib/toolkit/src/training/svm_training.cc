#include "woc/toolkit/training/svm_training.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <libsvm/svm.h>
#include <map>
#include <mutex>
#include <opencv2/ml.hpp>
#include <random>
#include <set>
#include <sstream>
#include <unordered_map>

#include "woc/internal/parallel.h"
#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/threading.h"

namespace woc {
namespace {

using internal::Stopwatch;

void SilentPrint(const char*) {}

void SilenceLibsvm() {
  static std::once_flag once;
  std::call_once(once, [] { svm_set_print_string_function(&SilentPrint); });
}

// A portable shuffle: std::shuffle's algorithm differs between standard libraries, and the
// folds must be the same everywhere for a given seed.
void DeterministicShuffle(std::vector<int>& values, std::mt19937_64& rng) {
  for (size_t i = values.size(); i > 1; --i) {
    const size_t j = static_cast<size_t>(rng() % i);
    std::swap(values[i - 1], values[j]);
  }
}

// Per-class weights multiplying C: n / (K * n_class) for "balanced", 1 otherwise.
std::vector<double> ClassWeights(const std::vector<int>& labels,
                                 int num_classes,
                                 ClassWeighting weighting) {
  std::vector<double> weights(num_classes, 1.0);
  if (weighting == ClassWeighting::kNone) return weights;
  std::vector<double> counts(num_classes, 0.0);
  for (const int label : labels) counts[label] += 1;
  for (int c = 0; c < num_classes; ++c) {
    weights[c] = counts[c] > 0 ? labels.size() / (num_classes * counts[c]) : 1.0;
  }
  return weights;
}

// One binary or multi-class decision function in the solver's own terms: decision > 0 means
// class `positive` (a label of the training call).
struct CollapsedFunction {
  int positive = 0;
  int negative = 0;
  Eigen::VectorXd w;
  double b = 0;
};

// ---- libsvm ----

// Sparse libsvm rows of a dense CV_32F matrix (zeros are skipped, as libsvm allows).
struct LibsvmRows {
  std::vector<svm_node> nodes;
  std::vector<svm_node*> rows;
};

LibsvmRows MakeLibsvmRows(const cv::Mat& x) {
  LibsvmRows out;
  size_t nonzero = 0;
  for (int r = 0; r < x.rows; ++r) {
    const float* row = x.ptr<float>(r);
    for (int c = 0; c < x.cols; ++c) nonzero += row[c] != 0.0f;
  }
  out.nodes.reserve(nonzero + x.rows);
  std::vector<size_t> starts;
  for (int r = 0; r < x.rows; ++r) {
    starts.push_back(out.nodes.size());
    const float* row = x.ptr<float>(r);
    for (int c = 0; c < x.cols; ++c) {
      if (row[c] != 0.0f) out.nodes.push_back({c + 1, static_cast<double>(row[c])});
    }
    out.nodes.push_back({-1, 0.0});
  }
  for (const size_t start : starts) out.rows.push_back(out.nodes.data() + start);
  return out;
}

struct LibsvmModelDeleter {
  void operator()(svm_model* model) const { svm_free_and_destroy_model(&model); }
};

// Trains libsvm on rows `x` with integer labels; returns one function per pair of the model's
// labels, in the model's order, decision > 0 meaning the first label of the pair.
std::vector<CollapsedFunction> TrainLibsvm(const cv::Mat& x,
                                           const std::vector<int>& labels,
                                           const std::map<int, double>& weight_by_label,
                                           double c,
                                           const TrainingOptions& options,
                                           int* support_vectors) {
  SilenceLibsvm();
  // Rows grouped by label in label order, so libsvm's label order is ascending and its
  // tie-breaking matches LinearClassifier's; libsvm groups rows by class internally anyway.
  std::vector<int> order(labels.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return labels[a] < labels[b]; });
  cv::Mat sorted(x.rows, x.cols, CV_32F);
  std::vector<double> y(labels.size());
  for (size_t i = 0; i < order.size(); ++i) {
    x.row(order[i]).copyTo(sorted.row(static_cast<int>(i)));
    y[i] = labels[order[i]];
  }
  LibsvmRows rows = MakeLibsvmRows(sorted);
  svm_problem problem{};
  problem.l = static_cast<int>(y.size());
  problem.y = y.data();
  problem.x = rows.rows.data();

  std::vector<int> weight_labels;
  std::vector<double> weights;
  for (const auto& [label, weight] : weight_by_label) {
    weight_labels.push_back(label);
    weights.push_back(weight);
  }
  svm_parameter parameter{};
  parameter.svm_type = C_SVC;
  parameter.kernel_type = LINEAR;
  parameter.cache_size = options.cache_mb;
  parameter.eps = options.tolerance;
  parameter.C = c;
  parameter.nr_weight = static_cast<int>(weights.size());
  parameter.weight_label = weight_labels.data();
  parameter.weight = weights.data();
  parameter.shrinking = 1;
  parameter.probability = 0;
  if (const char* message = svm_check_parameter(&problem, &parameter)) {
    throw InputError(std::string("libsvm refused the parameters: ") + message);
  }
  std::unique_ptr<svm_model, LibsvmModelDeleter> model(svm_train(&problem, &parameter));
  WOC_CHECK(model != nullptr, "svm_train returned no model");
  const int k = model->nr_class;
  if (support_vectors != nullptr) *support_vectors = model->l;
  std::vector<int> start(k, 0);
  for (int i = 1; i < k; ++i) start[i] = start[i - 1] + model->nSV[i - 1];

  // For the pair (i, j) the coefficients of class i's support vectors are in row j-1 of
  // sv_coef and those of class j's in row i; decision = sum coef * <sv, x> - rho.
  std::vector<CollapsedFunction> functions;
  int pair = 0;
  for (int i = 0; i < k; ++i) {
    for (int j = i + 1; j < k; ++j, ++pair) {
      CollapsedFunction f;
      f.positive = model->label[i];
      f.negative = model->label[j];
      f.w = Eigen::VectorXd::Zero(x.cols);
      const auto add = [&](int first, int count, int coef_row) {
        for (int s = first; s < first + count; ++s) {
          const double coef = model->sv_coef[coef_row][s];
          for (const svm_node* node = model->SV[s]; node->index != -1; ++node) {
            f.w(node->index - 1) += coef * node->value;
          }
        }
      };
      add(start[i], model->nSV[i], j - 1);
      add(start[j], model->nSV[j], i);
      f.b = -model->rho[pair];
      functions.push_back(std::move(f));
    }
  }
  return functions;
}

// ---- OpenCV ----

std::vector<CollapsedFunction> TrainOpencv(const cv::Mat& x,
                                           const std::vector<int>& labels,
                                           const std::map<int, double>& weight_by_label,
                                           double c,
                                           const TrainingOptions& options,
                                           int* support_vectors) {
  cv::Ptr<cv::ml::SVM> svm = cv::ml::SVM::create();
  svm->setType(cv::ml::SVM::C_SVC);
  svm->setKernel(cv::ml::SVM::LINEAR);
  svm->setC(c);
  // OpenCV's default stops after 1000 iterations, long before convergence on real features;
  // stop on the tolerance alone, like libsvm.
  svm->setTermCriteria(cv::TermCriteria(
      cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 10000000, options.tolerance));
  // OpenCV orders its classes by ascending label; class weights follow that order.
  std::vector<int> sorted_labels;
  for (const auto& [label, weight] : weight_by_label) sorted_labels.push_back(label);
  bool weighted = false;
  cv::Mat class_weights(1, static_cast<int>(weight_by_label.size()), CV_64F);
  int column = 0;
  for (const auto& [label, weight] : weight_by_label) {
    class_weights.at<double>(0, column++) = weight;
    weighted = weighted || weight != 1.0;
  }
  if (weighted) svm->setClassWeights(class_weights);
  cv::Mat responses(static_cast<int>(labels.size()), 1, CV_32S);
  for (size_t i = 0; i < labels.size(); ++i) responses.at<int>(static_cast<int>(i)) = labels[i];
  svm->train(cv::ml::TrainData::create(x, cv::ml::ROW_SAMPLE, responses));
  WOC_CHECK(svm->isTrained(), "OpenCV SVM did not train");
  if (support_vectors != nullptr) {
    const cv::Mat uncompressed = svm->getUncompressedSupportVectors();
    *support_vectors = uncompressed.empty() ? svm->getSupportVectors().rows : uncompressed.rows;
  }
  const cv::Mat sv = svm->getSupportVectors();
  const int k = static_cast<int>(sorted_labels.size());
  std::vector<CollapsedFunction> functions;
  int index = 0;
  for (int i = 0; i < k; ++i) {
    for (int j = i + 1; j < k; ++j, ++index) {
      cv::Mat alpha, sv_index;
      const double rho = svm->getDecisionFunction(index, alpha, sv_index);
      CollapsedFunction f;
      f.positive = sorted_labels[i];
      f.negative = sorted_labels[j];
      f.w = Eigen::VectorXd::Zero(x.cols);
      for (int s = 0; s < static_cast<int>(alpha.total()); ++s) {
        const double a = alpha.at<double>(s);
        const float* v = sv.ptr<float>(sv_index.at<int>(s));
        for (int col = 0; col < x.cols; ++col) f.w(col) += a * v[col];
      }
      f.b = -rho;
      functions.push_back(std::move(f));
    }
  }
  return functions;
}

std::vector<CollapsedFunction> TrainSolver(const cv::Mat& x,
                                           const std::vector<int>& labels,
                                           const std::map<int, double>& weight_by_label,
                                           double c,
                                           const TrainingOptions& options,
                                           int* support_vectors) {
  return options.trainer == SvmTrainer::kLibsvm
             ? TrainLibsvm(x, labels, weight_by_label, c, options, support_vectors)
             : TrainOpencv(x, labels, weight_by_label, c, options, support_vectors);
}

// Chooses the function for (positive, negative) among a solver's pairs, flipping its sign when
// the solver has the pair the other way round.
void StoreFunction(const std::vector<CollapsedFunction>& functions,
                   int positive,
                   int negative,
                   LinearClassifier::WeightMatrix& weights,
                   Eigen::VectorXd& bias,
                   int row) {
  for (const CollapsedFunction& f : functions) {
    double sign = 0;
    if (f.positive == positive && f.negative == negative) sign = 1;
    if (f.positive == negative && f.negative == positive) sign = -1;
    if (sign == 0) continue;
    weights.row(row) = (sign * f.w).cast<float>().transpose();
    bias(row) = sign * f.b;
    return;
  }
  WOC_CHECK(false, "the solver returned no function for a pair");
}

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

std::string_view ToString(SvmTrainer trainer) {
  return trainer == SvmTrainer::kLibsvm ? "libsvm" : "opencv";
}

SvmTrainer ParseSvmTrainer(std::string_view text) {
  if (text == "libsvm") return SvmTrainer::kLibsvm;
  if (text == "opencv") return SvmTrainer::kOpencv;
  throw InputError(ExpectedFound("a trainer (libsvm, opencv)", "'" + std::string(text) + "'"));
}

std::string_view ToString(ClassWeighting weighting) {
  return weighting == ClassWeighting::kNone ? "none" : "balanced";
}

ClassWeighting ParseClassWeighting(std::string_view text) {
  if (text == "none") return ClassWeighting::kNone;
  if (text == "balanced") return ClassWeighting::kBalanced;
  throw InputError(ExpectedFound("class weights (none, balanced)", "'" + std::string(text) + "'"));
}

std::string_view ToString(CvMetric metric) {
  return metric == CvMetric::kAccuracy ? "accuracy" : "balanced_accuracy";
}

CvMetric ParseCvMetric(std::string_view text) {
  if (text == "accuracy") return CvMetric::kAccuracy;
  if (text == "balanced_accuracy") return CvMetric::kBalancedAccuracy;
  throw InputError(
      ExpectedFound("a CV metric (accuracy, balanced_accuracy)", "'" + std::string(text) + "'"));
}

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

std::vector<int> StratifiedFolds(const std::vector<int>& labels,
                                 int num_classes,
                                 int folds,
                                 uint64_t seed) {
  WOC_CHECK(folds >= 1, "folds must be positive");
  std::vector<int> fold(labels.size(), 0);
  std::mt19937_64 rng(seed);
  int next = 0;
  for (int c = 0; c < num_classes; ++c) {
    std::vector<int> members;
    for (size_t i = 0; i < labels.size(); ++i) {
      if (labels[i] == c) members.push_back(static_cast<int>(i));
    }
    DeterministicShuffle(members, rng);
    for (const int row : members) {
      fold[row] = next;
      next = (next + 1) % folds;
    }
  }
  return fold;
}

namespace {

// The rows of each group, groups in the order they first appear; a row of group "" is a group
// of its own.
std::vector<std::vector<int>> GroupMembers(const std::vector<std::string>& groups) {
  std::vector<std::vector<int>> members;
  std::unordered_map<std::string, size_t> index;
  for (size_t i = 0; i < groups.size(); ++i) {
    if (groups[i].empty()) {
      members.push_back({static_cast<int>(i)});
      continue;
    }
    const auto [it, inserted] = index.emplace(groups[i], members.size());
    if (inserted) members.emplace_back();
    members[it->second].push_back(static_cast<int>(i));
  }
  return members;
}

bool AnyGroup(const std::vector<std::string>& groups) {
  return std::any_of(groups.begin(), groups.end(), [](const std::string& g) { return !g.empty(); });
}

// Deals whole groups to folds; see StratifiedGroupFolds in the header for the rule.
class GroupDealer {
 public:
  GroupDealer(const std::vector<int>& labels, int num_classes, int folds)
      : labels_(labels),
        k_(num_classes),
        fold_counts_(static_cast<size_t>(folds), std::vector<int64_t>(num_classes, 0)),
        fold_rows_(static_cast<size_t>(folds), 0),
        weight_(num_classes, 0.0),
        target_(num_classes, 0.0) {
    std::vector<int64_t> totals(num_classes, 0);
    for (const int label : labels) ++totals[label];
    for (int c = 0; c < k_; ++c) {
      target_[c] = static_cast<double>(totals[c]) / folds;
      if (totals[c] > 0) weight_[c] = 1.0 / (target_[c] * target_[c]);
    }
  }

  // The fold group `members` goes to; its rows are counted there.
  int Deal(const std::vector<int>& members) {
    std::vector<int64_t> counts(k_, 0);
    for (const int row : members) ++counts[labels_[row]];
    int best = 0;
    double best_cost = 0;
    for (size_t f = 0; f < fold_counts_.size(); ++f) {
      const double cost = Cost(counts, fold_counts_[f]);
      if (f == 0 || cost < best_cost ||
          (cost == best_cost && fold_rows_[f] < fold_rows_[static_cast<size_t>(best)])) {
        best = static_cast<int>(f);
        best_cost = cost;
      }
    }
    for (int c = 0; c < k_; ++c) fold_counts_[static_cast<size_t>(best)][c] += counts[c];
    fold_rows_[static_cast<size_t>(best)] += static_cast<int64_t>(members.size());
    return best;
  }

 private:
  // How much the weighted squared deviation from the targets grows when `counts` join a fold:
  // (n + g - t)^2 - (n - t)^2 = g (2 (n - t) + g) per class.
  double Cost(const std::vector<int64_t>& counts, const std::vector<int64_t>& fold) const {
    double cost = 0;
    for (int c = 0; c < k_; ++c) {
      if (counts[c] == 0) continue;
      const double g = static_cast<double>(counts[c]);
      cost += weight_[c] * g * (2 * (static_cast<double>(fold[c]) - target_[c]) + g);
    }
    return cost;
  }

  const std::vector<int>& labels_;
  const int k_;
  std::vector<std::vector<int64_t>> fold_counts_;  // Per fold, rows per class.
  std::vector<int64_t> fold_rows_;
  std::vector<double> weight_;  // 1 / target^2 per class (0 for a class without rows).
  std::vector<double> target_;  // Rows per class / folds.
};

}  // namespace

std::vector<int> StratifiedGroupFolds(const std::vector<int>& labels,
                                      const std::vector<std::string>& groups,
                                      int num_classes,
                                      int folds,
                                      uint64_t seed) {
  WOC_CHECK(folds >= 1, "folds must be positive");
  WOC_CHECK(labels.size() == groups.size(), "labels and groups differ in length");
  for (const int label : labels) {
    WOC_CHECK(label >= 0 && label < num_classes, "label out of range");
  }
  // Dealt by row as before when nothing is grouped, so results without groups do not change.
  if (!AnyGroup(groups)) return StratifiedFolds(labels, num_classes, folds, seed);
  const std::vector<std::vector<int>> members = GroupMembers(groups);
  std::vector<int> order(members.size());
  for (size_t g = 0; g < order.size(); ++g) order[g] = static_cast<int>(g);
  std::mt19937_64 rng(seed);
  DeterministicShuffle(order, rng);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return members[static_cast<size_t>(a)].size() > members[static_cast<size_t>(b)].size();
  });
  GroupDealer dealer(labels, num_classes, folds);
  std::vector<int> fold(labels.size(), 0);
  for (const int g : order) {
    const int f = dealer.Deal(members[static_cast<size_t>(g)]);
    for (const int row : members[static_cast<size_t>(g)]) fold[static_cast<size_t>(row)] = f;
  }
  return fold;
}

std::vector<int64_t> GroupsPerClass(const std::vector<int>& labels,
                                    const std::vector<std::string>& groups,
                                    int num_classes) {
  WOC_CHECK(labels.size() == groups.size(), "labels and groups differ in length");
  std::vector<int64_t> count(num_classes, 0);
  for (const std::vector<int>& members : GroupMembers(groups)) {
    std::set<int> classes;
    for (const int row : members) classes.insert(labels[static_cast<size_t>(row)]);
    for (const int c : classes) {
      WOC_CHECK(c >= 0 && c < num_classes, "label out of range");
      ++count[c];
    }
  }
  return count;
}

PlattSigmoid FitPlattSigmoid(const std::vector<double>& decision_values,
                             const std::vector<char>& is_positive) {
  WOC_CHECK(decision_values.size() == is_positive.size(),
            "decision values and labels differ in length");
  const size_t n = decision_values.size();
  double prior1 = 0, prior0 = 0;
  for (const char positive : is_positive) (positive ? prior1 : prior0) += 1;
  // Smoothed targets (Platt 1999) keep the fit finite on separable data.
  const double high = (prior1 + 1) / (prior1 + 2);
  const double low = 1 / (prior0 + 2);
  std::vector<double> target(n);
  for (size_t i = 0; i < n; ++i) target[i] = is_positive[i] ? high : low;

  const auto objective = [&](double a, double b) {
    double f = 0;
    for (size_t i = 0; i < n; ++i) {
      const double z = decision_values[i] * a + b;
      f += z >= 0 ? target[i] * z + std::log1p(std::exp(-z))
                  : (target[i] - 1) * z + std::log1p(std::exp(z));
    }
    return f;
  };
  constexpr int kMaxIterations = 100;
  constexpr double kMinStep = 1e-10;
  constexpr double kSigma = 1e-12;  // Keeps the Hessian strictly positive definite.
  constexpr double kEpsilon = 1e-5;
  double a = 0;
  double b = std::log((prior0 + 1) / (prior1 + 1));
  double value = objective(a, b);
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    double h11 = kSigma, h22 = kSigma, h21 = 0, g1 = 0, g2 = 0;
    for (size_t i = 0; i < n; ++i) {
      const double z = decision_values[i] * a + b;
      double p, q;  // p = P(positive) = 1 / (1 + exp(z)), q = 1 - p.
      if (z >= 0) {
        p = std::exp(-z) / (1 + std::exp(-z));
        q = 1 / (1 + std::exp(-z));
      } else {
        p = 1 / (1 + std::exp(z));
        q = std::exp(z) / (1 + std::exp(z));
      }
      const double d2 = p * q;
      h11 += decision_values[i] * decision_values[i] * d2;
      h22 += d2;
      h21 += decision_values[i] * d2;
      const double d1 = target[i] - p;
      g1 += decision_values[i] * d1;
      g2 += d1;
    }
    if (std::abs(g1) < kEpsilon && std::abs(g2) < kEpsilon) break;
    const double det = h11 * h22 - h21 * h21;
    const double da = -(h22 * g1 - h21 * g2) / det;
    const double db = -(-h21 * g1 + h11 * g2) / det;
    const double gd = g1 * da + g2 * db;
    double step = 1;
    while (step >= kMinStep) {
      const double new_a = a + step * da;
      const double new_b = b + step * db;
      const double new_value = objective(new_a, new_b);
      if (new_value < value + 0.0001 * step * gd) {
        a = new_a;
        b = new_b;
        value = new_value;
        break;
      }
      step /= 2;
    }
    if (step < kMinStep) break;  // The line search failed: keep the best point found.
  }
  return {a, b};
}

LinearClassifier TrainLinearSvmAtC(const cv::Mat& features,
                                   const std::vector<int>& labels,
                                   const std::vector<std::string>& class_names,
                                   double c,
                                   const TrainingOptions& options,
                                   int* support_vectors) {
  const int k = static_cast<int>(class_names.size());
  WOC_CHECK(features.type() == CV_32F && features.rows == static_cast<int>(labels.size()),
            "features and labels disagree");
  WOC_CHECK(k >= 2, "training needs two classes");
  std::vector<int> counts(k, 0);
  for (const int label : labels) {
    WOC_CHECK(label >= 0 && label < k, "label out of range");
    ++counts[label];
  }
  for (int cls = 0; cls < k; ++cls) {
    if (counts[cls] == 0) throw InputError("class '" + class_names[cls] + "' has no training rows");
  }
  FeatureNormalizer normalizer = FeatureNormalizer::Fit(options.normalization, features);
  const cv::Mat x = normalizer.Apply(features);
  const std::vector<double> class_weight = ClassWeights(labels, k, options.class_weights);
  const auto problems = LinearClassifier::BinaryProblems(options.scheme, k);
  LinearClassifier::WeightMatrix weights(static_cast<Eigen::Index>(problems.size()), x.cols);
  Eigen::VectorXd bias(static_cast<Eigen::Index>(problems.size()));

  if (options.scheme == ClassifierScheme::kOneVsOne) {
    std::map<int, double> weight_by_label;
    for (int cls = 0; cls < k; ++cls) weight_by_label[cls] = class_weight[cls];
    const auto functions = TrainSolver(x, labels, weight_by_label, c, options, support_vectors);
    for (size_t p = 0; p < problems.size(); ++p) {
      StoreFunction(functions,
                    problems[p].positive,
                    problems[p].negative,
                    weights,
                    bias,
                    static_cast<int>(p));
    }
  } else {
    // One binary problem per class: label 1 for the class, 0 for the rest.
    std::set<int> distinct_support_vectors;
    int total_support_vectors = 0;
    for (int cls = 0; cls < k; ++cls) {
      std::vector<int> binary(labels.size());
      for (size_t i = 0; i < labels.size(); ++i) binary[i] = labels[i] == cls ? 1 : 0;
      std::map<int, double> weight_by_label{{1, 1.0}, {0, 1.0}};
      if (options.class_weights == ClassWeighting::kBalanced) {
        const double n = static_cast<double>(labels.size());
        weight_by_label[1] = n / (2.0 * counts[cls]);
        weight_by_label[0] = n / (2.0 * (n - counts[cls]));
      }
      int count = 0;
      const auto functions = TrainSolver(x, binary, weight_by_label, c, options, &count);
      total_support_vectors = std::max(total_support_vectors, count);
      StoreFunction(functions, 1, 0, weights, bias, cls);
    }
    // The binaries share rows as support vectors; the largest count is a lower bound of the
    // distinct ones and what matters for the kernel-evaluation cost comparison.
    if (support_vectors != nullptr) *support_vectors = total_support_vectors;
  }
  return LinearClassifier(
      class_names, options.scheme, std::move(normalizer), std::move(weights), std::move(bias));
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
    } else if (AnyGroup(groups_)) {
      CheckGroupsPerClass();
      fold_of_ = StratifiedGroupFolds(labels_, groups_, k_, options_.folds, options_.seed);
      summary_.cv_groups = static_cast<int64_t>(GroupMembers(groups_).size());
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
