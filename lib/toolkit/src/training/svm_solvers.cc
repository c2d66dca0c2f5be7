// The solvers behind TrainLinearSvmAtC: libsvm's C-SVC and OpenCV's cv::ml::SVM, each collapsed
// to one weight vector and bias per binary classifier. (TrainLinearSvmAtC is declared in
// svm_training.h, beside the options it takes.)
#include <algorithm>
#include <libsvm/svm.h>
#include <map>
#include <mutex>
#include <opencv2/ml.hpp>
#include <set>

#include "woc/runtime/base/error.h"
#include "woc/toolkit/training/svm_training.h"

namespace woc {
namespace {

void SilentPrint(const char*) {}

void SilenceLibsvm() {
  static std::once_flag once;
  std::call_once(once, [] { svm_set_print_string_function(&SilentPrint); });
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
}  // namespace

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
}  // namespace woc
