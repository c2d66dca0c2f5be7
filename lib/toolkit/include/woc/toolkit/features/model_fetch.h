// Downloading the files of a model description (`woc model fetch`): resumable, capped and
// verified, through the toolkit's one download client (http_download.h), so only http and https
// URLs are fetched. Offline-only, so it lives in the toolkit (the runtime never links libcurl).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "woc/runtime/features/model_description.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

struct ModelFetchOptions {
  std::filesystem::path out_dir = "models";  // Folder the files are downloaded into.
  std::string alternative;            // Files to fetch: "" = the primary ones, else an alternative.
  long connect_timeout_seconds = 30;  // Give up on a host that does not answer in this time.
  long stall_timeout_seconds = 60;    // Give up on a transfer that receives nothing this long.
  int attempts = 3;                   // Tries per file; each retry resumes the partial file.
  int64_t max_file_bytes = int64_t{4} << 30;  // Cap for a file whose size is not described.
  void Check() const;                         // Throws UsageError.
};

struct DownloadResult {
  int64_t bytes_downloaded = 0;  // Received in this call.
  int64_t resumed_from = 0;      // Bytes of an earlier partial download that were kept.
  std::string sha256;            // Of the complete file.
  std::string verified_by;       // "sha256", "sha1", "size" or "none".
};

// Downloads `url` (http or https) to `target`. Data goes to "<target>.part" first; a partial
// file left by an interrupted or failed run is resumed (an HTTP range request; a server that
// cannot continue it sends the whole file and the partial one is replaced). The file may not be
// larger than expected.size_bytes, or options.max_file_bytes when the size is not described.
// Once complete, the file is checked against `expected` (size, then SHA-256 or the published
// SHA-1), flushed to disk and renamed to `target`, so `target` is never a partial or unverified
// file. `progress` gets a "download <file>" task counting bytes.
// Throws InputError naming the URL and the allowed schemes for any other scheme (ftp, file:
// nothing is downloaded; the message says to copy the file into a --model-dir folder instead);
// IoError for a host that cannot be reached (the message says there may be no network and how
// to copy the file by hand), an HTTP error status, a stalled transfer or a local write failure
// (the partial file is kept for the next run); InputError when the file exceeds its cap or the
// complete file does not match `expected` (the partial file is deleted); CancelledError when
// `cancel` is set (kept).
DownloadResult DownloadFile(const std::string& url,
                            const std::filesystem::path& target,
                            const ModelFile& expected,
                            const ModelFetchOptions& options,
                            ProgressReporter* progress = nullptr,
                            const CancellationToken* cancel = nullptr);

struct FetchedFile {
  std::string file_name;
  std::string url;
  std::filesystem::path path;  // Where the file is now (or would have gone).
  std::string status;          // "present" (found and verified), "downloaded" or "failed".
  int64_t bytes_downloaded = 0;
  int64_t resumed_from = 0;
  std::string sha256;
  std::string verified_by;
  double seconds = 0;
  std::string error;  // Why it failed.
};

struct ModelFetchSummary {
  std::string model;
  std::filesystem::path description;
  std::string variant;
  std::vector<FetchedFile> files;
  int failed = 0;
  double seconds = 0;

  // Some files failed (exit status 3); each says why in its `error`.
  bool partial() const { return failed > 0; }
  std::string BriefReport() const;
  std::string ToJson() const;
};

// Fetches the files of model `name` (its description found in `search_path`): each file already
// in options.out_dir or the search path and verified is kept; the others are downloaded into
// options.out_dir. A file that fails (no URL, HTTP error, digest mismatch) is recorded in the
// summary and the others are still fetched. Throws UsageError for an unknown alternative,
// IoError at once when a host cannot be reached (no network), CancelledError when cancelled.
ModelFetchSummary FetchModel(const std::string& name,
                             const std::vector<std::filesystem::path>& search_path,
                             const ModelFetchOptions& options,
                             ProgressReporter* progress = nullptr,
                             const CancellationToken* cancel = nullptr);

}  // namespace woc
