#include "woc/runtime/classification/linear_classifier.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr double kMinPairwiseProbability = 1e-7;  // libsvm's clamp, keeps the coupling stable.

bool AllFinite(const float* values, size_t count) {
  for (size_t i = 0; i < count; ++i) {
    if (!std::isfinite(values[i])) return false;
  }
  return true;
}

}  // namespace

std::string_view ToString(ClassifierScheme scheme) {
  switch (scheme) {
    case ClassifierScheme::kOneVsOne:
      return "one_vs_one";
    case ClassifierScheme::kOneVsRest:
      return "one_vs_rest";
  }
  return "unknown";
}

ClassifierScheme ParseClassifierScheme(std::string_view text) {
  if (text == "one_vs_one") return ClassifierScheme::kOneVsOne;
  if (text == "one_vs_rest") return ClassifierScheme::kOneVsRest;
  throw InputError(ExpectedFound("a scheme (one_vs_one, one_vs_rest)", "'" + std::string(text) + "'"));
}

std::string_view ToString(FeatureNormalization normalization) {
  switch (normalization) {
    case FeatureNormalization::kNone:
      return "none";
    case FeatureNormalization::kL2:
      return "l2";
    case FeatureNormalization::kStandardize:
      return "standardize";
  }
  return "unknown";
}

FeatureNormalization ParseFeatureNormalization(std::string_view text) {
  if (text == "none") return FeatureNormalization::kNone;
  if (text == "l2") return FeatureNormalization::kL2;
  if (text == "standardize") return FeatureNormalization::kStandardize;
  throw InputError(ExpectedFound("a normalization (none, l2, standardize)",
                                 "'" + std::string(text) + "'"));
}

FeatureNormalizer FeatureNormalizer::L2() {
  FeatureNormalizer normalizer;
  normalizer.method_ = FeatureNormalization::kL2;
  return normalizer;
}

FeatureNormalizer FeatureNormalizer::Standardize(std::vector<float> mean,
                                                 std::vector<float> stddev) {
  if (mean.size() != stddev.size() || mean.empty()) {
    throw InputError(ExpectedFound("as many means as standard deviations (at least one)",
                                   std::to_string(mean.size()) + " means and " +
                                       std::to_string(stddev.size()) + " standard deviations"));
  }
  for (size_t i = 0; i < mean.size(); ++i) {
    if (!std::isfinite(mean[i]) || !std::isfinite(stddev[i]) || !(stddev[i] > 0)) {
      throw InputError(ExpectedFound("a finite mean and a standard deviation > 0",
                                     "mean " + std::to_string(mean[i]) + ", stddev " +
                                         std::to_string(stddev[i])),
                       {"", 0, "dimension " + std::to_string(i)});
    }
  }
  FeatureNormalizer normalizer;
  normalizer.method_ = FeatureNormalization::kStandardize;
  normalizer.inverse_stddev_.resize(stddev.size());
  for (size_t i = 0; i < stddev.size(); ++i) normalizer.inverse_stddev_[i] = 1.0f / stddev[i];
  normalizer.mean_ = std::move(mean);
  normalizer.stddev_ = std::move(stddev);
  return normalizer;
}

FeatureNormalizer FeatureNormalizer::Fit(FeatureNormalization method, const cv::Mat& features) {
  if (features.empty() || features.type() != CV_32F) {
    throw InputError(ExpectedFound("a non-empty CV_32F feature matrix to fit the normalisation",
                                   std::to_string(features.rows) + " x " +
                                       std::to_string(features.cols) + " of type " +
                                       std::to_string(features.type())));
  }
  switch (method) {
    case FeatureNormalization::kNone:
      return FeatureNormalizer();
    case FeatureNormalization::kL2:
      return L2();
    case FeatureNormalization::kStandardize:
      break;
  }
  // Accumulate in double: float sums over thousands of rows lose digits that matter here.
  const int dimension = features.cols;
  std::vector<double> sum(dimension, 0.0);
  std::vector<double> sum_squares(dimension, 0.0);
  for (int r = 0; r < features.rows; ++r) {
    const float* row = features.ptr<float>(r);
    for (int c = 0; c < dimension; ++c) sum[c] += row[c];
  }
  std::vector<float> mean(dimension);
  for (int c = 0; c < dimension; ++c) mean[c] = static_cast<float>(sum[c] / features.rows);
  for (int r = 0; r < features.rows; ++r) {
    const float* row = features.ptr<float>(r);
    for (int c = 0; c < dimension; ++c) {
      const double d = static_cast<double>(row[c]) - mean[c];
      sum_squares[c] += d * d;
    }
  }
  std::vector<float> stddev(dimension);
  for (int c = 0; c < dimension; ++c) {
    const double sd = std::sqrt(sum_squares[c] / features.rows);
    stddev[c] = sd < 1e-6 ? 1.0f : static_cast<float>(sd);
  }
  return Standardize(std::move(mean), std::move(stddev));
}

void FeatureNormalizer::Apply(float* values, int dimension) const {
  switch (method_) {
    case FeatureNormalization::kNone:
      return;
    case FeatureNormalization::kL2: {
      double norm = 0;
      for (int i = 0; i < dimension; ++i) norm += static_cast<double>(values[i]) * values[i];
      norm = std::sqrt(norm);
      if (norm > 0) {
        const float scale = static_cast<float>(1.0 / norm);
        for (int i = 0; i < dimension; ++i) values[i] *= scale;
      }
      return;
    }
    case FeatureNormalization::kStandardize:
      WOC_CHECK(dimension == this->dimension(), "normaliser applied to a vector of another length");
      for (int i = 0; i < dimension; ++i) values[i] = (values[i] - mean_[i]) * inverse_stddev_[i];
      return;
  }
}

cv::Mat FeatureNormalizer::Apply(const cv::Mat& features) const {
  WOC_CHECK(features.type() == CV_32F || features.empty(), "features must be CV_32F");
  cv::Mat normalised = features.clone();
  for (int r = 0; r < normalised.rows; ++r) Apply(normalised.ptr<float>(r), normalised.cols);
  return normalised;
}

double SigmoidProbability(double decision, const PlattSigmoid& sigmoid) {
  const double f = decision * sigmoid.a + sigmoid.b;
  // Both branches compute 1 / (1 + exp(f)); each avoids exp of a large positive number.
  if (f >= 0) {
    const double e = std::exp(-f);
    return e / (1.0 + e);
  }
  return 1.0 / (1.0 + std::exp(f));
}

std::vector<double> CouplePairwiseProbabilities(const std::vector<std::vector<double>>& pairwise) {
  const int k = static_cast<int>(pairwise.size());
  for (const auto& row : pairwise) WOC_CHECK(static_cast<int>(row.size()) == k, "not square");
  if (k == 0) return {};
  if (k == 1) return {1.0};
  if (k == 2) return {pairwise[0][1], pairwise[1][0]};  // The exact minimiser for two classes.

  // Minimise p' Q p subject to sum(p) = 1, where Q collects the squared disagreement of p with
  // every pairwise estimate; solved by cyclic coordinate updates that keep sum(p) = 1.
  std::vector<std::vector<double>> q(k, std::vector<double>(k, 0.0));
  for (int t = 0; t < k; ++t) {
    for (int j = 0; j < k; ++j) {
      if (j == t) continue;
      q[t][t] += pairwise[j][t] * pairwise[j][t];
      q[t][j] = -pairwise[j][t] * pairwise[t][j];
    }
  }
  std::vector<double> p(k, 1.0 / k);
  std::vector<double> qp(k, 0.0);
  const int max_iterations = std::max(100, k);
  const double tolerance = 0.005 / k;
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    double pqp = 0;
    for (int t = 0; t < k; ++t) {
      qp[t] = 0;
      for (int j = 0; j < k; ++j) qp[t] += q[t][j] * p[j];
      pqp += p[t] * qp[t];
    }
    double max_error = 0;
    for (int t = 0; t < k; ++t) max_error = std::max(max_error, std::abs(qp[t] - pqp));
    if (max_error < tolerance) break;
    for (int t = 0; t < k; ++t) {
      const double diff = (pqp - qp[t]) / q[t][t];
      p[t] += diff;
      pqp = (pqp + diff * (diff * q[t][t] + 2 * qp[t])) / ((1 + diff) * (1 + diff));
      for (int j = 0; j < k; ++j) {
        qp[j] = (qp[j] + diff * q[t][j]) / (1 + diff);
        p[j] /= (1 + diff);
      }
    }
  }
  return p;
}

LinearClassifier::LinearClassifier(std::vector<std::string> class_names, ClassifierScheme scheme,
                                   FeatureNormalizer normalizer, WeightMatrix weights,
                                   Eigen::VectorXd bias, std::vector<PlattSigmoid> platt)
    : class_names_(std::move(class_names)),
      scheme_(scheme),
      normalizer_(std::move(normalizer)),
      weights_(std::move(weights)),
      bias_(std::move(bias)),
      platt_(std::move(platt)) {
  if (class_names_.size() < 2) {
    throw InputError(ExpectedFound("at least 2 classes", std::to_string(class_names_.size())));
  }
  std::set<std::string> seen;
  for (const std::string& name : class_names_) {
    if (name.empty()) throw InputError("a class name is empty");
    if (!seen.insert(name).second) throw InputError("class '" + name + "' appears twice");
  }
  problems_ = BinaryProblems(scheme_, num_classes());
  if (static_cast<size_t>(weights_.rows()) != problems_.size() || weights_.cols() < 1) {
    throw InputError(ExpectedFound(std::to_string(problems_.size()) + " weight vectors for " +
                                       std::to_string(class_names_.size()) + " classes (" +
                                       std::string(ToString(scheme_)) + ")",
                                   std::to_string(weights_.rows()) + " x " +
                                       std::to_string(weights_.cols()) + " weights"));
  }
  if (static_cast<size_t>(bias_.size()) != problems_.size()) {
    throw InputError(ExpectedFound(std::to_string(problems_.size()) + " biases",
                                   std::to_string(bias_.size())));
  }
  if (!platt_.empty() && platt_.size() != problems_.size()) {
    throw InputError(ExpectedFound("no Platt sigmoids or " + std::to_string(problems_.size()),
                                   std::to_string(platt_.size())));
  }
  if (normalizer_.dimension() != 0 && normalizer_.dimension() != weights_.cols()) {
    throw InputError(ExpectedFound("a normalisation of dimension " + std::to_string(weights_.cols()),
                                   std::to_string(normalizer_.dimension())));
  }
  if (!AllFinite(weights_.data(), static_cast<size_t>(weights_.size())) || !bias_.allFinite()) {
    throw InputError("a weight or bias is not finite");
  }
  for (const PlattSigmoid& sigmoid : platt_) {
    if (!std::isfinite(sigmoid.a) || !std::isfinite(sigmoid.b)) {
      throw InputError("a Platt sigmoid parameter is not finite");
    }
  }
}

std::vector<BinaryProblem> LinearClassifier::BinaryProblems(ClassifierScheme scheme,
                                                           int num_classes) {
  std::vector<BinaryProblem> problems;
  if (scheme == ClassifierScheme::kOneVsOne) {
    for (int a = 0; a < num_classes; ++a) {
      for (int b = a + 1; b < num_classes; ++b) problems.push_back({a, b});
    }
  } else {
    for (int a = 0; a < num_classes; ++a) problems.push_back({a, -1});
  }
  return problems;
}

int LinearClassifier::ClassIndex(std::string_view class_name) const {
  for (size_t i = 0; i < class_names_.size(); ++i) {
    if (class_names_[i] == class_name) return static_cast<int>(i);
  }
  return -1;
}

void LinearClassifier::CheckFeatures(const cv::Mat& features) const {
  if (features.type() != CV_32F || features.cols != dimension()) {
    throw InputError(ExpectedFound("CV_32F features of dimension " + std::to_string(dimension()),
                                   std::to_string(features.rows) + " x " +
                                       std::to_string(features.cols) + " of type " +
                                       std::to_string(features.type())));
  }
}

LinearPrediction LinearClassifier::Predict(const float* features, int dimension,
                                           const std::vector<int>* candidates) const {
  if (dimension != this->dimension()) {
    throw InputError(ExpectedFound("a feature vector of dimension " +
                                       std::to_string(this->dimension()),
                                   std::to_string(dimension)));
  }
  Eigen::VectorXf x = Eigen::Map<const Eigen::VectorXf>(features, dimension);
  normalizer_.Apply(x.data(), dimension);
  const Eigen::VectorXd decisions = (weights_ * x).cast<double>() + bias_;
  return Decide(std::vector<double>(decisions.data(), decisions.data() + decisions.size()),
                candidates);
}

LinearPrediction LinearClassifier::Predict(const cv::Mat& feature,
                                           const std::vector<int>* candidates) const {
  if (feature.type() != CV_32F || feature.total() != static_cast<size_t>(dimension()) ||
      (feature.rows != 1 && feature.cols != 1)) {
    throw InputError(ExpectedFound("a 1 x " + std::to_string(dimension()) + " CV_32F feature vector",
                                   std::to_string(feature.rows) + " x " +
                                       std::to_string(feature.cols) + " of type " +
                                       std::to_string(feature.type())));
  }
  const cv::Mat contiguous = feature.isContinuous() ? feature : feature.clone();
  return Predict(contiguous.ptr<float>(), dimension(), candidates);
}

Eigen::MatrixXd LinearClassifier::DecisionValues(const cv::Mat& features) const {
  CheckFeatures(features);
  const cv::Mat normalised = normalizer_.Apply(features);
  using RowMajorMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::Map<const RowMajorMatrix> x(normalised.ptr<float>(), normalised.rows,
                                           normalised.cols);
  Eigen::MatrixXd decisions = (x * weights_.transpose()).cast<double>();
  decisions.rowwise() += bias_.transpose();
  return decisions;
}

std::vector<LinearPrediction> LinearClassifier::PredictBatch(const cv::Mat& features) const {
  const Eigen::MatrixXd decisions = DecisionValues(features);
  std::vector<LinearPrediction> predictions;
  predictions.reserve(static_cast<size_t>(decisions.rows()));
  std::vector<double> row(static_cast<size_t>(decisions.cols()));
  for (Eigen::Index r = 0; r < decisions.rows(); ++r) {
    for (Eigen::Index c = 0; c < decisions.cols(); ++c) row[c] = decisions(r, c);
    predictions.push_back(Decide(row, nullptr));
  }
  return predictions;
}

std::vector<int> LinearClassifier::PredictClasses(const cv::Mat& features) const {
  std::vector<int> classes;
  for (const LinearPrediction& prediction : PredictBatch(features)) {
    classes.push_back(prediction.class_index);
  }
  return classes;
}

LinearPrediction LinearClassifier::Decide(std::vector<double> decision_values,
                                          const std::vector<int>* candidates) const {
  const int k = num_classes();
  std::vector<char> allowed(k, candidates == nullptr ? 1 : 0);
  if (candidates != nullptr) {
    for (const int c : *candidates) {
      if (c < 0 || c >= k) {
        throw InputError(ExpectedFound("candidate class indices below " + std::to_string(k),
                                       std::to_string(c)));
      }
      allowed[c] = 1;
    }
  }
  LinearPrediction prediction;
  prediction.votes.assign(k, 0);
  prediction.decision_values = std::move(decision_values);
  const std::vector<double>& d = prediction.decision_values;

  if (scheme_ == ClassifierScheme::kOneVsOne) {
    for (size_t i = 0; i < problems_.size(); ++i) {
      const BinaryProblem& pair = problems_[i];
      if (!allowed[pair.positive] || !allowed[pair.negative]) continue;
      ++prediction.votes[d[i] > 0 ? pair.positive : pair.negative];
    }
    for (int c = 0; c < k; ++c) {
      if (allowed[c] && (prediction.class_index < 0 ||
                         prediction.votes[c] > prediction.votes[prediction.class_index])) {
        prediction.class_index = c;
      }
    }
  } else {
    for (int c = 0; c < k; ++c) {
      if (allowed[c] && (prediction.class_index < 0 || d[c] > d[prediction.class_index])) {
        prediction.class_index = c;
      }
    }
    if (prediction.class_index >= 0) prediction.votes[prediction.class_index] = 1;
  }

  if (has_probabilities() && prediction.class_index >= 0) {
    std::vector<int> members;
    for (int c = 0; c < k; ++c) {
      if (allowed[c]) members.push_back(c);
    }
    prediction.probabilities.assign(k, 0.0);
    if (scheme_ == ClassifierScheme::kOneVsOne) {
      // Pairwise probabilities among the candidates only, then coupled.
      std::vector<int> position(k, -1);
      for (size_t m = 0; m < members.size(); ++m) position[members[m]] = static_cast<int>(m);
      std::vector<std::vector<double>> pairwise(members.size(),
                                                std::vector<double>(members.size(), 0.0));
      for (size_t i = 0; i < problems_.size(); ++i) {
        const int a = position[problems_[i].positive];
        const int b = position[problems_[i].negative];
        if (a < 0 || b < 0) continue;
        const double r = std::clamp(SigmoidProbability(d[i], platt_[i]), kMinPairwiseProbability,
                                    1 - kMinPairwiseProbability);
        pairwise[a][b] = r;
        pairwise[b][a] = 1 - r;
      }
      const std::vector<double> p = CouplePairwiseProbabilities(pairwise);
      for (size_t m = 0; m < members.size(); ++m) prediction.probabilities[members[m]] = p[m];
    } else {
      double sum = 0;
      for (const int c : members) {
        prediction.probabilities[c] = SigmoidProbability(d[c], platt_[c]);
        sum += prediction.probabilities[c];
      }
      for (const int c : members) {
        prediction.probabilities[c] =
            sum > 0 ? prediction.probabilities[c] / sum : 1.0 / members.size();
      }
    }
  }
  return prediction;
}

}  // namespace woc
