#include "woc/toolkit/dataset_build.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <functional>
#include <iomanip>
#include <memory>
#include <mutex>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <sstream>

#include "woc/internal/parallel.h"
#include "woc/internal/stopwatch.h"
#include "woc/runtime/build_info.h"
#include "woc/runtime/error.h"
#include "woc/runtime/json_input.h"
#include "woc/runtime/names.h"
#include "woc/runtime/sha256.h"
#include "woc/toolkit/atomic_file.h"
#include "woc/toolkit/perceptual_hash.h"
#include "woc/toolkit/tar_reader.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

constexpr char kIndexName[] = "index.jsonl";
constexpr char kImagesFolder[] = "images";
constexpr char kCropSeparator = '~';
constexpr const char* kSplitPriority[] = {"train", "validation", "test"};

std::string Trim(std::string_view text) {
  const auto start = text.find_first_not_of(" \t\r\n");
  if (start == std::string_view::npos) return "";
  const auto end = text.find_last_not_of(" \t\r\n");
  return std::string(text.substr(start, end - start + 1));
}

std::string CropId(const std::string& record_id, size_t box) {
  return record_id + kCropSeparator + std::to_string(box);
}

bool IsValidImageId(std::string_view id) {
  const auto separator = id.find(kCropSeparator);
  if (separator == std::string_view::npos) return IsSafeName(id);
  const std::string_view digits = id.substr(separator + 1);
  return IsSafeName(id.substr(0, separator)) && !digits.empty() && digits.size() <= 6 &&
         std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// ---- Split ----

// Shares `total` among weights in proportion (largest remainder; ties to the earlier entry).
// Never gives an entry more than its weight when total <= the sum of the weights.
std::vector<size_t> Apportion(size_t total, const std::vector<size_t>& weights) {
  const size_t sum = std::accumulate(weights.begin(), weights.end(), size_t{0});
  std::vector<size_t> shares(weights.size(), 0);
  if (sum == 0 || total == 0) return shares;
  std::vector<std::pair<size_t, size_t>> remainders;  // (remainder, index)
  size_t given = 0;
  for (size_t i = 0; i < weights.size(); ++i) {
    shares[i] = total * weights[i] / sum;
    given += shares[i];
    remainders.emplace_back(total * weights[i] % sum, i);
  }
  std::stable_sort(remainders.begin(), remainders.end(), [](const auto& a, const auto& b) {
    return a.first > b.first;
  });
  for (size_t k = 0; given < total && k < remainders.size(); ++k) {
    ++shares[remainders[k].second];
    ++given;
  }
  return shares;
}

// ---- Reading sources ----

struct SourceBytes {
  std::string bytes;
  std::optional<Failure> failure;
  long http_status = 0;
};

SourceBytes ReadLocalFile(const fs::path& path, int64_t max_bytes) {
  SourceBytes result;
  std::error_code error;
  if (!fs::is_regular_file(path, error)) {
    result.failure = Failure{FailureReason::kMissingFile, "no file " + path.string()};
    return result;
  }
  const auto size = fs::file_size(path, error);
  if (error) {
    result.failure = Failure{FailureReason::kIoError, "cannot read " + path.string()};
    return result;
  }
  if (static_cast<int64_t>(size) > max_bytes) {
    result.failure =
        Failure{FailureReason::kTooLarge,
                std::to_string(size) + " bytes exceeds the cap of " + std::to_string(max_bytes)};
    return result;
  }
  try {
    result.bytes = ReadFile(path);
  } catch (const Error& read_error) {
    result.failure = Failure{FailureReason::kIoError, read_error.what()};
  }
  return result;
}

fs::path ResolveLocal(const fs::path& manifest, const std::string& path) {
  const fs::path given(path);
  if (given.is_absolute()) return given.lexically_normal();
  return (fs::absolute(manifest).parent_path() / given).lexically_normal();
}

// Symbolic links are resolved on both sides: a link inside the folder that points out of it
// reads a file outside, which is what the check is for.
bool IsInsideFolder(const fs::path& folder, const fs::path& file) {
  std::error_code error;
  const fs::path real_folder = fs::weakly_canonical(folder, error);
  if (error) return false;
  const fs::path real_file = fs::weakly_canonical(file, error);
  if (error) return false;
  return std::mismatch(real_folder.begin(), real_folder.end(), real_file.begin(), real_file.end())
             .first == real_folder.end();
}

void RequireInsideManifestFolder(const fs::path& manifest,
                                 const fs::path& resolved,
                                 const ManifestRecord& m) {
  const fs::path folder = fs::absolute(manifest).parent_path();
  if (IsInsideFolder(folder, resolved)) return;
  const std::string& given = m.path.empty() ? m.archive : m.path;
  throw InputError(ExpectedFound("a local file inside the manifest's folder " + folder.string() +
                                     " (files elsewhere are read only with --allow-outside-paths)",
                                 DescribeJson(nlohmann::json(given))),
                   {manifest.string(), m.line, "record '" + m.id + "'"});
}

// ---- What an earlier build left in the dataset folder ----

struct EarlierDataset {
  std::set<std::string> listed;  // The image files ("images/CLASS/ID.png") its index lists.
};

// "images/CLASS/ID.png" with a valid class and image id: the only files a build deletes.
bool IsImagePathWocWrites(const std::string& relative) {
  const std::string prefix = std::string(kImagesFolder) + "/";
  const std::string suffix = ".png";
  if (relative.rfind(prefix, 0) != 0 || relative.size() < prefix.size() + suffix.size() ||
      relative.compare(relative.size() - suffix.size(), suffix.size(), suffix) != 0) {
    return false;
  }
  const std::string rest =
      relative.substr(prefix.size(), relative.size() - prefix.size() - suffix.size());
  const auto slash = rest.find('/');
  return slash != std::string::npos && IsSafeName(rest.substr(0, slash)) &&
         IsValidImageId(rest.substr(slash + 1));
}

// The image paths of an index woc wrote, or nullopt for a missing file or one that is not such
// an index (a line that is not an object with a string "id" and a "path" woc writes).
std::optional<std::set<std::string>> ReadEarlierIndex(const fs::path& index) {
  std::error_code error;
  if (!fs::is_regular_file(index, error)) return std::nullopt;
  std::set<std::string> listed;
  try {
    std::istringstream lines(ReadFile(index));
    std::string line;
    while (std::getline(lines, line)) {
      if (line.empty()) continue;
      const nlohmann::json entry = ParseJson(line, {index.string()});
      if (!entry.is_object() || !entry.contains("id") || !entry["id"].is_string() ||
          !entry.contains("path") || !entry["path"].is_string() ||
          !IsImagePathWocWrites(entry["path"].get<std::string>())) {
        return std::nullopt;
      }
      listed.insert(entry["path"].get<std::string>());
    }
  } catch (const Error&) {
    return std::nullopt;
  }
  return listed;
}

bool IsSummaryWocWrote(const fs::path& summary) {
  std::error_code error;
  if (!fs::is_regular_file(summary, error)) return false;
  try {
    const nlohmann::json json = ReadJsonFile(summary);
    return json.is_object() && json.contains("woc_version") && json.contains("dataset");
  } catch (const Error&) {
    return false;
  }
}

// Reads what an earlier build left, and refuses a folder the build may not write in.
EarlierDataset InspectDatasetFolder(const fs::path& out, bool force) {
  EarlierDataset earlier;
  std::error_code error;
  if (!fs::exists(out, error)) return earlier;
  if (!fs::is_directory(out, error)) {
    throw UsageError(ExpectedFound("a folder for the dataset", "a file that is no folder"),
                     {out.string()});
  }
  if (fs::is_empty(out, error)) return earlier;
  const fs::path index = out / kIndexName;
  const fs::path summary = out / kDatasetSummaryName;
  std::optional<std::set<std::string>> listed = ReadEarlierIndex(index);
  if (listed) earlier.listed = std::move(*listed);
  if (listed || IsSummaryWocWrote(summary)) return earlier;
  if (!force) {
    throw UsageError("the folder is not empty and is no woc dataset (it has no " +
                         std::string(kIndexName) + " or " + kDatasetSummaryName +
                         " written by woc); to add the dataset beside its files, pass --force "
                         "(woc deletes no file it did not write)",
                     {out.string()});
  }
  for (const fs::path& own : {index, summary}) {
    if (fs::exists(own, error)) {
      throw UsageError(
          "exists but was not written by woc, and even --force does not overwrite "
          "it: move it away first",
          {own.string()});
    }
  }
  return earlier;
}

// For a temporary file of WriteAtomically, "DIR/.NAME.tmp-PID-N", the file it was for, "DIR/NAME".
std::optional<std::string> TargetOfTemporary(const std::string& relative) {
  const fs::path path(relative);
  const std::string name = path.filename().string();
  const auto tmp = name.rfind(".tmp-");
  if (name.empty() || name[0] != '.' || tmp == std::string::npos || tmp < 2) return std::nullopt;
  return (path.parent_path() / name.substr(1, tmp - 1)).generic_string();
}

struct Record {
  ManifestRecord manifest_record;
  fs::path manifest;
  fs::path local_path;  // Resolved `path` or `archive`.
  std::string origin;   // For reports.
  bool rejected = false;
  std::string reject_reason;
  std::set<size_t> rejected_boxes;
  std::map<size_t, std::string> rejected_box_reasons;
};

Json OriginJson(const Record& record) {
  const ManifestRecord& m = record.manifest_record;
  Json origin = Json::object();
  if (!m.url.empty()) {
    origin["url"] = m.url;
  } else if (!m.path.empty()) {
    origin["path"] = Utf8ForJson(record.local_path.string());
  } else {
    origin["archive"] = Utf8ForJson(record.local_path.string());
    origin["member"] = m.member;
  }
  return origin;
}

// ---- Images ----

struct ImageOut {
  std::string id;
  size_t record = 0;
  int box = -1;   // Index into the record's boxes; -1 for the whole image.
  cv::Rect crop;  // In source pixels; empty for the whole image.
  int width = 0;
  int height = 0;
  std::string sha256;  // Of the PNG.
  uint64_t phash = 0;
  std::string relative_path;
};

struct RecordResult {
  bool attempted = false;
  std::optional<Failure> failure;
  long http_status = 0;
  std::string source_sha256;
  std::vector<ImageOut> images;
  std::vector<std::pair<std::string, Failure>> crop_failures;  // (image id, failure)
};

std::string BoxText(const cv::Rect& rect) {
  return "[" + std::to_string(rect.x) + ", " + std::to_string(rect.y) + ", " +
         std::to_string(rect.x + rect.width) + ", " + std::to_string(rect.y + rect.height) + "]";
}

// The box widened by the margin on each side, clipped to the image; empty when the box lies
// outside the image.
cv::Rect CropRect(const PixelBox& box, double margin, const cv::Size& size) {
  const int dx = static_cast<int>(std::lround(margin * box.width()));
  const int dy = static_cast<int>(std::lround(margin * box.height()));
  const cv::Rect inside(0, 0, size.width, size.height);
  const cv::Rect original(box.x_min, box.y_min, box.width(), box.height());
  if ((original & inside).empty()) return {};
  const cv::Rect widened(
      box.x_min - dx, box.y_min - dy, box.width() + 2 * dx, box.height() + 2 * dy);
  return widened & inside;
}

// Writes the PNG unless the file already holds exactly these bytes; returns whether it wrote.
bool WriteImageFile(const fs::path& path, const std::vector<uchar>& png, const std::string& sha) {
  std::error_code error;
  if (fs::is_regular_file(path, error) &&
      static_cast<size_t>(fs::file_size(path, error)) == png.size() && Sha256OfFile(path) == sha) {
    return false;
  }
  WriteFileAtomically(path,
                      std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
  return true;
}

class Builder {
 public:
  Builder(const std::vector<fs::path>& manifests,
          const DatasetBuildOptions& options,
          ProgressReporter* progress,
          const CancellationToken* cancel)
      : manifests_(manifests), options_(options), progress_(progress), cancel_(cancel) {}

  DatasetBuildSummary Run() {
    const internal::Stopwatch total;
    summary_.out_dir = options_.out_dir;
    if (options_.cache_dir.empty()) {
      fs::path out = fs::absolute(options_.out_dir).lexically_normal();
      if (out.has_parent_path() && out.filename().empty()) out = out.parent_path();  // "a/b/".
      summary_.cache_dir = out.parent_path() / ".cache";
    } else {
      summary_.cache_dir = options_.cache_dir;
    }
    summary_.rejects_file = options_.rejects_file;
    summary_.manifests = manifests_;
    ReadInputs();
    ApplyRejects();
    earlier_ = InspectDatasetFolder(options_.out_dir, options_.force);
    internal::Stopwatch step;
    Fetch();
    summary_.fetch_seconds = step.Seconds();
    step.Restart();
    OpenArchives();
    ProcessRecords();
    summary_.image_seconds = step.Seconds();
    CollectFailures();
    std::vector<ImageOut> images = CollectImages();
    RemoveExactDuplicates(images);
    const std::vector<std::string> splits = GroupAndSplit(images);
    WriteDataset(images, splits);
    summary_.total_seconds = total.Seconds();
    WriteFileAtomically(
        options_.out_dir / kDatasetSummaryName,
        summary_.ToJson().dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    return summary_;
  }

 private:
  void ReadInputs() {
    std::map<std::string, std::pair<std::string, int>> first_seen;
    for (const fs::path& path : manifests_) {
      Manifest manifest = ReadManifest(path);
      for (ManifestRecord& m : manifest.records) {
        const auto [it, inserted] = first_seen.emplace(m.id, std::make_pair(path.string(), m.line));
        if (!inserted) {
          throw InputError("id '" + m.id + "' is used again (first in " + it->second.first + ":" +
                               std::to_string(it->second.second) + ")",
                           {path.string(), m.line});
        }
        Record record;
        record.manifest = path;
        if (!m.path.empty()) record.local_path = ResolveLocal(path, m.path);
        if (!m.archive.empty()) record.local_path = ResolveLocal(path, m.archive);
        if (!record.local_path.empty() && !options_.allow_outside_paths) {
          RequireInsideManifestFolder(path, record.local_path, m);
        }
        record.origin = !m.url.empty()    ? m.url
                        : !m.path.empty() ? record.local_path.string()
                                          : record.local_path.string() + ":" + m.member;
        record.rejected = m.rejected;
        record.reject_reason =
            m.reject_reason.empty() ? "rejected in the manifest" : m.reject_reason;
        record.manifest_record = std::move(m);
        index_of_id_[record.manifest_record.id] = records_.size();
        records_.push_back(std::move(record));
      }
    }
    summary_.records = records_.size();
  }

  void ApplyRejects() {
    if (!options_.rejects_file.empty()) {
      for (const RejectEntry& entry : ReadRejects(options_.rejects_file)) {
        const auto separator = entry.id.find(kCropSeparator);
        const std::string record_id = entry.id.substr(0, separator);
        const auto it = index_of_id_.find(record_id);
        if (it == index_of_id_.end()) {
          summary_.unknown_rejects.push_back(entry.id);
          continue;
        }
        Record& record = records_[it->second];
        const std::string reason =
            entry.reason.empty() ? "rejected in " + options_.rejects_file.string() : entry.reason;
        if (separator == std::string::npos) {
          record.rejected = true;
          record.reject_reason = reason;
          continue;
        }
        const size_t box = std::stoul(entry.id.substr(separator + 1));
        if (box >= record.manifest_record.boxes.size()) {
          summary_.unknown_rejects.push_back(entry.id);
          continue;
        }
        record.rejected_boxes.insert(box);
        record.rejected_box_reasons[box] = reason;
      }
    }
    for (const Record& record : records_) {
      SourceStats& stats =
          summary_.per_source[std::string(ToString(record.manifest_record.source))];
      ++stats.records;
      if (record.rejected) {
        ++stats.rejected;
        ++summary_.rejected;
        Drop(record.manifest_record.id,
             record.manifest_record.class_name,
             DropReason::kRejected,
             record.reject_reason);
      } else {
        for (const auto& [box, reason] : record.rejected_box_reasons) {
          Drop(CropId(record.manifest_record.id, box),
               record.manifest_record.class_name,
               DropReason::kRejected,
               reason);
        }
      }
    }
  }

  void Drop(const std::string& id,
            const std::string& class_name,
            DropReason reason,
            std::string detail) {
    summary_.dropped.push_back(DroppedImage{id, class_name, reason, std::move(detail)});
    ++summary_.dropped_by_reason[std::string(ToString(reason))];
  }

  void Fetch() {
    std::vector<FetchRequest> requests;
    for (size_t i = 0; i < records_.size(); ++i) {
      const ManifestRecord& m = records_[i].manifest_record;
      if (records_[i].rejected || m.url.empty()) continue;
      request_of_record_[i] = requests.size();
      requests.push_back(FetchRequest{m.url, m.sha256});
    }
    if (requests.empty()) return;  // Local records only: no cache folder is made.
    cache_ = std::make_unique<DownloadCache>(summary_.cache_dir);
    FetchSummary fetched = FetchUrls(requests, *cache_, options_.fetch, progress_, cancel_);
    std::set<std::string> distinct;
    for (const FetchRequest& request : requests) distinct.insert(request.url);
    summary_.urls = distinct.size();
    summary_.urls_from_cache = fetched.from_cache;
    summary_.urls_downloaded = fetched.downloaded;
    summary_.transfers = fetched.transfers;
    summary_.retries = fetched.retries;
    summary_.bytes_downloaded = fetched.bytes_downloaded;
    fetch_results_ = std::move(fetched.results);
  }

  void OpenArchives() {
    for (const Record& record : records_) {
      if (record.rejected || record.manifest_record.archive.empty()) continue;
      const std::string key = record.local_path.string();
      if (archives_.count(key) != 0 || archive_errors_.count(key) != 0) continue;
      std::error_code error;
      if (!fs::is_regular_file(record.local_path, error)) {
        archive_errors_[key] = Failure{FailureReason::kMissingFile, "no archive " + key};
        continue;
      }
      try {
        archives_.emplace(key, std::make_unique<TarIndex>(record.local_path));
      } catch (const Error& open_error) {
        archive_errors_[key] = Failure{FailureReason::kIoError, open_error.what()};
      }
    }
  }

  SourceBytes ReadSource(size_t index) {
    const Record& record = records_[index];
    const ManifestRecord& m = record.manifest_record;
    const int64_t max_bytes = options_.fetch.max_bytes;
    SourceBytes source;
    if (!m.url.empty()) {
      const FetchResult& fetched = fetch_results_[request_of_record_.at(index)];
      source.http_status = fetched.http_status;
      if (!fetched.ok) {
        source.failure = fetched.failure;
        return source;
      }
      return WithStatus(ReadLocalFile(cache_->BlobPath(fetched.entry.sha256), max_bytes),
                        fetched.http_status);
    }
    if (!m.path.empty()) {
      source = ReadLocalFile(record.local_path, max_bytes);
    } else {
      const std::string key = record.local_path.string();
      if (const auto error = archive_errors_.find(key); error != archive_errors_.end()) {
        source.failure = error->second;
        return source;
      }
      const TarIndex& archive = *archives_.at(key);
      const std::optional<TarMember> member = archive.Find(m.member);
      if (!member) {
        source.failure =
            Failure{FailureReason::kMissingFile, "no member '" + m.member + "' in " + key};
        return source;
      }
      if (static_cast<int64_t>(member->size) > max_bytes) {
        source.failure = Failure{FailureReason::kTooLarge,
                                 std::to_string(member->size) + " bytes exceeds the cap of " +
                                     std::to_string(max_bytes)};
        return source;
      }
      try {
        source.bytes = archive.Read(*member, static_cast<uint64_t>(max_bytes));
      } catch (const Error& read_error) {
        source.failure = Failure{FailureReason::kTruncated, read_error.what()};
      }
    }
    return source;
  }

  static SourceBytes WithStatus(SourceBytes source, long status) {
    source.http_status = status;
    return source;
  }

  void ProcessRecords() {
    results_.assign(records_.size(), RecordResult{});
    std::vector<size_t> todo;
    for (size_t i = 0; i < records_.size(); ++i) {
      if (!records_[i].rejected) todo.push_back(i);
    }
    if (progress_ != nullptr) progress_->Start("images", todo.size());
    try {
      internal::ParallelFor(
          todo.size(),
          options_.workers,
          [&](size_t k) {
            ProcessRecord(todo[k]);
            if (progress_ != nullptr) progress_->Advance();
          },
          [this] { return cancel_ != nullptr && cancel_->IsCancelled(); });
    } catch (...) {
      // The progress line ends before the error is reported, as it does on success.
      if (progress_ != nullptr) progress_->Finish();
      throw;
    }
    if (progress_ != nullptr) progress_->Finish();
    if (cancel_ != nullptr) {
      cancel_->ThrowIfCancelled("downloads are kept in the cache " + summary_.cache_dir.string() +
                                "; the index was not changed");
    }
  }

  void ProcessRecord(size_t index) {
    const Record& record = records_[index];
    const ManifestRecord& m = record.manifest_record;
    RecordResult& result = results_[index];
    result.attempted = true;
    SourceBytes source = ReadSource(index);
    result.http_status = source.http_status;
    if (source.failure) {
      result.failure = source.failure;
      return;
    }
    result.source_sha256 = Sha256Hex(source.bytes);
    if (!m.sha256.empty() && m.url.empty()) {
      std::string expected = m.sha256;
      for (char& c : expected) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      if (expected != result.source_sha256) {
        result.failure = Failure{FailureReason::kSha256Mismatch,
                                 "the file is " + ExpectedFound(expected, result.source_sha256)};
        return;
      }
    }
    DecodedImage decoded = DecodeImageChecked(source.bytes, options_.limits, m.boxes.empty());
    source.bytes.clear();
    source.bytes.shrink_to_fit();
    if (!decoded.ok()) {
      result.failure = decoded.failure;
      return;
    }
    if (m.boxes.empty()) {
      result.failure = Emit(index, m.id, -1, cv::Rect(), decoded.image, result);
      return;
    }
    for (size_t b = 0; b < m.boxes.size(); ++b) {
      if (record.rejected_boxes.count(b) != 0) continue;
      const std::string id = CropId(m.id, b);
      const cv::Rect rect = CropRect(m.boxes[b], options_.crop_margin, decoded.image.size());
      const PixelBox& box = m.boxes[b];
      const cv::Rect box_rect(box.x_min, box.y_min, box.width(), box.height());
      if (rect.empty()) {
        result.crop_failures.emplace_back(
            id,
            Failure{FailureReason::kBadCrop,
                    "box " + BoxText(box_rect) + " lies outside the " +
                        std::to_string(decoded.image.cols) + "x" +
                        std::to_string(decoded.image.rows) + " image"});
        continue;
      }
      if (rect.width < options_.limits.min_width_px ||
          rect.height < options_.limits.min_height_px) {
        result.crop_failures.emplace_back(
            id,
            Failure{FailureReason::kTooSmall,
                    "crop " + BoxText(rect) + " is " + std::to_string(rect.width) + "x" +
                        std::to_string(rect.height) + ", below the minimum " +
                        std::to_string(options_.limits.min_width_px) + "x" +
                        std::to_string(options_.limits.min_height_px)});
        continue;
      }
      if (auto failure = Emit(index, id, static_cast<int>(b), rect, decoded.image(rect), result)) {
        result.crop_failures.emplace_back(id, std::move(*failure));
      }
    }
    if (result.images.empty() && !result.crop_failures.empty()) {
      // No box gave an image: the record itself failed, for the first box's reason.
      result.failure = result.crop_failures.front().second;
      result.failure->detail = result.crop_failures.front().first + ": " + result.failure->detail;
      result.crop_failures.clear();
    }
  }

  // Writes one image and adds it to `result`; returns the failure when a file woc did not write
  // is in its place.
  std::optional<Failure> Emit(size_t index,
                              const std::string& id,
                              int box,
                              const cv::Rect& crop,
                              const cv::Mat& pixels,
                              RecordResult& result) {
    const ManifestRecord& m = records_[index].manifest_record;
    cv::Mat image = pixels;
    const int longer = std::max(image.cols, image.rows);
    if (options_.resize_max_side_px > 0 && longer > options_.resize_max_side_px) {
      const double scale = static_cast<double>(options_.resize_max_side_px) / longer;
      cv::Mat resized;
      cv::resize(image,
                 resized,
                 cv::Size(std::max(1, static_cast<int>(std::lround(image.cols * scale))),
                          std::max(1, static_cast<int>(std::lround(image.rows * scale)))),
                 0,
                 0,
                 cv::INTER_AREA);
      image = resized;
    }
    std::vector<uchar> png;
    if (!cv::imencode(".png", image, png, {cv::IMWRITE_PNG_COMPRESSION, 3})) {
      throw IoError("OpenCV cannot encode PNG", {"", 0, "image '" + id + "'"});
    }
    ImageOut out;
    out.id = id;
    out.record = index;
    out.box = box;
    out.crop = crop;
    out.width = image.cols;
    out.height = image.rows;
    out.sha256 = Sha256Hex(std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
    out.phash = PerceptualHash(image);
    // Both parts were validated (record ids and class names by the manifest parser); the check
    // keeps it so if that ever changes.
    WOC_CHECK(IsSafeName(m.class_name) && IsValidImageId(id), "unsafe output name " + id);
    out.relative_path = std::string(kImagesFolder) + "/" + m.class_name + "/" + id + ".png";
    const fs::path target = options_.out_dir / out.relative_path;
    if (IsForeignFile(target, out.relative_path, out.sha256)) {
      return Failure{FailureReason::kIoError,
                     target.string() + " is a file woc did not write (no earlier " +
                         std::string(kIndexName) + " lists it); it was left alone"};
    }
    if (WriteImageFile(target, png, out.sha256)) {
      std::lock_guard<std::mutex> lock(written_mutex_);
      written_.insert(out.relative_path);
    }
    result.images.push_back(std::move(out));
    return std::nullopt;
  }

  // A file other than this image that no earlier index listed is not woc's to overwrite.
  bool IsForeignFile(const fs::path& target, const std::string& relative, const std::string& sha) {
    std::error_code error;
    if (!fs::exists(fs::symlink_status(target, error)) || earlier_.listed.count(relative) != 0) {
      return false;
    }
    return !fs::is_regular_file(fs::symlink_status(target, error)) || Sha256OfFile(target) != sha;
  }

  void CollectFailures() {
    for (size_t i = 0; i < records_.size(); ++i) {
      const RecordResult& result = results_[i];
      if (!result.attempted) continue;
      const Record& record = records_[i];
      const ManifestRecord& m = record.manifest_record;
      SourceStats& stats = summary_.per_source[std::string(ToString(m.source))];
      const auto add = [&](const std::string& id, const Failure& failure) {
        BuildFailure entry;
        entry.id = id;
        entry.class_name = m.class_name;
        entry.source = std::string(ToString(m.source));
        entry.manifest = record.manifest.string();
        entry.line = m.line;
        entry.origin = record.origin;
        entry.failure = failure;
        entry.http_status = result.http_status;
        summary_.failures.push_back(std::move(entry));
        ++summary_.failures_by_reason[std::string(ToString(failure.reason))];
      };
      if (result.failure) {
        ++stats.failed;
        ++summary_.failed_records;
        add(m.id, *result.failure);
      } else {
        ++stats.usable;
      }
      for (const auto& [id, failure] : result.crop_failures) add(id, failure);
    }
  }

  std::vector<ImageOut> CollectImages() {
    std::vector<ImageOut> images;
    for (RecordResult& result : results_) {
      for (ImageOut& image : result.images) images.push_back(std::move(image));
    }
    std::sort(images.begin(), images.end(), [](const ImageOut& a, const ImageOut& b) {
      return a.id < b.id;
    });
    return images;
  }

  const std::string& ClassOf(const ImageOut& image) const {
    return records_[image.record].manifest_record.class_name;
  }

  // Keeps the smallest id of each set of identical images (`images` is sorted by id).
  void RemoveExactDuplicates(std::vector<ImageOut>& images) {
    std::map<std::string, size_t> first_with_hash;
    std::vector<ImageOut> kept;
    for (ImageOut& image : images) {
      const auto [it, inserted] = first_with_hash.emplace(image.sha256, kept.size());
      if (inserted) {
        kept.push_back(std::move(image));
        continue;
      }
      const ImageOut& original = kept[it->second];
      DuplicatePair pair;
      pair.kept = original.id;
      pair.other = image.id;
      pair.cross_class = ClassOf(original) != ClassOf(image);
      summary_.duplicates.push_back(pair);
      Drop(image.id,
           ClassOf(image),
           DropReason::kDuplicate,
           "same pixels as " + original.id +
               (pair.cross_class ? " (class " + ClassOf(original) + ")" : ""));
    }
    images = std::move(kept);
  }

  // Groups images (near duplicates, crops of one record), resolves leaks, splits. Returns the
  // split per image ("" = dropped).
  std::vector<std::string> GroupAndSplit(std::vector<ImageOut>& images) {
    const size_t n = images.size();
    std::vector<size_t> parent(n);
    std::iota(parent.begin(), parent.end(), size_t{0});
    const std::function<size_t(size_t)> find = [&](size_t i) {
      while (parent[i] != i) i = parent[i] = parent[parent[i]];
      return i;
    };
    const auto unite = [&](size_t a, size_t b) {
      a = find(a);
      b = find(b);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    };
    std::map<size_t, size_t> first_of_record;
    for (size_t i = 0; i < n; ++i) {
      const auto [it, inserted] = first_of_record.emplace(images[i].record, i);
      if (!inserted) unite(it->second, i);
    }
    struct NearPair {
      size_t a, b;
      int distance;
    };
    std::vector<NearPair> near;
    if (options_.near_duplicate_distance >= 0) {
      for (size_t i = 0; i < n; ++i) {
        for (size_t j = i + 1; j < n; ++j) {
          if (images[i].record == images[j].record) continue;
          const int distance = HammingDistance(images[i].phash, images[j].phash);
          if (distance <= options_.near_duplicate_distance) {
            near.push_back({i, j, distance});
            unite(i, j);
          }
        }
      }
    }
    // Groups in order of their smallest member (images are sorted by id).
    std::map<size_t, std::vector<size_t>> groups;
    for (size_t i = 0; i < n; ++i) groups[find(i)].push_back(i);

    std::vector<std::string> split(n);
    std::vector<bool> leaked(n, false);
    std::vector<SplitUnit> units;
    std::vector<size_t> unit_root;
    for (const auto& [root, members] : groups) {
      std::string winner;
      for (const char* candidate : kSplitPriority) {
        for (const size_t i : members) {
          if (FixedSplit(images[i]) == candidate) winner = candidate;
        }
        if (!winner.empty()) break;
      }
      size_t kept = 0;
      std::string first_winner_id;
      for (const size_t i : members) {
        if (!winner.empty() && FixedSplit(images[i]) == winner && first_winner_id.empty()) {
          first_winner_id = images[i].id;
        }
      }
      for (const size_t i : members) {
        const std::string fixed = FixedSplit(images[i]);
        if (!fixed.empty() && fixed != winner) {
          leaked[i] = true;
          continue;
        }
        ++kept;
      }
      SplitUnit unit;
      unit.key = images[members.front()].id;
      for (const size_t i : members) {
        if (!leaked[i]) {
          unit.key = images[i].id;
          unit.class_name = ClassOf(images[i]);
          unit.source = std::string(ToString(records_[images[i].record].manifest_record.source));
          break;
        }
      }
      unit.fixed_split = winner;
      unit.size = kept;
      units.push_back(unit);
      unit_root.push_back(root);
    }
    const std::vector<std::string> unit_splits = AssignSplits(units, options_.split);
    std::map<size_t, std::string> split_of_root;
    for (size_t u = 0; u < units.size(); ++u) split_of_root[unit_root[u]] = unit_splits[u];
    for (size_t i = 0; i < n; ++i) split[i] = leaked[i] ? "" : split_of_root[find(i)];

    const auto split_or_dropped = [&](size_t i) { return split[i]; };
    for (const NearPair& pair : near) {
      DuplicatePair entry;
      // The kept side of a pair is the one that is not a leak, else the smaller id.
      const bool swap = leaked[pair.a] && !leaked[pair.b];
      const size_t kept = swap ? pair.b : pair.a;
      const size_t other = swap ? pair.a : pair.b;
      entry.kept = images[kept].id;
      entry.other = images[other].id;
      entry.distance = pair.distance;
      entry.cross_class = ClassOf(images[kept]) != ClassOf(images[other]);
      entry.kept_split = split_or_dropped(kept);
      entry.other_split = split_or_dropped(other);
      if (leaked[other] && !leaked[kept]) {
        entry.other_split = FixedSplit(images[other]);
        summary_.leaks.push_back(entry);
      } else {
        summary_.near_duplicates.push_back(entry);
      }
    }
    for (size_t i = 0; i < n; ++i) {
      if (leaked[i]) {
        const size_t root = find(i);
        std::string partner;
        for (const NearPair& pair : near) {
          const size_t other = pair.a == i ? pair.b : pair.b == i ? pair.a : n;
          if (other < n && !leaked[other]) {
            partner = images[other].id + " (" + split[other] + ", distance " +
                      std::to_string(pair.distance) + ")";
            break;
          }
        }
        if (partner.empty()) partner = "the group of " + images[root].id;
        Drop(images[i].id,
             ClassOf(images[i]),
             DropReason::kLeak,
             "manifest split " + FixedSplit(images[i]) + ", but a near duplicate of " + partner);
      } else if (split[i].empty()) {
        Drop(images[i].id,
             ClassOf(images[i]),
             DropReason::kSurplus,
             "beyond the split counts of class " + ClassOf(images[i]));
      }
    }
    return split;
  }

  std::string FixedSplit(const ImageOut& image) const {
    return records_[image.record].manifest_record.split;
  }

  void WriteDataset(const std::vector<ImageOut>& images, const std::vector<std::string>& splits) {
    std::string index;
    std::set<std::string> kept_paths;
    for (size_t i = 0; i < images.size(); ++i) {
      if (splits[i].empty()) continue;
      const ImageOut& image = images[i];
      const Record& record = records_[image.record];
      const ManifestRecord& m = record.manifest_record;
      Json line;
      line["id"] = image.id;
      line["class"] = m.class_name;
      line["split"] = splits[i];
      line["path"] = image.relative_path;
      line["sha256"] = image.sha256;
      line["source"] = ToString(m.source);
      if (image.box >= 0) {
        const cv::Rect& c = image.crop;
        const PixelBox& b = m.boxes[image.box];
        line["crop"] = {c.x, c.y, c.x + c.width, c.y + c.height};
        line["box"] = {b.x_min, b.y_min, b.x_max, b.y_max};
      } else {
        line["crop"] = nullptr;
        line["box"] = nullptr;
      }
      line["record"] = m.id;
      line["origin"] = OriginJson(record);
      line["source_sha256"] = results_[image.record].source_sha256;
      line["width"] = image.width;
      line["height"] = image.height;
      line["phash"] = FormatHash(image.phash);
      line["license"] = m.license;
      line["attribution"] = m.attribution;
      index += line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
      kept_paths.insert(image.relative_path);
      ++summary_.split_counts[m.class_name][splits[i]];
      ++summary_.images;
    }
    // The index first: a kill in between leaves stray files, never an index naming a deleted one.
    WriteFileAtomically(options_.out_dir / kIndexName, index);
    RemoveStaleImages(kept_paths);
  }

  // Deletes the files under DATASET/images that the new index does not list but the earlier
  // one did or this build wrote (dropped images, images of records that left the manifests),
  // and temporary files of killed runs for woc's files; then the class folders this left
  // empty. Whatever else is there, woc did not write, so it stays.
  void RemoveStaleImages(const std::set<std::string>& kept_paths) {
    const fs::path images = options_.out_dir / kImagesFolder;
    std::error_code error;
    if (!fs::is_directory(images, error)) return;
    const auto is_ours = [&](const std::string& relative) {
      return kept_paths.count(relative) != 0 || earlier_.listed.count(relative) != 0 ||
             written_.count(relative) != 0;
    };
    const auto is_stale = [&](const std::string& relative) {
      if (kept_paths.count(relative) != 0) return false;
      if (is_ours(relative)) return true;
      const std::optional<std::string> target = TargetOfTemporary(relative);
      return target && is_ours(*target);
    };
    std::vector<fs::path> stale;
    for (auto it = fs::recursive_directory_iterator(images, error);
         !error && it != fs::recursive_directory_iterator();
         it.increment(error)) {
      if (it->is_directory(error)) continue;
      if (is_stale(it->path().lexically_relative(options_.out_dir).generic_string())) {
        stale.push_back(it->path());
      }
    }
    std::set<fs::path> folders;
    for (const fs::path& path : stale) {
      if (fs::remove(path, error)) folders.insert(path.parent_path());
    }
    for (const fs::path& folder : folders) {
      if (fs::is_empty(folder, error)) fs::remove(folder, error);
    }
  }

  const std::vector<fs::path>& manifests_;
  const DatasetBuildOptions& options_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  DatasetBuildSummary summary_;
  EarlierDataset earlier_;
  std::mutex written_mutex_;
  std::set<std::string> written_;  // Image files this build wrote (relative to DATASET).
  std::vector<Record> records_;
  std::map<std::string, size_t> index_of_id_;
  std::map<size_t, size_t> request_of_record_;
  std::vector<FetchResult> fetch_results_;
  std::unique_ptr<DownloadCache> cache_;
  std::map<std::string, std::unique_ptr<TarIndex>> archives_;
  std::map<std::string, Failure> archive_errors_;
  std::vector<RecordResult> results_;
};

nlohmann::json PairJson(const DuplicatePair& pair) {
  nlohmann::json json;
  json["kept"] = pair.kept;
  json["other"] = pair.other;
  json["distance"] = pair.distance;
  json["cross_class"] = pair.cross_class;
  json["kept_split"] = pair.kept_split;
  json["other_split"] = pair.other_split;
  return json;
}

std::string Percent(double fraction) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << 100 * fraction << '%';
  return out.str();
}

}  // namespace

void SplitOptions::Check() const {
  if (train_count < 0 || test_count < 0) {
    throw UsageError(
        ExpectedFound("train and test counts of at least 0",
                      std::to_string(train_count) + " and " + std::to_string(test_count)));
  }
  const auto in_range = [](double f) { return f >= 0 && f <= 1; };
  if (!in_range(train_fraction) || !in_range(test_fraction) ||
      train_fraction + test_fraction > 1 + 1e-9) {
    throw UsageError(
        ExpectedFound("train and test fractions in [0, 1] summing to at most 1",
                      NumberText(train_fraction) + " and " + NumberText(test_fraction)));
  }
  if ((train_fraction > 0) != (test_fraction > 0)) {
    throw UsageError(ExpectedFound(
        "both a train and a test fraction (or neither)",
        "only the " + std::string(train_fraction > 0 ? "train" : "test") + " fraction"));
  }
}

std::vector<std::string> AssignSplits(const std::vector<SplitUnit>& units,
                                      const SplitOptions& options) {
  options.Check();
  std::vector<std::string> result(units.size());
  std::map<std::string, std::vector<size_t>> by_class;
  for (size_t i = 0; i < units.size(); ++i) by_class[units[i].class_name].push_back(i);
  const bool fractions = options.train_fraction > 0;
  for (const auto& [class_name, members] : by_class) {
    size_t fixed_train = 0, fixed_test = 0, fixed_total = 0, free_total = 0;
    std::map<std::string, std::vector<size_t>> strata;
    for (const size_t i : members) {
      const SplitUnit& unit = units[i];
      if (!unit.fixed_split.empty()) {
        result[i] = unit.fixed_split;
        fixed_total += unit.size;
        if (unit.fixed_split == "train") fixed_train += unit.size;
        if (unit.fixed_split == "test") fixed_test += unit.size;
      } else if (unit.size > 0) {
        strata[unit.source].push_back(i);
        free_total += unit.size;
      }
    }
    size_t train_total = static_cast<size_t>(options.train_count);
    size_t test_total = static_cast<size_t>(options.test_count);
    if (fractions) {
      const double all = static_cast<double>(fixed_total + free_total);
      train_total = static_cast<size_t>(std::llround(all * options.train_fraction));
      test_total = static_cast<size_t>(std::llround(all * options.test_fraction));
      test_total = std::min(
          test_total, fixed_total + free_total - std::min(train_total, fixed_total + free_total));
    }
    size_t train = train_total > fixed_train ? train_total - fixed_train : 0;
    size_t test = test_total > fixed_test ? test_total - fixed_test : 0;
    if (train + test > free_total) {
      const size_t wanted = train + test;
      train = static_cast<size_t>(
          std::llround(static_cast<double>(free_total) * static_cast<double>(train) / wanted));
      test = free_total - train;
    }
    std::vector<size_t> weights;
    for (const auto& [source, stratum] : strata) {
      size_t size = 0;
      for (const size_t i : stratum) size += units[i].size;
      weights.push_back(size);
    }
    const std::vector<size_t> taken = Apportion(train + test, weights);
    const std::vector<size_t> train_shares = Apportion(train, taken);
    size_t s = 0;
    for (auto& [source, stratum] : strata) {
      std::vector<std::pair<std::string, size_t>> order;
      for (const size_t i : stratum)
        order.emplace_back(Sha256Hex(options.seed + "\n" + units[i].key), i);
      std::sort(order.begin(), order.end());
      size_t train_left = train_shares[s];
      size_t test_left = taken[s] - train_shares[s];
      for (const auto& [hash, i] : order) {
        if (train_left > 0) {
          result[i] = "train";
          train_left -= std::min(train_left, units[i].size);
        } else if (test_left > 0) {
          result[i] = "test";
          test_left -= std::min(test_left, units[i].size);
        }
      }
      ++s;
    }
  }
  return result;
}

std::vector<RejectEntry> ReadRejects(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open rejects file", {path.string()});
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw IoError("cannot read rejects file", {path.string()});
  return ParseRejects(text.str(), path.string());
}

std::vector<RejectEntry> ParseRejects(std::string_view text, const std::string& source) {
  std::istringstream in{std::string(text)};
  std::vector<RejectEntry> entries;
  std::string line_text;
  int line = 0;
  while (std::getline(in, line_text)) {
    ++line;
    std::string content = Trim(line_text);
    if (content.empty() || content[0] == '#') continue;
    for (size_t i = 1; i < content.size(); ++i) {
      if (content[i] == '#' && std::isspace(static_cast<unsigned char>(content[i - 1]))) {
        content = Trim(content.substr(0, i));
        break;
      }
    }
    const auto space = content.find_first_of(" \t");
    RejectEntry entry;
    entry.id = content.substr(0, space);
    entry.reason = space == std::string::npos ? "" : Trim(content.substr(space));
    entry.line = line;
    if (!IsValidImageId(entry.id)) {
      throw InputError(ExpectedFound("a record id or image id (ID~N) at the start of the line",
                                     "'" + entry.id + "'"),
                       {source, line});
    }
    entries.push_back(std::move(entry));
  }
  return entries;
}

std::string_view ToString(DropReason reason) {
  switch (reason) {
    case DropReason::kRejected:
      return "rejected";
    case DropReason::kDuplicate:
      return "duplicate";
    case DropReason::kLeak:
      return "leak";
    case DropReason::kSurplus:
      return "surplus";
  }
  return "unknown";
}

DropReason DropReasonFromString(std::string_view text) {
  for (const DropReason reason :
       {DropReason::kRejected, DropReason::kDuplicate, DropReason::kLeak, DropReason::kSurplus}) {
    if (ToString(reason) == text) return reason;
  }
  throw InputError(ExpectedFound("a drop reason (rejected, duplicate, leak, surplus)",
                                 "'" + std::string(text) + "'"));
}

void DatasetBuildOptions::Check() const {
  if (out_dir.empty()) throw UsageError(ExpectedFound("a dataset folder to write", "none"));
  fetch.Check();
  limits.Check();
  split.Check();
  if (!(crop_margin >= 0 && crop_margin <= 1)) {
    throw UsageError(
        ExpectedFound("a crop margin in [0, 1] (a fraction of the box)", NumberText(crop_margin)));
  }
  if (resize_max_side_px < 0) {
    throw UsageError(ExpectedFound("a resize limit of 0 (off) or more pixels",
                                   std::to_string(resize_max_side_px)));
  }
  if (near_duplicate_distance < -1 || near_duplicate_distance > 64) {
    throw UsageError(ExpectedFound("a near-duplicate distance in -1 (off) .. 64",
                                   std::to_string(near_duplicate_distance)));
  }
  if (workers < 0)
    throw UsageError(ExpectedFound("workers of 0 (all cores) or more", std::to_string(workers)));
}

double SourceStats::SuccessRate() const {
  const size_t attempted = records - rejected;
  return attempted == 0 ? 1.0 : static_cast<double>(usable) / static_cast<double>(attempted);
}

std::string DatasetBuildSummary::BriefReport() const {
  std::ostringstream out;
  out << "dataset " << out_dir.string() << ": " << images << " images";
  if (!split_counts.empty()) {
    out << " (";
    bool first_class = true;
    for (const auto& [class_name, counts] : split_counts) {
      out << (first_class ? "" : "; ") << class_name << ":";
      first_class = false;
      for (const auto& [split, count] : counts) out << ' ' << count << ' ' << split;
    }
    out << ")";
  }
  out << "\nrecords: " << records << ", rejected " << rejected << ", failed " << failed_records;
  if (!failures_by_reason.empty()) {
    out << " (";
    bool first = true;
    for (const auto& [reason, count] : failures_by_reason) {
      out << (first ? "" : ", ") << reason << ' ' << count;
      first = false;
    }
    out << ")";
  }
  out << "\nsuccess per source:";
  for (const auto& [source, stats] : per_source) {
    out << ' ' << source << ' ' << Percent(stats.SuccessRate()) << " (" << stats.usable << '/'
        << stats.records - stats.rejected << ')';
  }
  out << "\ndownloads: " << urls << " URLs, " << urls_from_cache << " from the cache, "
      << urls_downloaded << " downloaded (" << bytes_downloaded << " bytes), " << retries
      << " retries\n";
  if (!dropped_by_reason.empty()) {
    out << "dropped:";
    for (const auto& [reason, count] : dropped_by_reason) out << ' ' << reason << ' ' << count;
    out << '\n';
  }
  if (!leaks.empty())
    out << "leaks resolved (near duplicates across splits): " << leaks.size() << '\n';
  if (!unknown_rejects.empty()) {
    out << "rejects naming no record: " << unknown_rejects.size() << '\n';
  }
  constexpr size_t kShown = 50;
  for (size_t i = 0; i < failures.size() && i < kShown; ++i) {
    const BuildFailure& failure = failures[i];
    out << "  failed " << failure.id << ": " << ToString(failure.failure.reason) << " ("
        << failure.failure.detail << ")\n";
  }
  if (failures.size() > kShown) {
    out << "  ... and " << failures.size() - kShown << " more in " << kDatasetSummaryName << '\n';
  }
  return out.str();
}

nlohmann::json DatasetBuildSummary::ToJson() const {
  nlohmann::json json;
  const BuildInfo& build = GetBuildInfo();
  json["woc_version"] = build.version;
  json["woc_commit"] = build.git_commit;
  json["dataset"] = Utf8ForJson(out_dir.string());
  json["cache"] = Utf8ForJson(cache_dir.string());
  json["rejects_file"] = Utf8ForJson(rejects_file.string());
  json["manifests"] = nlohmann::json::array();
  for (const fs::path& manifest : manifests) json["manifests"].push_back(Utf8ForJson(manifest.string()));
  json["records"] = records;
  json["rejected"] = rejected;
  json["failed_records"] = failed_records;
  json["images"] = images;
  json["per_source"] = nlohmann::json::object();
  for (const auto& [source, stats] : per_source) {
    json["per_source"][source] = {{"records", stats.records},
                                  {"rejected", stats.rejected},
                                  {"failed", stats.failed},
                                  {"usable", stats.usable},
                                  {"success_rate", stats.SuccessRate()}};
  }
  json["failures_by_reason"] = failures_by_reason;
  json["dropped_by_reason"] = dropped_by_reason;
  json["splits"] = split_counts;
  json["failures"] = nlohmann::json::array();
  for (const BuildFailure& failure : failures) {
    json["failures"].push_back({{"id", failure.id},
                                {"class", failure.class_name},
                                {"source", failure.source},
                                {"manifest", failure.manifest},
                                {"line", failure.line},
                                {"origin", failure.origin},
                                {"reason", ToString(failure.failure.reason)},
                                {"detail", Utf8ForJson(failure.failure.detail)},
                                {"http_status", failure.http_status}});
  }
  json["dropped"] = nlohmann::json::array();
  for (const DroppedImage& dropped_image : dropped) {
    json["dropped"].push_back({{"id", dropped_image.id},
                               {"class", dropped_image.class_name},
                               {"reason", ToString(dropped_image.reason)},
                               {"detail", Utf8ForJson(dropped_image.detail)}});
  }
  for (const auto& [key, pairs] : {std::pair{"duplicates", &duplicates},
                                   std::pair{"near_duplicates", &near_duplicates},
                                   std::pair{"leaks", &leaks}}) {
    json[key] = nlohmann::json::array();
    for (const DuplicatePair& pair : *pairs) json[key].push_back(PairJson(pair));
  }
  json["unknown_rejects"] = unknown_rejects;
  json["downloads"] = {{"urls", urls},
                       {"from_cache", urls_from_cache},
                       {"downloaded", urls_downloaded},
                       {"transfers", transfers},
                       {"retries", retries},
                       {"bytes", bytes_downloaded}};
  json["seconds"] = {{"fetch", fetch_seconds}, {"images", image_seconds}, {"total", total_seconds}};
  return json;
}

bool IsInsideManifestFolder(const fs::path& manifest, const std::string& path) {
  try {
    return IsInsideFolder(fs::absolute(manifest).parent_path(), ResolveLocal(manifest, path));
  } catch (const std::exception&) {
    return false;
  }
}

DatasetBuildSummary BuildDataset(const std::vector<fs::path>& manifests,
                                 const DatasetBuildOptions& options,
                                 ProgressReporter* progress,
                                 const CancellationToken* cancel) {
  options.Check();
  if (manifests.empty()) throw UsageError(ExpectedFound("at least one manifest", "none"));
  Builder builder(manifests, options, progress, cancel);
  return builder.Run();
}

}  // namespace woc
