// Downloading many images from hosts that may be dead, slow or hostile, into a content-addressed
// cache: many transfers at once in one libcurl multi handle (offline-only: the runtime never
// links libcurl).
//
// Every transfer follows the policy of http_download.h (the same client `woc model fetch` uses):
// a connect timeout, a stall timeout, an overall timeout, a size cap, a bounded redirect chain,
// and only http and https (file with a flag; redirects never lead to file). 429, 5xx and dropped
// connections are retried with exponential back-off, honouring Retry-After (a 429 holds back the
// whole host). A 200 answer whose first bytes are not an image (an HTML error page) is refused at
// once. Content-Type is not trusted either way: the bytes decide.
//
// The cache (e.g. datasets/.cache) holds
//   sha256/ab/abcdef...  each downloaded body once, named by its SHA-256;
//   urls.jsonl           one line per download: {"url", "sha256", "bytes", "content_type"};
//   tmp/                 bodies being downloaded ("<pid>-<n>.part").
// A body is written to tmp/, flushed and renamed into sha256/ when complete, then its URL line is
// appended, so a kill at any moment leaves at most one partial file (removed by the next run,
// which downloads that URL again from the start) and never a wrong entry. A URL with an entry
// whose body exists is never downloaded again.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "woc/toolkit/support/failure_reason.h"
#include "woc/toolkit/support/http_download.h"  // DefaultUserAgent, and the policy of every transfer.
#include "woc/toolkit/support/progress.h"

namespace woc {

struct FetchOptions {
  int max_transfers = 16;                 // Transfers at once, over all hosts.
  int max_per_host = 4;                   // Transfers at once to one host (host:port).
  double connect_timeout_seconds = 15;    // Give up on a host that does not accept in this time.
  long stall_timeout_seconds = 30;        // Abort a transfer that gets < 1 byte/s this long.
  double transfer_timeout_seconds = 300;  // Abort a transfer that takes longer than this overall.
  int attempts = 4;                       // Tries per URL for 429, 5xx and dropped connections.
  double backoff_seconds = 1;             // Wait before the first retry; doubles per retry...
  double max_backoff_seconds = 60;        // ...up to this.
  double max_retry_after_seconds = 120;   // A longer Retry-After fails the URL (rate_limited).
  int64_t max_bytes = 50 << 20;           // Bodies larger than this are aborted (too_large).
  long max_redirects = 5;                 // Longer redirect chains fail (redirect_loop).
  bool allow_file_urls = false;           // Also fetch file:// URLs (never via a redirect).
  bool offline = false;                   // Use the cache only; anything else is not_cached.
  std::string user_agent;                 // "" = DefaultUserAgent().

  // Throws UsageError naming the option that is out of range.
  void Check() const;
};

// Where the cache at `cache_root` keeps the body with this SHA-256:
// cache_root/sha256/<first 2 hex digits>/<64 hex digits, lower case>. WOC_CHECKs the hash.
std::filesystem::path CacheBlobPath(const std::filesystem::path& cache_root,
                                    std::string_view sha256);

// The content-addressed store described at the top of this file. Thread-safe.
class DownloadCache {
 public:
  struct Entry {
    std::string sha256;        // Of the body; names the blob.
    int64_t bytes = 0;         // Size of the body.
    std::string content_type;  // As the server said (not trusted), or "".
  };

  // Opens (creating the folders of) the cache at `root`, reads urls.jsonl (a torn last line of
  // a killed run is skipped) and removes partial files of runs that are no longer alive. Throws
  // IoError when the folders cannot be made or the map cannot be read.
  explicit DownloadCache(std::filesystem::path root);

  // The entries of urls.jsonl's text by URL (a later line wins). A line that is not an object
  // with a non-empty "url", a 64-hex-digit "sha256", an integer "bytes" >= 0 and optionally a
  // string "content_type" is skipped and counted in `*skipped_lines`; never throws.
  static std::map<std::string, Entry> ParseUrlMap(std::string_view text, size_t* skipped_lines);

  const std::filesystem::path& root() const { return root_; }

  std::filesystem::path BlobPath(std::string_view sha256) const {
    return CacheBlobPath(root_, sha256);
  }
  bool HasBlob(std::string_view sha256) const;

  // The entry of `url` if it has one and its blob exists.
  std::optional<Entry> Find(const std::string& url) const;

  // A fresh path in tmp/ for a body being downloaded.
  std::filesystem::path NewTemporaryPath();

  // Moves a complete, flushed body from `temporary` (made by NewTemporaryPath) into its blob (or
  // drops it when the blob exists already) and appends the URL's entry. Throws IoError.
  void Add(const std::string& url, const std::filesystem::path& temporary, const Entry& entry);

  size_t entries() const;
  size_t skipped_lines() const { return skipped_lines_; }  // Unreadable lines in urls.jsonl.

 private:
  std::filesystem::path root_;
  mutable std::mutex mutex_;
  std::map<std::string, Entry> by_url_;
  size_t skipped_lines_ = 0;
  unsigned next_temporary_ = 0;
};

struct FetchRequest {
  std::string url;
  std::string expected_sha256;  // "" = unknown; else a blob with this hash satisfies the request.
};

struct FetchResult {
  std::string url;
  bool ok = false;
  DownloadCache::Entry entry;      // When ok.
  bool from_cache = false;         // Nothing was downloaded for it in this call.
  int attempts = 0;                // Transfers started for it in this call.
  long http_status = 0;            // Of the last answer (0 for none, and for file URLs).
  std::optional<Failure> failure;  // When not ok.
  double seconds = 0;              // Time from the first transfer to the end of the last.
};

struct FetchSummary {
  std::vector<FetchResult> results;  // One per request, in the order of the requests.
  size_t from_cache = 0;             // Requests the cache answered.
  size_t downloaded = 0;             // Distinct URLs downloaded in this call.
  size_t failed = 0;
  size_t transfers = 0;  // Transfers started (first tries and retries).
  size_t retries = 0;
  int64_t bytes_downloaded = 0;  // Body bytes of the successful downloads.
  double seconds = 0;
};

// Fetches every request into `cache` (see the top of this file). A request is answered from the
// cache when a blob with its expected SHA-256 exists or its URL has an entry; the rest are
// downloaded (each distinct URL once). A download whose body differs from the expected SHA-256
// is kept in the cache and reported as kSha256Mismatch. Failures are returned per request,
// never thrown. `progress` gets a "download" task with one item per URL to download. Throws
// UsageError for bad options, IoError when the cache cannot be written, CancelledError when
// `cancel` fires (transfers are aborted; finished downloads stay in the cache).
FetchSummary FetchUrls(const std::vector<FetchRequest>& requests,
                       DownloadCache& cache,
                       const FetchOptions& options,
                       ProgressReporter* progress = nullptr,
                       const CancellationToken* cancel = nullptr);

}  // namespace woc
