// Writing an evaluation as files a person or a script reads: Markdown, CSV, JSON and a PNG
// heat-map of the confusion matrix. Every file says which data (cache path and SHA-256), which
// model (folder and weights SHA-256) and which woc commit produced it: the CSV files in leading
// "# " comment lines, the picture in a caption. Paths, splits and row ids appear as
// Utf8ForJson (woc/runtime/base/json_input.h) gives them, so every text file is valid UTF-8.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "woc/toolkit/training/evaluation.h"

namespace woc {

// File names inside a report folder.
struct EvaluationReportFiles {
  static constexpr const char* kMarkdown = "evaluation.md";
  static constexpr const char* kJson = "evaluation.json";
  static constexpr const char* kConfusionCsv = "confusion_matrix.csv";
  static constexpr const char* kMetricsCsv = "metrics.csv";
  static constexpr const char* kPredictionsCsv = "predictions.csv";
  static constexpr const char* kHeatmapPng = "confusion_matrix.png";
};

// The report as Markdown: provenance, the confusion matrix with the paper's Acc column, the
// per-class metrics with their intervals, overall and balanced accuracy.
std::string FormatEvaluationMarkdown(const ModelEvaluation& evaluation);
// truth,<class>...,unknown,total rows; then the "# " provenance lines first.
std::string FormatConfusionCsv(const ModelEvaluation& evaluation);
// class,support,predicted,correct,accuracy,accuracy_low,accuracy_high,precision,recall,f1 and
// rows "overall" and "balanced".
std::string FormatMetricsCsv(const ModelEvaluation& evaluation);
// id,truth,predicted,score_<class>... per evaluated row.
std::string FormatPredictionsCsv(const ModelEvaluation& evaluation);
// {"provenance": ..., "result": EvaluationResult::ToJson()}.
nlohmann::json EvaluationReportJson(const ModelEvaluation& evaluation);
// The confusion matrix as an 8-bit BGR picture: cells shaded by the row share (white = 0, dark
// blue = all of the row), each with its count and row percentage; `caption` lines below.
cv::Mat DrawConfusionHeatmap(const EvaluationResult& result, const std::vector<std::string>& caption);

// The provenance as caption lines: "data: ...", "model: ...", "woc ...".
std::vector<std::string> ProvenanceLines(const EvaluationProvenance& provenance);

// Writes all six files into `folder` (created when missing), each atomically; returns their
// paths. All are rendered before the first is written. Throws IoError naming a file that cannot
// be written.
std::vector<std::filesystem::path> WriteEvaluationReport(const ModelEvaluation& evaluation,
                                                         const std::filesystem::path& folder);

}  // namespace woc
