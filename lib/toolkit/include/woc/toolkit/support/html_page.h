// The pieces every HTML page woc writes shares (the dataset review sheets, report.html): text
// escaping, relative links, the page skeleton and small JPEG thumbnails. Pages are
// self-contained: their style sheet and script are inline and they link only files beside
// them, so they open from file:// with no network, no external script and no font download.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <string_view>

namespace woc {

// `text` with & < > " ' replaced by entities: safe in element content and quoted attributes.
// Bytes that are not UTF-8 pass through Utf8ForJson first (they show as the text \xHH).
std::string HtmlEscape(std::string_view text);

// A relative path as a URL path: '/' separators, every byte outside A-Z a-z 0-9 - . _ ~ /
// percent-encoded, so any file name links correctly.
std::string UrlPath(const std::filesystem::path& relative);

// A whole page: doctype, UTF-8, `title` (escaped), `style` inline in <head>, `body` (HTML as
// given), then `script` (JavaScript, without the <script> tags; "" = none) at the end of body.
std::string HtmlPage(std::string_view title,
                     std::string_view style,
                     std::string_view body,
                     std::string_view script = "");

// How a figure taken from a JSON report is shown: kPercent the value x 100 with one decimal,
// kCount an integer, kDecimal the value with three decimals; null shows as "n/a".
enum class FigureUnit { kPercent, kCount, kDecimal };

// The figure at JSON pointer `pointer` of `report` as a table cell that names its source:
// <td data-key="POINTER" data-unit="percent|count|decimal">TEXT</td>, so a test can read the
// page and the JSON file and compare them. `key_attribute` names the pointer's attribute (a
// figure from a second JSON file, a baseline, uses another name). Throws
// nlohmann::json::out_of_range for a pointer that is not in `report` (a bug of the page's
// writer, not bad input).
std::string JsonFigureCell(const nlohmann::json& report,
                           const std::string& pointer,
                           FigureUnit unit,
                           std::string_view key_attribute = "data-key");

// `image` shrunk (INTER_AREA) so its longer side is at most `longest_px`, or a copy when it is
// already that small; `scale` (optional) gets the factor applied (<= 1).
cv::Mat ShrinkToFit(const cv::Mat& image, int longest_px, double* scale = nullptr);

// `image` as JPEG bytes at `quality` (0..100). Throws IoError naming `target` (the file it is
// meant for) when OpenCV cannot encode it.
std::string EncodeJpeg(const cv::Mat& image, int quality, const std::filesystem::path& target);

}  // namespace woc
