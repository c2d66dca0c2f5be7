#include "woc/toolkit/training/run_comparison.h"

#include <cmath>
#include <gtest/gtest.h>
#include <regex>

#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/toolkit/training/evaluation.h"
#include "woc/toolkit/training/report.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

const std::vector<std::string> kClasses = {"forklift", "pallet", "human"};
// Ten images: forklift 0-3, pallet 4-6, human 7-9.
const std::vector<int> kTruth = {0, 0, 0, 0, 1, 1, 1, 2, 2, 2};

// Writes the report files `woc eval` writes (evaluation.json, predictions.csv, ...) into
// `folder` for these predictions of the ten images.
void WriteEvaluation(const fs::path& folder,
                     const std::vector<int>& predicted,
                     const std::string& split = "test",
                     const std::vector<std::string>& classes = kClasses) {
  ModelEvaluation evaluation;
  EvaluationOptions options;
  options.split = split;
  options.bootstrap_resamples = 20;
  evaluation.result = EvaluatePredictions(classes, kTruth, predicted, options);
  for (size_t i = 0; i < kTruth.size(); ++i) {
    RowPrediction row;
    row.id = classes[kTruth[i]] + "/img" + std::to_string(i) + ".png";
    row.truth = kTruth[i];
    row.predicted = predicted[i];
    row.scores.assign(classes.size(), 0.0);
    evaluation.rows.push_back(row);
  }
  evaluation.provenance.data_path = "cache.h5";
  evaluation.provenance.data_sha256 = "d00d";
  evaluation.provenance.split = split;
  evaluation.provenance.model_path = folder.filename().string() + "-model";
  evaluation.provenance.woc_commit = "abc123";
  WriteEvaluationReport(evaluation, folder);
}

// A: forklift 3 of 4 right (image 3 wrong), pallet 2 of 3 (image 6 wrong), human 3 of 3.
const std::vector<int> kA = {0, 0, 0, 1, 1, 1, 2, 2, 2, 2};
// B: forklift 4 of 4, pallet 3 of 3, human 2 of 3 (image 9 wrong). So b = 1 (image 9),
// c = 2 (images 3 and 6).
const std::vector<int> kB = {0, 0, 0, 0, 1, 1, 1, 2, 2, 0};

TEST(RunComparisonTest, AccuraciesDifferencesAndMcNemarPerClassAndOverall) {
  testing::TemporaryDirectory dir;
  WriteEvaluation(dir / "a", kA);
  WriteEvaluation(dir / "b", kB);
  const Json comparison = CompareRuns(FindRunEvaluations(dir / "a"), FindRunEvaluations(dir / "b"));
  ASSERT_EQ(comparison["splits"].size(), 1u);
  const Json& split = comparison["splits"][0];
  EXPECT_EQ(split["split"], "test");
  EXPECT_EQ(split["mcnemar_note"], "");
  EXPECT_TRUE(split["same_data_file"].get<bool>());
  const Json& forklift = split["classes"][0];
  EXPECT_EQ(forklift["class"], "forklift");
  EXPECT_DOUBLE_EQ(forklift["a"].get<double>(), 0.75);
  EXPECT_DOUBLE_EQ(forklift["b"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(forklift["difference"].get<double>(), 0.25);
  EXPECT_EQ(forklift["mcnemar"]["rows"], 4);
  EXPECT_EQ(forklift["mcnemar"]["only_a"], 0);
  EXPECT_EQ(forklift["mcnemar"]["only_b"], 1);
  const Json& human = split["classes"][2];
  EXPECT_NEAR(human["difference"].get<double>(), -1.0 / 3, 1e-12);
  EXPECT_EQ(human["mcnemar"]["only_a"], 1);
  EXPECT_EQ(human["better"], "A better");
  const Json& overall = split["overall"];
  EXPECT_DOUBLE_EQ(overall["a"].get<double>(), 0.8);
  EXPECT_DOUBLE_EQ(overall["b"].get<double>(), 0.9);
  EXPECT_EQ(overall["mcnemar"]["rows"], 10);
  EXPECT_EQ(overall["mcnemar"]["only_a"], 1);
  EXPECT_EQ(overall["mcnemar"]["only_b"], 2);
  // Exact two-sided test with b + c = 3: 2 * P(X <= 1) = 2 * 4/8, capped at 1.
  EXPECT_DOUBLE_EQ(overall["mcnemar"]["p_value"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(overall["mcnemar"]["p_value"].get<double>(), McNemarExactPValue(1, 2));
  EXPECT_TRUE(comparison["only_in_a"].empty());
}

TEST(RunComparisonTest, WithoutPredictionsTheTestIsLeftOutAndThePageSaysWhy) {
  testing::TemporaryDirectory dir;
  WriteEvaluation(dir / "a", kA);
  WriteEvaluation(dir / "b", kB);
  fs::remove(dir / "b" / EvaluationReportFiles::kPredictionsCsv);
  const Json comparison = CompareRuns(FindRunEvaluations(dir / "a"), FindRunEvaluations(dir / "b"));
  const Json& split = comparison["splits"][0];
  EXPECT_TRUE(split["overall"]["mcnemar"].is_null());
  EXPECT_TRUE(split["classes"][0]["mcnemar"].is_null());
  EXPECT_NE(split["mcnemar_note"].get<std::string>().find("predictions.csv"), std::string::npos);
  EXPECT_DOUBLE_EQ(split["overall"]["difference"].get<double>(), 0.9 - 0.8);
  const std::string page = RunComparisonHtml(comparison, dir.path());
  EXPECT_NE(page.find("No McNemar test: McNemar&#39;s test needs the per-image predictions"),
            std::string::npos)
      << page;
}

TEST(RunComparisonTest, OtherImageIdsGiveNoTest) {
  testing::TemporaryDirectory dir;
  WriteEvaluation(dir / "a", kA);
  WriteEvaluation(dir / "b", kB);
  // B's predictions of other images: same figures, ids that A does not have.
  const fs::path csv = dir / "b" / EvaluationReportFiles::kPredictionsCsv;
  std::string text = ReadFile(csv);
  text = std::regex_replace(text, std::regex("img"), "other");
  testing::WriteTextFile(csv, text);
  const Json comparison = CompareRuns(FindRunEvaluations(dir / "a"), FindRunEvaluations(dir / "b"));
  EXPECT_TRUE(comparison["splits"][0]["overall"]["mcnemar"].is_null());
  EXPECT_NE(comparison["splits"][0]["mcnemar_note"].get<std::string>().find("same image ids"),
            std::string::npos);
}

TEST(RunComparisonTest, AReportWithoutProvenanceOrPredictionsIsStillCompared) {
  testing::TemporaryDirectory dir;
  WriteEvaluation(dir / "a", kA);
  // The least ReadEvaluationReportJson takes: accuracies, no provenance, no predictions.csv.
  testing::WriteTextFile(dir / "b" / "evaluation.json", R"({"result": {
      "accuracy": 0.5, "balanced_accuracy": 0.4, "per_class": [
      {"class": "forklift", "accuracy": 0.25}, {"class": "pallet", "accuracy": 0.5},
      {"class": "human", "accuracy": 0.45}]}})");
  const Json comparison = CompareRuns(FindRunEvaluations(dir / "a"), FindRunEvaluations(dir / "b"));
  const Json& split = comparison["splits"][0];
  EXPECT_EQ(split["split"], "test");  // What an eval folder holds when it does not say.
  EXPECT_DOUBLE_EQ(split["classes"][0]["difference"].get<double>(), 0.25 - 0.75);
  EXPECT_DOUBLE_EQ(split["balanced"]["b"].get<double>(), 0.4);
  EXPECT_TRUE(split["overall"]["mcnemar"].is_null());
  EXPECT_EQ(split["b"]["data_sha256"], "");
  EXPECT_FALSE(split["same_data_file"].get<bool>());
  EXPECT_NE(RunComparisonHtml(comparison, dir.path()).find("No McNemar test"), std::string::npos);
}

TEST(RunComparisonTest, RefusesOtherClassesNamingBothFiles) {
  testing::TemporaryDirectory dir;
  WriteEvaluation(dir / "a", kA);
  WriteEvaluation(dir / "b", kB, "test", {"forklift", "pallet", "person"});
  try {
    CompareRuns(FindRunEvaluations(dir / "a"), FindRunEvaluations(dir / "b"));
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("different classes"), std::string::npos) << message;
    EXPECT_NE(message.find((dir / "a" / "evaluation.json").string()), std::string::npos);
    EXPECT_NE(message.find((dir / "b" / "evaluation.json").string()), std::string::npos);
  }
}

TEST(RunComparisonTest, RefusesAFolderWithoutEvaluation) {
  testing::TemporaryDirectory dir;
  fs::create_directories(dir / "empty");
  EXPECT_THROW(
      {
        try {
          FindRunEvaluations(dir / "empty");
        } catch (const InputError& e) {
          EXPECT_NE(std::string(e.what()).find((dir / "empty").string()), std::string::npos);
          EXPECT_NE(std::string(e.what()).find("holds no evaluation"), std::string::npos);
          throw;
        }
      },
      InputError);
  // A reproduce folder whose main run has no evaluation files.
  testing::WriteTextFile(dir / "repro" / "reproduction.json", R"({"main": {"name": "run"}})");
  EXPECT_THROW(FindRunEvaluations(dir / "repro"), InputError);
}

TEST(RunComparisonTest, ReproduceFolderGivesTestAndValidation) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "repro" / "reproduction.json", R"({"main": {"name": "run"}})");
  WriteEvaluation(dir / "repro" / "run" / "test", kA);
  WriteEvaluation(dir / "repro" / "run" / "validation", kB, "validation");
  WriteEvaluation(dir / "eval", kB);
  const RunFolder repro = FindRunEvaluations(dir / "repro");
  EXPECT_EQ(repro.kind, "reproduce");
  ASSERT_EQ(repro.evaluations.size(), 2u);
  const Json comparison = CompareRuns(repro, FindRunEvaluations(dir / "eval"));
  ASSERT_EQ(comparison["splits"].size(), 1u);
  EXPECT_EQ(comparison["only_in_a"], Json::array({"validation"}));
  // Runs that share no split cannot be compared.
  WriteEvaluation(dir / "other", kB, "train");
  EXPECT_THROW(CompareRuns(repro, FindRunEvaluations(dir / "other")), InputError);
}

// The text a figure cell must show for `value` (html_page.h's FigureUnit).
std::string Expected(const Json& value, const std::string& unit) {
  if (value.is_null()) return "n/a";
  char text[64];
  if (unit == "percent") std::snprintf(text, sizeof(text), "%.1f", value.get<double>() * 100);
  if (unit == "count") std::snprintf(text, sizeof(text), "%lld", value.get<long long>());
  if (unit == "decimal") std::snprintf(text, sizeof(text), "%.3f", value.get<double>());
  return text;
}

TEST(RunComparisonTest, EveryFigureOnThePageIsTheJsonValue) {
  testing::TemporaryDirectory dir;
  WriteEvaluation(dir / "a", kA);
  WriteEvaluation(dir / "b", kB);
  const Json comparison = CompareRuns(FindRunEvaluations(dir / "a"), FindRunEvaluations(dir / "b"));
  const std::string page = RunComparisonHtml(comparison, dir.path());
  const std::regex cell(R"re(<td data-key="([^"]+)" data-unit="(\w+)">([^<]*)</td>)re");
  size_t figures = 0;
  for (auto it = std::sregex_iterator(page.begin(), page.end(), cell); it != std::sregex_iterator();
       ++it) {
    const Json& value = comparison.at(Json::json_pointer((*it)[1].str()));
    EXPECT_EQ((*it)[3].str(), Expected(value, (*it)[2].str())) << (*it)[1].str();
    ++figures;
  }
  // Five rows (three classes, overall, balanced) of A, B, B - A; four of b, c, p.
  EXPECT_EQ(figures, 5u * 3 + 4u * 3);
  EXPECT_EQ(page.find("http"), std::string::npos) << "the page must load nothing remote";
  // Both confusion heat-maps, linked relative to the page's folder.
  const std::regex image(R"re(<img src="([^"]+)")re");
  size_t images = 0;
  for (auto it = std::sregex_iterator(page.begin(), page.end(), image);
       it != std::sregex_iterator();
       ++it) {
    EXPECT_TRUE(fs::is_regular_file(dir / (*it)[1].str())) << (*it)[1].str();
    ++images;
  }
  EXPECT_EQ(images, 2u);
}

}  // namespace
}  // namespace woc
