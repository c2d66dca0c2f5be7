#include "woc/toolkit/training/run_comparison.h"

#include <map>

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/support/csv_reader.h"
#include "woc/toolkit/support/html_page.h"
#include "woc/toolkit/training/evaluation.h"
#include "woc/toolkit/training/html_report.h"
#include "woc/toolkit/training/report.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

// A string field of a JSON object, or "" when it is missing or not a string: reports of older
// woc versions lack some provenance fields, and the comparison should still be made.
std::string StringField(const Json& object, const char* key) {
  const auto it = object.find(key);
  return it != object.end() && it->is_string() ? it->get<std::string>() : "";
}

int64_t CountField(const Json& object, const char* key) {
  const auto it = object.find(key);
  return it != object.end() && it->is_number_integer() ? it->get<int64_t>() : 0;
}

// predictions.csv starts with '#' provenance lines; blanking them (rather than dropping them)
// keeps ParseCsv's line numbers those of the file.
std::string BlankCommentLines(std::string text) {
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    if (text[start] == '#') {
      text.erase(start, end - start);
      end = start;
    }
    start = end + 1;
  }
  return text;
}

std::vector<ImageOutcome> ReadOutcomes(const fs::path& csv_file) {
  const CsvTable table = ParseCsv(BlankCommentLines(ReadFile(csv_file)), csv_file.string());
  const int id = table.Column("id");
  const int truth = table.Column("truth");
  const int predicted = table.Column("predicted");
  if (id < 0 || truth < 0 || predicted < 0) {
    throw InputError(
        "expected the columns id, truth and predicted, found " + table.DescribeColumns(),
        {csv_file.string(), table.header_line});
  }
  std::vector<ImageOutcome> outcomes;
  for (const CsvRow& row : table.rows) {
    outcomes.push_back(
        {row.fields[id], row.fields[truth], row.fields[truth] == row.fields[predicted]});
  }
  return outcomes;
}

RunEvaluation ReadRunEvaluation(const fs::path& json_file, const std::string& split) {
  RunEvaluation evaluation;
  evaluation.json_file = json_file;
  evaluation.report = ReadEvaluationReportJson(json_file);
  Json& provenance = evaluation.report["provenance"];
  if (!provenance.is_object()) provenance = Json::object();
  evaluation.split = StringField(provenance, "split");
  if (evaluation.split.empty()) evaluation.split = split;
  const fs::path csv = json_file.parent_path() / EvaluationReportFiles::kPredictionsCsv;
  if (fs::is_regular_file(csv)) evaluation.outcomes = ReadOutcomes(csv);
  return evaluation;
}

// A reproduce folder keeps its main run's evaluations in <main.name>/{test,validation}/.
std::vector<RunEvaluation> ReproduceEvaluations(const fs::path& folder) {
  const fs::path record = folder / "reproduction.json";
  const Json reproduction = ReadJsonFile(record);
  const Json* name = nullptr;
  if (reproduction.is_object() && reproduction.contains("main") &&
      reproduction["main"].is_object() && reproduction["main"].contains("name")) {
    name = &reproduction["main"]["name"];
  }
  if (name == nullptr || !name->is_string()) {
    throw InputError("expected a string main.name (the folder of the main run's reports)",
                     {record.string()});
  }
  std::vector<RunEvaluation> evaluations;
  for (const char* split : {"test", "validation"}) {
    const fs::path file = folder / name->get<std::string>() / split / EvaluationReportFiles::kJson;
    if (fs::is_regular_file(file)) evaluations.push_back(ReadRunEvaluation(file, split));
  }
  return evaluations;
}

std::string Relation(double a, double b) {
  return b > a ? "B better" : b < a ? "A better" : "equal";
}

Json AccuracyPair(double a, double b) {
  return {{"a", a}, {"b", b}, {"difference", b - a}, {"better", Relation(a, b)}};
}

// McNemar over the images both evaluations have (by id), optionally only those of one class.
Json McNemarJson(const std::vector<ImageOutcome>& a,
                 const std::vector<ImageOutcome>& b,
                 const std::string& only_class) {
  std::map<std::string, bool> right_in_b;
  for (const ImageOutcome& image : b) right_in_b[image.id] = image.correct;
  int64_t rows = 0, only_a = 0, only_b = 0;
  for (const ImageOutcome& image : a) {
    if (!only_class.empty() && image.truth != only_class) continue;
    const auto other = right_in_b.find(image.id);
    if (other == right_in_b.end()) continue;
    ++rows;
    if (image.correct && !other->second) ++only_a;
    if (!image.correct && other->second) ++only_b;
  }
  return {{"rows", rows},
          {"only_a", only_a},
          {"only_b", only_b},
          {"p_value", McNemarExactPValue(only_a, only_b)}};
}

// Why McNemar cannot be computed for this pair, or "" when it can: it needs each image's
// outcome in both runs, and the same image ids in both (the images are paired by id).
std::string McNemarObstacle(const RunEvaluation& a, const RunEvaluation& b) {
  for (const RunEvaluation* run : {&a, &b}) {
    if (!run->outcomes) {
      return "McNemar's test needs the per-image predictions (" +
             std::string(EvaluationReportFiles::kPredictionsCsv) + " beside " +
             run->json_file.string() + "), which are not there";
    }
  }
  std::map<std::string, int> ids;
  for (const ImageOutcome& image : *a.outcomes) ids[image.id] |= 1;
  for (const ImageOutcome& image : *b.outcomes) ids[image.id] |= 2;
  for (const auto& [id, where] : ids) {
    if (where != 3) {
      return "the two runs did not evaluate the same image ids (" + id + " is in " +
             (where == 1 ? "A" : "B") + " only)";
    }
  }
  return "";
}

// A cache holds the training rows too, so two runs can share their test images while their
// data files differ; the page says so, since pairing then rests on the ids alone.
bool SameDataFile(const RunEvaluation& a, const RunEvaluation& b) {
  const std::string sha_a = StringField(a.report["provenance"], "data_sha256");
  return !sha_a.empty() && sha_a == StringField(b.report["provenance"], "data_sha256");
}

// The evaluation's provenance, every field a string (missing ones ""), and where it came from.
Json ProvenanceOf(const RunEvaluation& run) {
  Json provenance = Json::object();
  for (const char* key : {"data_path",
                          "data_sha256",
                          "split",
                          "model_path",
                          "model_sha256",
                          "model_commit",
                          "feature",
                          "woc_version",
                          "woc_commit"}) {
    provenance[key] = StringField(run.report["provenance"], key);
  }
  provenance["file"] = run.json_file.generic_string();
  // The confusion heat-map `woc eval` draws beside the JSON, for the page (absolute, so the page
  // can link it from wherever it is written).
  const fs::path heatmap = run.json_file.parent_path() / EvaluationReportFiles::kHeatmapPng;
  provenance["heatmap"] =
      fs::is_regular_file(heatmap) ? fs::absolute(heatmap).lexically_normal().generic_string() : "";
  return provenance;
}

// The class names in the order of result.per_class (which ReadEvaluationReportJson checked).
Json ClassNames(const Json& result) {
  Json names = Json::array();
  for (const Json& entry : result["per_class"]) names.push_back(entry["class"]);
  return names;
}

Json CompareSplit(const RunEvaluation& a, const RunEvaluation& b) {
  const Json& ra = a.report["result"];
  const Json& rb = b.report["result"];
  const Json classes_a = ClassNames(ra);
  const Json classes_b = ClassNames(rb);
  if (classes_a != classes_b) {
    throw InputError("the two runs have different classes in split '" + a.split +
                         "': " + DescribeJson(classes_a) + " in " + a.json_file.string() + ", " +
                         DescribeJson(classes_b) + " in " + b.json_file.string(),
                     {b.json_file.string()});
  }
  const std::string obstacle = McNemarObstacle(a, b);
  Json classes = Json::array();
  for (size_t c = 0; c < ra["per_class"].size(); ++c) {
    const Json& ca = ra["per_class"][c];
    const Json& cb = rb["per_class"][c];
    const std::string name = ca["class"].get<std::string>();
    Json entry = AccuracyPair(ca["accuracy"].get<double>(), cb["accuracy"].get<double>());
    entry["class"] = name;
    entry["support_a"] = CountField(ca, "support");
    entry["support_b"] = CountField(cb, "support");
    entry["mcnemar"] = obstacle.empty() ? McNemarJson(*a.outcomes, *b.outcomes, name) : Json();
    classes.push_back(entry);
  }
  Json overall = AccuracyPair(ra["accuracy"].get<double>(), rb["accuracy"].get<double>());
  overall["rows_a"] = CountField(ra, "rows");
  overall["rows_b"] = CountField(rb, "rows");
  overall["mcnemar"] = obstacle.empty() ? McNemarJson(*a.outcomes, *b.outcomes, "") : Json();
  return {
      {"split", a.split},
      {"a", ProvenanceOf(a)},
      {"b", ProvenanceOf(b)},
      {"classes", classes},
      {"overall", overall},
      {"balanced",
       AccuracyPair(ra["balanced_accuracy"].get<double>(), rb["balanced_accuracy"].get<double>())},
      {"same_data_file", SameDataFile(a, b)},
      {"mcnemar_note", obstacle}};
}

const RunEvaluation* FindSplit(const RunFolder& run, const std::string& split) {
  for (const RunEvaluation& evaluation : run.evaluations) {
    if (evaluation.split == split) return &evaluation;
  }
  return nullptr;
}

std::string Cell(const Json& comparison, const std::string& pointer, FigureUnit unit) {
  return JsonFigureCell(comparison, pointer, unit);
}

// One row of a split's table: A, B, B - A, and McNemar's b / c / p (n/a when not computed).
std::string FigureRow(const Json& comparison, const std::string& label, const std::string& at) {
  const Json::json_pointer pointer(at);
  std::string row = "<tr><th>" + HtmlEscape(label) + "</th>" +
                    Cell(comparison, at + "/a", FigureUnit::kPercent) +
                    Cell(comparison, at + "/b", FigureUnit::kPercent) +
                    Cell(comparison, at + "/difference", FigureUnit::kPercent);
  if (comparison[pointer].contains("mcnemar") && !comparison[pointer]["mcnemar"].is_null()) {
    for (const char* key : {"only_a", "only_b"}) {
      row += Cell(comparison, at + "/mcnemar/" + key, FigureUnit::kCount);
    }
    row += Cell(comparison, at + "/mcnemar/p_value", FigureUnit::kDecimal);
  } else {
    row += "<td>n/a</td><td>n/a</td><td>n/a</td>";
  }
  return row + "</tr>\n";
}

std::string ProvenanceHtml(const std::string& side, const Json& provenance) {
  return "<li><b>" + side + "</b>: " + HtmlEscape(StringField(provenance, "file")) + "; data " +
         HtmlEscape(StringField(provenance, "data_path")) + " (sha256 " +
         HtmlEscape(StringField(provenance, "data_sha256")) + "); model " +
         HtmlEscape(StringField(provenance, "model_path")) + " (weights sha256 " +
         HtmlEscape(StringField(provenance, "model_sha256")) + "); evaluated by woc " +
         HtmlEscape(StringField(provenance, "woc_version")) + " (" +
         HtmlEscape(StringField(provenance, "woc_commit")) + ")</li>\n";
}

// The two confusion heat-maps side by side, linked relative to the page's folder.
std::string HeatmapsHtml(const Json& split, const fs::path& page_folder) {
  std::string html = "<div class=\"heatmaps\">";
  for (const char* side : {"a", "b"}) {
    const std::string heatmap = StringField(split[side], "heatmap");
    if (heatmap.empty()) continue;
    const fs::path relative =
        fs::weakly_canonical(heatmap).lexically_relative(fs::weakly_canonical(page_folder));
    const std::string name = side[0] == 'a' ? "A" : "B";
    html += "<figure><img src=\"" + UrlPath(relative) + "\" alt=\"confusion matrix of " + name +
            "\"><figcaption>" + name + "</figcaption></figure>";
  }
  return html + "</div>\n";
}

std::string SplitHtml(const Json& comparison, size_t index, const fs::path& page_folder) {
  const Json& split = comparison["splits"][index];
  const std::string at = "/splits/" + std::to_string(index);
  std::string html = "<section><h2>Split '" + HtmlEscape(split["split"].get<std::string>()) +
                     "'</h2>\n<ul class=\"provenance\">\n" + ProvenanceHtml("A", split["a"]) +
                     ProvenanceHtml("B", split["b"]) + "</ul>\n";
  html +=
      "<table><thead><tr><th>class</th><th>A</th><th>B</th><th>B &minus; A (points)</th>"
      "<th>only A right (b)</th><th>only B right (c)</th><th>McNemar p</th></tr></thead>"
      "<tbody>\n";
  for (size_t c = 0; c < split["classes"].size(); ++c) {
    html += FigureRow(comparison,
                      split["classes"][c]["class"].get<std::string>(),
                      at + "/classes/" + std::to_string(c));
  }
  html += FigureRow(comparison, "overall", at + "/overall");
  html += FigureRow(comparison, "balanced", at + "/balanced");
  html += "</tbody></table>\n" + HeatmapsHtml(split, page_folder);
  const std::string note = split["mcnemar_note"].get<std::string>();
  if (!note.empty()) {
    html += "<p class=\"note\">No McNemar test: " + HtmlEscape(note) + ".</p>\n";
  } else {
    html +=
        "<p>McNemar's exact test (two-sided) on the images both runs classified, paired by "
        "image id";
    html += split["same_data_file"].get<bool>()
                ? " in the same data file.</p>\n"
                : ". The two data files differ (their SHA-256 above; a cache holds the training "
                  "rows too), so the pairing assumes an id names the same image in both.</p>\n";
  }
  return html + "</section>\n";
}

constexpr const char* kStyle =
    "body{font-family:sans-serif;margin:2em;max-width:70em}table{border-collapse:collapse}"
    "td,th{border:1px solid #ccc;padding:.3em .6em;text-align:right}th:first-child{text-align:"
    "left}.note{color:#a40}.provenance{font-size:.85em;color:#444}.heatmaps{display:flex;gap:1em}"
    ".heatmaps img{max-width:34em;height:auto}";

}  // namespace

RunFolder FindRunEvaluations(const fs::path& folder) {
  RunFolder run;
  run.folder = folder;
  // exists, not is_regular_file: a FIFO or a folder by that name goes to the reader, which
  // refuses it naming the file, rather than being taken for no evaluation at all.
  std::error_code error;
  if (fs::exists(folder / "reproduction.json", error)) {
    run.kind = "reproduce";
    run.evaluations = ReproduceEvaluations(folder);
  } else if (fs::exists(folder / EvaluationReportFiles::kJson, error)) {
    run.kind = "eval";
    run.evaluations.push_back(ReadRunEvaluation(folder / EvaluationReportFiles::kJson, "test"));
  } else {
    throw InputError(
        "holds no evaluation: expected a woc reproduce folder (reproduction.json) "
        "or a woc eval folder (evaluation.json)",
        {folder.string()});
  }
  if (run.evaluations.empty()) {
    throw InputError(
        "holds no evaluation: reproduction.json is there but no "
        "<main run>/test or /validation evaluation.json",
        {folder.string()});
  }
  return run;
}

Json CompareRuns(const RunFolder& a, const RunFolder& b) {
  Json splits = Json::array();
  Json only_a = Json::array();
  Json only_b = Json::array();
  for (const RunEvaluation& evaluation : a.evaluations) {
    const RunEvaluation* other = FindSplit(b, evaluation.split);
    if (other != nullptr) {
      splits.push_back(CompareSplit(evaluation, *other));
    } else {
      only_a.push_back(evaluation.split);
    }
  }
  for (const RunEvaluation& evaluation : b.evaluations) {
    if (FindSplit(a, evaluation.split) == nullptr) only_b.push_back(evaluation.split);
  }
  if (splits.empty()) {
    throw InputError("the two runs share no evaluated split (" + a.folder.string() + ": " +
                         DescribeJson(only_a) + ", " + b.folder.string() + ": " +
                         DescribeJson(only_b) + ")",
                     {b.folder.string()});
  }
  const BuildInfo& build = GetBuildInfo();
  return {{"a", {{"folder", a.folder.generic_string()}, {"kind", a.kind}}},
          {"b", {{"folder", b.folder.generic_string()}, {"kind", b.kind}}},
          {"splits", splits},
          {"only_in_a", only_a},
          {"only_in_b", only_b},
          {"woc_version", build.version},
          {"woc_commit", build.git_commit}};
}

std::string RunComparisonHtml(const Json& comparison, const fs::path& page_folder) {
  // data-json names the file the figures' data-key pointers refer to (html_page.h).
  std::string body =
      "<main data-json=\"comparison.json\">\n<h1>woc report: A beside B</h1>\n<p>A = " +
      HtmlEscape(comparison["a"]["folder"].get<std::string>()) + " (woc " +
      HtmlEscape(comparison["a"]["kind"].get<std::string>()) +
      "), B = " + HtmlEscape(comparison["b"]["folder"].get<std::string>()) + " (woc " +
      HtmlEscape(comparison["b"]["kind"].get<std::string>()) +
      "). Accuracies in %, differences in percentage points; every figure is "
      "read from <a href=\"comparison.json\">comparison.json</a>.</p>\n";
  for (size_t i = 0; i < comparison["splits"].size(); ++i)
    body += SplitHtml(comparison, i, page_folder);
  for (const char* side : {"only_in_a", "only_in_b"}) {
    for (const Json& split : comparison[side]) {
      body += "<p class=\"note\">Split '" + HtmlEscape(split.get<std::string>()) +
              "' was evaluated by " + (side[8] == 'a' ? "A" : "B") + " only.</p>\n";
    }
  }
  body += "<p class=\"provenance\">Compared by woc " +
          HtmlEscape(comparison["woc_version"].get<std::string>()) + " (" +
          HtmlEscape(comparison["woc_commit"].get<std::string>()) + ").</p>\n</main>\n";
  return HtmlPage("woc report", kStyle, body);
}

}  // namespace woc
