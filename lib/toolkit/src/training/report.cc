#include "woc/toolkit/training/report.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

std::string Fixed(double value, int digits = 3) {
  if (std::isnan(value)) return "";
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << value;
  return out.str();
}

std::string Interval(const ConfidenceInterval& interval) {
  if (std::isnan(interval.low)) return "n/a";
  return "[" + Fixed(interval.low) + ", " + Fixed(interval.high) + "]";
}

std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\n\r") == std::string::npos) return text;
  std::string quoted = "\"";
  for (const char c : text) {
    if (c == '"') quoted += '"';
    quoted += c;
  }
  return quoted + "\"";
}

std::string CsvHeader(const EvaluationProvenance& provenance) {
  std::string header;
  for (const std::string& line : ProvenanceLines(provenance)) header += "# " + line + "\n";
  return header;
}

}  // namespace

std::vector<std::string> ProvenanceLines(const EvaluationProvenance& p) {
  return {"data: " + Utf8ForJson(p.data_path) + " (sha256 " + p.data_sha256 + "), split '" +
              Utf8ForJson(p.split) + "'",
          "model: " + Utf8ForJson(p.model_path) + " (weights sha256 " + p.model_sha256 + ")",
          "model written by woc " + p.model_commit + ", features " + p.feature,
          "evaluated by woc " + p.woc_version + " (" + p.woc_commit + ")"};
}

std::string FormatEvaluationMarkdown(const ModelEvaluation& evaluation) {
  const EvaluationResult& r = evaluation.result;
  const EvaluationProvenance& p = evaluation.provenance;
  const int k = static_cast<int>(r.class_names.size());
  const std::string level = Fixed(r.options.confidence * 100, 0) + " %";
  std::ostringstream out;
  out << "# Evaluation on split '" << Utf8ForJson(p.split) << "'\n\n";
  out << "- data: `" << Utf8ForJson(p.data_path) << "` (SHA-256 `" << p.data_sha256 << "`)\n";
  out << "- model: `" << Utf8ForJson(p.model_path) << "` (weights SHA-256 `" << p.model_sha256
      << "`, written by woc `" << p.model_commit << "`)\n";
  out << "- features: " << p.feature << "\n";
  out << "- evaluated by woc " << p.woc_version << " (`" << p.woc_commit << "`)\n\n";

  out << "## Confusion matrix\n\nRows are the truth, columns the prediction; Acc = correct / row "
         "total (the paper's Acc column), with its "
      << level << " bootstrap interval (" << r.options.bootstrap_resamples << " resamples, seed "
      << r.options.seed << ").\n\n";
  out << "| truth \\ prediction |";
  for (const std::string& name : r.class_names) out << " " << name << " |";
  if (r.unknown > 0) out << " unknown |";
  out << " Acc | " << level << " interval |\n|---|";
  for (int c = 0; c < k + (r.unknown > 0 ? 1 : 0); ++c) out << "---:|";
  out << "---:|---|\n";
  for (int t = 0; t < k; ++t) {
    out << "| " << r.class_names[t] << " |";
    for (int c = 0; c < k; ++c) out << " " << r.confusion[t][c] << " |";
    if (r.unknown > 0) out << " " << r.confusion[t][k] << " |";
    out << " " << Fixed(r.classes[t].accuracy) << " | " << Interval(r.classes[t].accuracy_interval)
        << " |\n";
  }
  out << "\n**Overall accuracy " << Fixed(r.accuracy) << "** " << Interval(r.accuracy_interval)
      << ", balanced accuracy " << Fixed(r.balanced_accuracy) << " "
      << Interval(r.balanced_accuracy_interval) << ", " << r.rows << " rows";
  if (r.unknown > 0) out << " (" << r.unknown << " unknown)";
  out << ".\n\n## Per class\n\n| class | support | predicted | Acc | precision | recall | F1 |\n"
         "|---|---:|---:|---:|---:|---:|---:|\n";
  for (const ClassMetrics& m : r.classes) {
    out << "| " << m.class_name << " | " << m.support << " | " << m.predicted << " | "
        << Fixed(m.accuracy) << " | " << Fixed(m.precision) << " | " << Fixed(m.recall) << " | "
        << Fixed(m.f1) << " |\n";
  }
  return out.str();
}

std::string FormatConfusionCsv(const ModelEvaluation& evaluation) {
  const EvaluationResult& r = evaluation.result;
  const int k = static_cast<int>(r.class_names.size());
  std::string csv = CsvHeader(evaluation.provenance) + "truth";
  for (const std::string& name : r.class_names) csv += "," + CsvField(name);
  csv += ",unknown,total\n";
  for (int t = 0; t < k; ++t) {
    csv += CsvField(r.class_names[t]);
    for (int c = 0; c <= k; ++c) csv += "," + std::to_string(r.confusion[t][c]);
    csv += "," + std::to_string(r.classes[t].support) + "\n";
  }
  return csv;
}

std::string FormatMetricsCsv(const ModelEvaluation& evaluation) {
  const EvaluationResult& r = evaluation.result;
  std::string csv = CsvHeader(evaluation.provenance) +
                    "class,support,predicted,correct,accuracy,accuracy_low,accuracy_high,"
                    "precision,recall,f1\n";
  for (const ClassMetrics& m : r.classes) {
    csv += CsvField(m.class_name) + "," + std::to_string(m.support) + "," +
           std::to_string(m.predicted) + "," + std::to_string(m.correct) + "," +
           Fixed(m.accuracy, 6) + "," + Fixed(m.accuracy_interval.low, 6) + "," +
           Fixed(m.accuracy_interval.high, 6) + "," + Fixed(m.precision, 6) + "," +
           Fixed(m.recall, 6) + "," + Fixed(m.f1, 6) + "\n";
  }
  int64_t correct = 0;
  for (const ClassMetrics& m : r.classes) correct += m.correct;
  csv += "overall," + std::to_string(r.rows) + "," + std::to_string(r.rows - r.unknown) + "," +
         std::to_string(correct) + "," + Fixed(r.accuracy, 6) + "," +
         Fixed(r.accuracy_interval.low, 6) + "," + Fixed(r.accuracy_interval.high, 6) + ",,,\n";
  csv += "balanced," + std::to_string(r.rows) + ",,," + Fixed(r.balanced_accuracy, 6) + "," +
         Fixed(r.balanced_accuracy_interval.low, 6) + "," +
         Fixed(r.balanced_accuracy_interval.high, 6) + ",,,\n";
  return csv;
}

std::string FormatPredictionsCsv(const ModelEvaluation& evaluation) {
  const EvaluationResult& r = evaluation.result;
  std::string csv = CsvHeader(evaluation.provenance) + "id,truth,predicted";
  for (const std::string& name : r.class_names) csv += ",score_" + CsvField(name);
  csv += "\n";
  for (const RowPrediction& row : evaluation.rows) {
    csv += CsvField(Utf8ForJson(row.id)) + "," + CsvField(r.class_names[row.truth]) + "," +
           (row.predicted < 0 ? std::string("unknown") : CsvField(r.class_names[row.predicted]));
    for (const double score : row.scores) {
      std::ostringstream value;
      value << std::setprecision(6) << score;
      csv += "," + value.str();
    }
    csv += "\n";
  }
  return csv;
}

nlohmann::json EvaluationReportJson(const ModelEvaluation& evaluation) {
  const EvaluationProvenance& p = evaluation.provenance;
  return {{"provenance",
           {{"data_path", Utf8ForJson(p.data_path)},
            {"data_sha256", p.data_sha256},
            {"split", Utf8ForJson(p.split)},
            {"model_path", Utf8ForJson(p.model_path)},
            {"model_sha256", p.model_sha256},
            {"model_commit", p.model_commit},
            {"feature", p.feature},
            {"woc_version", p.woc_version},
            {"woc_commit", p.woc_commit}}},
          {"result", evaluation.result.ToJson()}};
}

cv::Mat DrawConfusionHeatmap(const EvaluationResult& r, const std::vector<std::string>& caption) {
  const int k = static_cast<int>(r.class_names.size());
  const int columns = k + (r.unknown > 0 ? 1 : 0);
  const int cell = 110;
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  int label_width = 0;
  for (const std::string& name : r.class_names) {
    int baseline = 0;
    label_width = std::max(label_width, cv::getTextSize(name, font, 0.6, 1, &baseline).width);
  }
  const int left = label_width + 60;
  const int top = 110;
  const int caption_scale_height = 22;
  int width = left + columns * cell + 30;
  for (const std::string& line : caption) {
    int baseline = 0;
    width = std::max(width, cv::getTextSize(line, font, 0.45, 1, &baseline).width + 30);
  }
  const int height = top + k * cell + 40 + static_cast<int>(caption.size()) * caption_scale_height + 20;
  cv::Mat image(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const cv::Scalar black(0, 0, 0);

  const std::string title = "Confusion matrix, split '" + r.options.split + "': " +
                            std::to_string(r.rows) + " rows, accuracy " + Fixed(r.accuracy) +
                            ", balanced " + Fixed(r.balanced_accuracy);
  cv::putText(image, title, {15, 30}, font, 0.6, black, 1, cv::LINE_AA);
  cv::putText(image, "prediction", {left + columns * cell / 2 - 45, 60}, font, 0.55, black, 1,
              cv::LINE_AA);
  cv::putText(image, "truth", {10, top - 12}, font, 0.55, black, 1, cv::LINE_AA);
  for (int c = 0; c < columns; ++c) {
    const std::string name = c < k ? r.class_names[c] : "unknown";
    int baseline = 0;
    const cv::Size size = cv::getTextSize(name, font, 0.5, 1, &baseline);
    cv::putText(image, name, {left + c * cell + (cell - size.width) / 2, top - 12}, font, 0.5,
                black, 1, cv::LINE_AA);
  }
  for (int t = 0; t < k; ++t) {
    cv::putText(image, r.class_names[t], {left - label_width - 10, top + t * cell + cell / 2 + 5},
                font, 0.6, black, 1, cv::LINE_AA);
    const int64_t total = r.classes[t].support;
    for (int c = 0; c < columns; ++c) {
      const int64_t count = r.confusion[t][c < k ? c : k];
      const double share = total > 0 ? static_cast<double>(count) / total : 0.0;
      // White to dark blue (BGR 140, 50, 10).
      const cv::Scalar colour(255 - share * 115, 255 - share * 205, 255 - share * 245);
      const cv::Rect box(left + c * cell, top + t * cell, cell, cell);
      cv::rectangle(image, box, colour, cv::FILLED);
      cv::rectangle(image, box, cv::Scalar(180, 180, 180), 1);
      const cv::Scalar ink = share > 0.5 ? cv::Scalar(255, 255, 255) : black;
      const std::string count_text = std::to_string(count);
      const std::string share_text = Fixed(share * 100, 1) + " %";
      int baseline = 0;
      const cv::Size count_size = cv::getTextSize(count_text, font, 0.8, 2, &baseline);
      const cv::Size share_size = cv::getTextSize(share_text, font, 0.45, 1, &baseline);
      cv::putText(image, count_text,
                  {box.x + (cell - count_size.width) / 2, box.y + cell / 2}, font, 0.8, ink, 2,
                  cv::LINE_AA);
      cv::putText(image, share_text,
                  {box.x + (cell - share_size.width) / 2, box.y + cell / 2 + 25}, font, 0.45, ink,
                  1, cv::LINE_AA);
    }
  }
  int y = top + k * cell + 35;
  for (const std::string& line : caption) {
    cv::putText(image, line, {15, y}, font, 0.45, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
    y += caption_scale_height;
  }
  return image;
}

std::vector<std::filesystem::path> WriteEvaluationReport(const ModelEvaluation& evaluation,
                                                         const std::filesystem::path& folder) {
  // Every file is rendered before the first is written, so a failure leaves no partial report.
  const cv::Mat heatmap =
      DrawConfusionHeatmap(evaluation.result, ProvenanceLines(evaluation.provenance));
  std::vector<uchar> png;
  if (!cv::imencode(".png", heatmap, png)) {
    throw IoError("cannot encode the heat-map as PNG",
                  {(folder / EvaluationReportFiles::kHeatmapPng).string()});
  }
  const std::vector<std::pair<const char*, std::string>> files = {
      {EvaluationReportFiles::kMarkdown, FormatEvaluationMarkdown(evaluation)},
      {EvaluationReportFiles::kJson, EvaluationReportJson(evaluation).dump(2) + "\n"},
      {EvaluationReportFiles::kConfusionCsv, FormatConfusionCsv(evaluation)},
      {EvaluationReportFiles::kMetricsCsv, FormatMetricsCsv(evaluation)},
      {EvaluationReportFiles::kPredictionsCsv, FormatPredictionsCsv(evaluation)},
      {EvaluationReportFiles::kHeatmapPng,
       std::string(reinterpret_cast<const char*>(png.data()), png.size())}};
  std::error_code error;
  std::filesystem::create_directories(folder, error);
  if (error) {
    throw IoError("cannot create the report folder: " + error.message(), {folder.string()});
  }
  std::vector<std::filesystem::path> written;
  for (const auto& [name, content] : files) {
    WriteFileAtomically(folder / name, content);
    written.push_back(folder / name);
  }
  return written;
}

}  // namespace woc
