// Evaluation: a confusion matrix and its metrics computed by hand, bootstrap intervals,
// evaluating a model on features, the report files, and McNemar's paired test.
#include "woc/toolkit/training/evaluation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>

#include "error_message.h"
#include "generated_features.h"
#include "test_support.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/log.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/training/bundle_export.h"
#include "woc/toolkit/training/report.h"
#include "woc/toolkit/training/svm_training.h"

namespace woc {
namespace {

// a->a x3, a->b, a->unknown, b->b x2, b->c x2, c->c, c->a.
EvaluationResult HandCase(EvaluationOptions options = {}) {
  const std::vector<int> truth = {0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2};
  const std::vector<int> predicted = {0, 0, 0, 1, -1, 1, 1, 2, 2, 2, 0};
  return EvaluatePredictions({"a", "b", "c"}, truth, predicted, options);
}

ModelBundle TrainedBundle(const FeatureSet& set) {
  TrainingOptions options;
  options.c_grid = {0.01, 0.1};
  options.folds = 3;
  options.threads = 2;
  return MakeTrainedModel(TrainLinearSvm(set, options), set.identity,
                          {"generated.h5", std::string(64, 'f')});
}

TEST(EvaluationTest, ConfusionMatrixAndMetricsByHand) {
  const EvaluationResult r = HandCase();
  const std::vector<std::vector<int64_t>> expected = {{3, 1, 0, 1}, {0, 2, 2, 0}, {1, 0, 1, 0}};
  EXPECT_EQ(r.confusion, expected);
  EXPECT_EQ(r.rows, 11);
  EXPECT_EQ(r.unknown, 1);
  EXPECT_DOUBLE_EQ(r.classes[0].accuracy, 3.0 / 5);  // The paper's Acc: correct / row total.
  EXPECT_DOUBLE_EQ(r.classes[1].accuracy, 2.0 / 4);
  EXPECT_DOUBLE_EQ(r.classes[2].accuracy, 1.0 / 2);
  EXPECT_DOUBLE_EQ(r.classes[0].precision, 3.0 / 4);
  EXPECT_DOUBLE_EQ(r.classes[1].precision, 2.0 / 3);
  EXPECT_DOUBLE_EQ(r.classes[2].precision, 1.0 / 3);
  EXPECT_DOUBLE_EQ(r.classes[0].recall, 3.0 / 5);
  EXPECT_NEAR(r.classes[0].f1, 2.0 / 3, 1e-12);
  EXPECT_NEAR(r.classes[1].f1, 4.0 / 7, 1e-12);
  EXPECT_NEAR(r.classes[2].f1, 0.4, 1e-12);
  EXPECT_EQ(r.classes[0].support, 5);
  EXPECT_EQ(r.classes[0].predicted, 4);
  EXPECT_DOUBLE_EQ(r.accuracy, 6.0 / 11);
  EXPECT_NEAR(r.balanced_accuracy, (0.6 + 0.5 + 0.5) / 3, 1e-12);
  const std::string brief = r.BriefReport();
  EXPECT_NE(brief.find("unknown"), std::string::npos) << brief;
  EXPECT_NE(brief.find("0.545"), std::string::npos) << brief;
}

TEST(EvaluationTest, BootstrapIntervalsAreSeededAndSensible) {
  const EvaluationResult r = HandCase();
  EXPECT_LE(r.accuracy_interval.low, r.accuracy);
  EXPECT_GE(r.accuracy_interval.high, r.accuracy);
  EXPECT_LT(r.accuracy_interval.low, r.accuracy_interval.high);
  for (const ClassMetrics& m : r.classes) {
    EXPECT_LE(m.accuracy_interval.low, m.accuracy_interval.high);
    EXPECT_GE(m.accuracy_interval.low, 0);
    EXPECT_LE(m.accuracy_interval.high, 1);
  }
  const EvaluationResult again = HandCase();
  EXPECT_EQ(again.accuracy_interval.low, r.accuracy_interval.low);
  EXPECT_EQ(again.classes[1].accuracy_interval.high, r.classes[1].accuracy_interval.high);
  EvaluationOptions other;
  other.seed = 2;
  const EvaluationResult reseeded = HandCase(other);
  EXPECT_TRUE(reseeded.balanced_accuracy_interval.low != r.balanced_accuracy_interval.low ||
              reseeded.balanced_accuracy_interval.high != r.balanced_accuracy_interval.high);

  // All correct: no spread. Ten times the rows: a narrower interval.
  const EvaluationResult perfect = EvaluatePredictions({"a", "b"}, {0, 1, 1, 0}, {0, 1, 1, 0});
  EXPECT_EQ(perfect.accuracy_interval.low, 1);
  EXPECT_EQ(perfect.accuracy_interval.high, 1);
  std::vector<int> truth, predicted;
  for (int copy = 0; copy < 10; ++copy) {
    const std::vector<int> t = {0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2};
    const std::vector<int> p = {0, 0, 0, 1, -1, 1, 1, 2, 2, 2, 0};
    truth.insert(truth.end(), t.begin(), t.end());
    predicted.insert(predicted.end(), p.begin(), p.end());
  }
  const EvaluationResult large = EvaluatePredictions({"a", "b", "c"}, truth, predicted);
  EXPECT_DOUBLE_EQ(large.accuracy, r.accuracy);
  EXPECT_LT(large.accuracy_interval.high - large.accuracy_interval.low,
            r.accuracy_interval.high - r.accuracy_interval.low);

  EvaluationOptions none;
  none.bootstrap_resamples = 0;
  EXPECT_TRUE(std::isnan(HandCase(none).accuracy_interval.low));
  EXPECT_TRUE(HandCase(none).ToJson()["accuracy_interval"].is_null());
}

TEST(EvaluationTest, RefusesMismatchedPredictionsAndOptions) {
  EXPECT_THROW(EvaluatePredictions({"a", "b"}, {0, 1}, {0}), InputError);
  EXPECT_THROW(EvaluatePredictions({"a", "b"}, {0, 2}, {0, 1}), InputError);
  EXPECT_THROW(EvaluatePredictions({"a", "b"}, {0, 1}, {0, -2}), InputError);
  EvaluationOptions options;
  options.confidence = 1;
  EXPECT_THROW(options.Check(), UsageError);
  options = {};
  options.bootstrap_resamples = -1;
  EXPECT_THROW(options.Check(), UsageError);
  options = {};
  options.split = "";
  EXPECT_THROW(options.Check(), UsageError);
}

TEST(EvaluationTest, EvaluatesAModelOnFeaturesMatchingClassesByName) {
  const FeatureSet set = testing::GeneratedFeatures();
  const ModelBundle bundle = TrainedBundle(set);
  const ModelEvaluation evaluation = EvaluateModel(bundle, set, {}, "generated.h5");
  EXPECT_EQ(evaluation.result.rows, 120);
  EXPECT_GT(evaluation.result.accuracy, 0.9);
  EXPECT_EQ(evaluation.rows.size(), 120u);
  EXPECT_EQ(evaluation.provenance.model_sha256, "");  // Not loaded from disk: no weights file.

  // The same rows with the class list in another order give the same matrix.
  FeatureSet reordered = set;
  reordered.class_names = {"human", "forklift", "pallet"};
  for (FeatureRow& row : reordered.rows) row.label = (row.label + 1) % 3;
  const ModelEvaluation same = EvaluateModel(bundle, reordered, {}, "generated.h5");
  EXPECT_EQ(same.result.confusion, evaluation.result.confusion);
}

TEST(EvaluationTest, DerivedRowsAreNeverScoredAndTheSkipIsLogged) {
  const FeatureSet set = testing::GeneratedFeatures();
  const FeatureSet mirrored = testing::WithMirrorRows(set);
  const ModelBundle bundle = TrainedBundle(set);
  std::vector<std::string> logged;
  SetLogSink([&](LogLevel, std::string_view message) { logged.emplace_back(message); });
  const ModelEvaluation plain = EvaluateModel(bundle, set, {}, "plain.h5");
  EXPECT_TRUE(logged.empty());
  const ModelEvaluation skipping = EvaluateModel(bundle, mirrored, {}, "mirrored.h5");
  SetLogSink(nullptr);
  EXPECT_EQ(skipping.result.rows, 120);
  EXPECT_EQ(skipping.result.confusion, plain.result.confusion);
  ASSERT_EQ(skipping.rows.size(), plain.rows.size());
  for (const RowPrediction& row : skipping.rows) {
    EXPECT_EQ(row.id.find('#'), std::string::npos) << row.id;
  }
  ASSERT_EQ(logged.size(), 1u);
  EXPECT_EQ(logged[0],
            "evaluation: skipped 120 derived rows (--augment) of split 'test' in mirrored.h5; "
            "only the dataset's own images are scored");
}

TEST(EvaluationTest, RefusesOtherFeaturesUnknownClassesAndEmptySplits) {
  const FeatureSet set = testing::GeneratedFeatures();
  const ModelBundle bundle = TrainedBundle(set);
  const auto message = [&](const FeatureSet& data, const std::string& split) {
    EvaluationOptions options;
    options.split = split;
    try {
      EvaluateModel(bundle, data, options, "other.h5");
    } catch (const InputError& error) {
      return std::string(error.what());
    }
    return std::string("(accepted)");
  };
  FeatureSet other_layer = set;
  other_layer.identity.layer = "fc6";
  std::string m = message(other_layer, "test");
  EXPECT_NE(m.find("layer: expected 'blobs', found 'fc6'"), std::string::npos) << m;
  EXPECT_NE(m.find("other.h5"), std::string::npos) << m;

  FeatureSet extra_class = set;
  extra_class.class_names.push_back("clutter");
  extra_class.rows.back().label = 3;
  m = message(extra_class, "test");
  EXPECT_NE(m.find("class 'clutter' is not one of the model's classes"), std::string::npos) << m;
  EXPECT_NE(m.find(extra_class.rows.back().id), std::string::npos) << m;

  m = message(set, "validation");
  EXPECT_NE(m.find("'test' x 120"), std::string::npos) << m;
}

TEST(EvaluationTest, WritesAReportThatNamesItsData) {
  testing::TemporaryDirectory dir;
  const FeatureSet set = testing::GeneratedFeatures();
  ModelEvaluation evaluation = EvaluateModel(TrainedBundle(set), set, {}, "generated.h5");
  evaluation.provenance.data_path = "caches/generated.h5";
  evaluation.provenance.data_sha256 = std::string(64, '1');
  evaluation.provenance.model_path = "models/trained/generated";
  evaluation.provenance.model_sha256 = std::string(64, '2');
  const auto files = WriteEvaluationReport(evaluation, dir / "report");
  ASSERT_EQ(files.size(), 6u);
  for (const auto& file : files) {
    ASSERT_TRUE(std::filesystem::exists(file)) << file;
    if (file.extension() == ".png") continue;
    const std::string content = ReadFile(file);
    EXPECT_NE(content.find(std::string(64, '1')), std::string::npos) << file;
    EXPECT_NE(content.find(std::string(64, '2')), std::string::npos) << file;
    EXPECT_NE(content.find(evaluation.provenance.woc_commit), std::string::npos) << file;
    if (file.extension() == ".csv") {
      EXPECT_EQ(content.substr(0, 8), "# data: ") << file;
    }
  }
  const nlohmann::json json = nlohmann::json::parse(ReadFile(dir / "report" / "evaluation.json"));
  EXPECT_EQ(json["result"]["confusion"].get<std::vector<std::vector<int64_t>>>(),
            evaluation.result.confusion);
  EXPECT_EQ(json["provenance"]["data_path"], "caches/generated.h5");
  const std::string csv = ReadFile(dir / "report" / "confusion_matrix.csv");
  EXPECT_NE(csv.find("truth,forklift,pallet,human,unknown,total\n"), std::string::npos) << csv;
  const std::string predictions = ReadFile(dir / "report" / "predictions.csv");
  EXPECT_NE(predictions.find("test-pallet-3,pallet,"), std::string::npos);
  const cv::Mat png = cv::imread((dir / "report" / "confusion_matrix.png").string());
  ASSERT_FALSE(png.empty());
  EXPECT_GT(png.cols, 3 * 110);
  EXPECT_GT(png.rows, 3 * 110);
  const cv::Mat drawn = DrawConfusionHeatmap(HandCase(), {"caption"});
  EXPECT_EQ(drawn.type(), CV_8UC3);
}

// Exact binomial tails worked out by hand: n = b + c discordant rows, p = 2 P(X <= min(b, c)).
TEST(PairedComparisonTest, McNemarExactPValueByHand) {
  EXPECT_DOUBLE_EQ(McNemarExactPValue(0, 0), 1.0);
  // Summed in log space (lgamma), so equal to a few ulps rather than exactly.
  EXPECT_NEAR(McNemarExactPValue(0, 5), 2.0 / 32, 1e-14);         // 2 * 1/2^5.
  EXPECT_NEAR(McNemarExactPValue(9, 1), 22.0 / 1024, 1e-14);      // 2 * (1 + 10) / 2^10.
  EXPECT_DOUBLE_EQ(McNemarExactPValue(3, 3), 1.0);                // 2 * 42/64, capped.
  EXPECT_NEAR(McNemarExactPValue(2, 8), 2 * 56.0 / 1024, 1e-15);  // (1 + 10 + 45) / 2^10.
  // Thousands of rows: no underflow to NaN, symmetric in b and c.
  const double balanced = McNemarExactPValue(1000, 1000);
  EXPECT_GT(balanced, 0.9);
  EXPECT_LE(balanced, 1.0);
  EXPECT_EQ(McNemarExactPValue(0, 3000), 0.0);  // 2^-2999 is below the smallest double.
  EXPECT_DOUBLE_EQ(McNemarExactPValue(40, 60), McNemarExactPValue(60, 40));
  EXPECT_LT(McNemarExactPValue(40, 60), 0.06);
  EXPECT_GT(McNemarExactPValue(40, 60), 0.04);  // The normal approximation gives ~0.057.
}

ModelEvaluation EvaluationOf(const std::vector<std::pair<std::string, bool>>& rows) {
  ModelEvaluation evaluation;
  evaluation.result.class_names = {"a", "b"};
  for (const auto& [id, right] : rows) {
    RowPrediction row;
    row.id = id;
    row.truth = 0;
    row.predicted = right ? 0 : 1;
    evaluation.rows.push_back(row);
  }
  return evaluation;
}

TEST(PairedComparisonTest, CountsDisagreementsOnSharedIdsOnly) {
  const ModelEvaluation first =
      EvaluationOf({{"r1", true}, {"r2", true}, {"r3", false}, {"r4", true}, {"only1", true}});
  const ModelEvaluation second =
      EvaluationOf({{"r4", true}, {"r3", true}, {"r2", false}, {"r1", false}, {"only2", false}});
  const PairedComparison comparison = CompareEvaluations(first, second);
  EXPECT_EQ(comparison.rows, 4);
  EXPECT_EQ(comparison.only_first, 2);   // r1, r2.
  EXPECT_EQ(comparison.only_second, 1);  // r3.
  EXPECT_DOUBLE_EQ(comparison.p_value, McNemarExactPValue(2, 1));
  EXPECT_EQ(comparison.ToJson().at("only_first_right"), 2);
}

TEST(PairedComparisonTest, RefusesEvaluationsOfOtherRowsOrClasses) {
  const std::string other_rows = testing::ErrorMessage(
      [] { CompareEvaluations(EvaluationOf({{"x", true}}), EvaluationOf({{"y", true}})); });
  EXPECT_NE(other_rows.find("same rows"), std::string::npos) << other_rows;
  EXPECT_NE(other_rows.find("no id in common"), std::string::npos) << other_rows;
  ModelEvaluation other_classes = EvaluationOf({{"x", true}});
  other_classes.result.class_names = {"a", "b", "c"};
  const std::string classes = testing::ErrorMessage(
      [&] { CompareEvaluations(EvaluationOf({{"x", true}}), other_classes); });
  EXPECT_NE(classes.find("same classes"), std::string::npos) << classes;
  EXPECT_NE(classes.find("2 and 3"), std::string::npos) << classes;
}

}  // namespace
}  // namespace woc
