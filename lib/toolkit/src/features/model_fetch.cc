#include "woc/toolkit/features/model_fetch.h"

#include <chrono>
#include <cstdio>
#include <fcntl.h>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <thread>
#include <unistd.h>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/support/http_download.h"

namespace woc {
namespace {

// The host could not be reached at all: FetchModel stops at once instead of trying every file.
class UnreachableError : public IoError {
 public:
  using IoError::IoError;
};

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

// The download policy with this file's cap. Model files are large and links may be slow, so
// there is no overall time limit: the stall timeout ends a dead transfer.
HttpDownloadOptions TransferPolicy(const ModelFetchOptions& options, const ModelFile& expected) {
  HttpDownloadOptions policy;
  policy.connect_timeout_seconds = static_cast<double>(options.connect_timeout_seconds);
  policy.stall_timeout_seconds = options.stall_timeout_seconds;
  policy.transfer_timeout_seconds = 0;
  policy.max_bytes = expected.size_bytes > 0 ? expected.size_bytes : options.max_file_bytes;
  policy.resume = true;
  return policy;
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

[[noreturn]] void Reject(const std::string& url,
                         const std::filesystem::path& part,
                         const ModelFile& expected,
                         const std::string& what) {
  std::error_code ignored;
  std::filesystem::remove(part, ignored);
  throw InputError("downloaded " + expected.file_name + ": " + what +
                       "; the download is deleted (a wrong URL, or the publisher changed the "
                       "file)",
                   {url});
}

// Checks a complete download against its description; a mismatch deletes it.
void VerifyDownload(const std::string& url,
                    const std::filesystem::path& part,
                    const ModelFile& expected,
                    DownloadResult& result) {
  const int64_t size = SizeOr0(part);
  if (expected.size_bytes > 0 && size != expected.size_bytes) {
    Reject(url,
           part,
           expected,
           ExpectedFound(std::to_string(expected.size_bytes) + " bytes", std::to_string(size)));
  }
  result.sha256 = Sha256OfFile(part);
  if (!expected.sha256.empty()) {
    if (result.sha256 != expected.sha256) {
      Reject(url, part, expected, ExpectedFound("SHA-256 " + expected.sha256, result.sha256));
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
    if (sha1 != expected.sha1)
      Reject(url, part, expected, ExpectedFound("SHA-1 " + expected.sha1, sha1));
    result.verified_by = "sha1";
  } else {
    result.verified_by = expected.size_bytes > 0 ? "size" : "none";
  }
}

// No connection was made at all: there may be no network.
bool Unreachable(const HttpDownloadResult& outcome) {
  if (outcome.connected) return false;
  switch (outcome.failure->reason) {
    case FailureReason::kHostNotFound:
    case FailureReason::kConnectionFailed:
    case FailureReason::kTimeout:
    case FailureReason::kStalled:
      return true;
    default:
      return false;
  }
}

// Throws for a failed attempt that another attempt cannot mend, or that was the last one.
void ThrowUnlessRetrying(const std::string& url,
                         const std::filesystem::path& part,
                         const ModelFile& expected,
                         const ModelFetchOptions& options,
                         const HttpDownloadResult& outcome,
                         int attempt) {
  const Failure& failure = *outcome.failure;
  const bool last = attempt >= options.attempts;
  const std::string kept = SizeOr0(part) > 0 ? "; " + KeptMessage(part) : "";
  if (Unreachable(outcome)) {
    throw UnreachableError(
        "cannot reach " + HostOf(url) + " (" + failure.detail +
            "): is there a network connection? Without one, download " + url +
            " elsewhere and copy it into a folder given with --model-dir" +
            (expected.sha256.empty() ? "" : " (SHA-256 " + expected.sha256 + ")"),
        {url});
  }
  switch (failure.reason) {
    case FailureReason::kIoError:
      throw IoError("cannot write the download (disk full?): " + failure.detail + kept,
                    {part.string()});
    case FailureReason::kTooLarge:
      Reject(url,
             part,
             expected,
             failure.detail + (expected.size_bytes > 0 ? ", the size its description gives"
                                                       : " for a file of unknown size"));
    case FailureReason::kStalled:
      if (last) {
        throw IoError("download of " + url + " failed: no data for " +
                          std::to_string(options.stall_timeout_seconds) +
                          " s, the transfer stalled" + kept,
                      {url});
      }
      return;
    default:
      if (outcome.retryable && !last) return;
      throw IoError("download of " + url + " failed" +
                        (attempt > 1 ? " after " + std::to_string(attempt) + " attempts" : "") +
                        ": " + failure.detail + kept,
                    {url});
  }
}

// A pause before the next attempt, cancellable.
void PauseBeforeAttempt(int attempt,
                        const std::filesystem::path& part,
                        const CancellationToken* cancel) {
  for (int i = 0; i < 10 * attempt; ++i) {
    if (cancel != nullptr) cancel->ThrowIfCancelled(KeptMessage(part));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

}  // namespace

void ModelFetchOptions::Check() const {
  if (out_dir.empty()) throw UsageError(ExpectedFound("an output folder (--out)", "\"\""));
  if (connect_timeout_seconds < 1 || connect_timeout_seconds > 3600) {
    throw UsageError("connect timeout: " +
                     ExpectedFound("1 to 3600 s", std::to_string(connect_timeout_seconds)));
  }
  if (stall_timeout_seconds < 1 || stall_timeout_seconds > 3600) {
    throw UsageError("stall timeout: " +
                     ExpectedFound("1 to 3600 s", std::to_string(stall_timeout_seconds)));
  }
  if (attempts < 1 || attempts > 100) {
    throw UsageError("attempts: " + ExpectedFound("1 to 100", std::to_string(attempts)));
  }
  if (max_file_bytes < 1) {
    throw UsageError("max_file_bytes: " +
                     ExpectedFound("at least 1", std::to_string(max_file_bytes)));
  }
}

DownloadResult DownloadFile(const std::string& url,
                            const std::filesystem::path& target,
                            const ModelFile& expected,
                            const ModelFetchOptions& options,
                            ProgressReporter* progress,
                            const CancellationToken* cancel) {
  options.Check();
  if (std::optional<Failure> refused = CheckDownloadUrl(url, /*allow_file_urls=*/false)) {
    throw InputError(refused->detail + ": model files are downloaded over HTTP(S) only; copy " +
                         expected.file_name + " by hand into a folder given with --model-dir",
                     {url});
  }
  std::filesystem::path part = target;
  part += ".part";
  if (target.has_parent_path()) {
    std::error_code error;
    std::filesystem::create_directories(target.parent_path(), error);
    if (error)
      throw IoError("cannot create the folder: " + error.message(),
                    {target.parent_path().string()});
  }

  DownloadResult result;
  int64_t existing = SizeOr0(part);
  if (expected.size_bytes > 0 && existing > expected.size_bytes) {
    std::filesystem::remove(part);
    existing = 0;
  }
  result.resumed_from = existing;
  int64_t reported = existing;
  if (progress != nullptr) {
    progress->Start("download " + expected.file_name,
                    static_cast<size_t>(std::max<int64_t>(expected.size_bytes, 0)));
    if (existing > 0) progress->Advance(static_cast<size_t>(existing));
  }
  const DownloadProgress on_progress = [&](int64_t file_bytes) {
    if (progress == nullptr || file_bytes <= reported) return;
    progress->Advance(static_cast<size_t>(file_bytes - reported));
    reported = file_bytes;
  };
  const HttpDownloadOptions policy = TransferPolicy(options, expected);
  bool complete = expected.size_bytes > 0 && existing == expected.size_bytes;
  for (int attempt = 1; !complete; ++attempt) {
    if (cancel != nullptr) cancel->ThrowIfCancelled(KeptMessage(part));
    const HttpDownloadResult outcome = DownloadOverHttp(url, part, policy, on_progress, cancel);
    result.bytes_downloaded += outcome.bytes_received;
    if (outcome.resumed_from == 0) result.resumed_from = 0;  // Started anew.
    complete = !outcome.failure;
    if (complete) break;
    if (SizeOr0(part) == 0) {
      std::error_code ignored;
      std::filesystem::remove(part, ignored);  // Nothing to resume: leave no empty file behind.
    }
    ThrowUnlessRetrying(url, part, expected, options, outcome, attempt);
    PauseBeforeAttempt(attempt, part, cancel);
  }
  VerifyDownload(url, part, expected, result);
  SyncAndRename(part, target);
  if (progress != nullptr) progress->Finish();
  return result;
}

ModelFetchSummary FetchModel(const std::string& name,
                             const std::vector<std::filesystem::path>& search_path,
                             const ModelFetchOptions& options,
                             ProgressReporter* progress,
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
                       options.alternative +
                       "\" (alternatives: " + (names.empty() ? "none" : names) + ")");
    }
  }
  summary.variant = variant->name;

  std::vector<std::filesystem::path> dirs = {options.out_dir};
  dirs.insert(dirs.end(), search_path.begin(), search_path.end());
  for (size_t i = 0; i < variant->files.size(); ++i) {
    const ModelFile& file = variant->files[i];
    const std::string key =
        (variant->json_key == "files" ? std::string() : variant->json_key + ".") + "files[" +
        std::to_string(i) + "]";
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
          throw InputError(std::string(error.what()) +
                           " (it is not replaced: delete it to fetch "
                           "it again)");
        }
      } else if (file.url.empty()) {
        throw IoError("no download URL in " + summary.description.string() + " " + key + ": copy " +
                      file.file_name + " by hand into a folder given with --model-dir");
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
