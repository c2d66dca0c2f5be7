#include "woc/toolkit/dataset/dataset_review.h"

#include <algorithm>
#include <map>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/dataset/dataset_build.h"
#include "woc/toolkit/dataset/fetch.h"
#include "woc/toolkit/dataset/image_dataset.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/image_check.h"
#include "woc/toolkit/support/output_folder.h"
#include "woc/toolkit/support/tar_reader.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

std::string Html(std::string_view text) {
  std::string out;
  for (const char c : text) {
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

// A relative path as a URL: every byte outside the unreserved set and '/' is percent-encoded.
std::string UrlPath(const fs::path& path) {
  static const char kHex[] = "0123456789ABCDEF";
  std::string out;
  for (const char c : path.generic_string()) {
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

std::string StringField(const nlohmann::json& record, const char* key) {
  const auto it = record.find(key);
  return it != record.end() && it->is_string() ? it->get<std::string>() : "";
}

std::optional<cv::Rect> RectField(const nlohmann::json& record, const char* key) {
  const auto it = record.find(key);
  if (it == record.end() || !it->is_array() || it->size() != 4) return std::nullopt;
  for (const auto& value : *it) {
    if (!value.is_number_integer()) return std::nullopt;
  }
  const int x0 = (*it)[0].get<int>(), y0 = (*it)[1].get<int>();
  const int x1 = (*it)[2].get<int>(), y1 = (*it)[3].get<int>();
  if (x1 <= x0 || y1 <= y0) return std::nullopt;
  return cv::Rect(x0, y0, x1 - x0, y1 - y0);
}

std::string RectText(const cv::Rect& rect) {
  return "[" + std::to_string(rect.x) + ", " + std::to_string(rect.y) + ", " +
         std::to_string(rect.x + rect.width) + ", " + std::to_string(rect.y + rect.height) + "]";
}

struct Entry {
  nlohmann::json record;
  std::string id;
  std::string class_name;
  std::string split;
  fs::path image_path;      // Absolute.
  fs::path thumb_relative;  // Relative to the review folder.
  bool on_source = false;
};

class SourceFinder {
 public:
  explicit SourceFinder(fs::path cache_dir) : cache_dir_(std::move(cache_dir)) {}

  // The source image's bytes when they are still there and match the recorded SHA-256.
  std::optional<std::string> Find(const nlohmann::json& record) {
    const std::string sha = StringField(record, "source_sha256");
    const auto origin = record.find("origin");
    if (!IsSha256Hex(sha) || origin == record.end() || !origin->is_object()) return std::nullopt;
    std::optional<std::string> bytes;
    try {
      if (origin->contains("url")) {
        const fs::path blob = CacheBlobPath(cache_dir_, sha);
        if (fs::is_regular_file(blob)) bytes = ReadFile(blob, kMaxImageFileBytes);
      } else if (origin->contains("path")) {
        const fs::path path = StringField(*origin, "path");
        if (fs::is_regular_file(path)) bytes = ReadFile(path, kMaxImageFileBytes);
      } else if (origin->contains("archive")) {
        const std::string archive = StringField(*origin, "archive");
        auto it = archives_.find(archive);
        if (it == archives_.end()) {
          std::unique_ptr<TarIndex> index;
          if (fs::is_regular_file(archive)) index = std::make_unique<TarIndex>(archive);
          it = archives_.emplace(archive, std::move(index)).first;
        }
        if (it->second) {
          if (const auto member = it->second->Find(StringField(*origin, "member"))) {
            bytes = it->second->Read(*member, uint64_t{1} << 30);
          }
        }
      }
    } catch (const Error&) {
      return std::nullopt;  // Gone or unreadable: the crop alone is shown.
    }
    if (bytes && Sha256Hex(*bytes) != sha) return std::nullopt;
    return bytes;
  }

 private:
  fs::path cache_dir_;
  std::map<std::string, std::unique_ptr<TarIndex>> archives_;
};

cv::Mat Shrink(const cv::Mat& image, int longest, double* scale) {
  *scale = std::min(1.0, static_cast<double>(longest) / std::max(image.cols, image.rows));
  if (*scale >= 1.0) return image.clone();
  cv::Mat small;
  cv::resize(image,
             small,
             cv::Size(std::max(1, static_cast<int>(image.cols * *scale)),
                      std::max(1, static_cast<int>(image.rows * *scale))),
             0,
             0,
             cv::INTER_AREA);
  return small;
}

cv::Rect Scaled(const cv::Rect& rect, double scale) {
  return cv::Rect(static_cast<int>(rect.x * scale),
                  static_cast<int>(rect.y * scale),
                  std::max(1, static_cast<int>(rect.width * scale)),
                  std::max(1, static_cast<int>(rect.height * scale)));
}

// The thumbnail: the source with the crop drawn when it can be had, else the dataset image.
cv::Mat MakeThumbnail(Entry& entry, SourceFinder& sources, int longest) {
  const std::optional<cv::Rect> crop = RectField(entry.record, "crop");
  if (crop) {
    if (const std::optional<std::string> bytes = sources.Find(entry.record)) {
      ImageLimits limits;
      limits.min_width_px = 1;
      limits.min_height_px = 1;
      const DecodedImage source = DecodeImageChecked(*bytes, limits, false);
      if (source.ok()) {
        double scale = 1;
        cv::Mat thumb = Shrink(source.image, longest, &scale);
        if (const std::optional<cv::Rect> box = RectField(entry.record, "box");
            box && *box != *crop) {
          cv::rectangle(thumb, Scaled(*box, scale), cv::Scalar(0, 200, 0), 1);
        }
        cv::rectangle(thumb, Scaled(*crop, scale), cv::Scalar(0, 0, 255), 2);
        entry.on_source = true;
        return thumb;
      }
    }
  }
  // Decoded only after its header is checked: the file may have been replaced by a bomb.
  ImageLimits limits;
  limits.min_width_px = 1;
  limits.min_height_px = 1;
  DecodedImage image;
  try {
    image = DecodeImageChecked(ReadFile(entry.image_path, kMaxImageFileBytes), limits);
  } catch (const IoError&) {
    image.failure = Failure{FailureReason::kMissingFile, entry.image_path.string()};
  }
  if (!image.ok()) {
    // A missing or refused image shows as a grey square; the page still lists it.
    return cv::Mat(longest, longest, CV_8UC3, cv::Scalar(128, 128, 128));
  }
  double scale = 1;
  return Shrink(image.image, longest, &scale);
}

constexpr char kStyle[] =
    "body{font-family:sans-serif;margin:1em;background:#fafafa}"
    ".how{background:#fff8dc;border:1px solid #e0d090;padding:.5em 1em;max-width:60em}"
    ".grid{display:flex;flex-wrap:wrap;gap:8px}"
    "figure{margin:0;background:#fff;border:1px solid #ccc;padding:4px;font-size:11px;"
    "overflow-wrap:anywhere}"
    "figure img{display:block;margin-bottom:2px}"
    "code{background:#eee;user-select:all}"
    "textarea{width:100%;max-width:60em;height:6em;font-family:monospace}";

constexpr char kScript[] =
    "<script>\n"
    "const boxes = document.querySelectorAll('input[type=checkbox][data-line]');\n"
    "boxes.forEach(b => b.addEventListener('change', () => {\n"
    "  document.getElementById('lines').value = Array.from(boxes).filter(c => c.checked)\n"
    "      .map(c => c.dataset.line).join('\\n');\n"
    "}));\n"
    "</script>\n";

std::string HowToReject(const std::string& rejects_file, bool with_lines) {
  return "<div class=\"how\"><p><b>To reject an image</b>, add its line (shown under it) to the "
         "rejects file <code>" +
         Html(rejects_file) +
         "</code>, one id per line, optionally followed by a reason, then build again with "
         "<code>woc dataset fetch MANIFEST... --out DATASET --rejects " +
         Html(rejects_file) +
         "</code>. An id <code>ID</code> rejects every image of a record, <code>ID~N</code> only "
         "its crop N. Lines starting with <code>#</code> are comments. Tick images to collect "
         "their lines below, then copy them into the file.</p><p>Red: the crop cut from the "
         "source image; green: the manifest's box before the margin.</p></div>\n" +
         std::string(with_lines ? "<textarea id=\"lines\" readonly "
                                  "placeholder=\"lines of the ticked images\"></textarea>\n"
                                : "");
}

}  // namespace

void ReviewOptions::Check() const {
  if (thumbnail_px < 16 || thumbnail_px > 2048) {
    throw UsageError(
        ExpectedFound("a thumbnail size of 16..2048 pixels", std::to_string(thumbnail_px)));
  }
}

std::string ReviewSummary::BriefReport() const {
  std::ostringstream out;
  out << "review of " << images << " images in " << class_pages.size() << " classes: open "
      << index_page.string() << " in a browser\n";
  if (crops_without_source > 0) {
    out << crops_without_source << " crops are shown without their source (not in the cache or "
        << "on disk any more)\n";
  }
  return out.str();
}

nlohmann::json ReviewSummary::ToJson() const {
  nlohmann::json json;
  json["out_dir"] = Utf8ForJson(out_dir.string());
  json["index_page"] = Utf8ForJson(index_page.string());
  json["class_pages"] = nlohmann::json::array();
  for (const fs::path& page : class_pages) {
    json["class_pages"].push_back(Utf8ForJson(page.string()));
  }
  json["images"] = images;
  json["crops_on_source"] = crops_on_source;
  json["crops_without_source"] = crops_without_source;
  json["seconds"] = seconds;
  return json;
}

namespace {

// Class names in an index come from validated manifests, but the page name must not be a path
// whatever the index says.
std::string PageName(const std::string& class_name) {
  std::string page_name;
  for (const char c : class_name) {
    page_name += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_') ? c : '_';
  }
  return page_name + ".html";
}

std::string ThumbName(const std::string& id) {
  std::string thumb_name;
  for (const char c : id) {
    thumb_name += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' ||
                   c == '~' || c == '.')
                      ? c
                      : '_';
  }
  if (thumb_name.empty() || thumb_name[0] == '.') thumb_name.insert(0, "_");
  return thumb_name;
}

// One WriteDatasetReview call: where the dataset and its build's files are, and the summary.
class DatasetReview {
 public:
  DatasetReview(const ReviewOptions& options,
                ProgressReporter* progress,
                const CancellationToken* cancel)
      : options_(options), progress_(progress), cancel_(cancel) {}

  ReviewSummary Run(const fs::path& dataset) {
    ReadIndex(dataset);
    ReadBuildSummary();
    out_dir_ = options_.out_dir.empty() ? root_ / "review"
                                        : fs::absolute(options_.out_dir).lexically_normal();
    OutputFolderOptions where;
    where.command = "dataset review";
    where.force = options_.force;
    where.inputs = {{root_, /*output_may_be_inside=*/true}};  // DATASET/review by default.
    folder_ = std::make_unique<OutputFolder>(out_dir_, std::move(where));
    std::map<std::string, std::vector<Entry>> by_class = GroupByClass();
    summary_.out_dir = out_dir_;
    WritePages(by_class);
    folder_->Finish();
    summary_.seconds = elapsed_.Seconds();
    return std::move(summary_);
  }

 private:
  // Checks the dataset's index.jsonl, a line at a time (it may be large).
  void ReadIndex(const fs::path& dataset) {
    root_ = fs::absolute(dataset).lexically_normal();
    if (root_.has_parent_path() && root_.filename().empty()) {
      root_ = root_.parent_path();  // "a/b/".
    }
    index_path_ = root_ / "index.jsonl";
    ReadDatasetIndex(index_path_);  // Throws for a malformed index.
  }

  // The build's summary says where the cache and the rejects file were.
  void ReadBuildSummary() {
    cache_dir_ = options_.cache_dir;
    rejects_file_ = options_.rejects_file;
    dataset_name_ = root_.string();
    std::error_code error;
    if (fs::is_regular_file(root_ / kDatasetSummaryName, error)) {
      try {
        const nlohmann::json build = ReadJsonFile(root_ / kDatasetSummaryName);
        if (cache_dir_.empty()) cache_dir_ = StringField(build, "cache");
        if (rejects_file_.empty()) rejects_file_ = StringField(build, "rejects_file");
      } catch (const std::exception&) {
        // An unreadable summary only costs the defaults below.
      }
    }
    if (cache_dir_.empty()) cache_dir_ = root_.parent_path() / ".cache";
    if (rejects_file_.empty()) rejects_file_ = "rejects.txt";
  }

  // The index's records by class, read again a line at a time (ReadIndex checked them).
  std::map<std::string, std::vector<Entry>> GroupByClass() const {
    std::map<std::string, std::vector<Entry>> by_class;
    LineReader lines(index_path_);
    std::string line;
    while (lines.Next(line)) {
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      Entry entry;
      entry.record = ParseJson(line, {index_path_.string()});  // Already checked above.
      entry.id = StringField(entry.record, "id");
      entry.class_name = StringField(entry.record, "class");
      entry.split = StringField(entry.record, "split");
      entry.image_path = (root_ / StringField(entry.record, "path")).lexically_normal();
      by_class[entry.class_name].push_back(std::move(entry));
    }
    return by_class;
  }

  // A page per class with its thumbnails, then the index page linking them.
  void WritePages(std::map<std::string, std::vector<Entry>>& by_class) {
    size_t total = 0;
    for (const auto& [name, entries] : by_class) total += entries.size();
    if (progress_ != nullptr) progress_->Start("thumbnails", total);
    SourceFinder sources(cache_dir_);
    std::string index_html =
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>woc dataset review</title>"
        "<style>" +
        std::string(kStyle) + "</style></head><body>\n<h1>Dataset " + Html(dataset_name_) +
        "</h1>\n" + HowToReject(rejects_file_, false) + "<ul>\n";
    for (auto& [class_name, entries] : by_class) {
      index_html += WriteClassPage(class_name, entries, sources);
    }
    if (progress_ != nullptr) progress_->Finish();
    index_html += "</ul>\n</body></html>\n";
    summary_.index_page = out_dir_ / "index.html";
    WriteFileAtomically(folder_->Claim("index.html"), index_html);
  }

  // Writes the page of one class; returns its line of the index page.
  std::string WriteClassPage(const std::string& class_name,
                             std::vector<Entry>& entries,
                             SourceFinder& sources) {
    std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
      return a.split != b.split ? a.split > b.split : a.id < b.id;  // train before test.
    });
    const std::string page_name = PageName(class_name);
    std::map<std::string, size_t> per_split;
    for (const Entry& entry : entries) ++per_split[entry.split];
    std::string counts;
    for (const auto& [split, count] : per_split) {
      counts += (counts.empty() ? "" : ", ") + (split.empty() ? "no split" : split) + " " +
                std::to_string(count);
    }
    std::string page =
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>" + Html(class_name) +
        ": woc dataset review</title><style>" + kStyle +
        "</style></head><body>\n<p><a href=\"index.html\">all classes</a></p>\n<h1>" +
        Html(class_name) + "</h1>\n<p>" + std::to_string(entries.size()) + " images (" +
        Html(counts) + ") of dataset " + Html(dataset_name_) + "</p>\n" +
        HowToReject(rejects_file_, true);
    std::string current_split = "\x01";
    for (Entry& entry : entries) {
      if (cancel_ != nullptr) cancel_->ThrowIfCancelled("the pages were not written");
      if (entry.split != current_split) {
        if (current_split != "\x01") page += "</div>\n";
        current_split = entry.split;
        page += "<h2>" + Html(current_split.empty() ? "no split" : current_split) + " (" +
                std::to_string(per_split[current_split]) + ")</h2>\n<div class=\"grid\">\n";
      }
      entry.thumb_relative = fs::path("thumbs") / page_name.substr(0, page_name.size() - 5) /
                             (ThumbName(entry.id) + ".jpg");
      page += Figure(entry, WriteThumbnail(entry, sources));
      ++summary_.images;
      if (progress_ != nullptr) progress_->Advance();
    }
    if (current_split != "\x01") page += "</div>\n";
    page += kScript;
    page += "</body></html>\n";
    const fs::path page_path = out_dir_ / page_name;
    WriteFileAtomically(folder_->Claim(page_name), page);
    summary_.class_pages.push_back(page_path);
    return "<li><a href=\"" + UrlPath(page_name) + "\">" + Html(class_name) + "</a>: " +
           std::to_string(entries.size()) + " images (" + Html(counts) + ")</li>\n";
  }

  // Writes the entry's thumbnail at its thumb_relative path and returns it.
  cv::Mat WriteThumbnail(Entry& entry, SourceFinder& sources) {
    const cv::Mat thumb = MakeThumbnail(entry, sources, options_.thumbnail_px);
    std::vector<uchar> jpeg;
    cv::imencode(".jpg", thumb, jpeg, {cv::IMWRITE_JPEG_QUALITY, 85});
    WriteFileAtomically(folder_->Claim(entry.thumb_relative.generic_string()),
                        std::string_view(reinterpret_cast<const char*>(jpeg.data()), jpeg.size()));
    const bool has_crop = RectField(entry.record, "crop").has_value();
    if (has_crop) ++(entry.on_source ? summary_.crops_on_source : summary_.crops_without_source);
    return thumb;
  }

  // The entry's thumbnail linking to the full image, with its reject line and details.
  std::string Figure(const Entry& entry, const cv::Mat& thumb) const {
    const std::string full = UrlPath(entry.image_path.lexically_relative(out_dir_));
    const std::string reject_line = entry.id + "  # reason";
    const auto crop = RectField(entry.record, "crop");
    const std::string width = entry.record.contains("width") ? entry.record["width"].dump() : "?";
    const std::string height =
        entry.record.contains("height") ? entry.record["height"].dump() : "?";
    return "<figure style=\"width:" + std::to_string(options_.thumbnail_px) + "px\"><a href=\"" +
           full + "\"><img src=\"" + UrlPath(entry.thumb_relative) + "\" width=\"" +
           std::to_string(thumb.cols) + "\" height=\"" + std::to_string(thumb.rows) +
           "\" alt=\"" + Html(entry.id) + "\" loading=\"lazy\"></a><figcaption><label>" +
           "<input type=\"checkbox\" data-line=\"" + Html(reject_line) + "\"> reject</label> <b>" +
           Html(entry.id) + "</b><br>" + Html(StringField(entry.record, "source")) +
           " &middot; " + Html(entry.split.empty() ? "no split" : entry.split) + " &middot; " +
           width + "x" + height + "<br>" +
           (crop ? "crop " + RectText(*crop) + (entry.on_source ? "" : " (source not at hand)")
                 : std::string("whole image")) +
           "<br><code>" + Html(reject_line) + "</code></figcaption></figure>\n";
  }

  const ReviewOptions& options_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  const internal::Stopwatch elapsed_;
  fs::path root_;        // The dataset folder, absolute.
  fs::path index_path_;  // Its index.jsonl.
  fs::path cache_dir_;   // The download cache.
  std::string rejects_file_;
  std::string dataset_name_;
  fs::path out_dir_;  // The review folder.
  std::unique_ptr<OutputFolder> folder_;  // Its files, as output_folder.h has them.
  ReviewSummary summary_;
};

}  // namespace

ReviewSummary WriteDatasetReview(const fs::path& dataset,
                                 const ReviewOptions& options,
                                 ProgressReporter* progress,
                                 const CancellationToken* cancel) {
  options.Check();
  return DatasetReview(options, progress, cancel).Run(dataset);
}

}  // namespace woc
