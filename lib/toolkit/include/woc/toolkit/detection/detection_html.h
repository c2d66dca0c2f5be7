// report.html of `woc detect`: the run's figures (frames, obstacles, detection recall and
// precision per class against the labels, mean stage times) and its annotated frames as a strip
// of thumbnails, each linking to the full annotated PNG. As report.html of an evaluation
// (training/html_report.h), every figure is read from DetectionSummary::ToJson(), the object
// summary.json holds, and its cell names its JSON pointer (JsonFigureCell, html_page.h); the
// page's <main> carries data-json="summary.json".
//
//   OUT/report.html
//   OUT/report-thumbs/frames/N.jpg   thumbnail of annotated frame N (in the order given)
#pragma once

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "woc/toolkit/detection/detection_run.h"

namespace woc {

struct DetectionHtmlSummary {
  size_t thumbnails = 0;
  uint64_t bytes = 0;  // The page and its thumbnails.
  double seconds = 0;
};

// Writes OUT/report.html and the thumbnails of `annotated` (paths relative to `folder`, e.g.
// "annotated/00001.png"; at most `max_frames` of them, evenly spaced, are shown), each claimed
// through `claim` (OutputFolder::Claim) and written atomically. A frame that cannot be read is
// left out. Throws IoError when a file cannot be written.
DetectionHtmlSummary WriteDetectionHtml(
    const DetectionSummary& summary,
    const std::filesystem::path& folder,
    const std::vector<std::string>& annotated,
    const std::function<std::filesystem::path(const std::string&)>& claim,
    size_t max_frames = 60);

}  // namespace woc
