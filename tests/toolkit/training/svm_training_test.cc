// Linear SVM training: the collapse against libsvm's own predictions, libsvm vs OpenCV, the
// cross-validation's determinism, one-vs-rest, Platt scaling, and every refused input.
#include "woc/toolkit/training/svm_training.h"

#include <cmath>
#include <functional>
#include <gtest/gtest.h>
#include <iostream>
#include <libsvm/svm.h>
#include <map>
#include <memory>
#include <opencv2/ml.hpp>
#include <random>
#include <set>

#include "error_message.h"
#include "generated_features.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

void Quiet(const char*) {}

struct LibsvmData {
  std::vector<std::vector<svm_node>> rows;
  std::vector<svm_node*> pointers;
  std::vector<double> y;
  svm_problem problem{};
};

// libsvm's input for rows of a CV_32F matrix, in the given order.
std::unique_ptr<LibsvmData> ToLibsvm(const cv::Mat& x, const std::vector<int>& labels) {
  auto data = std::make_unique<LibsvmData>();
  for (int r = 0; r < x.rows; ++r) {
    std::vector<svm_node> row;
    for (int c = 0; c < x.cols; ++c) {
      if (x.at<float>(r, c) != 0) row.push_back({c + 1, x.at<float>(r, c)});
    }
    row.push_back({-1, 0});
    data->rows.push_back(std::move(row));
    data->y.push_back(labels[r]);
  }
  for (auto& row : data->rows) data->pointers.push_back(row.data());
  data->problem.l = x.rows;
  data->problem.y = data->y.data();
  data->problem.x = data->pointers.data();
  return data;
}

svm_parameter LibsvmParameter(double c, bool probability = false) {
  svm_parameter parameter{};
  parameter.svm_type = C_SVC;
  parameter.kernel_type = LINEAR;
  parameter.cache_size = 100;
  parameter.eps = 1e-3;
  parameter.C = c;
  parameter.shrinking = 1;
  parameter.probability = probability ? 1 : 0;
  return parameter;
}

struct Split {
  cv::Mat train, test;
  std::vector<int> train_labels, test_labels;
};

Split SplitOf(const FeatureSet& set) {
  const FeatureSet train = SelectSplit(set, "train");
  const FeatureSet test = SelectSplit(set, "test");
  Split split{train.features, test.features, {}, {}};
  for (const FeatureRow& row : train.rows) split.train_labels.push_back(row.label);
  for (const FeatureRow& row : test.rows) split.test_labels.push_back(row.label);
  return split;
}

double Agreement(const std::vector<int>& a, const std::vector<int>& b) {
  int same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a[i] == b[i];
  return static_cast<double>(same) / a.size();
}

TrainingOptions FastOptions() {
  TrainingOptions options;
  options.c_grid = {0.01, 0.1, 1};
  options.folds = 3;
  options.threads = 2;
  return options;
}

TEST(SvmTrainingTest, SeparableTwoDimensionalSetGivesTheKnownLine) {
  // Hard-margin SVM: the support vectors are (0,0) and (1,1); the separating line is
  // x + y = 1 with margin 1/sqrt(2) each side, i.e. w = -(1, 1), b = 1 for "low" (decision > 0).
  const cv::Mat x = (cv::Mat_<float>(6, 2) << 0, 0, -1, 0, 0, -1, 1, 1, 2, 1, 1, 2);
  const std::vector<int> labels = {0, 0, 0, 1, 1, 1};
  for (const SvmTrainer trainer : {SvmTrainer::kLibsvm, SvmTrainer::kOpencv}) {
    TrainingOptions options;
    options.trainer = trainer;
    options.normalization = FeatureNormalization::kNone;
    options.tolerance = 1e-6;
    const LinearClassifier model = TrainLinearSvmAtC(x, labels, {"low", "high"}, 1000, options);
    ASSERT_EQ(model.num_binary(), 1);
    EXPECT_NEAR(model.weights()(0, 0), -1, 1e-3) << ToString(trainer);
    EXPECT_NEAR(model.weights()(0, 1), -1, 1e-3) << ToString(trainer);
    EXPECT_NEAR(model.bias()(0), 1, 1e-3) << ToString(trainer);
    EXPECT_EQ(model.PredictClasses(x), labels);
  }
}

TEST(SvmTrainingTest, CollapsedDecisionsEqualLibsvmsOwn) {
  svm_set_print_string_function(&Quiet);
  const FeatureSet set = testing::GeneratedFeatures();
  const Split split = SplitOf(set);
  for (const FeatureNormalization normalization :
       {FeatureNormalization::kNone, FeatureNormalization::kStandardize}) {
    TrainingOptions options;
    options.normalization = normalization;
    const double c = 0.05;
    const LinearClassifier model =
        TrainLinearSvmAtC(split.train, split.train_labels, set.class_names, c, options);
    // libsvm itself on the same (normalised) rows, in the same order (rows grouped by class).
    const auto train = ToLibsvm(model.normalizer().Apply(split.train), split.train_labels);
    const svm_parameter parameter = LibsvmParameter(c);
    svm_model* reference = svm_train(&train->problem, &parameter);
    ASSERT_EQ(reference->nr_class, 3);
    const cv::Mat test_normalised = model.normalizer().Apply(split.test);
    const auto test = ToLibsvm(test_normalised, split.test_labels);
    const Eigen::MatrixXd decisions = model.DecisionValues(split.test);
    const std::vector<int> predicted = model.PredictClasses(split.test);
    double largest_difference = 0;
    for (int r = 0; r < split.test.rows; ++r) {
      double values[3];
      const double label = svm_predict_values(reference, test->pointers[r], values);
      // libsvm's pair p = (label[i], label[j]), decision > 0 for label[i].
      int p = 0;
      for (int i = 0; i < 3; ++i) {
        for (int j = i + 1; j < 3; ++j, ++p) {
          const int a = reference->label[i], b = reference->label[j];
          const int mine = a < b ? (a == 0 ? b - 1 : 2) : (b == 0 ? a - 1 : 2);
          const double sign = a < b ? 1 : -1;
          const double difference = std::abs(decisions(r, mine) - sign * values[p]);
          largest_difference = std::max(largest_difference, difference);
          EXPECT_LT(difference, 1e-4 * (1 + std::abs(values[p]))) << "row " << r << " pair " << p;
        }
      }
      EXPECT_EQ(predicted[r], static_cast<int>(label)) << "row " << r;
    }
    std::cout << ToString(normalization)
              << ": largest |collapsed - svm_predict_values| = " << largest_difference << " over "
              << split.test.rows << " rows\n";
    svm_free_and_destroy_model(&reference);
  }
}

TEST(SvmTrainingTest, OpencvCollapseEqualsOpencvsPredictions) {
  const FeatureSet set = testing::GeneratedFeatures();
  const Split split = SplitOf(set);
  TrainingOptions options;
  options.trainer = SvmTrainer::kOpencv;
  options.normalization = FeatureNormalization::kNone;
  const LinearClassifier model =
      TrainLinearSvmAtC(split.train, split.train_labels, set.class_names, 0.05, options);
  cv::Ptr<cv::ml::SVM> svm = cv::ml::SVM::create();
  svm->setType(cv::ml::SVM::C_SVC);
  svm->setKernel(cv::ml::SVM::LINEAR);
  svm->setC(0.05);
  svm->setTermCriteria(
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 10000000, 1e-3));
  svm->train(split.train, cv::ml::ROW_SAMPLE, cv::Mat(split.train_labels, true));
  cv::Mat reference;
  svm->predict(split.test, reference);
  const std::vector<int> predicted = model.PredictClasses(split.test);
  for (int r = 0; r < split.test.rows; ++r) {
    EXPECT_EQ(predicted[r], static_cast<int>(reference.at<float>(r))) << "row " << r;
  }
}

TEST(SvmTrainingTest, LibsvmAndOpencvAgreeOnAlmostAllRows) {
  testing::GeneratedFeaturesOptions generated;
  generated.separation = 2.5;  // Overlapping classes, so the boundary matters.
  const FeatureSet set = testing::GeneratedFeatures(generated);
  const Split split = SplitOf(set);
  TrainingOptions options;
  const LinearClassifier libsvm =
      TrainLinearSvmAtC(split.train, split.train_labels, set.class_names, 0.1, options);
  options.trainer = SvmTrainer::kOpencv;
  const LinearClassifier opencv =
      TrainLinearSvmAtC(split.train, split.train_labels, set.class_names, 0.1, options);
  const std::vector<int> a = libsvm.PredictClasses(split.test);
  const std::vector<int> b = opencv.PredictClasses(split.test);
  int differ = 0;
  for (size_t i = 0; i < a.size(); ++i) differ += a[i] != b[i];
  std::cout << "libsvm and opencv disagree on " << differ << " of " << a.size() << " test rows\n";
  // Both solve the same problem to the same tolerance: only rows on the boundary may differ.
  EXPECT_LE(differ, static_cast<int>(a.size() / 50)) << differ << " of " << a.size();
}

TEST(SvmTrainingTest, CrossValidationIsDeterministicForAnyThreadCount) {
  testing::GeneratedFeaturesOptions generated;
  generated.separation = 2.0;
  const FeatureSet set = testing::GeneratedFeatures(generated);
  TrainingOptions options = FastOptions();
  options.threads = 1;
  const TrainedClassifier one = TrainLinearSvm(set, options);
  options.threads = 2;
  const TrainedClassifier two = TrainLinearSvm(set, options);
  EXPECT_EQ(one.summary.chosen_c, two.summary.chosen_c);
  ASSERT_EQ(one.summary.cross_validation.size(), 3u);
  for (size_t g = 0; g < 3; ++g) {
    EXPECT_EQ(one.summary.cross_validation[g].accuracy, two.summary.cross_validation[g].accuracy);
    EXPECT_EQ(one.summary.cross_validation[g].fold_accuracy,
              two.summary.cross_validation[g].fold_accuracy);
  }
  EXPECT_EQ(one.classifier.weights(), two.classifier.weights());
  EXPECT_EQ(one.classifier.bias(), two.classifier.bias());
  EXPECT_EQ(two.summary.threads_used, 2);
  // Another seed deals other folds.
  options.seed = 99;
  const TrainedClassifier other = TrainLinearSvm(set, options);
  bool any_differs = false;
  for (size_t g = 0; g < 3; ++g) {
    any_differs |= other.summary.cross_validation[g].fold_accuracy !=
                   one.summary.cross_validation[g].fold_accuracy;
  }
  EXPECT_TRUE(any_differs);
  std::cout << one.summary.BriefReport();
}

TEST(SvmTrainingTest, CrossValidationPicksAReasonableC) {
  const FeatureSet set = testing::GeneratedFeatures();
  TrainingOptions options = FastOptions();
  options.c_grid = {1e-6, 1e-2};
  const TrainedClassifier trained = TrainLinearSvm(set, options);
  // C = 1e-6 barely fits anything (accuracy near chance); 1e-2 separates these blobs.
  EXPECT_EQ(trained.summary.chosen_c, 1e-2);
  EXPECT_GT(trained.summary.cross_validation[1].accuracy, 0.9);
  EXPECT_LT(trained.summary.cross_validation[0].accuracy,
            trained.summary.cross_validation[1].accuracy);
  EXPECT_EQ(trained.summary.rows, 180);
  EXPECT_EQ(trained.summary.rows_per_class, (std::vector<int64_t>{60, 60, 60}));
  EXPECT_GT(trained.summary.support_vectors, 0);
  const nlohmann::json json = trained.summary.ToJson();
  EXPECT_EQ(json["chosen_c"], 1e-2);
  EXPECT_EQ(json["cross_validation"].size(), 2u);
  const FeatureSet test = SelectSplit(set, "test");
  std::vector<int> truth;
  for (const FeatureRow& row : test.rows) truth.push_back(row.label);
  EXPECT_GT(Agreement(trained.classifier.PredictClasses(test.features), truth), 0.9);
}

TEST(SvmTrainingTest, OneVsRestWorks) {
  const FeatureSet set = testing::GeneratedFeatures();
  for (const SvmTrainer trainer : {SvmTrainer::kLibsvm, SvmTrainer::kOpencv}) {
    TrainingOptions options = FastOptions();
    options.trainer = trainer;
    options.scheme = ClassifierScheme::kOneVsRest;
    const TrainedClassifier trained = TrainLinearSvm(set, options);
    EXPECT_EQ(trained.classifier.scheme(), ClassifierScheme::kOneVsRest);
    EXPECT_EQ(trained.classifier.num_binary(), 3);
    const FeatureSet test = SelectSplit(set, "test");
    std::vector<int> truth;
    for (const FeatureRow& row : test.rows) truth.push_back(row.label);
    const double accuracy = Agreement(trained.classifier.PredictClasses(test.features), truth);
    EXPECT_GT(accuracy, 0.9) << ToString(trainer);
    // Each binary classifier separates its class: positive on its own rows mostly.
    const Eigen::MatrixXd d = trained.classifier.DecisionValues(test.features);
    for (int c = 0; c < 3; ++c) {
      int positive_on_own = 0, own = 0;
      for (size_t r = 0; r < truth.size(); ++r) {
        if (truth[r] != c) continue;
        ++own;
        positive_on_own += d(static_cast<Eigen::Index>(r), c) > 0;
      }
      EXPECT_GT(positive_on_own, own * 7 / 10) << "class " << c << " " << ToString(trainer);
    }
  }
}

TEST(SvmTrainingTest, BalancedClassWeightsRaiseMinorityRecall) {
  testing::GeneratedFeaturesOptions generated;
  generated.class_names = {"many", "few"};
  generated.train_per_class = {150, 15};
  generated.test_per_class = {100, 100};
  generated.separation = 1.5;
  const FeatureSet set = testing::GeneratedFeatures(generated);
  const FeatureSet test = SelectSplit(set, "test");
  const auto minority_recall = [&](ClassWeighting weighting) {
    TrainingOptions options = FastOptions();
    options.class_weights = weighting;
    const TrainedClassifier trained = TrainLinearSvm(set, options);
    const std::vector<int> predicted = trained.classifier.PredictClasses(test.features);
    int correct = 0, total = 0;
    for (size_t i = 0; i < predicted.size(); ++i) {
      if (test.rows[i].label != 1) continue;
      ++total;
      correct += predicted[i] == 1;
    }
    return static_cast<double>(correct) / total;
  };
  const double none = minority_recall(ClassWeighting::kNone);
  const double balanced = minority_recall(ClassWeighting::kBalanced);
  std::cout << "minority recall: none " << none << ", balanced " << balanced << "\n";
  EXPECT_GT(balanced, none);
}

TEST(SvmTrainingTest, PlattProbabilitiesAreCalibratedAndSumToOne) {
  testing::GeneratedFeaturesOptions generated;
  generated.separation = 3.0;
  const FeatureSet set = testing::GeneratedFeatures(generated);
  TrainingOptions options = FastOptions();
  options.probability = true;
  const TrainedClassifier trained = TrainLinearSvm(set, options);
  ASSERT_TRUE(trained.classifier.has_probabilities());
  const FeatureSet test = SelectSplit(set, "test");
  const auto predictions = trained.classifier.PredictBatch(test.features);
  double true_class_probability = 0;
  int argmax_agrees = 0;
  for (size_t i = 0; i < predictions.size(); ++i) {
    const auto& p = predictions[i].probabilities;
    ASSERT_EQ(p.size(), 3u);
    EXPECT_NEAR(p[0] + p[1] + p[2], 1.0, 1e-9);
    true_class_probability += p[test.rows[i].label];
    const int argmax = static_cast<int>(std::max_element(p.begin(), p.end()) - p.begin());
    argmax_agrees += argmax == predictions[i].class_index;
  }
  true_class_probability /= predictions.size();
  std::cout << "mean probability of the true class " << true_class_probability << "\n";
  EXPECT_GT(true_class_probability, 0.7);
  EXPECT_GT(argmax_agrees, static_cast<int>(predictions.size() * 9 / 10));
  // Platt slopes are negative: larger decision values mean the positive class.
  for (const PlattSigmoid& s : trained.classifier.platt()) EXPECT_LT(s.a, 0);
}

TEST(SvmTrainingTest, CouplingMatchesLibsvmsProbabilities) {
  svm_set_print_string_function(&Quiet);
  const FeatureSet set = testing::GeneratedFeatures();
  const Split split = SplitOf(set);
  const auto train = ToLibsvm(split.train, split.train_labels);
  const svm_parameter parameter = LibsvmParameter(0.01, true);
  std::srand(5);
  svm_model* model = svm_train(&train->problem, &parameter);
  ASSERT_EQ(svm_check_probability_model(model), 1);
  const auto test = ToLibsvm(split.test, split.test_labels);
  for (int r = 0; r < split.test.rows; ++r) {
    double decisions[3], reference[3];
    svm_predict_values(model, test->pointers[r], decisions);
    svm_predict_probability(model, test->pointers[r], reference);
    std::vector<std::vector<double>> pairwise(3, std::vector<double>(3, 0));
    int p = 0;
    for (int i = 0; i < 3; ++i) {
      for (int j = i + 1; j < 3; ++j, ++p) {
        const double q = std::clamp(
            SigmoidProbability(decisions[p], {model->probA[p], model->probB[p]}), 1e-7, 1 - 1e-7);
        pairwise[i][j] = q;
        pairwise[j][i] = 1 - q;
      }
    }
    const std::vector<double> mine = CouplePairwiseProbabilities(pairwise);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(mine[i], reference[i], 1e-9) << "row " << r;
  }
  svm_free_and_destroy_model(&model);
}

TEST(SvmTrainingTest, PlattFitRecoversAKnownSigmoid) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uniform(-3, 3);
  std::uniform_real_distribution<double> coin(0, 1);
  const PlattSigmoid truth{-2.0, 0.5};
  std::vector<double> decisions;
  std::vector<char> positive;
  for (int i = 0; i < 20000; ++i) {
    const double f = uniform(rng);
    decisions.push_back(f);
    positive.push_back(coin(rng) < SigmoidProbability(f, truth));
  }
  const PlattSigmoid fitted = FitPlattSigmoid(decisions, positive);
  EXPECT_NEAR(fitted.a, truth.a, 0.1);
  EXPECT_NEAR(fitted.b, truth.b, 0.1);
}

TEST(SvmTrainingTest, StratifiedFoldsAreBalancedAndSeeded) {
  std::vector<int> labels;
  for (int i = 0; i < 23; ++i) labels.push_back(0);
  for (int i = 0; i < 7; ++i) labels.push_back(1);
  for (int i = 0; i < 11; ++i) labels.push_back(2);
  const std::vector<int> folds = StratifiedFolds(labels, 3, 5, 42);
  std::vector<std::vector<int>> counts(3, std::vector<int>(5, 0));
  std::vector<int> sizes(5, 0);
  for (size_t i = 0; i < labels.size(); ++i) {
    ++counts[labels[i]][folds[i]];
    ++sizes[folds[i]];
  }
  for (const auto& per_fold : counts) {
    EXPECT_LE(*std::max_element(per_fold.begin(), per_fold.end()) -
                  *std::min_element(per_fold.begin(), per_fold.end()),
              1);
  }
  EXPECT_LE(
      *std::max_element(sizes.begin(), sizes.end()) - *std::min_element(sizes.begin(), sizes.end()),
      1);
  EXPECT_EQ(StratifiedFolds(labels, 3, 5, 42), folds);
  EXPECT_NE(StratifiedFolds(labels, 3, 5, 43), folds);
}

// Random labels and groups: some rows without a group, groups of mixed classes and sizes.
struct GroupedRows {
  std::vector<int> labels;
  std::vector<std::string> groups;
  int classes = 0;
};

GroupedRows RandomGroupedRows(std::mt19937_64& rng, bool one_class_per_group) {
  GroupedRows rows;
  rows.classes = 2 + static_cast<int>(rng() % 3);
  const int group_count = 5 + static_cast<int>(rng() % 60);
  for (int g = 0; g < group_count; ++g) {
    const int size = 1 + static_cast<int>(rng() % 7);
    const int group_class = static_cast<int>(rng() % rows.classes);
    const bool named = rng() % 5 != 0;  // One group in five is rows of group "".
    for (int i = 0; i < size; ++i) {
      rows.labels.push_back(one_class_per_group ? group_class
                                                : static_cast<int>(rng() % rows.classes));
      rows.groups.push_back(named ? "photo-" + std::to_string(g) : "");
    }
  }
  return rows;
}

// The group of row i, a row of group "" being a group of its own.
std::string GroupKey(const GroupedRows& rows, size_t i) {
  return rows.groups[i].empty() ? "row " + std::to_string(i) : rows.groups[i];
}

// Per class, the largest minus the smallest count over the folds.
std::vector<int> ClassSpread(const GroupedRows& rows, const std::vector<int>& fold, int folds) {
  std::vector<std::vector<int>> counts(rows.classes, std::vector<int>(folds, 0));
  for (size_t i = 0; i < fold.size(); ++i) ++counts[rows.labels[i]][fold[i]];
  std::vector<int> spread;
  for (const auto& per_fold : counts) {
    spread.push_back(*std::max_element(per_fold.begin(), per_fold.end()) -
                     *std::min_element(per_fold.begin(), per_fold.end()));
  }
  return spread;
}

TEST(SvmTrainingTest, GroupedFoldsNeverSplitAGroup) {
  std::mt19937_64 rng(2024);
  for (int iteration = 0; iteration < 300; ++iteration) {
    const GroupedRows rows = RandomGroupedRows(rng, false);
    const int folds = 2 + static_cast<int>(rng() % 5);
    const uint64_t seed = rng();
    const std::vector<int> fold =
        StratifiedGroupFolds(rows.labels, rows.groups, rows.classes, folds, seed);
    ASSERT_EQ(fold.size(), rows.labels.size());
    std::map<std::string, int> fold_of_group;
    std::set<int> used;
    size_t dealt = 0;  // Groups, each row of group "" counting as one.
    for (size_t i = 0; i < fold.size(); ++i) {
      ASSERT_GE(fold[i], 0);
      ASSERT_LT(fold[i], folds);
      used.insert(fold[i]);
      if (rows.groups[i].empty()) {
        ++dealt;
        continue;
      }
      const auto [it, first] = fold_of_group.emplace(rows.groups[i], fold[i]);
      dealt += first ? 1 : 0;
      EXPECT_EQ(it->second, fold[i])
          << "group " << rows.groups[i] << " split, iteration " << iteration;
    }
    // Enough groups leave no fold empty, and the folds come from the seed alone.
    if (dealt >= static_cast<size_t>(folds)) {
      EXPECT_EQ(used.size(), static_cast<size_t>(folds));
    }
    EXPECT_EQ(StratifiedGroupFolds(rows.labels, rows.groups, rows.classes, folds, seed), fold);
  }
}

TEST(SvmTrainingTest, GroupedFoldsKeepEachClassBalanced) {
  std::mt19937_64 rng(77);
  for (int iteration = 0; iteration < 300; ++iteration) {
    // Groups of one class each: a class's fold counts differ by at most its largest group.
    const GroupedRows rows = RandomGroupedRows(rng, true);
    const int folds = 2 + static_cast<int>(rng() % 5);
    const std::vector<int> fold =
        StratifiedGroupFolds(rows.labels, rows.groups, rows.classes, folds, rng());
    std::map<std::string, int> group_size;
    for (size_t i = 0; i < rows.groups.size(); ++i) ++group_size[GroupKey(rows, i)];
    std::vector<int> largest(rows.classes, 0);
    for (size_t i = 0; i < rows.groups.size(); ++i) {
      largest[rows.labels[i]] = std::max(largest[rows.labels[i]], group_size[GroupKey(rows, i)]);
    }
    const std::vector<int> spread = ClassSpread(rows, fold, folds);
    for (int c = 0; c < rows.classes; ++c) {
      EXPECT_LE(spread[c], largest[c]) << "class " << c << ", iteration " << iteration;
    }
  }
  // Groups of mixed classes: no exact bound, but the deal stays far better than dealing the
  // same groups at random.
  double dealt_spread = 0, random_spread = 0;
  for (int iteration = 0; iteration < 200; ++iteration) {
    const GroupedRows rows = RandomGroupedRows(rng, false);
    const int folds = 3;
    const std::vector<int> fold =
        StratifiedGroupFolds(rows.labels, rows.groups, rows.classes, folds, rng());
    std::map<std::string, int> random_fold;
    std::vector<int> random(rows.labels.size());
    for (size_t i = 0; i < random.size(); ++i) {
      random[i] =
          random_fold.emplace(GroupKey(rows, i), static_cast<int>(rng() % folds)).first->second;
    }
    for (const int spread : ClassSpread(rows, fold, folds)) dealt_spread += spread;
    for (const int spread : ClassSpread(rows, random, folds)) random_spread += spread;
  }
  EXPECT_LT(dealt_spread, 0.25 * random_spread);
}

TEST(SvmTrainingTest, WithoutGroupsGroupedFoldsAreTheStratifiedFolds) {
  std::mt19937_64 rng(5);
  for (int iteration = 0; iteration < 50; ++iteration) {
    std::vector<int> labels(20 + rng() % 200);
    for (int& label : labels) label = static_cast<int>(rng() % 3);
    const std::vector<std::string> none(labels.size());
    const int folds = 2 + static_cast<int>(rng() % 6);
    const uint64_t seed = rng();
    EXPECT_EQ(StratifiedGroupFolds(labels, none, 3, folds, seed),
              StratifiedFolds(labels, 3, folds, seed));
  }
  // Groups per class: a group holding two classes counts for both; rows of "" one each.
  EXPECT_EQ(GroupsPerClass({0, 0, 1, 1, 2, 0}, {"a", "a", "a", "", "", ""}, 3),
            (std::vector<int64_t>{2, 2, 1}));
}

// Training rows of each class in photos of `per_photo` crops: "<class>-photo-<i / per_photo>".
FeatureSet GroupedFeatures(int per_photo) {
  FeatureSet set = testing::GeneratedFeatures();
  std::map<int, int> seen;
  for (FeatureRow& row : set.rows) {
    if (row.split != "train") continue;
    row.group =
        set.class_names[row.label] + "-photo-" + std::to_string(seen[row.label]++ / per_photo);
  }
  return set;
}

TEST(SvmTrainingTest, RowsWithGroupsAreCrossValidatedByGroup) {
  const FeatureSet set = GroupedFeatures(3);  // 60 training rows per class: 20 photos each.
  const TrainedClassifier trained = TrainLinearSvm(set, FastOptions());
  const TrainingSummary& summary = trained.summary;
  EXPECT_EQ(summary.cv_groups, 60);
  ASSERT_EQ(summary.fold_rows.size(), 3u);
  EXPECT_EQ(summary.fold_rows[0] + summary.fold_rows[1] + summary.fold_rows[2], 180);
  for (const int64_t rows : summary.fold_rows) EXPECT_EQ(rows % 3, 0);  // Whole photos.
  for (const CrossValidationPoint& point : summary.cross_validation) {
    ASSERT_EQ(point.fold_balanced_accuracy.size(), 3u);
    ASSERT_EQ(point.fold_accuracy.size(), 3u);
    for (const double value : point.fold_balanced_accuracy) {
      EXPECT_GT(value, 0.5);
      EXPECT_LE(value, 1.0);
    }
  }
  EXPECT_NE(summary.BriefReport().find("3-fold cross-validation by group (60 groups; seed 1"),
            std::string::npos)
      << summary.BriefReport();
  const nlohmann::json json = summary.ToJson();
  EXPECT_EQ(json["folds_by"], "group");
  EXPECT_EQ(json["cv_groups"], 60);
  EXPECT_EQ(json["cross_validation"][0]["fold_balanced_accuracy"].size(), 3u);

  // The folds CrossValidationFolds reports are the ones training used: given back, they give
  // the same cross-validation.
  const FoldAssignment folds = CrossValidationFolds(set, FastOptions(), "cache.h5");
  EXPECT_TRUE(folds.by_group());
  EXPECT_EQ(folds.groups, 60);
  ASSERT_EQ(folds.ids.size(), 180u);
  EXPECT_EQ(folds.ids.front(), "train-forklift-0");
  const TrainedClassifier again = TrainLinearSvmWithFolds(set, FastOptions(), folds, "cache.h5");
  ASSERT_EQ(again.summary.cross_validation.size(), summary.cross_validation.size());
  for (size_t g = 0; g < summary.cross_validation.size(); ++g) {
    EXPECT_EQ(again.summary.cross_validation[g].fold_accuracy,
              summary.cross_validation[g].fold_accuracy);
  }
  EXPECT_EQ(again.summary.cv_groups, 60);
  EXPECT_EQ(again.summary.chosen_c, summary.chosen_c);

  // Without groups: dealt by row, as before groups existed.
  const TrainedClassifier plain = TrainLinearSvm(testing::GeneratedFeatures(), FastOptions());
  EXPECT_EQ(plain.summary.cv_groups, 0);
  EXPECT_NE(plain.summary.BriefReport().find("3-fold cross-validation by row (seed 1"),
            std::string::npos);
  EXPECT_EQ(plain.summary.ToJson()["folds_by"], "row");
  const FoldAssignment row_folds =
      CrossValidationFolds(testing::GeneratedFeatures(), FastOptions());
  EXPECT_FALSE(row_folds.by_group());
  std::vector<int> labels;
  for (const FeatureRow& row : SelectSplit(testing::GeneratedFeatures(), "train").rows) {
    labels.push_back(row.label);
  }
  EXPECT_EQ(row_folds.fold, StratifiedFolds(labels, 3, 3, 1));
}

TEST(SvmTrainingTest, RefusesFewerGroupsThanFoldsNamingTheClass) {
  FeatureSet set = GroupedFeatures(3);
  for (FeatureRow& row : set.rows) {
    if (row.split == "train" && row.label == 1) row.group = row.id < "train-pallet-3" ? "p1" : "p2";
  }
  const std::string message =
      testing::ErrorMessage([&] { TrainLinearSvm(set, FastOptions(), "cache.h5"); });
  EXPECT_NE(message.find("cache.h5: class 'pallet': expected at least 3 groups (source photos) "
                         "per class for 3-fold cross-validation by group, found 2 groups of "
                         "'pallet' (60 rows)"),
            std::string::npos)
      << message;
  EXPECT_THROW(CrossValidationFolds(set, FastOptions()), InputError);
  TrainingOptions two = FastOptions();
  two.folds = 2;
  EXPECT_EQ(TrainLinearSvm(set, two).summary.cv_groups, 42);
}

TEST(SvmTrainingTest, GivenFoldsMustBeOfTheTrainingRows) {
  const FeatureSet set = GroupedFeatures(3);
  const FoldAssignment good = CrossValidationFolds(set, FastOptions());
  const auto refusal = [&](const std::function<void(FoldAssignment&)>& change) {
    FoldAssignment folds = good;
    change(folds);
    return testing::ErrorMessage(
        [&] { TrainLinearSvmWithFolds(set, FastOptions(), folds, "cache.h5"); });
  };
  EXPECT_NE(refusal([](FoldAssignment& f) { f.folds = 4; }).find("a fold assignment of 3 folds"),
            std::string::npos);
  EXPECT_NE(refusal([](FoldAssignment& f) {
              f.ids.pop_back();
            }).find("the 180 rows of split 'train', found 179 ids and 180 folds"),
            std::string::npos);
  EXPECT_NE(refusal([](FoldAssignment& f) { std::swap(f.ids[0], f.ids[1]); })
                .find("row 'train-forklift-0': expected the fold assignment's row 0 to be "
                      "'train-forklift-0', found 'train-forklift-1'"),
            std::string::npos);
  EXPECT_NE(refusal([](FoldAssignment& f) { f.fold[5] = 3; }).find("a fold in 0..2, found 3"),
            std::string::npos);
  EXPECT_NE(refusal([](FoldAssignment& f) {
              for (int& fold : f.fold) fold = fold == 2 ? 1 : fold;
            }).find("rows in every fold, found none in fold 2"),
            std::string::npos);
  const std::string all_in_one = refusal([&](FoldAssignment& f) {
    for (size_t i = 0; i < f.ids.size(); ++i) {
      if (f.ids[i].rfind("train-human-", 0) == 0) f.fold[i] = 0;
    }
  });
  EXPECT_NE(all_in_one.find("class 'human': expected rows of every class outside each fold to "
                            "train on, found all 60 rows of 'human' in fold 0"),
            std::string::npos)
      << all_in_one;
  TrainingOptions no_cv = FastOptions();
  no_cv.folds = 0;
  no_cv.c_grid = {1};
  EXPECT_THROW(TrainLinearSvmWithFolds(set, no_cv, good), UsageError);
  EXPECT_THROW(CrossValidationFolds(set, no_cv), UsageError);
}

TEST(SvmTrainingTest, RefusesBadInputNamingTheSource) {
  const FeatureSet good = testing::GeneratedFeatures();
  const TrainingOptions options = FastOptions();
  const auto train = [&](const FeatureSet& set) {
    return testing::ErrorMessage([&] { TrainLinearSvm(set, options, "cache.h5"); });
  };
  {  // A class without training rows.
    FeatureSet set = good;
    set.class_names.push_back("clutter");
    const std::string message = train(set);
    EXPECT_NE(message.find("class 'clutter' has no rows in split 'train'"), std::string::npos)
        << message;
    EXPECT_NE(message.find("cache.h5"), std::string::npos) << message;
  }
  {  // One class only.
    FeatureSet set = SelectSplit(good, "train");
    set.class_names = {"forklift"};
    set.rows.resize(60);
    set.features = set.features.rowRange(0, 60).clone();
    const std::string message = train(set);
    EXPECT_NE(message.find("at least 2 classes"), std::string::npos) << message;
    EXPECT_NE(message.find("'forklift'"), std::string::npos) << message;
  }
  {  // NaN in a feature.
    FeatureSet set = good;
    set.features = good.features.clone();  // cv::Mat copies share their pixels.
    set.features.at<float>(17, 3) = std::nanf("");
    const std::string message = train(set);
    EXPECT_NE(message.find("row '" + set.rows[17].id + "'"), std::string::npos) << message;
    EXPECT_NE(message.find("feature 3 is not finite"), std::string::npos) << message;
    EXPECT_NE(message.find("cache.h5"), std::string::npos) << message;
  }
  {  // Features of another dimension than the identity says.
    FeatureSet set = good;
    set.identity.dimension = 51;
    const std::string message = train(set);
    EXPECT_NE(message.find("x 51"), std::string::npos) << message;
    EXPECT_NE(message.find("cache.h5"), std::string::npos) << message;
  }
  {  // No training split.
    FeatureSet set = good;
    for (FeatureRow& row : set.rows) row.split = "";
    const std::string message = train(set);
    EXPECT_NE(message.find("rows of split 'train'"), std::string::npos) << message;
    EXPECT_NE(message.find("'' x 300"), std::string::npos) << message;
  }
  {  // Fewer rows of a class than folds.
    FeatureSet set = good;
    for (size_t i = 0; i < set.rows.size(); ++i) {
      if (set.rows[i].label == 1 && set.rows[i].split == "train" &&
          set.rows[i].id != "train-pallet-0") {
        set.rows[i].split = "test";
      }
    }
    const std::string message = train(set);
    EXPECT_NE(message.find("1 rows of 'pallet'"), std::string::npos) << message;
  }
}

TEST(SvmTrainingTest, OptionsCheckNamesTheProblem) {
  const auto message = [](const std::function<void(TrainingOptions&)>& change) {
    return testing::CheckRefusal(TrainingOptions(), change);
  };
  EXPECT_EQ(message([](TrainingOptions&) {}), "(accepted)");
  EXPECT_NE(message([](TrainingOptions& o) { o.c_grid.clear(); }).find("c_grid"),
            std::string::npos);
  EXPECT_NE(message([](TrainingOptions& o) {
              o.c_grid = {1, -1};
            }).find("C values > 0"),
            std::string::npos);
  EXPECT_NE(message([](TrainingOptions& o) {
              o.c_grid = {1, 1};
            }).find("twice"),
            std::string::npos);
  EXPECT_NE(message([](TrainingOptions& o) { o.folds = 1; }).find("folds"), std::string::npos);
  EXPECT_NE(message([](TrainingOptions& o) { o.folds = 0; }).find("one C value"),
            std::string::npos);
  EXPECT_NE(message([](TrainingOptions& o) {
              o.folds = 0;
              o.c_grid = {1};
              o.probability = true;
            }).find("probability"),
            std::string::npos);
  EXPECT_NE(message([](TrainingOptions& o) { o.tolerance = 0; }).find("tolerance"),
            std::string::npos);
  for (const auto trainer : {SvmTrainer::kLibsvm, SvmTrainer::kOpencv}) {
    EXPECT_EQ(ParseSvmTrainer(ToString(trainer)), trainer);
  }
  EXPECT_THROW(ParseSvmTrainer("liblinear"), InputError);
  EXPECT_EQ(ParseClassWeighting("balanced"), ClassWeighting::kBalanced);
  EXPECT_EQ(ParseCvMetric("balanced_accuracy"), CvMetric::kBalancedAccuracy);
}

// Every name both ways, and a wrong one refused with the valid names listed.
TEST(SvmTrainingTest, EnumNamesConvertBothWaysAndListTheValidOnes) {
  for (const auto weighting : {ClassWeighting::kNone, ClassWeighting::kBalanced}) {
    EXPECT_EQ(ParseClassWeighting(ToString(weighting)), weighting);
  }
  for (const auto metric : {CvMetric::kAccuracy, CvMetric::kBalancedAccuracy}) {
    EXPECT_EQ(ParseCvMetric(ToString(metric)), metric);
  }
  EXPECT_EQ(ToString(CvMetric::kBalancedAccuracy), "balanced_accuracy");
  const auto message = [](auto parse) {
    try {
      parse();
    } catch (const InputError& error) {
      return std::string(error.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_NE(message([] { ParseSvmTrainer("liblinear"); }).find("libsvm | opencv"),
            std::string::npos);
  EXPECT_NE(message([] { ParseClassWeighting("Balanced"); }).find("none | balanced"),
            std::string::npos);
  EXPECT_NE(message([] { ParseCvMetric("f1"); }).find("accuracy | balanced_accuracy"),
            std::string::npos);
  EXPECT_NE(message([] { ParseCvMetric("f1"); }).find("\"f1\""), std::string::npos);
}

TEST(CrossValidationFoldsTest, CountFoldGroupsCountsDistinctGroupsAndUngroupedRows) {
  EXPECT_EQ(CountFoldGroups({"", "", ""}), 0) << "no group: dealt by row";
  EXPECT_EQ(CountFoldGroups(std::vector<std::string>{}), 0);
  EXPECT_EQ(CountFoldGroups({"a", "b", "a", ""}), 3) << "a, b and the row of its own";
  EXPECT_EQ(CountFoldGroups({"a", "", "", "a"}), 3);
}

TEST(SvmTrainingTest, NoCrossValidationWithOneC) {
  const FeatureSet set = testing::GeneratedFeatures();
  TrainingOptions options;
  options.folds = 0;
  options.c_grid = {0.1};
  const TrainedClassifier trained = TrainLinearSvm(set, options);
  EXPECT_TRUE(trained.summary.cross_validation.empty());
  EXPECT_EQ(trained.summary.chosen_c, 0.1);
}

// --- Derived rows (--augment flip) ---------------------------------------------------------

bool SameModel(const LinearClassifier& a, const LinearClassifier& b) {
  return a.weights() == b.weights() && a.bias() == b.bias();
}

TEST(SvmTrainingTest, WithoutAugmentDerivedRowsAreIgnored) {
  const FeatureSet set = GroupedFeatures(3);
  const FeatureSet mirrored = testing::WithMirrorRows(set);
  const TrainedClassifier plain = TrainLinearSvm(set, FastOptions());
  const TrainedClassifier ignoring = TrainLinearSvm(mirrored, FastOptions());
  EXPECT_TRUE(SameModel(plain.classifier, ignoring.classifier));
  EXPECT_EQ(ignoring.summary.chosen_c, plain.summary.chosen_c);
  ASSERT_EQ(ignoring.summary.cross_validation.size(), plain.summary.cross_validation.size());
  for (size_t g = 0; g < plain.summary.cross_validation.size(); ++g) {
    EXPECT_EQ(ignoring.summary.cross_validation[g].fold_accuracy,
              plain.summary.cross_validation[g].fold_accuracy);
  }
  EXPECT_EQ(ignoring.summary.rows, 180);
  EXPECT_EQ(ignoring.summary.augmented_rows, 0);
  EXPECT_EQ(ignoring.summary.augmented_rows_unused, 180);  // The test split's are not counted.
  EXPECT_NE(ignoring.summary.BriefReport().find(
                "180 derived rows of split 'train' not trained on (train with --augment to use "
                "them)"),
            std::string::npos)
      << ignoring.summary.BriefReport();
  EXPECT_EQ(plain.summary.BriefReport().find("derived"), std::string::npos);
  EXPECT_EQ(CrossValidationFolds(mirrored, FastOptions()).fold,
            CrossValidationFolds(set, FastOptions()).fold);
}

TEST(SvmTrainingTest, WithAugmentMirrorsTrainBesideTheirOriginalsAndAreNeverHeldOut) {
  const FeatureSet set = testing::WithMirrorRows(GroupedFeatures(3));
  TrainingOptions options = FastOptions();
  options.augment = Augmentation::kFlip;
  const TrainedClassifier trained = TrainLinearSvm(set, options, "cache.h5");
  const TrainingSummary& summary = trained.summary;
  EXPECT_EQ(summary.rows, 180);
  EXPECT_EQ(summary.augmented_rows, 180);
  EXPECT_EQ(summary.augmented_rows_unused, 0);
  EXPECT_EQ(summary.fold_rows[0] + summary.fold_rows[1] + summary.fold_rows[2], 180);
  EXPECT_NE(summary.BriefReport().find("+ 180 flip rows (derived from training rows) in every "
                                       "training fold and the final model; never held out"),
            std::string::npos)
      << summary.BriefReport();
  EXPECT_EQ(summary.ToJson()["augmented_rows"], 180);
  EXPECT_EQ(summary.ToJson()["options"]["augment"], "flip");
  EXPECT_EQ(TrainingOptions().ToJson()["augment"], "none");

  // The folds are those of the originals alone; no derived row is named in them.
  const FoldAssignment folds = CrossValidationFolds(set, options);
  EXPECT_EQ(folds.fold, CrossValidationFolds(GroupedFeatures(3), FastOptions()).fold);
  for (const std::string& id : folds.ids) EXPECT_EQ(id.find('#'), std::string::npos) << id;

  // Each fold, redone by hand: trained on the originals outside it and on the mirrors whose
  // original is outside it, scored on the originals in it, gives the summary's accuracy.
  std::map<std::string, int> fold_of;
  for (size_t i = 0; i < folds.ids.size(); ++i) fold_of[folds.ids[i]] = folds.fold[i];
  for (size_t g = 0; g < options.c_grid.size(); ++g) {
    for (int f = 0; f < options.folds; ++f) {
      std::vector<int> original, derived, held_out;
      for (size_t r = 0; r < set.rows.size(); ++r) {
        const FeatureRow& row = set.rows[r];
        if (row.split != "train") continue;
        const int fold = fold_of.at(OriginalImageId(row.id, row.augmentation));
        if (!row.augmentation.empty()) {
          if (fold != f) derived.push_back(static_cast<int>(r));
        } else {
          (fold == f ? held_out : original).push_back(static_cast<int>(r));
        }
      }
      original.insert(original.end(), derived.begin(), derived.end());
      cv::Mat x;
      std::vector<int> labels;
      for (const int r : original) {
        x.push_back(set.features.row(r));
        labels.push_back(set.rows[static_cast<size_t>(r)].label);
      }
      const LinearClassifier model =
          TrainLinearSvmAtC(x, labels, set.class_names, options.c_grid[g], options);
      int correct = 0;
      for (const int r : held_out) {
        const int predicted = model.PredictClasses(set.features.row(r))[0];
        correct += predicted == set.rows[static_cast<size_t>(r)].label ? 1 : 0;
      }
      EXPECT_DOUBLE_EQ(summary.cross_validation[g].fold_accuracy[static_cast<size_t>(f)],
                       static_cast<double>(correct) / static_cast<double>(held_out.size()))
          << "C " << options.c_grid[g] << " fold " << f;
    }
  }
  EXPECT_FALSE(SameModel(trained.classifier, TrainLinearSvm(set, FastOptions()).classifier));
}

// Classes without any signal in 300 dimensions: a model scores above chance on a held-out row
// only when a near-copy of it was trained on. With the mirrors kept in their original's fold,
// cross-validation stays near chance, with or without photo groups, for each seed; the same
// near-copies as ordinary rows dealt by row leak, and the check sees it.
TEST(SvmTrainingTest, AMirrorNeverTrainsAFoldThatHoldsItsOriginalOut) {
  testing::GeneratedFeaturesOptions noise;
  noise.separation = 0;
  noise.dimension = 300;
  noise.train_per_class = {30, 30, 30};
  noise.test_per_class = {3, 3, 3};
  TrainingOptions options = FastOptions();
  options.c_grid = {100};
  options.folds = 5;  // A pair dealt by row is split 4 times in 5.
  options.augment = Augmentation::kFlip;
  for (const uint64_t seed : {1, 2, 3}) {
    noise.seed = seed;
    options.seed = seed;
    const FeatureSet base = testing::GeneratedFeatures(noise);
    FeatureSet grouped_base = base;  // Three crops of a class per photo.
    std::map<int, int> seen;
    for (FeatureRow& row : grouped_base.rows) {
      row.group = std::to_string(row.label) + "-" + std::to_string(seen[row.label]++ / 3);
    }
    const FeatureSet set = testing::WithMirrorRows(base, 0.01, seed);
    const FeatureSet grouped = testing::WithMirrorRows(grouped_base, 0.01, seed);
    for (const FeatureSet* candidate : {&set, &grouped}) {
      const TrainingSummary summary = TrainLinearSvm(*candidate, options).summary;
      EXPECT_EQ(summary.augmented_rows, 90);
      EXPECT_LT(summary.cross_validation[0].accuracy, 0.55) << "seed " << seed;
    }
    FeatureSet leaking = set;
    for (FeatureRow& row : leaking.rows) row.augmentation = "";
    const double leaked = TrainLinearSvm(leaking, options).summary.cross_validation[0].accuracy;
    EXPECT_GT(leaked, 0.7) << "seed " << seed;
  }
}

TEST(SvmTrainingTest, DerivedRowsMustNameTheirOriginalAndShareItsClass) {
  const FeatureSet good = testing::WithMirrorRows(testing::GeneratedFeatures());
  TrainingOptions options = FastOptions();
  options.augment = Augmentation::kFlip;
  const auto refusal = [&](const std::function<void(FeatureSet&)>& change) {
    FeatureSet set = good;
    change(set);
    return testing::ErrorMessage([&] { TrainLinearSvm(set, options, "cache.h5"); });
  };
  EXPECT_NE(refusal([](FeatureSet& set) { set.rows[1].id = "train-forklift-0-mirrored"; })
                .find("cache.h5: row 'train-forklift-0-mirrored': expected the id of a 'flip' "
                      "row to end in \"#flip\" after its original's"),
            std::string::npos);
  EXPECT_NE(refusal([](FeatureSet& set) { set.rows[1].label = 2; })
                .find("row 'train-forklift-0#flip': expected the class of its original "
                      "'train-forklift-0' ('forklift'), found 'human'"),
            std::string::npos);
  // A mirror whose original is not a training row (its image failed, or it is of another
  // split), or of an augmentation not asked for, is left out and counted.
  FeatureSet orphans = good;
  orphans.rows[0].split = "test";
  orphans.rows[3].augmentation = "rotate";
  orphans.rows[3].id = "train-forklift-1#rotate";
  const TrainingSummary summary = TrainLinearSvm(orphans, options).summary;
  EXPECT_EQ(summary.rows, 179);
  EXPECT_EQ(summary.augmented_rows, 178);
  EXPECT_EQ(summary.augmented_rows_unused, 2);
  EXPECT_NE(summary.BriefReport().find("2 derived rows of split 'train' not trained on (not of "
                                       "--augment flip, or without their original)"),
            std::string::npos)
      << summary.BriefReport();
}

TEST(SvmTrainingTest, CancellationStopsTraining) {
  const FeatureSet set = testing::GeneratedFeatures();
  CancellationToken token;
  token.Cancel();
  EXPECT_THROW(TrainLinearSvm(set, FastOptions(), "features", nullptr, &token), CancelledError);
}

}  // namespace
}  // namespace woc
