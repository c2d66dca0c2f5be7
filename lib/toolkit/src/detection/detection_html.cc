#include "woc/toolkit/detection/detection_html.h"

#include <opencv2/imgcodecs.hpp>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/html_page.h"
#include "woc/toolkit/support/image_check.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

// A table of one row per (label, pointer, unit) figure.
std::string FigureTable(const Json& json,
                        const std::vector<std::tuple<std::string, std::string, FigureUnit>>& rows) {
  std::string html = "<table>";
  for (const auto& [label, pointer, unit] : rows) {
    html +=
        "<tr><th>" + HtmlEscape(label) + "</th>" + JsonFigureCell(json, pointer, unit) + "</tr>";
  }
  return html + "</table>\n";
}

std::string RunTables(const Json& json) {
  std::string html =
      "<div><h2>Run</h2>\n" +
      FigureTable(json,
                  {{"frames", "/frames", FigureUnit::kCount},
                   {"failed frames", "/failed_frames", FigureUnit::kCount},
                   {"obstacles", "/obstacles", FigureUnit::kCount},
                   {"with candidate classes", "/obstacles_with_candidates", FigureUnit::kCount},
                   {"crops", "/crops", FigureUnit::kCount},
                   {"p95 frame time, ms", "/p95_total_ms", FigureUnit::kDecimal}});
  std::vector<std::tuple<std::string, std::string, FigureUnit>> stages;
  for (const auto& [stage, value] : json["mean_timings_ms"].items()) {
    stages.emplace_back(stage, "/mean_timings_ms/" + stage, FigureUnit::kDecimal);
  }
  return html + "</div><div><h2>Mean time per frame and stage, ms</h2>\n" +
         FigureTable(json, stages) + "</div>";
}

// Recall and precision against the labels, overall and per class.
std::string EvaluationTable(const Json& json) {
  if (!json["evaluated"].get<bool>()) return "<p>The recording has no labels: no recall.</p>\n";
  std::string html = "<div><h2>Against the labels</h2>\n" +
                     FigureTable(json,
                                 {{"labels", "/evaluation/labels", FigureUnit::kCount},
                                  {"detections", "/evaluation/detections", FigureUnit::kCount},
                                  {"matched", "/evaluation/matched", FigureUnit::kCount},
                                  {"recall %", "/evaluation/recall", FigureUnit::kPercent},
                                  {"precision %", "/evaluation/precision", FigureUnit::kPercent},
                                  {"mean IoU", "/evaluation/mean_iou", FigureUnit::kDecimal}});
  html +=
      "<table><tr><th>class</th><th>labels</th><th>matched</th><th>recall %</th>"
      "<th>precision %</th><th>classified right %</th></tr>";
  for (const auto& [name, figures] : json["evaluation"]["per_class"].items()) {
    const std::string at = "/evaluation/per_class/" + name;
    html += "<tr><th>" + HtmlEscape(name) + "</th>" +
            JsonFigureCell(json, at + "/labels", FigureUnit::kCount) +
            JsonFigureCell(json, at + "/matched_labels", FigureUnit::kCount) +
            JsonFigureCell(json, at + "/recall", FigureUnit::kPercent) +
            JsonFigureCell(json, at + "/precision", FigureUnit::kPercent) +
            JsonFigureCell(json, at + "/classification_accuracy", FigureUnit::kPercent) + "</tr>";
  }
  return html + "</table></div>\n";
}

// Every step-th frame as a thumbnail linking to its annotated PNG.
std::string FrameStrip(const fs::path& folder,
                       const std::vector<std::string>& annotated,
                       const std::function<fs::path(const std::string&)>& claim,
                       size_t max_frames,
                       DetectionHtmlSummary* summary) {
  const size_t step =
      std::max<size_t>(1, (annotated.size() + max_frames - 1) / std::max<size_t>(1, max_frames));
  ImageLimits limits;
  limits.min_width_px = 1;
  limits.min_height_px = 1;
  std::string html = "<h2>Annotated frames</h2>\n<div class=\"strip\">";
  for (size_t i = 0; i < annotated.size(); i += step) {
    DecodedImage frame;
    try {
      frame = DecodeImageChecked(ReadFile(folder / annotated[i], kMaxImageFileBytes), limits);
    } catch (const Error&) {
      continue;  // Listed in summary.json's failures already; the page shows the others.
    }
    if (!frame.ok()) continue;
    const std::string relative = "report-thumbs/frames/" + std::to_string(i) + ".jpg";
    const std::string jpeg = EncodeJpeg(ShrinkToFit(frame.image, 240), 80, folder / relative);
    WriteFileAtomically(claim(relative), jpeg);
    ++summary->thumbnails;
    summary->bytes += jpeg.size();
    html += "<figure><a href=\"" + UrlPath(annotated[i]) + "\"><img src=\"" + UrlPath(relative) +
            "\" alt=\"" + HtmlEscape(annotated[i]) + "\"></a><figcaption>" +
            HtmlEscape(fs::path(annotated[i]).stem().string()) + "</figcaption></figure>";
  }
  return html + "</div>\n";
}

// Links to the drive's video and top-down track plot (drive_pictures.h), those the run wrote.
std::string DrivePictures(const DetectionSummary& summary) {
  std::string html;
  if (!summary.video.file.empty()) {
    html += "<p><a href=\"annotated.avi\">annotated.avi</a>: the annotated frames as a video (" +
            std::to_string(summary.video.frames) + " frames, Motion-JPEG)</p>\n";
  }
  if (!summary.tracks_plot.empty()) {
    html +=
        "<figure><a href=\"tracks_topdown.png\"><img src=\"tracks_topdown.png\" "
        "width=\"400\" alt=\"the confirmed tracks from above\"></a><figcaption>Tracks from "
        "above: paths, velocity arrows, ids, the truck</figcaption></figure>\n";
  }
  return html.empty() ? html : "<h2>The drive</h2>\n" + html;
}

constexpr char kStyle[] =
    "body{font-family:sans-serif;margin:1em 2em;background:#fafafa;color:#222}"
    "table{border-collapse:collapse;margin:.5em 0;background:#fff}"
    "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f0f0f0}"
    ".provenance{font-size:12px;color:#555}"
    ".tables{display:flex;flex-wrap:wrap;gap:0 2.5em;align-items:flex-start}"
    ".tables>div{flex:none}"
    ".strip{display:flex;flex-wrap:wrap;gap:6px}"
    ".strip figure{margin:0;padding:3px;background:#fff;border:1px solid #ccc;font-size:11px;"
    "text-align:center}.strip img{display:block}";

}  // namespace

DetectionHtmlSummary WriteDetectionHtml(const DetectionSummary& summary,
                                        const fs::path& folder,
                                        const std::vector<std::string>& annotated,
                                        const std::function<fs::path(const std::string&)>& claim,
                                        size_t max_frames) {
  const internal::Stopwatch elapsed;
  DetectionHtmlSummary written;
  const Json json = summary.ToJson();
  const BuildInfo& build = GetBuildInfo();
  std::string body =
      "<main data-json=\"summary.json\"><h1>woc detect</h1>\n<ul class=\"provenance\">"
      "<li>recording: " +
      HtmlEscape(summary.recording) + "</li><li>features: " +
      HtmlEscape(summary.features.empty() ? "none (no model)" : summary.features) +
      (summary.engine.empty() ? "" : ", engine " + HtmlEscape(summary.engine)) + "</li><li>model: " +
      HtmlEscape(summary.model.empty() ? "none" : summary.model) + "</li><li>woc " +
      HtmlEscape(build.version) + " (" + HtmlEscape(build.git_commit) +
      ")</li></ul>\n<p>Figures from <a href=\"summary.json\">summary.json</a>.</p>\n" +
      "<div class=\"tables\">" + RunTables(json) + EvaluationTable(json) + "</div>\n" +
      DrivePictures(summary) + FrameStrip(folder, annotated, claim, max_frames, &written) +
      "</main>\n";
  const std::string page = HtmlPage("woc detect", kStyle, body);
  WriteFileAtomically(claim("report.html"), page);
  written.bytes += page.size();
  written.seconds = elapsed.Seconds();
  return written;
}

}  // namespace woc
