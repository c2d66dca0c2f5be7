// Reading sources: the manifests and the rejects file into records, and each record's bytes.
#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>

#include "dataset/dataset_build_internal.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"

namespace woc {
namespace internal::dataset {
namespace {

namespace fs = std::filesystem;

std::string Trim(std::string_view text) {
  const auto start = text.find_first_not_of(" \t\r\n");
  if (start == std::string_view::npos) return "";
  const auto end = text.find_last_not_of(" \t\r\n");
  return std::string(text.substr(start, end - start + 1));
}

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
    result.bytes = ReadFile(path, kMaxImageFileBytes);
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

SourceBytes WithStatus(SourceBytes source, long status) {
  source.http_status = status;
  return source;
}

}  // namespace

std::vector<Record> ReadRecords(const std::vector<fs::path>& manifests, bool allow_outside_paths) {
  std::vector<Record> records;
  std::map<std::string, std::pair<std::string, int>> first_seen;
  for (const fs::path& path : manifests) {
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
      if (!record.local_path.empty() && !allow_outside_paths) {
        RequireInsideManifestFolder(path, record.local_path, m);
      }
      record.origin = !m.url.empty()    ? m.url
                      : !m.path.empty() ? record.local_path.string()
                                        : record.local_path.string() + ":" + m.member;
      record.rejected = m.rejected;
      record.reject_reason = m.reject_reason.empty() ? "rejected in the manifest" : m.reject_reason;
      record.manifest_record = std::move(m);
      records.push_back(std::move(record));
    }
  }
  return records;
}

void ApplyRejects(const fs::path& rejects_file,
                  std::vector<Record>& records,
                  DatasetBuildSummary& summary) {
  // Ids are unique (ReadRecords refuses a second use).
  std::map<std::string, size_t> index_of_id;
  for (size_t i = 0; i < records.size(); ++i) index_of_id[records[i].manifest_record.id] = i;
  if (!rejects_file.empty()) {
    for (const RejectEntry& entry : ReadRejects(rejects_file)) {
      const auto separator = entry.id.find(kCropSeparator);
      const std::string record_id = entry.id.substr(0, separator);
      const auto it = index_of_id.find(record_id);
      if (it == index_of_id.end()) {
        summary.unknown_rejects.push_back(entry.id);
        continue;
      }
      Record& record = records[it->second];
      const std::string reason =
          entry.reason.empty() ? "rejected in " + rejects_file.string() : entry.reason;
      if (separator == std::string::npos) {
        record.rejected = true;
        record.reject_reason = reason;
        continue;
      }
      const size_t box = std::stoul(entry.id.substr(separator + 1));
      if (box >= record.manifest_record.boxes.size()) {
        summary.unknown_rejects.push_back(entry.id);
        continue;
      }
      record.rejected_boxes.insert(box);
      record.rejected_box_reasons[box] = reason;
    }
  }
  for (const Record& record : records) {
    SourceStats& stats = summary.per_source[std::string(ToString(record.manifest_record.source))];
    ++stats.records;
    if (record.rejected) {
      ++stats.rejected;
      ++summary.rejected;
      AddDrop(summary,
              record.manifest_record.id,
              record.manifest_record.class_name,
              DropReason::kRejected,
              record.reject_reason);
    } else {
      for (const auto& [box, reason] : record.rejected_box_reasons) {
        AddDrop(summary,
                CropId(record.manifest_record.id, box),
                record.manifest_record.class_name,
                DropReason::kRejected,
                reason);
      }
    }
  }
}

void SourceReader::Fetch(DatasetBuildSummary& summary,
                         ProgressReporter* progress,
                         const CancellationToken* cancel) {
  std::vector<FetchRequest> requests;
  for (size_t i = 0; i < records_.size(); ++i) {
    const ManifestRecord& m = records_[i].manifest_record;
    if (records_[i].rejected || m.url.empty()) continue;
    request_of_record_[i] = requests.size();
    requests.push_back(FetchRequest{m.url, m.sha256});
  }
  if (requests.empty()) return;  // Local records only: no cache folder is made.
  cache_ = std::make_unique<DownloadCache>(summary.cache_dir);
  FetchSummary fetched = FetchUrls(requests, *cache_, options_.fetch, progress, cancel);
  std::set<std::string> distinct;
  for (const FetchRequest& request : requests) distinct.insert(request.url);
  summary.urls = distinct.size();
  summary.urls_from_cache = fetched.from_cache;
  summary.urls_downloaded = fetched.downloaded;
  summary.transfers = fetched.transfers;
  summary.retries = fetched.retries;
  summary.bytes_downloaded = fetched.bytes_downloaded;
  fetch_results_ = std::move(fetched.results);
}

void SourceReader::OpenArchives() {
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

SourceBytes SourceReader::Read(size_t index) const {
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
      source.failure = Failure{
          FailureReason::kTooLarge,
          std::to_string(member->size) + " bytes exceeds the cap of " + std::to_string(max_bytes)};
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

}  // namespace internal::dataset

namespace fs = std::filesystem;
using internal::dataset::IsInsideFolder;
using internal::dataset::IsValidImageId;
using internal::dataset::ResolveLocal;
using internal::dataset::Trim;

std::vector<RejectEntry> ReadRejects(const fs::path& path) {
  return ParseRejects(ReadFile(path, kMaxListFileBytes), path.string());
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

bool IsInsideManifestFolder(const fs::path& manifest, const std::string& path) {
  try {
    return IsInsideFolder(fs::absolute(manifest).parent_path(), ResolveLocal(manifest, path));
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace woc
