// The collapsed linear model: decisions, votes, candidates, normalisation and probabilities on
// cases small enough to check by hand.
#include "woc/runtime/classification/linear_classifier.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <thread>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

using Weights = LinearClassifier::WeightMatrix;

Weights MakeWeights(int rows, int cols, std::initializer_list<float> values) {
  Weights w(rows, cols);
  auto it = values.begin();
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) w(r, c) = *it++;
  }
  return w;
}

Eigen::VectorXd Vector(std::initializer_list<double> values) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(values.size()));
  int i = 0;
  for (const double x : values) v(i++) = x;
  return v;
}

// Three classes in 2-D with pairwise lines through the origin: (a,b) decides on x, (a,c) on
// y, (b,c) on x - y.
LinearClassifier ThreeClassModel() {
  return LinearClassifier({"a", "b", "c"}, ClassifierScheme::kOneVsOne, FeatureNormalizer(),
                          MakeWeights(3, 2, {1, 0, 0, 1, 1, -1}), Vector({0, 0, 0}));
}

TEST(LinearClassifierTest, BinaryProblemsFollowLibsvmOrder) {
  const auto pairs = LinearClassifier::BinaryProblems(ClassifierScheme::kOneVsOne, 4);
  const std::vector<BinaryProblem> expected = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  EXPECT_EQ(pairs, expected);
  const auto rest = LinearClassifier::BinaryProblems(ClassifierScheme::kOneVsRest, 3);
  const std::vector<BinaryProblem> expected_rest = {{0, -1}, {1, -1}, {2, -1}};
  EXPECT_EQ(rest, expected_rest);
}

TEST(LinearClassifierTest, TwoClassLineDecidesBySide) {
  // The line x - y + 0.5 = 0: above it is "below_line"'s opposite.
  const LinearClassifier model({"right", "left"}, ClassifierScheme::kOneVsOne, FeatureNormalizer(),
                               MakeWeights(1, 2, {1, -1}), Vector({0.5}));
  const float right[] = {2, 1};
  const float left[] = {0, 3};
  const LinearPrediction p = model.Predict(right, 2);
  EXPECT_EQ(p.class_index, 0);
  EXPECT_DOUBLE_EQ(p.decision_values[0], 1.5);
  EXPECT_EQ(p.votes, (std::vector<int>{1, 0}));
  const LinearPrediction q = model.Predict(left, 2);
  EXPECT_EQ(q.class_index, 1);
  EXPECT_DOUBLE_EQ(q.decision_values[0], -2.5);
  EXPECT_TRUE(q.probabilities.empty());
}

TEST(LinearClassifierTest, OneVsOneVotesAndTies) {
  const LinearClassifier model = ThreeClassModel();
  const float point[] = {1, 2};  // a beats b (x > 0), a beats c (y > 0), c beats b (x - y < 0).
  const LinearPrediction p = model.Predict(point, 2);
  EXPECT_EQ(p.votes, (std::vector<int>{2, 0, 1}));
  EXPECT_EQ(p.class_index, 0);
  EXPECT_EQ(p.decision_values, (std::vector<double>{1, 2, -1}));
  // x > 0: a over b; y < 0: c over a; x - y > 0: b over c. One vote each: the lowest index wins,
  // as in libsvm.
  const float cycle[] = {1, -1};
  const LinearPrediction t = model.Predict(cycle, 2);
  EXPECT_EQ(t.votes, (std::vector<int>{1, 1, 1}));
  EXPECT_EQ(t.class_index, 0);
}

TEST(LinearClassifierTest, CandidatesRestrictTheVote) {
  const LinearClassifier model = ThreeClassModel();
  const float point[] = {1, 2};
  const std::vector<int> b_and_c = {1, 2};
  const LinearPrediction p = model.Predict(point, 2, &b_and_c);
  EXPECT_EQ(p.class_index, 2);  // Only the (b, c) pair votes: x - y = -1 -> c.
  EXPECT_EQ(p.votes, (std::vector<int>{0, 0, 1}));
  const std::vector<int> only_b = {1};
  EXPECT_EQ(model.Predict(point, 2, &only_b).class_index, 1);
  const std::vector<int> none;
  EXPECT_EQ(model.Predict(point, 2, &none).class_index, -1);
  const std::vector<int> bad = {3};
  EXPECT_THROW(model.Predict(point, 2, &bad), InputError);
}

TEST(LinearClassifierTest, OneVsRestTakesTheLargestDecision) {
  const LinearClassifier model({"a", "b", "c"}, ClassifierScheme::kOneVsRest, FeatureNormalizer(),
                               MakeWeights(3, 2, {1, 0, 0, 1, -1, -1}), Vector({0, 0, 0.5}));
  const float point[] = {0.2f, 0.7f};
  const LinearPrediction p = model.Predict(point, 2);
  EXPECT_EQ(p.class_index, 1);
  EXPECT_EQ(p.votes, (std::vector<int>{0, 1, 0}));
  const std::vector<int> not_b = {0, 2};
  EXPECT_EQ(model.Predict(point, 2, &not_b).class_index, 0);  // 0.2 > 0.5 - 0.9.
}

TEST(LinearClassifierTest, BatchEqualsSinglePredictions) {
  const LinearClassifier model = ThreeClassModel();
  std::mt19937 rng(3);
  std::normal_distribution<float> normal;
  cv::Mat rows(50, 2, CV_32F);
  for (int r = 0; r < rows.rows; ++r) {
    rows.at<float>(r, 0) = normal(rng);
    rows.at<float>(r, 1) = normal(rng);
  }
  const auto batch = model.PredictBatch(rows);
  const auto classes = model.PredictClasses(rows);
  const Eigen::MatrixXd decisions = model.DecisionValues(rows);
  ASSERT_EQ(batch.size(), 50u);
  for (int r = 0; r < rows.rows; ++r) {
    const LinearPrediction single = model.Predict(rows.row(r));
    EXPECT_EQ(batch[r].class_index, single.class_index);
    EXPECT_EQ(classes[r], single.class_index);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(decisions(r, k), single.decision_values[k], 1e-6);
  }
}

TEST(LinearClassifierTest, NormalisersComputeByHand) {
  float v[] = {3, 4};
  FeatureNormalizer::L2().Apply(v, 2);
  EXPECT_FLOAT_EQ(v[0], 0.6f);
  EXPECT_FLOAT_EQ(v[1], 0.8f);
  float zero[] = {0, 0};
  FeatureNormalizer::L2().Apply(zero, 2);
  EXPECT_EQ(zero[0], 0.0f);

  // Columns {1, 3} (mean 2, sd 1) and {5, 5} (constant: sd replaced by 1).
  const cv::Mat data = (cv::Mat_<float>(2, 2) << 1, 5, 3, 5);
  const FeatureNormalizer standard = FeatureNormalizer::Fit(FeatureNormalization::kStandardize, data);
  EXPECT_EQ(standard.mean(), (std::vector<float>{2, 5}));
  EXPECT_EQ(standard.stddev(), (std::vector<float>{1, 1}));
  float w[] = {4, 7};
  standard.Apply(w, 2);
  EXPECT_FLOAT_EQ(w[0], 2.0f);
  EXPECT_FLOAT_EQ(w[1], 2.0f);

  // The model applies its normaliser before the dot product.
  const LinearClassifier model({"a", "b"}, ClassifierScheme::kOneVsOne, standard,
                               MakeWeights(1, 2, {1, 0}), Vector({-1.5}));
  const float x[] = {4, 0};  // Standardised first value 2: decision 0.5.
  EXPECT_NEAR(model.Predict(x, 2).decision_values[0], 0.5, 1e-6);

  EXPECT_THROW(FeatureNormalizer::Standardize({1}, {0}), InputError);
  EXPECT_THROW(FeatureNormalizer::Standardize({1, 2}, {1}), InputError);
}

TEST(LinearClassifierTest, CouplingRecoversConsistentProbabilities) {
  const std::vector<double> p = {0.5, 0.3, 0.2};
  std::vector<std::vector<double>> r(3, std::vector<double>(3, 0));
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (i != j) r[i][j] = p[i] / (p[i] + p[j]);
    }
  }
  const std::vector<double> coupled = CouplePairwiseProbabilities(r);
  ASSERT_EQ(coupled.size(), 3u);
  double sum = 0;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(coupled[i], p[i], 1e-3);
    sum += coupled[i];
  }
  EXPECT_NEAR(sum, 1.0, 1e-9);
  // Two classes: the pairwise estimate itself.
  const std::vector<double> two = CouplePairwiseProbabilities({{0, 0.8}, {0.2, 0}});
  EXPECT_DOUBLE_EQ(two[0], 0.8);
  EXPECT_DOUBLE_EQ(two[1], 0.2);
}

TEST(LinearClassifierTest, SigmoidAndProbabilities) {
  EXPECT_DOUBLE_EQ(SigmoidProbability(0, {-1, 0}), 0.5);
  EXPECT_NEAR(SigmoidProbability(2, {-1, 0}), 1 / (1 + std::exp(-2.0)), 1e-15);
  EXPECT_NEAR(SigmoidProbability(-800, {-1, 0}), 0.0, 1e-300);  // No overflow.
  EXPECT_NEAR(SigmoidProbability(800, {-1, 0}), 1.0, 1e-15);

  const LinearClassifier plain = ThreeClassModel();
  const LinearClassifier model(plain.class_names(), plain.scheme(), plain.normalizer(),
                               plain.weights(), plain.bias(),
                               {{-2, 0}, {-2, 0}, {-2, 0}});
  const float point[] = {1, 2};
  const LinearPrediction p = model.Predict(point, 2);
  ASSERT_EQ(p.probabilities.size(), 3u);
  EXPECT_NEAR(p.probabilities[0] + p.probabilities[1] + p.probabilities[2], 1.0, 1e-9);
  EXPECT_GT(p.probabilities[0], 0.8);
  // The coupled p minimises sum_{i != j} (r_ji p_i - r_ij p_j)^2 on the simplex: at the
  // optimum (Q p)_t is the same for every t.
  const double r[3][3] = {{0, SigmoidProbability(1, {-2, 0}), SigmoidProbability(2, {-2, 0})},
                          {0, 0, SigmoidProbability(-1, {-2, 0})},
                          {0, 0, 0}};
  double full[3][3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) full[i][j] = i < j ? r[i][j] : (i > j ? 1 - r[j][i] : 0);
  }
  std::vector<double> qp(3, 0.0);
  for (int t = 0; t < 3; ++t) {
    for (int j = 0; j < 3; ++j) {
      if (j == t) continue;
      qp[t] += full[j][t] * full[j][t] * p.probabilities[t] - full[j][t] * full[t][j] * p.probabilities[j];
    }
  }
  EXPECT_NEAR(qp[0], qp[1], 0.005);
  EXPECT_NEAR(qp[1], qp[2], 0.005);
  // Restricted to b and c: the (b, c) pair alone, r_cb = 1 / (1 + exp(-2 * 1)).
  const std::vector<int> b_and_c = {1, 2};
  const LinearPrediction q = model.Predict(point, 2, &b_and_c);
  EXPECT_EQ(q.probabilities[0], 0.0);
  EXPECT_NEAR(q.probabilities[2], 1 / (1 + std::exp(-2.0)), 1e-9);
}

TEST(LinearClassifierTest, RefusesInconsistentModels) {
  const auto make = [](int rows, int bias_size, std::vector<std::string> names) {
    return LinearClassifier(std::move(names), ClassifierScheme::kOneVsOne, FeatureNormalizer(),
                            Weights::Zero(rows, 2), Eigen::VectorXd::Zero(bias_size));
  };
  EXPECT_NO_THROW(make(3, 3, {"a", "b", "c"}));
  EXPECT_THROW(make(2, 2, {"a", "b", "c"}), InputError);
  EXPECT_THROW(make(3, 2, {"a", "b", "c"}), InputError);
  EXPECT_THROW(make(0, 0, {"a"}), InputError);
  EXPECT_THROW(make(3, 3, {"a", "b", "a"}), InputError);
  Weights nan = Weights::Zero(1, 2);
  nan(0, 1) = std::nanf("");
  EXPECT_THROW(LinearClassifier({"a", "b"}, ClassifierScheme::kOneVsOne, FeatureNormalizer(), nan,
                                Eigen::VectorXd::Zero(1)),
               InputError);
  EXPECT_THROW(LinearClassifier({"a", "b"}, ClassifierScheme::kOneVsOne,
                                FeatureNormalizer::Standardize({0, 0, 0}, {1, 1, 1}),
                                Weights::Zero(1, 2), Eigen::VectorXd::Zero(1)),
               InputError);
  const LinearClassifier model = ThreeClassModel();
  const float three[] = {1, 2, 3};
  try {
    model.Predict(three, 3);
    FAIL() << "a 3-d vector was accepted by a 2-d model";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("dimension 2"), std::string::npos) << error.what();
  }
}

TEST(LinearClassifierTest, EnumsRoundTripAndListValidValues) {
  for (const auto scheme : {ClassifierScheme::kOneVsOne, ClassifierScheme::kOneVsRest}) {
    EXPECT_EQ(ParseClassifierScheme(ToString(scheme)), scheme);
  }
  for (const auto n : {FeatureNormalization::kNone, FeatureNormalization::kL2,
                       FeatureNormalization::kStandardize}) {
    EXPECT_EQ(ParseFeatureNormalization(ToString(n)), n);
  }
  try {
    ParseFeatureNormalization("zscore");
    FAIL();
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("none, l2, standardize"), std::string::npos);
  }
  EXPECT_THROW(ParseClassifierScheme("ovo"), InputError);
}

TEST(LinearClassifierTest, ConcurrentPredictionsMatchSequentialOnes) {
  const LinearClassifier model = ThreeClassModel();
  cv::Mat rows(200, 2, CV_32F);
  cv::randn(rows, 0, 1);
  const std::vector<int> expected = model.PredictClasses(rows);
  std::vector<std::vector<int>> results(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int r = 0; r < rows.rows; ++r) results[t].push_back(model.Predict(rows.row(r)).class_index);
    });
  }
  for (std::thread& thread : threads) thread.join();
  for (const auto& result : results) EXPECT_EQ(result, expected);
}

}  // namespace
}  // namespace woc
