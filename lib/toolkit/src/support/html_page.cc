#include "woc/toolkit/support/html_page.h"

#include <algorithm>
#include <cctype>
#include <iomanip>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <vector>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"

namespace woc {

std::string HtmlEscape(std::string_view text) {
  std::string out;
  for (const char c : Utf8ForJson(std::string(text))) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string UrlPath(const std::filesystem::path& relative) {
  static const char kHex[] = "0123456789ABCDEF";
  std::string out;
  for (const char c : relative.generic_string()) {
    const auto byte = static_cast<unsigned char>(c);
    if (std::isalnum(byte) || c == '-' || c == '.' || c == '_' || c == '~' || c == '/') {
      out += c;
    } else {
      out += '%';
      out += kHex[byte >> 4];
      out += kHex[byte & 15];
    }
  }
  return out;
}

std::string HtmlPage(std::string_view title,
                     std::string_view style,
                     std::string_view body,
                     std::string_view script) {
  std::string page = "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>" +
                     HtmlEscape(title) + "</title>\n<style>" + std::string(style) +
                     "</style></head>\n<body>\n" + std::string(body);
  if (!script.empty()) page += "<script>\n" + std::string(script) + "</script>\n";
  return page + "</body></html>\n";
}

std::string JsonFigureCell(const nlohmann::json& report,
                           const std::string& pointer,
                           FigureUnit unit,
                           std::string_view key_attribute) {
  static const char* const kUnitNames[] = {"percent", "count", "decimal"};
  const nlohmann::json& value = report.at(nlohmann::json::json_pointer(pointer));
  std::ostringstream text;
  if (value.is_null()) {
    text << "n/a";
  } else if (unit == FigureUnit::kCount) {
    text << value.get<int64_t>();
  } else {
    text << std::fixed << std::setprecision(unit == FigureUnit::kPercent ? 1 : 3)
         << value.get<double>() * (unit == FigureUnit::kPercent ? 100 : 1);
  }
  return "<td " + std::string(key_attribute) + "=\"" + HtmlEscape(pointer) + "\" data-unit=\"" +
         kUnitNames[static_cast<int>(unit)] + "\">" + text.str() + "</td>";
}

cv::Mat ShrinkToFit(const cv::Mat& image, int longest_px, double* scale) {
  const double factor =
      std::min(1.0, static_cast<double>(longest_px) / std::max({image.cols, image.rows, 1}));
  if (scale != nullptr) *scale = factor;
  if (factor >= 1.0) return image.clone();
  cv::Mat small;
  cv::resize(image,
             small,
             cv::Size(std::max(1, static_cast<int>(image.cols * factor)),
                      std::max(1, static_cast<int>(image.rows * factor))),
             0,
             0,
             cv::INTER_AREA);
  return small;
}

std::string EncodeJpeg(const cv::Mat& image, int quality, const std::filesystem::path& target) {
  std::vector<uchar> jpeg;
  if (image.empty() || !cv::imencode(".jpg", image, jpeg, {cv::IMWRITE_JPEG_QUALITY, quality})) {
    throw IoError("cannot encode the picture as JPEG", {target.string()});
  }
  return std::string(reinterpret_cast<const char*>(jpeg.data()), jpeg.size());
}

}  // namespace woc
