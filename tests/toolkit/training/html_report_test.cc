#include "woc/toolkit/training/html_report.h"

#include <fstream>
#include <gtest/gtest.h>
#include <regex>
#include <sstream>

#include "synthetic_images.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"
#include "woc/toolkit/training/report.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Three classes, 10 rows: forklift 3 of 4 right, pallet 2 of 3, human 3 of 3.
ModelEvaluation MakeEvaluation() {
  const std::vector<std::string> names = {"forklift", "pallet", "human"};
  const std::vector<int> truth = {0, 0, 0, 0, 1, 1, 1, 2, 2, 2};
  const std::vector<int> predicted = {0, 0, 0, 1, 1, 1, 2, 2, 2, 2};
  ModelEvaluation evaluation;
  EvaluationOptions options;
  options.bootstrap_resamples = 50;
  evaluation.result = EvaluatePredictions(names, truth, predicted, options);
  for (size_t i = 0; i < truth.size(); ++i) {
    RowPrediction row;
    row.id = names[truth[i]] + "/img" + std::to_string(i) + ".png";  // As in class folders.
    row.truth = truth[i];
    row.predicted = predicted[i];
    row.scores = {0.1, 0.2, 0.3};
    row.scores[predicted[i]] = 0.5 + 0.01 * static_cast<double>(i);
    evaluation.rows.push_back(row);
  }
  evaluation.provenance.data_path = "cache.h5";
  evaluation.provenance.model_path = "model";
  evaluation.provenance.woc_commit = "abc123";
  return evaluation;
}

// A class-folder dataset (ROOT/CLASS/imgN.png, ids as the rows') holding the rows' images.
void WriteImages(const fs::path& root, const ModelEvaluation& evaluation) {
  for (const RowPrediction& row : evaluation.rows) {
    testing::WriteTextFile(root / row.id,
                           testing::PatternPng(static_cast<uint32_t>(row.truth + 1), 300, 200));
  }
}

class HtmlReportTest : public ::testing::Test {
 protected:
  HtmlReportSummary Write(const HtmlReportSection& section, const HtmlReportOptions& options = {}) {
    HtmlReport report;
    report.title = "a <run>";
    report.provenance = {"data: here"};
    report.sections = {section};
    return WriteHtmlReport(
        report,
        dir_.path(),
        [&](const std::string& relative) {
          claimed_.push_back(relative);
          fs::create_directories((dir_.path() / relative).parent_path());
          return dir_.path() / relative;
        },
        options);
  }

  testing::TemporaryDirectory dir_;
  std::vector<std::string> claimed_;
  ModelEvaluation evaluation_ = MakeEvaluation();
};

TEST_F(HtmlReportTest, EveryFigureIsTheJsonValueItNames) {
  HtmlReportSection section;
  section.title = "Table 2";
  section.evaluation = &evaluation_;
  section.paper_percent = {{"forklift", 90.0}, {"pallet", 97.5}};
  section.json_relative = "evaluation.json";
  Write(section);
  const std::string page = ReadAll(dir_ / "report.html");
  const nlohmann::json json = EvaluationReportJson(evaluation_);
  const std::regex cell("data-key=\"([^\"]+)\" data-unit=\"(percent|count)\">([^<]*)<");
  size_t cells = 0;
  for (auto it = std::sregex_iterator(page.begin(), page.end(), cell); it != std::sregex_iterator();
       ++it, ++cells) {
    const nlohmann::json& value = json.at(nlohmann::json::json_pointer((*it)[1].str()));
    std::ostringstream expected;
    if ((*it)[2] == "percent") {
      expected << std::fixed << std::setprecision(1) << value.get<double>() * 100;
    } else {
      expected << value.get<int64_t>();
    }
    EXPECT_EQ((*it)[3].str(), expected.str()) << (*it)[1];
  }
  // 7 per class, 4 overall, 3 balanced, 3 x 4 in the confusion matrix.
  EXPECT_EQ(cells, 3u * 7 + 4 + 3 + 3 * 4);
  EXPECT_NE(page.find("data-key=\"/result/per_class/0/accuracy\" data-unit=\"percent\">75.0<"),
            std::string::npos);
  EXPECT_NE(page.find("<td class=\"paper\">90.0</td><td>-15.0</td>"), std::string::npos)
      << "the paper's figure and the difference beside woc's";
  EXPECT_NE(page.find("a &lt;run&gt;"), std::string::npos);
  EXPECT_NE(page.find("abc123"), std::string::npos) << "the commit the figures came from";
  EXPECT_NE(page.find("no dataset folder was given"), std::string::npos);
}

TEST_F(HtmlReportTest, StripsShowTheWrongCropsMostConfidentFirst) {
  WriteImages(dir_ / "data", evaluation_);
  HtmlReportSection section;
  section.title = "Table 2";
  section.evaluation = &evaluation_;
  section.json_relative = "evaluation.json";
  section.images_root = dir_ / "data";
  HtmlReportOptions options;
  options.right_per_class = 1;
  const HtmlReportSummary summary = Write(section, options);
  EXPECT_EQ(summary.thumbnails, 2u + 3u) << "two wrong crops, one right one per class";
  const std::string page = ReadAll(dir_ / "report.html");
  EXPECT_NE(page.find("forklift: 1 wrong of 4"), std::string::npos);
  EXPECT_NE(page.find("title=\"forklift/img3.png\"><img src=\"report-thumbs/0/0.jpg\" "
                      "alt=\"forklift/img3.png\">"
                      "<figcaption>pallet 0.53</figcaption>"),
            std::string::npos)
      << page;
  const cv::Mat thumb = cv::imread((dir_ / "report-thumbs/0/0.jpg").string());
  ASSERT_FALSE(thumb.empty());
  EXPECT_EQ(std::max(thumb.cols, thumb.rows), 96) << "a thumbnail, not the full image";
  EXPECT_EQ(claimed_.back(), "report.html") << "every file is claimed, the page last";
  EXPECT_EQ(claimed_.size(), summary.thumbnails + 1);
}

TEST_F(HtmlReportTest, AnUnreadableDatasetIsNamedOnThePage) {
  HtmlReportSection section;
  section.title = "Table 2";
  section.evaluation = &evaluation_;
  section.json_relative = "evaluation.json";
  section.images_root = dir_ / "missing";
  EXPECT_EQ(Write(section).thumbnails, 0u);
  const std::string page = ReadAll(dir_ / "report.html");
  EXPECT_NE(page.find("Crops not shown: "), std::string::npos);
  EXPECT_NE(page.find("missing"), std::string::npos);
}

TEST_F(HtmlReportTest, ABaselineStandsBesideThisRunWithTheDifference) {
  ModelEvaluation other = MakeEvaluation();
  other.result.classes[0].accuracy = 0.5;
  testing::WriteTextFile(dir_ / "old.json", EvaluationReportJson(other).dump());
  HtmlReportSection section;
  section.title = "Table 2";
  section.evaluation = &evaluation_;
  section.json_relative = "evaluation.json";
  section.baseline = ReadEvaluationReportJson(dir_ / "old.json");
  section.baseline_json = "old.json";
  Write(section);
  const std::string page = ReadAll(dir_ / "report.html");
  EXPECT_NE(page.find("data-baseline-json=\"old.json\""), std::string::npos);
  EXPECT_NE(
      page.find("<td data-key=\"/result/per_class/0/accuracy\" data-unit=\"percent\">75.0</td>"
                "<td data-baseline-key=\"/result/per_class/0/accuracy\" "
                "data-unit=\"percent\">50.0</td><td>+25.0</td>"),
      std::string::npos)
      << page;
}

TEST(ReadEvaluationReportJsonTest, RefusesWhatIsNotAnEvaluationNamingTheFile) {
  testing::TemporaryDirectory dir;
  testing::WriteTextFile(dir / "summary.json", R"({"result": {"accuracy": 1, "balanced_accuracy": 1,
      "per_class": [{"class": "human"}]}})");
  try {
    ReadEvaluationReportJson(dir / "summary.json");
    FAIL() << "a class without accuracy was accepted";
  } catch (const InputError& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find("summary.json"), std::string::npos) << message;
    EXPECT_NE(message.find("result.per_class[0] with a string class and a number accuracy"),
              std::string::npos)
        << message;
  }
  testing::WriteTextFile(dir / "list.json", "[1, 2]");
  EXPECT_THROW(ReadEvaluationReportJson(dir / "list.json"), InputError);
}

TEST_F(HtmlReportTest, BadOptionsAndAMissingEvaluationAreRefused) {
  HtmlReportOptions options;
  options.thumbnail_px = 4;
  try {
    options.Check();
    FAIL() << "a 4-pixel thumbnail was accepted";
  } catch (const UsageError& error) {
    EXPECT_NE(std::string(error.what()).find("16..512 pixels, found 4"), std::string::npos)
        << error.what();
  }
  options = {};
  options.wrong_per_class = -1;
  EXPECT_THROW(options.Check(), UsageError);
  HtmlReportSection empty;
  empty.title = "nothing";
  EXPECT_THROW(Write(empty), UsageError);
  EXPECT_TRUE(claimed_.empty()) << "refused before writing";
}

}  // namespace
}  // namespace woc
