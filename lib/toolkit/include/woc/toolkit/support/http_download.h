// One download over HTTP(S) under woc's transfer policy. This is the toolkit's one libcurl
// client (offline-only: the runtime never links libcurl): `woc dataset fetch` (fetch.h) runs many
// of these transfers at once, `woc model fetch` (model_fetch.h) one at a time.
//
// The policy, the same for every caller:
//  * only http and https; file only where a caller allows local files, and a redirect never
//    leads anywhere but http or https;
//  * at most max_redirects redirects;
//  * a connect timeout, a stall timeout (nothing received for that long ends the transfer) and
//    optionally an overall timeout;
//  * a size cap per call on the whole file, checked against Content-Length before the body comes
//    and again on every piece received;
//  * the body of an error answer (not 2xx) is never written;
//  * the body goes to a partial file, flushed to disk when it is complete. Renaming it into place
//    is the caller's step, after the caller's own checks: the dataset cache names it by its
//    SHA-256, model fetch checks its digest first;
//  * with `resume`, a partial file is continued with a range request; when the server cannot
//    continue it (no range support, or 416), the whole file is asked for and replaces it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

#include "woc/toolkit/support/failure_reason.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

struct HttpDownloadOptions {
  double connect_timeout_seconds = 15;  // Give up on a host that does not accept in this time.
  long stall_timeout_seconds = 30;      // End a transfer that receives nothing this long.
  double transfer_timeout_seconds = 0;  // End a transfer that takes longer overall; 0 = no limit.
  int64_t max_bytes = 50 << 20;         // The whole file may not be larger (too_large).
  long max_redirects = 5;               // Longer redirect chains fail (redirect_loop).
  bool allow_file_urls = false;         // Also read file:// URLs (never reached by a redirect).
  bool resume = false;                  // Continue the partial file instead of starting anew.
  std::string user_agent;               // "" = DefaultUserAgent().

  // Throws UsageError naming the field that is out of range.
  void Check() const;
};

struct HttpDownloadResult {
  std::optional<Failure> failure;  // Why the file is not complete; nullopt when it is.
  bool retryable = false;  // Another try may succeed: 5xx, 408, 429, a dropped or cut-off transfer.
  bool connected = false;  // A server was reached; false with a failure means it was not.
  long http_status = 0;    // Of the last answer (0 for none, and for file URLs).
  double retry_after_seconds = 0;  // The server's Retry-After, or 0.
  int64_t resumed_from = 0;        // Bytes of the partial file that were kept and continued.
  int64_t bytes_received = 0;      // Body bytes written in this call.
  std::string content_type;        // As the server said (not trusted), or "".
};

// The User-Agent that user_agent = "" stands for: "woc/<version> (libcurl/<version>)".
std::string DefaultUserAgent();

// nullopt when the policy lets `url` be downloaded; otherwise a kBadUrl failure whose detail
// names the scheme and the allowed ones, e.g. `the scheme "ftp" is not downloaded (allowed:
// http, https)`. The detail does not repeat the URL: callers put it in the error's context.
std::optional<Failure> CheckDownloadUrl(const std::string& url, bool allow_file_urls);

// Called with the size of the partial file after each piece of the body is written.
using DownloadProgress = std::function<void(int64_t file_bytes)>;

// Downloads `url` into `partial` under the policy at the top of this file, in one request (two
// when a resume is refused). Without options.resume an existing partial file is truncated.
// Transfer failures, including a URL the policy refuses, are returned, never thrown; the partial
// file is left as it is for the caller to resume or delete. Throws UsageError for bad options,
// IoError when `partial` cannot be opened, CancelledError when `cancel` fires (the transfer is
// aborted and the partial file kept).
HttpDownloadResult DownloadOverHttp(const std::string& url,
                                    const std::filesystem::path& partial,
                                    const HttpDownloadOptions& options,
                                    const DownloadProgress& progress = {},
                                    const CancellationToken* cancel = nullptr);

}  // namespace woc
