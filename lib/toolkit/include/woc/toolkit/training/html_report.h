// report.html: one self-contained page per run (`woc eval`, `woc reproduce`) for a person to
// look at: for each evaluation its per-class accuracy beside the paper's figures, overall and
// balanced accuracy, the confusion matrix, and per class a strip of the crops it got wrong
// (predicted class and score, the most confident mistakes first) and a few it got right, with
// the data, model and commit each came from.
//
// Every figure on the page is read from EvaluationReportJson(evaluation) (report.h), the same
// object evaluation.json holds, so the page and the JSON cannot disagree. Each figure's cell
// names its place in that JSON: the section carries data-json (the JSON file, relative to the
// page) and the cell data-key (a JSON pointer, e.g. "/result/per_class/0/accuracy") and
// data-unit (JsonFigureCell, html_page.h). The browser test compares them. The crops are small JPEG
// thumbnails written beside the page, so it opens quickly; the page links only files beside it (no
// network, no external script or font).
//
//   FOLDER/report.html
//   FOLDER/report-thumbs/S/N.jpg   crop N of section S
#pragma once

#include <filesystem>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "woc/toolkit/training/evaluation.h"

namespace woc {

struct HtmlReportFiles {
  static constexpr const char* kPage = "report.html";
  static constexpr const char* kThumbs = "report-thumbs";  // Folder of the crop thumbnails.
};

struct HtmlReportOptions {
  int thumbnail_px = 96;     // Longer side of a crop thumbnail, pixels.
  int wrong_per_class = 12;  // Wrong crops shown per true class, most confident first.
  int right_per_class = 4;   // Right crops shown per true class.

  // Throws UsageError for a thumbnail outside 16..512 or a count outside 0..1000.
  void Check() const;
};

// One evaluation on the page.
struct HtmlReportSection {
  std::string title;                            // e.g. "Table 2: test split".
  const ModelEvaluation* evaluation = nullptr;  // Must outlive the WriteHtmlReport call.
  std::map<std::string, double> paper_percent;  // The paper's Acc per class, %; empty = none.
  std::string json_relative;                    // Its evaluation.json, relative to the page.
  std::string heatmap_relative;                 // Its confusion_matrix.png; "" = none.
  // The dataset whose images the rows' ids name (image_dataset.h: an index or folders); ""
  // = no crop strips (the page says so).
  std::filesystem::path images_root;
  // Another run's evaluation.json (ReadEvaluationReportJson) to set this one beside: per class,
  // overall and balanced accuracy of both and their difference (its cells carry
  // data-baseline-key, the section data-baseline-json); null = none.
  nlohmann::json baseline;
  std::string baseline_json;  // Where the baseline was read, relative to the page.
};

struct HtmlReport {
  std::string title;
  std::vector<std::string> provenance;  // Lines naming the run's data, model and commit.
  std::vector<HtmlReportSection> sections;
  std::vector<std::string> links;  // Files beside the page to link (e.g. "README.md").
};

struct HtmlReportSummary {
  std::filesystem::path page;
  size_t thumbnails = 0;
  uint64_t bytes = 0;  // The page and its thumbnails.
  double seconds = 0;  // Time spent writing them.
};

// Reads an evaluation.json (EvaluationReportJson, report.h) to compare with. Throws IoError when
// it cannot be read, InputError naming the file when it is not JSON or lacks result.accuracy,
// result.balanced_accuracy or a result.per_class array of objects with "class" and "accuracy".
nlohmann::json ReadEvaluationReportJson(const std::filesystem::path& file);

// Claims a file (relative to the folder, '/'-separated) before it is written and returns its
// full path: OutputFolder::Claim.
using ClaimFile = std::function<std::filesystem::path(const std::string& relative)>;

// Writes FOLDER/report.html and its thumbnails, each claimed through `claim` and written
// atomically. A crop whose image cannot be read is listed without its picture; a dataset that
// cannot be read leaves that section without strips and says why on the page. Throws
// UsageError for bad options or a section without an evaluation, IoError when a file cannot
// be written.
HtmlReportSummary WriteHtmlReport(const HtmlReport& report,
                                  const std::filesystem::path& folder,
                                  const ClaimFile& claim,
                                  const HtmlReportOptions& options = {});

}  // namespace woc
