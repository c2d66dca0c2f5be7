#include "woc/toolkit/detection/detection_html.h"

#include <fstream>
#include <gtest/gtest.h>
#include <regex>
#include <sstream>

#include "synthetic_images.h"
#include "test_support.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

DetectionSummary MakeSummary() {
  DetectionSummary summary;
  summary.recording = "rec<1>";
  summary.model = "bundles/aisle&3";
  summary.frames = 10;
  summary.obstacles = 7;
  summary.crops = 5;
  summary.p95_total_ms = 12.3456;
  summary.mean_timings.segmentation_ms = 4.25;
  summary.mean_timings.total_ms = 9.5;
  summary.evaluated = true;
  summary.evaluation.labels = 6;
  summary.evaluation.detections = 7;
  summary.evaluation.matched = 5;
  summary.evaluation.recall = 5.0 / 6;
  summary.evaluation.precision = 5.0 / 7;
  summary.evaluation.per_class["human"].labels = 4;
  return summary;
}

class DetectionHtmlTest : public ::testing::Test {
 protected:
  DetectionHtmlSummary Write(const std::vector<std::string>& annotated, size_t max_frames) {
    return WriteDetectionHtml(
        summary_,
        dir_.path(),
        annotated,
        [&](const std::string& relative) {
          claimed_.push_back(relative);
          fs::create_directories((dir_.path() / relative).parent_path());
          return dir_.path() / relative;
        },
        max_frames);
  }

  testing::TemporaryDirectory dir_;
  std::vector<std::string> claimed_;
  DetectionSummary summary_ = MakeSummary();
};

TEST_F(DetectionHtmlTest, EveryFigureIsTheSummaryJsonValueItNames) {
  Write({}, 60);
  const std::string page = ReadAll(dir_ / "report.html");
  const nlohmann::json json = summary_.ToJson();
  const std::regex cell("data-key=\"([^\"]+)\" data-unit=\"(percent|count|decimal)\">([^<]*)<");
  size_t cells = 0;
  for (auto it = std::sregex_iterator(page.begin(), page.end(), cell); it != std::sregex_iterator();
       ++it, ++cells) {
    const nlohmann::json& value = json.at(nlohmann::json::json_pointer((*it)[1].str()));
    std::ostringstream expected;
    if ((*it)[2] == "count") {
      expected << value.get<int64_t>();
    } else {
      const bool percent = (*it)[2] == "percent";
      expected << std::fixed << std::setprecision(percent ? 1 : 3)
               << value.get<double>() * (percent ? 100 : 1);
    }
    EXPECT_EQ((*it)[3].str(), expected.str()) << (*it)[1];
  }
  EXPECT_GE(cells, 6u + 7 + 6 + 5) << "run, stage times, labels, one class";
  EXPECT_NE(page.find("data-unit=\"percent\">83.3<"), std::string::npos) << "recall 5 / 6";
  EXPECT_NE(page.find("data-unit=\"decimal\">12.346<"), std::string::npos) << "p95";
  EXPECT_NE(page.find("rec&lt;1&gt;"), std::string::npos) << "the recording, escaped";
  EXPECT_NE(page.find("model: bundles/aisle&amp;3"), std::string::npos) << "the bundle";
  EXPECT_EQ(claimed_, std::vector<std::string>{"report.html"});
}

TEST_F(DetectionHtmlTest, ShowsEvenlySpacedFramesAndSkipsUnreadableOnes) {
  std::vector<std::string> annotated;
  for (int i = 0; i < 10; ++i) {
    annotated.push_back("annotated/" + std::to_string(i) + ".png");
    if (i != 3) {
      testing::WriteTextFile(dir_ / annotated.back(), testing::PatternPng(i + 1, 640, 480));
    }
  }
  const DetectionHtmlSummary written = Write(annotated, 4);
  EXPECT_EQ(written.thumbnails, 3u) << "frames 0, 3, 6, 9; 3 is missing";
  const std::string page = ReadAll(dir_ / "report.html");
  for (const char* frame : {"annotated/0.png", "annotated/6.png", "annotated/9.png"}) {
    EXPECT_NE(page.find(std::string("<a href=\"") + frame + "\">"), std::string::npos) << frame;
  }
  EXPECT_EQ(page.find("annotated/3.png"), std::string::npos);
  const cv::Mat thumb = cv::imread((dir_ / "report-thumbs/frames/6.jpg").string());
  ASSERT_FALSE(thumb.empty());
  EXPECT_EQ(thumb.cols, 240) << "a thumbnail, not the frame";
  EXPECT_GT(written.bytes, ReadAll(dir_ / "report.html").size());
}

TEST_F(DetectionHtmlTest, ARecordingWithoutLabelsSaysSo) {
  summary_.evaluated = false;
  Write({}, 60);
  EXPECT_NE(ReadAll(dir_ / "report.html").find("no labels"), std::string::npos);
}

}  // namespace
}  // namespace woc
