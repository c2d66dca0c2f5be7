#include "woc/toolkit/training/html_report.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <map>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/dataset/image_dataset.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/html_page.h"
#include "woc/toolkit/support/image_check.h"
#include "woc/toolkit/training/report.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

std::string Fixed(double value, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << value;
  return out.str();
}

std::string Cell(const Json& json, const std::string& pointer, bool percent) {
  return JsonFigureCell(json, pointer, percent ? FigureUnit::kPercent : FigureUnit::kCount);
}

// An interval as two cells, or one "n/a" cell spanning both.
std::string IntervalCells(const Json& json, const std::string& pointer) {
  if (json.at(Json::json_pointer(pointer)).is_null()) return "<td colspan=\"2\">n/a</td>";
  return Cell(json, pointer + "/0", true) + Cell(json, pointer + "/1", true);
}

// Per class: support, correct, Acc with its interval, the paper's Acc and the difference.
std::string AccuracyTable(const Json& json, const std::map<std::string, double>& paper) {
  const bool with_paper = !paper.empty();
  std::string html =
      "<table class=\"figures\"><tr><th>class</th><th>support</th><th>correct</th>"
      "<th>woc Acc %</th><th colspan=\"2\">interval %</th>" +
      std::string(with_paper ? "<th>paper Acc %</th><th>woc &minus; paper</th>" : "") +
      "<th>precision %</th><th>F1 %</th></tr>\n";
  const Json& classes = json["result"]["per_class"];
  for (size_t i = 0; i < classes.size(); ++i) {
    const std::string at = "/result/per_class/" + std::to_string(i);
    const std::string name = classes[i]["class"].get<std::string>();
    html += "<tr><th>" + HtmlEscape(name) + "</th>" + Cell(json, at + "/support", false) +
            Cell(json, at + "/correct", false) + Cell(json, at + "/accuracy", true) +
            IntervalCells(json, at + "/accuracy_interval");
    if (with_paper) {
      const auto it = paper.find(name);
      html += it == paper.end()
                  ? std::string("<td>&ndash;</td><td>&ndash;</td>")
                  : "<td class=\"paper\">" + Fixed(it->second, 1) + "</td><td>" +
                        Fixed(classes[i]["accuracy"].get<double>() * 100 - it->second, 1) + "</td>";
    }
    html += Cell(json, at + "/precision", true) + Cell(json, at + "/f1", true) + "</tr>\n";
  }
  html += "<tr class=\"total\"><th>overall</th>" + Cell(json, "/result/rows", false) + "<td></td>" +
          Cell(json, "/result/accuracy", true) + IntervalCells(json, "/result/accuracy_interval") +
          "</tr>\n";
  html += "<tr class=\"total\"><th>balanced</th><td></td><td></td>" +
          Cell(json, "/result/balanced_accuracy", true) +
          IntervalCells(json, "/result/balanced_accuracy_interval") + "</tr>\n";
  return html + "</table>\n";
}

// One accuracy of this run beside the baseline's: both cells name their JSON pointers, the
// baseline's as data-baseline-key; the difference in percentage points.
std::string BaselineRow(const std::string& label,
                        const Json& json,
                        const std::string& pointer,
                        const Json& baseline,
                        const std::string& baseline_pointer) {
  std::string row = "<tr><th>" + HtmlEscape(label) + "</th>" + Cell(json, pointer, true);
  if (baseline_pointer.empty()) return row + "<td>&ndash;</td><td>&ndash;</td></tr>\n";
  const double difference = json.at(Json::json_pointer(pointer)).get<double>() -
                            baseline.at(Json::json_pointer(baseline_pointer)).get<double>();
  return row +
         JsonFigureCell(baseline, baseline_pointer, FigureUnit::kPercent, "data-baseline-key") +
         "<td>" + (difference > 0 ? "+" : "") + Fixed(difference * 100, 1) + "</td></tr>\n";
}

// This run's accuracies beside a baseline run's, classes matched by name.
std::string BaselineTable(const Json& json, const HtmlReportSection& section) {
  const Json& baseline = section.baseline;
  std::string html = "<h3>Against the baseline</h3>\n<p>Baseline: <a href=\"" +
                     UrlPath(section.baseline_json) + "\">" + HtmlEscape(section.baseline_json) +
                     "</a></p>\n<table class=\"baseline\"><tr><th>class</th><th>this run Acc "
                     "%</th><th>baseline Acc %</th><th>difference, points</th></tr>\n";
  const Json& classes = json["result"]["per_class"];
  const Json& theirs = baseline["result"]["per_class"];
  for (size_t i = 0; i < classes.size(); ++i) {
    std::string their_pointer;
    for (size_t j = 0; j < theirs.size(); ++j) {
      if (theirs[j]["class"] == classes[i]["class"]) {
        their_pointer = "/result/per_class/" + std::to_string(j) + "/accuracy";
      }
    }
    html += BaselineRow(classes[i]["class"].get<std::string>(),
                        json,
                        "/result/per_class/" + std::to_string(i) + "/accuracy",
                        baseline,
                        their_pointer);
  }
  html += BaselineRow("overall", json, "/result/accuracy", baseline, "/result/accuracy");
  html += BaselineRow(
      "balanced", json, "/result/balanced_accuracy", baseline, "/result/balanced_accuracy");
  return html + "</table>\n";
}

// Rows the truth, columns the prediction; each cell shaded by its share of the row.
std::string ConfusionTable(const Json& json) {
  const Json& result = json["result"];
  const Json& columns = result["confusion_columns"];
  std::string html = "<table class=\"confusion\"><tr><th>truth \\ prediction</th>";
  for (const Json& name : columns) html += "<th>" + HtmlEscape(name.get<std::string>()) + "</th>";
  html += "</tr>\n";
  for (size_t t = 0; t < result["confusion"].size(); ++t) {
    const Json& row = result["confusion"][t];
    int64_t total = 0;
    for (const Json& count : row) total += count.get<int64_t>();
    html += "<tr><th>" + HtmlEscape(result["confusion_rows"][t].get<std::string>()) + "</th>";
    for (size_t c = 0; c < row.size(); ++c) {
      const double share = total > 0 ? static_cast<double>(row[c].get<int64_t>()) / total : 0;
      std::string cell =
          Cell(json, "/result/confusion/" + std::to_string(t) + "/" + std::to_string(c), false);
      cell.insert(3,
                  " style=\"background:rgba(10,50,140," + Fixed(share * 0.85, 2) + ")" +
                      (share > 0.5 ? ";color:#fff" : "") + "\"");
      html += cell;
    }
    html += "</tr>\n";
  }
  return html + "</table>\n";
}

// The dataset's images by id, or the reason they cannot be had.
std::map<std::string, fs::path> ImagesById(const fs::path& root, std::string* why_not) {
  std::map<std::string, fs::path> images;
  try {
    for (const DatasetImage& image : ReadImageDataset(root).images) images[image.id] = image.path;
  } catch (const Error& error) {
    *why_not = error.what();
  }
  return images;
}

// A crop's thumbnail as JPEG bytes, or "" when its image cannot be read or decoded.
std::string CropThumbnail(const fs::path& path, int longest_px) {
  ImageLimits limits;
  limits.min_width_px = 1;
  limits.min_height_px = 1;
  try {
    const DecodedImage image = DecodeImageChecked(ReadFile(path, kMaxImageFileBytes), limits);
    if (!image.ok()) return "";
    return EncodeJpeg(ShrinkToFit(image.image, longest_px), 80, path);
  } catch (const Error&) {
    return "";
  }
}

// The rows of true class `label` that are wrong (most confident first) and a few right ones.
std::pair<std::vector<const RowPrediction*>, std::vector<const RowPrediction*>> PickRows(
    const ModelEvaluation& evaluation, int label, const HtmlReportOptions& options) {
  std::vector<const RowPrediction*> wrong, right;
  for (const RowPrediction& row : evaluation.rows) {
    if (row.truth != label) continue;
    (row.predicted == label ? right : wrong).push_back(&row);
  }
  const auto score = [](const RowPrediction* row) {
    return row->predicted >= 0 && row->predicted < static_cast<int>(row->scores.size())
               ? row->scores[row->predicted]
               : -INFINITY;
  };
  std::stable_sort(wrong.begin(), wrong.end(), [&](const auto* a, const auto* b) {
    return score(a) > score(b);
  });
  wrong.resize(std::min<size_t>(wrong.size(), options.wrong_per_class));
  right.resize(std::min<size_t>(right.size(), options.right_per_class));
  return {wrong, right};
}

// Writes the page's thumbnails of one section and returns its crop strips.
class StripWriter {
 public:
  StripWriter(const HtmlReportOptions& options, const ClaimFile& claim, HtmlReportSummary* summary)
      : options_(options), claim_(claim), summary_(summary) {}

  std::string Strips(const HtmlReportSection& section, size_t section_index) {
    if (section.images_root.empty()) {
      return "<p class=\"note\">Crops not shown: no dataset folder was given for these rows.</p>\n";
    }
    std::string why_not;
    images_ = ImagesById(section.images_root, &why_not);
    if (!why_not.empty()) {
      return "<p class=\"note\">Crops not shown: " + HtmlEscape(why_not) + "</p>\n";
    }
    folder_ = std::string(HtmlReportFiles::kThumbs) + "/" + std::to_string(section_index);
    const ModelEvaluation& evaluation = *section.evaluation;
    std::string html;
    for (size_t label = 0; label < evaluation.result.class_names.size(); ++label) {
      const auto [wrong, right] = PickRows(evaluation, static_cast<int>(label), options_);
      const ClassMetrics& metrics = evaluation.result.classes[label];
      html += "<h4>" + HtmlEscape(metrics.class_name) + ": " +
              std::to_string(metrics.support - metrics.correct) + " wrong of " +
              std::to_string(metrics.support) + "</h4>\n<div class=\"strip\">";
      for (const RowPrediction* row : wrong) html += Crop(evaluation, *row, false);
      if (!right.empty()) html += "<span class=\"gap\"></span>";
      for (const RowPrediction* row : right) html += Crop(evaluation, *row, true);
      html += "</div>\n";
    }
    return html;
  }

 private:
  std::string Crop(const ModelEvaluation& evaluation, const RowPrediction& row, bool right) {
    const std::vector<std::string>& names = evaluation.result.class_names;
    const std::string predicted = row.predicted < 0 ? "unknown" : names[row.predicted];
    const std::string score = row.predicted < 0 ? "" : " " + Fixed(row.scores[row.predicted], 2);
    std::string picture = "<span class=\"missing\">image not at hand</span>";
    const auto image = images_.find(row.id);
    if (image != images_.end()) {
      const std::string jpeg = CropThumbnail(image->second, options_.thumbnail_px);
      if (!jpeg.empty()) {
        const std::string relative = folder_ + "/" + std::to_string(next_++) + ".jpg";
        WriteFileAtomically(claim_(relative), jpeg);
        ++summary_->thumbnails;
        summary_->bytes += jpeg.size();
        picture = "<img src=\"" + UrlPath(relative) + "\" alt=\"" + HtmlEscape(row.id) + "\">";
      }
    }
    return "<figure class=\"" + std::string(right ? "right" : "wrong") + "\" title=\"" +
           HtmlEscape(row.id) + "\">" + picture + "<figcaption>" + HtmlEscape(predicted) + score +
           "</figcaption></figure>";
  }

  const HtmlReportOptions& options_;
  const ClaimFile& claim_;
  HtmlReportSummary* summary_;
  std::map<std::string, fs::path> images_;
  std::string folder_;
  size_t next_ = 0;
};

std::string SectionHtml(const HtmlReportSection& section, size_t index, StripWriter& strips) {
  const Json json = EvaluationReportJson(*section.evaluation);
  std::string html = "<section data-json=\"" + HtmlEscape(section.json_relative) + "\"" +
                     (section.baseline.is_null()
                          ? std::string()
                          : " data-baseline-json=\"" + HtmlEscape(section.baseline_json) + "\"") +
                     "><h2>" + HtmlEscape(section.title) + "</h2>\n<ul class=\"provenance\">";
  for (const std::string& line : ProvenanceLines(section.evaluation->provenance)) {
    html += "<li>" + HtmlEscape(line) + "</li>";
  }
  html += "</ul>\n<p>Figures from <a href=\"" + UrlPath(section.json_relative) + "\">" +
          HtmlEscape(section.json_relative) + "</a>.</p>\n" +
          AccuracyTable(json, section.paper_percent) +
          (section.baseline.is_null() ? std::string() : BaselineTable(json, section)) +
          "<h3>Confusion matrix</h3>\n" + ConfusionTable(json);
  if (!section.heatmap_relative.empty()) {
    html += "<details><summary>as a picture</summary><img class=\"heatmap\" src=\"" +
            UrlPath(section.heatmap_relative) + "\" alt=\"confusion matrix\"></details>\n";
  }
  return html +
         "<h3>Crops</h3>\n<p class=\"note\">Red: wrong, the most confident first; green: right. "
         "Under each: the predicted class and its score (a probability when the model has them, "
         "else one-vs-one votes).</p>\n" +
         strips.Strips(section, index) + "</section>\n";
}

constexpr char kStyle[] =
    "body{font-family:sans-serif;margin:1em 2em;background:#fafafa;color:#222}"
    "table{border-collapse:collapse;margin:.5em 0;background:#fff}"
    "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f0f0f0}"
    "td.paper{color:#666;font-style:italic}tr.total th,tr.total td{font-weight:bold}"
    "table.confusion td{min-width:3em;text-align:center}"
    ".provenance{font-size:12px;color:#555}.note{color:#a60}"
    ".strip{display:flex;flex-wrap:wrap;gap:6px;align-items:flex-end;margin-bottom:.5em}"
    ".strip figure{margin:0;padding:3px;background:#fff;font-size:11px;text-align:center}"
    ".strip figure.wrong{border:2px solid #d33}.strip figure.right{border:2px solid #3a3}"
    ".strip img{display:block;margin:auto}.gap{width:2em}"
    "img.heatmap{max-width:100%}section{border-top:2px solid #ddd;margin-top:1.5em}";

// Throws InputError naming the file and the key when `json` is not an evaluation report.
void CheckEvaluationJson(const Json& json, const std::string& file) {
  const auto require = [&](bool ok, const std::string& what) {
    if (!ok) throw InputError("not a woc evaluation report: expected " + what, {file});
  };
  require(json.is_object() && json.contains("result") && json["result"].is_object(),
          "an object with \"result\"");
  const Json& result = json["result"];
  for (const char* key : {"accuracy", "balanced_accuracy"}) {
    require(result.contains(key) && result[key].is_number(), std::string("a number result.") + key);
  }
  require(result.contains("per_class") && result["per_class"].is_array(),
          "an array result.per_class");
  for (size_t i = 0; i < result["per_class"].size(); ++i) {
    const Json& entry = result["per_class"][i];
    require(entry.is_object() && entry.contains("class") && entry["class"].is_string() &&
                entry.contains("accuracy") && entry["accuracy"].is_number(),
            "result.per_class[" + std::to_string(i) +
                "] with a string class and a number "
                "accuracy");
  }
}

}  // namespace

nlohmann::json ReadEvaluationReportJson(const std::filesystem::path& file) {
  const Json json = ReadJsonFile(file);
  CheckEvaluationJson(json, file.string());
  return json;
}

void HtmlReportOptions::Check() const {
  if (thumbnail_px < 16 || thumbnail_px > 512) {
    throw UsageError(
        ExpectedFound("a report thumbnail of 16..512 pixels", std::to_string(thumbnail_px)));
  }
  for (const int count : {wrong_per_class, right_per_class}) {
    if (count < 0 || count > 1000) {
      throw UsageError(ExpectedFound("0..1000 crops per class", std::to_string(count)));
    }
  }
}

HtmlReportSummary WriteHtmlReport(const HtmlReport& report,
                                  const fs::path& folder,
                                  const ClaimFile& claim,
                                  const HtmlReportOptions& options) {
  options.Check();
  for (const HtmlReportSection& section : report.sections) {
    if (section.evaluation == nullptr) {
      throw UsageError("report section '" + section.title + "' has no evaluation");
    }
  }
  const internal::Stopwatch elapsed;
  HtmlReportSummary summary;
  StripWriter strips(options, claim, &summary);
  std::string body = "<h1>" + HtmlEscape(report.title) + "</h1>\n<ul class=\"provenance\">";
  for (const std::string& line : report.provenance) body += "<li>" + HtmlEscape(line) + "</li>";
  body += "</ul>\n";
  if (!report.links.empty()) {
    body += "<p>Beside this page:";
    for (const std::string& link : report.links) {
      body += " <a href=\"" + UrlPath(link) + "\">" + HtmlEscape(link) + "</a>";
    }
    body += "</p>\n";
  }
  for (size_t i = 0; i < report.sections.size(); ++i) {
    body += SectionHtml(report.sections[i], i, strips);
  }
  const std::string page = HtmlPage(report.title, kStyle, body);
  summary.page = folder / HtmlReportFiles::kPage;
  WriteFileAtomically(claim(HtmlReportFiles::kPage), page);
  summary.bytes += page.size();
  summary.seconds = elapsed.Seconds();
  return summary;
}

}  // namespace woc
