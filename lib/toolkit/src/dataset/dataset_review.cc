#include "woc/toolkit/dataset/dataset_review.h"

#include <algorithm>
#include <iomanip>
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
#include "woc/toolkit/support/html_page.h"
#include "woc/toolkit/support/image_check.h"
#include "woc/toolkit/support/output_folder.h"
#include "woc/toolkit/support/tar_reader.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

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
  fs::path source_relative;   // The small copy of its source photo; "" when not at hand.
  cv::Size source_size;       // The source photo's size, pixels.
  cv::Size source_copy_size;  // Its small copy's.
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

// The crop's place in its source as CSS percentages of the source's size, so one small copy
// of a photo serves every crop cut from it.
std::string BoxStyle(const cv::Rect& rect, const cv::Size& source) {
  const auto percent = [](double part, double whole) {
    std::ostringstream out;
    out << std::fixed << std::setprecision(2) << 100.0 * part / whole << "%";
    return out.str();
  };
  return "left:" + percent(rect.x, source.width) + ";top:" + percent(rect.y, source.height) +
         ";width:" + percent(rect.width, source.width) +
         ";height:" + percent(rect.height, source.height);
}

constexpr char kStyle[] =
    "body{font-family:sans-serif;margin:1em;background:#fafafa}"
    ".how{background:#fff8dc;border:1px solid #e0d090;padding:.5em 1em;max-width:60em}"
    ".grid{display:flex;flex-wrap:wrap;gap:10px}"
    "figure{margin:0;background:#fff;border:2px solid #ccc;padding:4px;font-size:12px;"
    "overflow-wrap:anywhere;position:relative}"
    "figure:focus{outline:3px solid #1a73e8;border-color:#1a73e8}"
    "figure.rejected{border-color:#c00;background:#fee}"
    ".pic{position:relative}"
    ".pic>a>img{display:block}"
    // Beside the crop, and never in the way of a click: the reject box stays reachable.
    ".source{display:none;position:absolute;left:100%;top:0;margin-left:8px;z-index:5;"
    "pointer-events:none;background:#fff;"
    "border:1px solid #888;box-shadow:0 2px 8px #0006}"
    ".source img{display:block}"
    "figure:hover .source,figure.pinned .source{display:block}"
    "figure.flip .source{left:auto;right:100%;margin:0 8px 0 0}"
    ".box{position:absolute;box-sizing:border-box;pointer-events:none}"
    ".box.crop{border:2px solid #e00}.box.margin{border:1px solid #0a0}"
    ".bar{display:flex;flex-wrap:wrap;gap:4px;justify-content:space-between;align-items:center;"
    "margin-top:3px;min-width:140px}"
    "details{margin-top:2px}summary{cursor:pointer;color:#555}"
    "code{background:#eee;user-select:all}"
    "textarea{width:100%;max-width:60em;height:6em;font-family:monospace}";

// Ticks are kept in localStorage under the page's key, so a reload keeps them; the list is
// what a person copies into the rejects file.
constexpr char kScript[] = R"JS(
const store = 'woc-review:' + document.getElementById('sheet').dataset.store;
const items = Array.from(document.querySelectorAll('figure.item'));
const lines = document.getElementById('lines');
let current = -1;
function kept() {
  try { return new Set(JSON.parse(localStorage.getItem(store) || '[]')); } catch (e) { return new Set(); }
}
function collect() {
  const ticked = items.filter(f => f.querySelector('input.reject').checked);
  items.forEach(f => f.classList.toggle('rejected', f.querySelector('input.reject').checked));
  lines.value = ticked.map(f => f.dataset.line).join('\n');
  document.getElementById('count').textContent = ticked.length;
  localStorage.setItem(store, JSON.stringify(ticked.map(f => f.dataset.line)));
}
function focusAt(i) {
  if (items.length === 0) return;
  current = Math.max(0, Math.min(items.length - 1, i));
  items[current].focus();
}
const saved = kept();
items.forEach((f, i) => {
  const box = f.querySelector('input.reject');
  box.checked = saved.has(f.dataset.line);
  box.addEventListener('change', collect);
  const where = f.querySelector('button.where');
  if (where) where.addEventListener('click', () => f.classList.toggle('pinned'));
  f.addEventListener('focusin', () => { current = i; });
  // Near the right edge the source opens to the left of the crop, inside the window.
  f.addEventListener('mouseenter', () => {
    const source = f.querySelector('.source');
    const width = source ? source.querySelector('img').width : 0;
    f.classList.toggle('flip', f.getBoundingClientRect().right + width + 16 > window.innerWidth);
  });
});
document.getElementById('forget').addEventListener('click', () => {
  items.forEach(f => { f.querySelector('input.reject').checked = false; });
  collect();
});
collect();
document.addEventListener('keydown', e => {
  if (e.target.tagName === 'TEXTAREA' || e.ctrlKey || e.metaKey || e.altKey) return;
  if (e.key === 'j' || e.key === 'ArrowRight') focusAt(current + 1);
  else if (e.key === 'k' || e.key === 'ArrowLeft') focusAt(current - 1);
  else if ((e.key === 'x' || e.key === 'Delete') && current >= 0) {
    const box = items[current].querySelector('input.reject');
    box.checked = !box.checked;
    collect();
  } else if (e.key === 's' && current >= 0) items[current].classList.toggle('pinned');
  else return;
  e.preventDefault();
});
)JS";

std::string HowToReject(const std::string& rejects_file, bool with_lines) {
  std::string how =
      "<div class=\"how\"><p><b>To reject an image</b>, add its line to the rejects file <code>" +
      HtmlEscape(rejects_file) +
      "</code>, one id per line, optionally followed by a reason, then build again with "
      "<code>woc dataset fetch MANIFEST... --out DATASET --rejects " +
      HtmlEscape(rejects_file) +
      "</code>. An id <code>ID</code> rejects every image of a record, <code>ID~N</code> only "
      "its crop N. Lines starting with <code>#</code> are comments.</p>";
  if (!with_lines) return how + "</div>\n";
  return how +
         "<p>Tick images (or press <b>x</b>) to collect their lines below; the ticks are kept in "
         "this browser across reloads. Keys: <b>j</b>/<b>&rarr;</b> next, <b>k</b>/<b>&larr;</b> "
         "previous, <b>x</b> reject, <b>s</b> source. Hover over an image (or press <b>s</b>) to "
         "see it in its source photo: red, the crop cut; green, the manifest's box before the "
         "margin.</p></div>\n<p><span id=\"count\">0</span> ticked <button type=\"button\" "
         "id=\"forget\">untick all</button></p>\n<textarea id=\"lines\" readonly "
         "placeholder=\"lines of the ticked images\"></textarea>\n";
}
}  // namespace

void ReviewOptions::Check() const {
  if (thumbnail_px < 16 || thumbnail_px > 2048) {
    throw UsageError(
        ExpectedFound("a thumbnail size of 16..2048 pixels", std::to_string(thumbnail_px)));
  }
  if (source_px < 16 || source_px > 4096) {
    throw UsageError(
        ExpectedFound("a source copy size of 16..4096 pixels", std::to_string(source_px)));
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
    std::string body = "<h1>Dataset " + HtmlEscape(dataset_name_) + "</h1>\n" +
                       HowToReject(rejects_file_, false) + "<ul>\n";
    for (auto& [class_name, entries] : by_class) {
      body += WriteClassPage(class_name, entries, sources);
    }
    if (progress_ != nullptr) progress_->Finish();
    body += "</ul>\n";
    summary_.index_page = out_dir_ / "index.html";
    WriteFileAtomically(folder_->Claim("index.html"), HtmlPage("woc dataset review", kStyle, body));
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
    // The storage key names the dataset and the class, so two sheets never share ticks.
    std::string body =
        "<main id=\"sheet\" data-store=\"" + HtmlEscape(dataset_name_ + "/" + class_name) +
        "\">\n<p><a href=\"index.html\">all classes</a></p>\n<h1>" + HtmlEscape(class_name) +
        "</h1>\n<p>" + std::to_string(entries.size()) + " images (" + HtmlEscape(counts) +
        ") of dataset " + HtmlEscape(dataset_name_) + "</p>\n" + HowToReject(rejects_file_, true);
    std::string current_split = "\x01";
    for (Entry& entry : entries) {
      if (cancel_ != nullptr) cancel_->ThrowIfCancelled("the pages were not written");
      if (entry.split != current_split) {
        if (current_split != "\x01") body += "</div>\n";
        current_split = entry.split;
        body += "<h2>" + HtmlEscape(current_split.empty() ? "no split" : current_split) + " (" +
                std::to_string(per_split[current_split]) + ")</h2>\n<div class=\"grid\">\n";
      }
      entry.thumb_relative = fs::path("thumbs") / page_name.substr(0, page_name.size() - 5) /
                             (ThumbName(entry.id) + ".jpg");
      body += Figure(entry, WriteThumbnails(entry, sources));
      ++summary_.images;
      if (progress_ != nullptr) progress_->Advance();
    }
    if (current_split != "\x01") body += "</div>\n";
    body += "</main>\n";
    const fs::path page_path = out_dir_ / page_name;
    WriteFileAtomically(folder_->Claim(page_name),
                        HtmlPage(class_name + ": woc dataset review", kStyle, body, kScript));
    summary_.class_pages.push_back(page_path);
    return "<li><a href=\"" + UrlPath(page_name) + "\">" + HtmlEscape(class_name) +
           "</a>: " + std::to_string(entries.size()) + " images (" + HtmlEscape(counts) +
           ")</li>\n";
  }

  // Writes the entry's thumbnail (the image itself, shrunk) and, the first time its source
  // photo is met, the source's small copy; returns the thumbnail.
  cv::Mat WriteThumbnails(Entry& entry, SourceFinder& sources) {
    const cv::Mat thumb = ShrinkToFit(DecodeEntryImage(entry), options_.thumbnail_px);
    WriteFileAtomically(folder_->Claim(entry.thumb_relative.generic_string()),
                        EncodeJpeg(thumb, 85, out_dir_ / entry.thumb_relative));
    if (RectField(entry.record, "crop").has_value()) {
      WriteSourceCopy(entry, sources);
      ++(entry.on_source ? summary_.crops_on_source : summary_.crops_without_source);
    }
    return thumb;
  }

  // Decoded only after its header is checked: the file may have been replaced by a bomb. A
  // missing or refused image shows as a grey square; the page still lists it.
  cv::Mat DecodeEntryImage(const Entry& entry) const {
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
      return cv::Mat(
          options_.thumbnail_px, options_.thumbnail_px, CV_8UC3, cv::Scalar(128, 128, 128));
    }
    return image.image;
  }

  // The source photo's small copy, one per photo (named by its SHA-256), when it is at hand.
  void WriteSourceCopy(Entry& entry, SourceFinder& sources) {
    const std::string sha = StringField(entry.record, "source_sha256");
    const fs::path relative = fs::path("thumbs") / "sources" / (sha + ".jpg");
    if (const auto known = source_sizes_.find(sha); known != source_sizes_.end()) {
      entry.on_source = true;
      entry.source_relative = relative;
      entry.source_size = known->second.first;
      entry.source_copy_size = known->second.second;
      return;
    }
    const std::optional<std::string> bytes = sources.Find(entry.record);
    if (!bytes) return;
    ImageLimits limits;
    limits.min_width_px = 1;
    limits.min_height_px = 1;
    const DecodedImage source = DecodeImageChecked(*bytes, limits, false);
    if (!source.ok()) return;
    const cv::Mat copy = ShrinkToFit(source.image, options_.source_px);
    WriteFileAtomically(folder_->Claim(relative.generic_string()),
                        EncodeJpeg(copy, 80, out_dir_ / relative));
    source_sizes_[sha] = {source.image.size(), copy.size()};
    WriteSourceCopy(entry, sources);  // Now known.
  }

  // The entry's thumbnail linking to the full image, its reject box and, under a disclosure,
  // its id and details.
  std::string Figure(const Entry& entry, const cv::Mat& thumb) const {
    const std::string full = UrlPath(entry.image_path.lexically_relative(out_dir_));
    const std::string reject_line = entry.id + "  # reason";
    const auto crop = RectField(entry.record, "crop");
    const std::string width = entry.record.contains("width") ? entry.record["width"].dump() : "?";
    const std::string height =
        entry.record.contains("height") ? entry.record["height"].dump() : "?";
    std::string figure = "<figure class=\"item\" tabindex=\"0\" data-line=\"" +
                         HtmlEscape(reject_line) + "\"><div class=\"pic\"><a href=\"" + full +
                         "\"><img src=\"" + UrlPath(entry.thumb_relative) + "\" width=\"" +
                         std::to_string(thumb.cols) + "\" height=\"" + std::to_string(thumb.rows) +
                         "\" alt=\"" + HtmlEscape(entry.id) + "\" loading=\"lazy\"></a>" +
                         SourcePopup(entry) +
                         "</div>\n<div class=\"bar\"><label><input type=\"checkbox\" "
                         "class=\"reject\"> reject</label>";
    if (entry.on_source) figure += "<button type=\"button\" class=\"where\">in source</button>";
    return figure + "</div>\n<details><summary>" + HtmlEscape(entry.id) + "</summary>" +
           HtmlEscape(StringField(entry.record, "source")) + " &middot; " +
           HtmlEscape(entry.split.empty() ? "no split" : entry.split) + " &middot; " + width + "x" +
           height + "<br>" +
           (crop ? "crop " + RectText(*crop) + (entry.on_source ? "" : " (source not at hand)")
                 : std::string("whole image")) +
           "<br><code>" + HtmlEscape(reject_line) + "</code></details></figure>\n";
  }

  // The source's small copy with the crop (red) and the manifest's box (green) drawn over it.
  std::string SourcePopup(const Entry& entry) const {
    if (!entry.on_source) return "";
    const cv::Rect crop = *RectField(entry.record, "crop");
    std::string popup = "<div class=\"source\"><img src=\"" + UrlPath(entry.source_relative) +
                        "\" width=\"" + std::to_string(entry.source_copy_size.width) +
                        "\" height=\"" + std::to_string(entry.source_copy_size.height) +
                        "\" alt=\"source of " + HtmlEscape(entry.id) + "\" loading=\"lazy\">";
    if (const std::optional<cv::Rect> box = RectField(entry.record, "box"); box && *box != crop) {
      popup += "<i class=\"box margin\" style=\"" + BoxStyle(*box, entry.source_size) + "\"></i>";
    }
    return popup + "<i class=\"box crop\" style=\"" + BoxStyle(crop, entry.source_size) +
           "\"></i></div>";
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
  fs::path out_dir_;                      // The review folder.
  std::unique_ptr<OutputFolder> folder_;  // Its files, as output_folder.h has them.
  // Source photos already copied, by SHA-256: their size and their copy's.
  std::map<std::string, std::pair<cv::Size, cv::Size>> source_sizes_;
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
