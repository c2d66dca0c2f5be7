// The collapsed linear SVMs the truck evaluates: one weight vector and bias per binary
// classifier (w = sum_i alpha_i y_i x_i, computed once after training), so classifying a feature
// vector costs one dot product per binary classifier instead of one kernel per support vector.
//
// Two schemes:
//  * one-vs-one (the paper's, libsvm's): a classifier per pair of classes (a, b), a < b, in
//    libsvm's order (0,1), (0,2), ..., (0,K-1), (1,2), ...; a decision value > 0 is a vote for a,
//    otherwise for b; the class with most votes wins, ties going to the lower class index;
//  * one-vs-rest: a classifier per class (decision > 0 means "this class"); the largest decision
//    value wins.
// The features are normalised (none, L2 per vector, or standardised with the training mean and
// standard deviation) before the dot products, exactly as during training.
//
// Probability-like scores come from Platt sigmoids, one per binary classifier, when the model
// has them: for one-vs-one the pairwise probabilities are coupled into class probabilities with
// libsvm's method (Wu, Lin and Weng 2004, "second approach"); for one-vs-rest the per-class
// sigmoids are normalised to sum to 1.
//
// All const methods are thread-safe: a model may be shared by any number of threads.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace woc {

enum class ClassifierScheme { kOneVsOne, kOneVsRest };

// "one_vs_one", "one_vs_rest".
std::string_view ToString(ClassifierScheme scheme);
// Parses ToString's form; throws InputError listing the valid values.
ClassifierScheme ParseClassifierScheme(std::string_view text);

enum class FeatureNormalization { kNone, kL2, kStandardize };

// "none", "l2", "standardize".
std::string_view ToString(FeatureNormalization normalization);
// Parses ToString's form; throws InputError listing the valid values.
FeatureNormalization ParseFeatureNormalization(std::string_view text);

// The normalisation applied to every feature vector before classification.
class FeatureNormalizer {
 public:
  // No normalisation.
  FeatureNormalizer() = default;
  // L2: each vector divided by its Euclidean norm (an all-zero vector stays zero).
  static FeatureNormalizer L2();
  // Standardise: (x - mean) / stddev per dimension. Throws InputError when the sizes differ or a
  // value is not finite or a stddev is not > 0.
  static FeatureNormalizer Standardize(std::vector<float> mean, std::vector<float> stddev);
  // Fits `method` to the rows of a CV_32F matrix: for kStandardize the per-column mean and
  // population standard deviation; a column with a standard deviation below 1e-6 (constant in
  // the training data) gets stddev 1 so it only shifts. Throws InputError for an empty matrix.
  static FeatureNormalizer Fit(FeatureNormalization method, const cv::Mat& features);

  FeatureNormalization method() const { return method_; }
  const std::vector<float>& mean() const { return mean_; }      // Empty unless standardising.
  const std::vector<float>& stddev() const { return stddev_; }  // Empty unless standardising.
  // The dimension the normaliser needs, or 0 when it works on any (none, L2).
  int dimension() const { return static_cast<int>(mean_.size()); }

  // Normalises `dimension` values in place. The dimension must match (WOC_CHECK).
  void Apply(float* values, int dimension) const;
  // A normalised copy of a rows x dimension CV_32F matrix.
  cv::Mat Apply(const cv::Mat& features) const;

  bool operator==(const FeatureNormalizer& other) const {
    return method_ == other.method_ && mean_ == other.mean_ && stddev_ == other.stddev_;
  }

 private:
  FeatureNormalization method_ = FeatureNormalization::kNone;
  std::vector<float> mean_;
  std::vector<float> stddev_;
  std::vector<float> inverse_stddev_;
};

// One binary classifier: decision > 0 means `positive`; `negative` is the other class of a pair,
// or -1 ("the rest") for one-vs-rest.
struct BinaryProblem {
  int positive = 0;
  int negative = -1;

  bool operator==(const BinaryProblem& other) const {
    return positive == other.positive && negative == other.negative;
  }
};

// Platt's sigmoid as libsvm defines it: P(positive | f) = 1 / (1 + exp(a * f + b)).
struct PlattSigmoid {
  double a = 0;
  double b = 0;
};

// P(positive | decision) for a sigmoid, computed without overflow.
double SigmoidProbability(double decision, const PlattSigmoid& sigmoid);

// Couples pairwise probabilities into class probabilities with libsvm's iterative method:
// `pairwise[i][j]` is P(class i | class i or j) for i != j (the diagonal is ignored). Returns k
// probabilities that sum to 1. When the pairwise values are consistent (r_ij = p_i / (p_i + p_j)
// for some p) the result is that p, to within about 1e-3. WOC_CHECKs that the matrix is square.
std::vector<double> CouplePairwiseProbabilities(const std::vector<std::vector<double>>& pairwise);

// The outcome of classifying one feature vector.
struct LinearPrediction {
  int class_index = -1;                 // Winning class; -1 ("unknown") when no class may win.
  std::vector<int> votes;               // Per class: one-vs-one wins (among candidates);
                                        // one-vs-rest: 1 for the winner, else 0.
  std::vector<double> decision_values;  // Per binary classifier, in binary_problems() order.
  std::vector<double> probabilities;    // Per class, summing to 1 over the candidates (0 for the
                                        // others); empty when the model has no Platt sigmoids.
};

class LinearClassifier {
 public:
  using WeightMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

  // An empty model (no classes); only assignable.
  LinearClassifier() = default;
  // `weights` has one row per binary classifier (BinaryProblems(scheme, classes) order) and one
  // column per feature; `bias` one entry per row; `platt` is empty or one sigmoid per row. The
  // normaliser's dimension must be 0 or the weights' column count. Throws InputError when a size
  // disagrees, there are fewer than 2 classes, a class name is empty or repeated, or a weight,
  // bias or sigmoid is not finite.
  LinearClassifier(std::vector<std::string> class_names, ClassifierScheme scheme,
                   FeatureNormalizer normalizer, WeightMatrix weights, Eigen::VectorXd bias,
                   std::vector<PlattSigmoid> platt = {});

  // The binary classifiers a scheme uses for `num_classes` classes, in their fixed order.
  static std::vector<BinaryProblem> BinaryProblems(ClassifierScheme scheme, int num_classes);

  const std::vector<std::string>& class_names() const { return class_names_; }
  int num_classes() const { return static_cast<int>(class_names_.size()); }
  // The index of a class name, or -1.
  int ClassIndex(std::string_view class_name) const;
  ClassifierScheme scheme() const { return scheme_; }
  const FeatureNormalizer& normalizer() const { return normalizer_; }
  const std::vector<BinaryProblem>& binary_problems() const { return problems_; }
  int num_binary() const { return static_cast<int>(problems_.size()); }
  // Length of the feature vectors the model takes.
  int dimension() const { return static_cast<int>(weights_.cols()); }
  const WeightMatrix& weights() const { return weights_; }
  const Eigen::VectorXd& bias() const { return bias_; }
  bool has_probabilities() const { return !platt_.empty(); }
  const std::vector<PlattSigmoid>& platt() const { return platt_; }

  // Classifies one raw (not yet normalised) feature vector of dimension() values.
  // `candidates`, when given, lists the class indices allowed to win (the size prior): only
  // pairs of two candidates vote, probabilities are coupled over the candidates only, and an
  // empty list gives class_index -1. Throws InputError when `dimension` differs from the model's
  // or a candidate index is out of range.
  LinearPrediction Predict(const float* features, int dimension,
                           const std::vector<int>* candidates = nullptr) const;
  // The same for a 1 x dimension() (or dimension() x 1) CV_32F matrix.
  LinearPrediction Predict(const cv::Mat& feature, const std::vector<int>* candidates = nullptr) const;
  // Each row of a rows x dimension() CV_32F matrix, with one matrix product for all rows.
  std::vector<LinearPrediction> PredictBatch(const cv::Mat& features) const;
  // Only the winning class of each row (no candidates); the fast path of evaluation.
  std::vector<int> PredictClasses(const cv::Mat& features) const;
  // rows x num_binary() decision values of raw feature rows.
  Eigen::MatrixXd DecisionValues(const cv::Mat& features) const;

 private:
  void CheckFeatures(const cv::Mat& features) const;
  LinearPrediction Decide(std::vector<double> decision_values,
                          const std::vector<int>* candidates) const;

  std::vector<std::string> class_names_;
  ClassifierScheme scheme_ = ClassifierScheme::kOneVsOne;
  FeatureNormalizer normalizer_;
  std::vector<BinaryProblem> problems_;
  WeightMatrix weights_;
  Eigen::VectorXd bias_;
  std::vector<PlattSigmoid> platt_;
};

}  // namespace woc
