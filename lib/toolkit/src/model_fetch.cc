#include "woc/toolkit/model_fetch.h"

#include <curl/curl.h>
#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <thread>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/build_info.h"
#include "woc/runtime/error.h"
#include "woc/runtime/json_input.h"
#include "woc/runtime/sha256.h"

namespace woc {
namespace {

// The host could not be reached at all: FetchModel stops at once instead of trying every file.
class UnreachableError : public IoError {
 public:
  using IoError::IoError;
};

void InitCurlOnce() {
  static std::once_flag once;
  std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
}

std::string HostOf(const std::string& url) {
  const auto scheme_end = url.find("://");
  if (scheme_end == std::string::npos) return url;
  const auto host_begin = scheme_end + 3;
  return url.substr(host_begin, url.find('/', host_begin) - host_begin);
}

int64_t SizeOr0(const std::filesystem::path& path) {
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  return error ? 0 : static_cast<int64_t>(size);
}

struct Transfer {
  CURL* curl = nullptr;
  std::FILE* file = nullptr;
  int64_t offset = 0;  // Bytes in the partial file when this attempt began.
  bool status_checked = false;
  bool restarted = false;  // The server ignored the range request and sent the whole file.
  bool write_failed = false;
  int64_t received = 0;
  ProgressReporter* progress = nullptr;
  const CancellationToken* cancel = nullptr;
};

size_t WriteBody(char* data, size_t size, size_t count, void* user) {
  Transfer& transfer = *static_cast<Transfer*>(user);
  const size_t bytes = size * count;
  if (!transfer.status_checked) {
    transfer.status_checked = true;
    long status = 0;
    curl_easy_getinfo(transfer.curl, CURLINFO_RESPONSE_CODE, &status);
    if (transfer.offset > 0 && status == 200) {
      // The partial file is replaced: appending a whole file to part of it would corrupt it.
      if (std::fflush(transfer.file) != 0 || ::ftruncate(::fileno(transfer.file), 0) != 0) {
        transfer.write_failed = true;
        return 0;
      }
      transfer.restarted = true;
    }
  }
  if (std::fwrite(data, 1, bytes, transfer.file) != bytes) {
    transfer.write_failed = true;
    return 0;
  }
  transfer.received += static_cast<int64_t>(bytes);
  if (transfer.progress != nullptr) transfer.progress->Advance(bytes);
  return bytes;
}

int OnProgress(void* user, curl_off_t, curl_off_t, curl_off_t, curl_off_t) {
  const Transfer& transfer = *static_cast<Transfer*>(user);
  return transfer.cancel != nullptr && transfer.cancel->IsCancelled() ? 1 : 0;
}

struct AttemptOutcome {
  CURLcode code = CURLE_OK;
  long http_status = 0;
  bool connected = false;
  bool restarted = false;
  bool write_failed = false;
  int64_t received = 0;
  std::string message;
};

AttemptOutcome TransferOnce(const std::string& url, const std::filesystem::path& part,
                            const ModelFetchOptions& options, ProgressReporter* progress,
                            const CancellationToken* cancel) {
  Transfer transfer;
  transfer.offset = SizeOr0(part);
  transfer.progress = progress;
  transfer.cancel = cancel;
  transfer.file = std::fopen(part.c_str(), "ab");
  if (transfer.file == nullptr) {
    throw IoError("cannot open the partial download for writing", {part.string()});
  }
  std::unique_ptr<CURL, void (*)(CURL*)> curl(curl_easy_init(), curl_easy_cleanup);
  WOC_CHECK(curl != nullptr, "curl_easy_init");
  transfer.curl = curl.get();
  char error_buffer[CURL_ERROR_SIZE] = "";
  const std::string user_agent = "woc/" + GetBuildInfo().version;
  CURL* handle = curl.get();
  curl_easy_setopt(handle, CURLOPT_URL, url.c_str());
  curl_easy_setopt(handle, CURLOPT_PROTOCOLS_STR, "http,https,ftp,file");
  curl_easy_setopt(handle, CURLOPT_REDIR_PROTOCOLS_STR, "http,https,ftp");
  curl_easy_setopt(handle, CURLOPT_FOLLOWLOCATION, 1L);
  curl_easy_setopt(handle, CURLOPT_MAXREDIRS, 10L);
  curl_easy_setopt(handle, CURLOPT_FAILONERROR, 1L);
  curl_easy_setopt(handle, CURLOPT_NOSIGNAL, 1L);
  curl_easy_setopt(handle, CURLOPT_USERAGENT, user_agent.c_str());
  curl_easy_setopt(handle, CURLOPT_ERRORBUFFER, error_buffer);
  curl_easy_setopt(handle, CURLOPT_CONNECTTIMEOUT, options.connect_timeout_seconds);
  // Fewer than 1 byte/s over the stall time aborts the transfer.
  curl_easy_setopt(handle, CURLOPT_LOW_SPEED_LIMIT, 1L);
  curl_easy_setopt(handle, CURLOPT_LOW_SPEED_TIME, options.stall_timeout_seconds);
  curl_easy_setopt(handle, CURLOPT_WRITEFUNCTION, WriteBody);
  curl_easy_setopt(handle, CURLOPT_WRITEDATA, &transfer);
  curl_easy_setopt(handle, CURLOPT_NOPROGRESS, 0L);
  curl_easy_setopt(handle, CURLOPT_XFERINFOFUNCTION, OnProgress);
  curl_easy_setopt(handle, CURLOPT_XFERINFODATA, &transfer);
  if (transfer.offset > 0) {
    curl_easy_setopt(handle, CURLOPT_RESUME_FROM_LARGE, static_cast<curl_off_t>(transfer.offset));
  }

  AttemptOutcome outcome;
  outcome.code = curl_easy_perform(handle);
  curl_easy_getinfo(handle, CURLINFO_RESPONSE_CODE, &outcome.http_status);
  double connect_seconds = 0;
  curl_easy_getinfo(handle, CURLINFO_CONNECT_TIME, &connect_seconds);
  outcome.connected = connect_seconds > 0 || transfer.received > 0;
  outcome.message = error_buffer[0] != '\0' ? error_buffer : curl_easy_strerror(outcome.code);
  outcome.restarted = transfer.restarted;
  outcome.received = transfer.received;
  outcome.write_failed = transfer.write_failed;
  if (std::fclose(transfer.file) != 0) outcome.write_failed = true;
  return outcome;
}

void SyncAndRename(const std::filesystem::path& part, const std::filesystem::path& target) {
  const int fd = ::open(part.c_str(), O_RDONLY);
  if (fd < 0 || ::fsync(fd) != 0) {
    if (fd >= 0) ::close(fd);
    throw IoError("cannot flush the download to disk", {part.string()});
  }
  ::close(fd);
  std::error_code error;
  std::filesystem::rename(part, target, error);
  if (error) throw IoError("cannot rename the download: " + error.message(), {target.string()});
}

std::string KeptMessage(const std::filesystem::path& part) {
  return std::to_string(SizeOr0(part)) + " bytes are kept in " + part.string() +
         "; run again to resume";
}

// Checks a complete download against its description; a mismatch deletes it.
void VerifyDownload(const std::string& url, const std::filesystem::path& part,
                    const ModelFile& expected, DownloadResult& result) {
  const auto reject = [&](const std::string& what) {
    std::error_code ignored;
    std::filesystem::remove(part, ignored);
    throw InputError("downloaded " + expected.file_name + ": " + what +
                         "; the download is deleted (a wrong URL, or the publisher changed the "
                         "file)",
                     {url});
  };
  const int64_t size = SizeOr0(part);
  if (expected.size_bytes > 0 && size != expected.size_bytes) {
    reject(ExpectedFound(std::to_string(expected.size_bytes) + " bytes", std::to_string(size)));
  }
  result.sha256 = Sha256OfFile(part);
  if (!expected.sha256.empty()) {
    if (result.sha256 != expected.sha256) {
      reject(ExpectedFound("SHA-256 " + expected.sha256, result.sha256));
    }
    result.verified_by = "sha256";
  } else if (!expected.sha1.empty()) {
    std::FILE* file = std::fopen(part.c_str(), "rb");
    if (file == nullptr) throw IoError("cannot read the download", {part.string()});
    std::string content(static_cast<size_t>(size), '\0');
    const size_t read = std::fread(content.data(), 1, content.size(), file);
    std::fclose(file);
    if (read != content.size()) throw IoError("cannot read the download", {part.string()});
    const std::string sha1 = Sha1Hex(content);
    if (sha1 != expected.sha1) reject(ExpectedFound("SHA-1 " + expected.sha1, sha1));
    result.verified_by = "sha1";
  } else {
    result.verified_by = expected.size_bytes > 0 ? "size" : "none";
  }
}

}  // namespace

void ModelFetchOptions::Check() const {
  if (out_dir.empty()) throw UsageError(ExpectedFound("an output folder (--out)", "\"\""));
  if (connect_timeout_seconds < 1 || connect_timeout_seconds > 3600) {
    throw UsageError("connect timeout: " + ExpectedFound("1 to 3600 s",
                                                         std::to_string(connect_timeout_seconds)));
  }
  if (stall_timeout_seconds < 1 || stall_timeout_seconds > 3600) {
    throw UsageError("stall timeout: " + ExpectedFound("1 to 3600 s",
                                                       std::to_string(stall_timeout_seconds)));
  }
  if (attempts < 1 || attempts > 100) {
    throw UsageError("attempts: " + ExpectedFound("1 to 100", std::to_string(attempts)));
  }
}

DownloadResult DownloadFile(const std::string& url, const std::filesystem::path& target,
                            const ModelFile& expected, const ModelFetchOptions& options,
                            ProgressReporter* progress, const CancellationToken* cancel) {
  options.Check();
  InitCurlOnce();
  std::filesystem::path part = target;
  part += ".part";
  if (target.has_parent_path()) {
    std::error_code error;
    std::filesystem::create_directories(target.parent_path(), error);
    if (error) throw IoError("cannot create the folder: " + error.message(),
                             {target.parent_path().string()});
  }

  DownloadResult result;
  int64_t existing = SizeOr0(part);
  if (expected.size_bytes > 0 && existing > expected.size_bytes) {
    std::filesystem::remove(part);
    existing = 0;
  }
  result.resumed_from = existing;
  bool complete = expected.size_bytes > 0 && existing == expected.size_bytes;
  if (progress != nullptr) {
    progress->Start("download " + expected.file_name,
                    static_cast<size_t>(std::max<int64_t>(expected.size_bytes, 0)));
    if (existing > 0) progress->Advance(static_cast<size_t>(existing));
  }
  bool restarted_once = false;
  for (int attempt = 1; !complete; ++attempt) {
    if (cancel != nullptr) cancel->ThrowIfCancelled(KeptMessage(part));
    const AttemptOutcome outcome = TransferOnce(url, part, options, progress, cancel);
    result.bytes_downloaded += outcome.received;
    if (outcome.code != CURLE_OK && SizeOr0(part) == 0) {
      std::error_code ignored;
      std::filesystem::remove(part, ignored);  // Nothing to resume: leave no empty file behind.
    }
    if (outcome.restarted) result.resumed_from = 0;
    const std::string what = "download of " + url + " failed";
    if (outcome.write_failed) {
      throw IoError("cannot write the download (disk full?); " + KeptMessage(part), {part.string()});
    }
    switch (outcome.code) {
      case CURLE_OK:
        complete = true;
        continue;
      case CURLE_ABORTED_BY_CALLBACK:
        throw CancelledError("download of " + expected.file_name + " stopped; " + KeptMessage(part));
      case CURLE_COULDNT_RESOLVE_HOST:
      case CURLE_COULDNT_RESOLVE_PROXY:
      case CURLE_COULDNT_CONNECT:
        throw UnreachableError(
            "cannot reach " + HostOf(url) + " (" + outcome.message +
                "): is there a network connection? Without one, download " + url +
                " elsewhere and copy it into a folder given with --model-dir" +
                (expected.sha256.empty() ? "" : " (SHA-256 " + expected.sha256 + ")"),
            {url});
      case CURLE_HTTP_RETURNED_ERROR:
        if (outcome.http_status == 416 && SizeOr0(part) > 0 && !restarted_once) {
          // Nothing left to send: the partial file is complete when the size is not known,
          // otherwise (it was checked above) it is stale and is fetched again.
          if (expected.size_bytes == 0) {
            complete = true;
          } else {
            std::filesystem::remove(part);
            restarted_once = true;
          }
          continue;
        }
        throw IoError("HTTP " + std::to_string(outcome.http_status) + " from " + url, {url});
      case CURLE_BAD_DOWNLOAD_RESUME:
      case CURLE_RANGE_ERROR:
        if (!restarted_once) {
          std::filesystem::remove(part);
          restarted_once = true;
          result.resumed_from = 0;
          continue;
        }
        throw IoError(what + ": " + outcome.message, {url});
      case CURLE_OPERATION_TIMEDOUT:
        if (!outcome.connected) {
          throw UnreachableError("cannot reach " + HostOf(url) + " within " +
                                     std::to_string(options.connect_timeout_seconds) +
                                     " s: is there a network connection? Without one, download " +
                                     url + " elsewhere and copy it into a folder given with "
                                     "--model-dir",
                                 {url});
        }
        if (attempt >= options.attempts) {
          throw IoError(what + ": no data for " + std::to_string(options.stall_timeout_seconds) +
                            " s, the transfer stalled; " + KeptMessage(part),
                        {url});
        }
        break;
      case CURLE_FILE_COULDNT_READ_FILE:
      case CURLE_REMOTE_FILE_NOT_FOUND:
      case CURLE_UNSUPPORTED_PROTOCOL:
      case CURLE_URL_MALFORMAT:
      case CURLE_LOGIN_DENIED:
      case CURLE_REMOTE_ACCESS_DENIED:
        throw IoError(what + ": " + outcome.message, {url});
      default:
        if (attempt >= options.attempts) {
          throw IoError(what + " after " + std::to_string(attempt) + " attempt(s): " +
                            outcome.message + "; " + KeptMessage(part),
                        {url});
        }
        break;
    }
    // A transient failure: wait a little (checking for Ctrl-C), then resume.
    for (int i = 0; i < 10 * attempt; ++i) {
      if (cancel != nullptr) cancel->ThrowIfCancelled(KeptMessage(part));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  VerifyDownload(url, part, expected, result);
  SyncAndRename(part, target);
  if (progress != nullptr) progress->Finish();
  return result;
}

ModelFetchSummary FetchModel(const std::string& name,
                             const std::vector<std::filesystem::path>& search_path,
                             const ModelFetchOptions& options, ProgressReporter* progress,
                             const CancellationToken* cancel) {
  options.Check();
  const internal::Stopwatch elapsed;
  ModelFetchSummary summary;
  summary.description = FindModelDescription(name, search_path);
  const ModelDescription description = LoadModelDescription(summary.description);
  summary.model = description.name;

  const ModelVariant* variant = &description.variants.front();
  if (!options.alternative.empty()) {
    variant = nullptr;
    std::string names;
    for (const ModelVariant& candidate : description.variants) {
      if (candidate.name == options.alternative) variant = &candidate;
      if (candidate.name != "primary") names += (names.empty() ? "" : ", ") + candidate.name;
    }
    if (variant == nullptr) {
      throw UsageError("model " + description.name + " has no alternative \"" +
                       options.alternative + "\" (alternatives: " +
                       (names.empty() ? "none" : names) + ")");
    }
  }
  summary.variant = variant->name;

  std::vector<std::filesystem::path> dirs = {options.out_dir};
  dirs.insert(dirs.end(), search_path.begin(), search_path.end());
  for (size_t i = 0; i < variant->files.size(); ++i) {
    const ModelFile& file = variant->files[i];
    const std::string key = (variant->json_key == "files" ? std::string() : variant->json_key + ".") +
                            "files[" + std::to_string(i) + "]";
    const internal::Stopwatch file_elapsed;
    FetchedFile fetched;
    fetched.file_name = file.file_name;
    fetched.url = file.url;
    fetched.path = options.out_dir / file.file_name;
    std::optional<std::filesystem::path> found;
    for (const auto& dir : dirs) {
      std::error_code error;
      if (std::filesystem::is_regular_file(dir / file.file_name, error)) {
        found = dir / file.file_name;
        break;
      }
    }
    try {
      if (found) {
        fetched.path = *found;
        try {
          const ResolvedFile verified = VerifyModelFile(file, *found, description, key);
          fetched.status = "present";
          fetched.sha256 = verified.sha256;
          fetched.verified_by = verified.verified_by;
        } catch (const InputError& error) {
          throw InputError(std::string(error.what()) + " (it is not replaced: delete it to fetch "
                                                       "it again)");
        }
      } else if (file.url.empty()) {
        throw IoError("no download URL in " + summary.description.string() + " " + key +
                      ": copy " + file.file_name + " by hand into a folder given with --model-dir");
      } else {
        const DownloadResult result =
            DownloadFile(file.url, fetched.path, file, options, progress, cancel);
        fetched.status = "downloaded";
        fetched.bytes_downloaded = result.bytes_downloaded;
        fetched.resumed_from = result.resumed_from;
        fetched.sha256 = result.sha256;
        fetched.verified_by = result.verified_by;
      }
    } catch (const UnreachableError&) {
      throw;
    } catch (const CancelledError&) {
      throw;
    } catch (const Error& error) {
      fetched.status = "failed";
      fetched.error = error.what();
      ++summary.failed;
    }
    fetched.seconds = file_elapsed.Seconds();
    summary.files.push_back(fetched);
  }
  summary.seconds = elapsed.Seconds();
  return summary;
}

std::string ModelFetchSummary::BriefReport() const {
  int present = 0, downloaded = 0;
  for (const FetchedFile& file : files) {
    present += file.status == "present";
    downloaded += file.status == "downloaded";
  }
  std::ostringstream out;
  char seconds_text[32];
  std::snprintf(seconds_text, sizeof(seconds_text), "%.1f", seconds);
  out << "model " << model << " (" << variant << "): " << present << " present, " << downloaded
      << " downloaded, " << failed << " failed in " << seconds_text << " s\n";
  for (const FetchedFile& file : files) {
    out << "  " << file.status << " " << file.file_name;
    if (file.status == "failed") {
      out << ": " << file.error;
    } else {
      out << " (" << file.path.string() << ", verified by " << file.verified_by;
      if (file.status == "downloaded") {
        out << ", " << file.bytes_downloaded << " bytes received";
        if (file.resumed_from > 0) out << ", resumed at byte " << file.resumed_from;
      }
      out << ")";
    }
    out << "\n";
  }
  return out.str();
}

std::string ModelFetchSummary::ToJson() const {
  nlohmann::json json;
  json["model"] = model;
  json["description"] = Utf8ForJson(description.string());
  json["variant"] = variant;
  json["failed"] = failed;
  json["seconds"] = seconds;
  json["files"] = nlohmann::json::array();
  for (const FetchedFile& file : files) {
    json["files"].push_back({{"file", file.file_name},
                             {"url", file.url},
                             {"path", Utf8ForJson(file.path.string())},
                             {"status", file.status},
                             {"bytes_downloaded", file.bytes_downloaded},
                             {"resumed_from", file.resumed_from},
                             {"sha256", file.sha256},
                             {"verified_by", file.verified_by},
                             {"seconds", file.seconds},
                             {"error", Utf8ForJson(file.error)}});
  }
  return json.dump(2);
}

}  // namespace woc
