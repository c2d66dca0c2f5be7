#include "woc/toolkit/fetch.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <curl/curl.h>
#include <deque>
#include <fcntl.h>
#include <fstream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <signal.h>
#include <sstream>
#include <unistd.h>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/build_info.h"
#include "woc/runtime/error.h"
#include "woc/runtime/json_input.h"
#include "woc/runtime/sha256.h"
#include "woc/toolkit/image_check.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr char kUrlMapName[] = "urls.jsonl";
// Enough for every format's magic bytes and for LooksLikeHtml to see past a doctype.
constexpr size_t kHeadBytes = 64;

using internal::MonotonicSeconds;

void InitCurlOnce() {
  static std::once_flag once;
  std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
}

std::string ErrnoText() { return std::strerror(errno); }

bool IsAlive(pid_t pid) { return ::kill(pid, 0) == 0 || errno != ESRCH; }

// Partial bodies of runs that were killed: "<pid>-<n>.part" whose process is gone.
void RemoveStalePartials(const fs::path& folder) {
  std::error_code error;
  for (const fs::directory_entry& entry : fs::directory_iterator(folder, error)) {
    const std::string name = entry.path().filename().string();
    const auto dash = name.find('-');
    if (dash == std::string::npos || name.size() < 5 ||
        name.compare(name.size() - 5, 5, ".part") != 0) {
      continue;
    }
    pid_t pid = 0;
    try {
      pid = static_cast<pid_t>(std::stol(name.substr(0, dash)));
    } catch (const std::exception&) {
      continue;
    }
    if (pid > 0 && pid != ::getpid() && !IsAlive(pid)) {
      std::error_code ignored;
      fs::remove(entry.path(), ignored);
    }
  }
}

std::string ToLower(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

// "host:port" for the per-host limits, or nullopt for a URL curl cannot parse.
std::optional<std::string> HostKey(const std::string& url) {
  CURLU* parsed = curl_url();
  WOC_CHECK(parsed != nullptr, "curl_url");
  std::optional<std::string> key;
  if (curl_url_set(parsed, CURLUPART_URL, url.c_str(), 0) == CURLUE_OK) {
    char* scheme = nullptr;
    char* host = nullptr;
    char* port = nullptr;
    curl_url_get(parsed, CURLUPART_SCHEME, &scheme, 0);
    curl_url_get(parsed, CURLUPART_HOST, &host, 0);
    curl_url_get(parsed, CURLUPART_PORT, &port, CURLU_DEFAULT_PORT);
    if (scheme != nullptr && std::string(scheme) == "file") {
      key = "file";
    } else if (host != nullptr) {
      key = ToLower(host) + ":" + (port != nullptr ? port : "");
    }
    curl_free(scheme);
    curl_free(host);
    curl_free(port);
  }
  curl_url_cleanup(parsed);
  return key;
}

std::string SchemeOf(const std::string& url) {
  const auto colon = url.find(':');
  return colon == std::string::npos ? "" : ToLower(url.substr(0, colon));
}

int64_t FileSizeOr(const fs::path& path, int64_t fallback) {
  std::error_code error;
  const auto size = fs::file_size(path, error);
  return error ? fallback : static_cast<int64_t>(size);
}

struct Job {
  std::string url;
  std::string host;
  std::vector<size_t> requests;
  int attempts = 0;
  double not_before = 0;
  double first_start = -1;
};

struct Transfer {
  Job* job = nullptr;
  CURL* easy = nullptr;
  int fd = -1;
  fs::path temporary;
  Sha256 hash;
  int64_t bytes = 0;
  int64_t max_bytes = 0;
  std::string head;
  bool head_checked = false;
  bool status_known = false;
  bool bad_status = false;       // A non-2xx answer: its body is not wanted.
  std::optional<Failure> abort;  // Why a callback stopped the transfer.
  double started = 0;            // MonotonicSeconds() when the transfer began.
  double last_activity = 0;      // MonotonicSeconds() when body bytes last arrived (or it began).
  curl_off_t last_received = 0;
  double stall_seconds = 0;
  char error[CURL_ERROR_SIZE] = "";
};

bool IsSuccessStatus(long status) { return status == 0 || (status >= 200 && status < 300); }

size_t OnBody(char* data, size_t size, size_t count, void* user) {
  Transfer& transfer = *static_cast<Transfer*>(user);
  const size_t bytes = size * count;
  if (!transfer.status_known) {
    long status = 0;
    curl_easy_getinfo(transfer.easy, CURLINFO_RESPONSE_CODE, &status);
    // The body of a redirect that libcurl follows is not the one wanted; skip it.
    if (status >= 300 && status < 400) return bytes;
    transfer.status_known = true;
    transfer.bad_status = !IsSuccessStatus(status);
  }
  // An error page's body is of no use; stopping here keeps its status and Retry-After.
  if (transfer.bad_status) return 0;
  if (transfer.bytes + static_cast<int64_t>(bytes) > transfer.max_bytes) {
    transfer.abort =
        Failure{FailureReason::kTooLarge,
                "body exceeds the cap of " + std::to_string(transfer.max_bytes) + " bytes"};
    return 0;
  }
  if (!transfer.head_checked) {
    transfer.head.append(data, std::min(bytes, kHeadBytes - transfer.head.size()));
    if (transfer.head.size() >= kHeadBytes) {
      transfer.head_checked = true;
      if (std::optional<Failure> failure = CheckImageMagic(transfer.head)) {
        transfer.abort = std::move(failure);
        return 0;
      }
    }
  }
  size_t written = 0;
  while (written < bytes) {
    const ssize_t n = ::write(transfer.fd, data + written, bytes - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      transfer.abort = Failure{FailureReason::kIoError,
                               "cannot write " + transfer.temporary.string() + ": " + ErrnoText()};
      return 0;
    }
    written += static_cast<size_t>(n);
  }
  transfer.hash.Update(data, bytes);
  transfer.bytes += static_cast<int64_t>(bytes);
  return bytes;
}

// libcurl's low-speed check averages over a window of several seconds, so a server that sends a
// little and then nothing is caught late; this watches for the last byte itself. Time spent
// connecting is the connect timeout's business, not a stall.
int OnProgress(void* user, curl_off_t, curl_off_t received, curl_off_t, curl_off_t) {
  Transfer& transfer = *static_cast<Transfer*>(user);
  const double now = MonotonicSeconds();
  if (received != transfer.last_received) {
    transfer.last_received = received;
    transfer.last_activity = now;
    return 0;
  }
  curl_off_t connect_us = 0;
  curl_easy_getinfo(transfer.easy, CURLINFO_CONNECT_TIME_T, &connect_us);
  if (connect_us <= 0) return 0;
  const double since = std::max(transfer.last_activity, transfer.started + connect_us * 1e-6);
  if (now - since < transfer.stall_seconds) return 0;
  transfer.abort =
      Failure{FailureReason::kStalled,
              "nothing received for " + std::to_string(static_cast<long>(now - since)) +
                  " s after " + std::to_string(received) + " bytes"};
  return 1;
}

// What one finished transfer means for its URL.
struct Outcome {
  bool success = false;
  bool retryable = false;
  bool rate_limited = false;
  long http_status = 0;
  double retry_after_seconds = 0;
  Failure failure;
};

Outcome ClassifyStatus(long status) {
  Outcome outcome;
  outcome.http_status = status;
  outcome.failure.detail = "HTTP " + std::to_string(status);
  if (status == 404) {
    outcome.failure.reason = FailureReason::kHttp404;
  } else if (status == 429) {
    outcome.failure.reason = FailureReason::kRateLimited;
    outcome.retryable = true;
    outcome.rate_limited = true;
  } else {
    outcome.failure.reason = FailureReason::kHttpStatus;
    outcome.retryable = status == 408 || (status >= 500 && status <= 599 && status != 501);
  }
  return outcome;
}

Outcome ClassifyCurlCode(CURLcode code, const Transfer& transfer, const FetchOptions& options) {
  Outcome outcome;
  const std::string message = transfer.error[0] != '\0' ? transfer.error : curl_easy_strerror(code);
  outcome.failure.detail = message;
  switch (code) {
    case CURLE_TOO_MANY_REDIRECTS:
      outcome.failure = {FailureReason::kRedirectLoop,
                         "more than " + std::to_string(options.max_redirects) + " redirects"};
      break;
    case CURLE_UNSUPPORTED_PROTOCOL:
    case CURLE_URL_MALFORMAT:
      outcome.failure.reason = FailureReason::kBadUrl;
      break;
    case CURLE_OPERATION_TIMEDOUT:
      // libcurl reports its low-speed abort as "Operation too slow. Less than ..."; every other
      // timeout (connect, overall) is worded differently.
      outcome.failure.reason = message.find("too slow") != std::string::npos
                                   ? FailureReason::kStalled
                                   : FailureReason::kTimeout;
      break;
    case CURLE_FILESIZE_EXCEEDED:
      outcome.failure = {
          FailureReason::kTooLarge,
          "Content-Length exceeds the cap of " + std::to_string(options.max_bytes) + " bytes"};
      break;
    case CURLE_PARTIAL_FILE:
      outcome.failure.reason = FailureReason::kTruncated;
      outcome.retryable = true;
      break;
    case CURLE_RECV_ERROR:
    case CURLE_SEND_ERROR:
    case CURLE_GOT_NOTHING:
    case CURLE_HTTP2:
    case CURLE_HTTP2_STREAM:
      outcome.failure.reason = FailureReason::kConnectionFailed;
      outcome.retryable = true;
      break;
    case CURLE_COULDNT_RESOLVE_HOST:
    case CURLE_COULDNT_RESOLVE_PROXY:
      outcome.failure.reason = FailureReason::kHostNotFound;
      break;
    case CURLE_PEER_FAILED_VERIFICATION:
    case CURLE_SSL_CONNECT_ERROR:
    case CURLE_SSL_CERTPROBLEM:
    case CURLE_SSL_CIPHER:
    case CURLE_SSL_CACERT_BADFILE:
      outcome.failure.reason = FailureReason::kTlsError;
      break;
    case CURLE_FILE_COULDNT_READ_FILE:
      outcome.failure.reason = FailureReason::kMissingFile;
      break;
    case CURLE_WRITE_ERROR:
      outcome.failure.reason = FailureReason::kIoError;
      break;
    default:
      outcome.failure.reason = FailureReason::kConnectionFailed;
      break;
  }
  return outcome;
}

Outcome Classify(CURLcode code, Transfer& transfer, const FetchOptions& options) {
  long status = 0;
  curl_easy_getinfo(transfer.easy, CURLINFO_RESPONSE_CODE, &status);
  curl_off_t retry_after = 0;
  curl_easy_getinfo(transfer.easy, CURLINFO_RETRY_AFTER, &retry_after);
  Outcome outcome;
  if (transfer.abort) {
    outcome.failure = *transfer.abort;
  } else if (transfer.bad_status || (code == CURLE_OK && !IsSuccessStatus(status))) {
    outcome = ClassifyStatus(status);
  } else if (code == CURLE_OK) {
    if (!transfer.head_checked) {
      if (std::optional<Failure> failure = CheckImageMagic(transfer.head)) {
        outcome.failure = *failure;
        outcome.http_status = status;
        return outcome;
      }
    }
    outcome.success = true;
  } else {
    outcome = ClassifyCurlCode(code, transfer, options);
  }
  outcome.http_status = status;
  outcome.retry_after_seconds = static_cast<double>(retry_after);
  return outcome;
}

class Fetcher {
 public:
  Fetcher(std::vector<Job>& jobs,
          DownloadCache& cache,
          const FetchOptions& options,
          FetchSummary& summary,
          ProgressReporter* progress,
          const CancellationToken* cancel)
      : jobs_(jobs),
        cache_(cache),
        options_(options),
        summary_(summary),
        progress_(progress),
        cancel_(cancel),
        user_agent_(options.user_agent.empty() ? DefaultUserAgent() : options.user_agent),
        protocols_(options.allow_file_urls ? "http,https,file" : "http,https") {
    multi_ = curl_multi_init();
    WOC_CHECK(multi_ != nullptr, "curl_multi_init");
    curl_multi_setopt(
        multi_, CURLMOPT_MAX_HOST_CONNECTIONS, static_cast<long>(options.max_per_host));
    curl_multi_setopt(
        multi_, CURLMOPT_MAX_TOTAL_CONNECTIONS, static_cast<long>(options.max_transfers));
  }

  ~Fetcher() {
    for (auto& transfer : active_) Discard(*transfer);
    curl_multi_cleanup(multi_);
  }

  void Run() {
    for (Job& job : jobs_) waiting_.push_back(&job);
    while (!waiting_.empty() || !active_.empty()) {
      if (cancel_ != nullptr && cancel_->IsCancelled()) {
        cancel_->ThrowIfCancelled(std::to_string(summary_.downloaded) +
                                  " finished downloads are kept in the cache " +
                                  cache_.root().string());
      }
      StartReady();
      int running = 0;
      curl_multi_perform(multi_, &running);
      int left = 0;
      while (CURLMsg* message = curl_multi_info_read(multi_, &left)) {
        if (message->msg == CURLMSG_DONE) Finish(message->easy_handle, message->data.result);
      }
      curl_multi_poll(multi_, nullptr, 0, WaitMilliseconds(), nullptr);
    }
  }

 private:
  int WaitMilliseconds() const {
    // Short enough to notice a cancellation and a retry that is due.
    constexpr int kMaxWaitMs = 100;
    if (!active_.empty() || waiting_.empty()) return kMaxWaitMs;
    double earliest = 1e300;
    for (const Job* job : waiting_) {
      earliest = std::min(earliest, std::max(job->not_before, HostNotBefore(job->host)));
    }
    const double wait_ms = (earliest - MonotonicSeconds()) * 1000;
    return static_cast<int>(std::clamp(wait_ms, 1.0, static_cast<double>(kMaxWaitMs)));
  }

  double HostNotBefore(const std::string& host) const {
    const auto it = host_not_before_.find(host);
    return it == host_not_before_.end() ? 0 : it->second;
  }

  void StartReady() {
    const double now = MonotonicSeconds();
    for (auto it = waiting_.begin(); it != waiting_.end();) {
      if (static_cast<int>(active_.size()) >= options_.max_transfers) return;
      Job& job = **it;
      if (job.not_before > now || HostNotBefore(job.host) > now ||
          per_host_active_[job.host] >= options_.max_per_host) {
        ++it;
        continue;
      }
      it = waiting_.erase(it);
      Start(job);
    }
  }

  void Start(Job& job) {
    auto transfer = std::make_unique<Transfer>();
    transfer->job = &job;
    transfer->max_bytes = options_.max_bytes;
    transfer->temporary = cache_.NewTemporaryPath();
    transfer->fd =
        ::open(transfer->temporary.c_str(), O_CREAT | O_EXCL | O_WRONLY | O_CLOEXEC, 0644);
    if (transfer->fd < 0) {
      throw IoError("cannot create a download file: " + ErrnoText(),
                    {transfer->temporary.string()});
    }
    transfer->easy = curl_easy_init();
    WOC_CHECK(transfer->easy != nullptr, "curl_easy_init");
    CURL* easy = transfer->easy;
    curl_easy_setopt(easy, CURLOPT_URL, job.url.c_str());
    curl_easy_setopt(easy, CURLOPT_PRIVATE, transfer.get());
    curl_easy_setopt(easy, CURLOPT_PROTOCOLS_STR, protocols_.c_str());
    curl_easy_setopt(easy, CURLOPT_REDIR_PROTOCOLS_STR, "http,https");
    curl_easy_setopt(easy, CURLOPT_FOLLOWLOCATION, 1L);
    curl_easy_setopt(easy, CURLOPT_MAXREDIRS, options_.max_redirects);
    curl_easy_setopt(easy, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(easy, CURLOPT_USERAGENT, user_agent_.c_str());
    curl_easy_setopt(easy, CURLOPT_ERRORBUFFER, transfer->error);
    curl_easy_setopt(easy,
                     CURLOPT_CONNECTTIMEOUT_MS,
                     static_cast<long>(options_.connect_timeout_seconds * 1000));
    curl_easy_setopt(
        easy, CURLOPT_TIMEOUT_MS, static_cast<long>(options_.transfer_timeout_seconds * 1000));
    curl_easy_setopt(easy, CURLOPT_LOW_SPEED_LIMIT, 1L);
    curl_easy_setopt(easy, CURLOPT_LOW_SPEED_TIME, options_.stall_timeout_seconds);
    curl_easy_setopt(easy, CURLOPT_MAXFILESIZE_LARGE, static_cast<curl_off_t>(options_.max_bytes));
    curl_easy_setopt(easy, CURLOPT_WRITEFUNCTION, OnBody);
    curl_easy_setopt(easy, CURLOPT_WRITEDATA, transfer.get());
    transfer->started = transfer->last_activity = MonotonicSeconds();
    transfer->stall_seconds = static_cast<double>(options_.stall_timeout_seconds);
    curl_easy_setopt(easy, CURLOPT_NOPROGRESS, 0L);
    curl_easy_setopt(easy, CURLOPT_XFERINFOFUNCTION, OnProgress);
    curl_easy_setopt(easy, CURLOPT_XFERINFODATA, transfer.get());
    if (job.first_start < 0) job.first_start = MonotonicSeconds();
    ++job.attempts;
    ++summary_.transfers;
    if (job.attempts > 1) ++summary_.retries;
    ++per_host_active_[job.host];
    const CURLMcode added = curl_multi_add_handle(multi_, easy);
    WOC_CHECK(added == CURLM_OK, curl_multi_strerror(added));
    active_.push_back(std::move(transfer));
  }

  // Closes the transfer and removes its partial file.
  void Discard(Transfer& transfer) {
    if (transfer.easy != nullptr) {
      curl_multi_remove_handle(multi_, transfer.easy);
      curl_easy_cleanup(transfer.easy);
      transfer.easy = nullptr;
    }
    if (transfer.fd >= 0) {
      ::close(transfer.fd);
      transfer.fd = -1;
      std::error_code ignored;
      fs::remove(transfer.temporary, ignored);
    }
  }

  void Finish(CURL* easy, CURLcode code) {
    Transfer* raw = nullptr;
    curl_easy_getinfo(easy, CURLINFO_PRIVATE, &raw);
    const auto it = std::find_if(active_.begin(), active_.end(), [raw](const auto& transfer) {
      return transfer.get() == raw;
    });
    WOC_CHECK(it != active_.end(), "finished transfer is not active");
    std::unique_ptr<Transfer> transfer = std::move(*it);
    active_.erase(it);
    Job& job = *transfer->job;
    --per_host_active_[job.host];
    const Outcome outcome = Classify(code, *transfer, options_);
    if (outcome.success) {
      Store(*transfer);
      return;
    }
    Discard(*transfer);
    if (outcome.retryable && job.attempts < options_.attempts) {
      if (outcome.retry_after_seconds <= options_.max_retry_after_seconds) {
        const double backoff = std::min(options_.max_backoff_seconds,
                                        options_.backoff_seconds * std::pow(2.0, job.attempts - 1));
        const double delay = std::max(backoff, outcome.retry_after_seconds);
        job.not_before = MonotonicSeconds() + delay;
        if (outcome.rate_limited) {
          host_not_before_[job.host] = std::max(HostNotBefore(job.host), job.not_before);
        }
        waiting_.push_back(&job);
        return;
      }
    }
    Failure failure = outcome.failure;
    if (job.attempts > 1) failure.detail += " after " + std::to_string(job.attempts) + " attempts";
    if (outcome.retryable && outcome.retry_after_seconds > options_.max_retry_after_seconds) {
      failure.detail += "; Retry-After " +
                        std::to_string(static_cast<long>(outcome.retry_after_seconds)) +
                        " s exceeds the limit of " +
                        std::to_string(static_cast<long>(options_.max_retry_after_seconds)) + " s";
    }
    Report(job, outcome.http_status, nullptr, &failure);
  }

  void Store(Transfer& transfer) {
    Job& job = *transfer.job;
    long status = 0;
    curl_easy_getinfo(transfer.easy, CURLINFO_RESPONSE_CODE, &status);
    char* content_type = nullptr;
    curl_easy_getinfo(transfer.easy, CURLINFO_CONTENT_TYPE, &content_type);
    DownloadCache::Entry entry;
    entry.sha256 = transfer.hash.HexDigest();
    entry.bytes = transfer.bytes;
    entry.content_type = content_type != nullptr ? content_type : "";
    curl_multi_remove_handle(multi_, transfer.easy);
    curl_easy_cleanup(transfer.easy);
    transfer.easy = nullptr;
    const int fd = transfer.fd;
    transfer.fd = -1;
    const bool flushed = ::fsync(fd) == 0;
    const bool closed = ::close(fd) == 0;
    if (!flushed || !closed) {
      const Failure failure{FailureReason::kIoError, "cannot flush the download: " + ErrnoText()};
      std::error_code ignored;
      fs::remove(transfer.temporary, ignored);
      Report(job, status, nullptr, &failure);
      return;
    }
    try {
      cache_.Add(job.url, transfer.temporary, entry);
    } catch (...) {
      std::error_code ignored;
      fs::remove(transfer.temporary, ignored);
      throw;
    }
    ++summary_.downloaded;
    summary_.bytes_downloaded += entry.bytes;
    Report(job, status, &entry, nullptr);
  }

  void Report(const Job& job,
              long status,
              const DownloadCache::Entry* entry,
              const Failure* failure) {
    const double seconds = MonotonicSeconds() - job.first_start;
    for (const size_t index : job.requests) {
      FetchResult& result = summary_.results[index];
      result.attempts = job.attempts;
      result.http_status = status;
      result.seconds = seconds;
      if (entry != nullptr) {
        result.entry = *entry;
        result.ok = true;
      } else {
        result.failure = *failure;
      }
    }
    if (progress_ != nullptr) progress_->Advance();
  }

  std::vector<Job>& jobs_;
  DownloadCache& cache_;
  const FetchOptions& options_;
  FetchSummary& summary_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  const std::string user_agent_;
  const std::string protocols_;
  CURLM* multi_ = nullptr;
  std::deque<Job*> waiting_;
  std::vector<std::unique_ptr<Transfer>> active_;
  std::map<std::string, int> per_host_active_;
  std::map<std::string, double> host_not_before_;
};

void CheckPositive(double value, const char* name) {
  if (!(value > 0) || !std::isfinite(value)) {
    throw UsageError(ExpectedFound(std::string(name) + " above 0", NumberText(value)));
  }
}

}  // namespace

void FetchOptions::Check() const {
  if (max_transfers < 1) {
    throw UsageError(ExpectedFound("max_transfers of at least 1", std::to_string(max_transfers)));
  }
  if (max_per_host < 1) {
    throw UsageError(ExpectedFound("max_per_host of at least 1", std::to_string(max_per_host)));
  }
  CheckPositive(connect_timeout_seconds, "connect_timeout_seconds");
  CheckPositive(transfer_timeout_seconds, "transfer_timeout_seconds");
  if (stall_timeout_seconds < 1) {
    throw UsageError(ExpectedFound("stall_timeout_seconds of at least 1 (whole seconds)",
                                   std::to_string(stall_timeout_seconds)));
  }
  if (attempts < 1)
    throw UsageError(ExpectedFound("attempts of at least 1", std::to_string(attempts)));
  if (!(backoff_seconds >= 0) || !(max_backoff_seconds >= backoff_seconds)) {
    throw UsageError(
        ExpectedFound("0 <= backoff_seconds <= max_backoff_seconds",
                      NumberText(backoff_seconds) + " and " + NumberText(max_backoff_seconds)));
  }
  if (!(max_retry_after_seconds >= 0)) {
    throw UsageError(ExpectedFound("max_retry_after_seconds of at least 0",
                                   NumberText(max_retry_after_seconds)));
  }
  if (max_bytes < 1)
    throw UsageError(ExpectedFound("max_bytes of at least 1", std::to_string(max_bytes)));
  if (max_redirects < 0) {
    throw UsageError(ExpectedFound("max_redirects of at least 0", std::to_string(max_redirects)));
  }
}

std::string DefaultUserAgent() {
  return "woc/" + GetBuildInfo().version + " (dataset fetch; libcurl/" +
         curl_version_info(CURLVERSION_NOW)->version + ")";
}

DownloadCache::DownloadCache(fs::path root) : root_(std::move(root)) {
  std::error_code error;
  for (const char* folder : {"sha256", "tmp"}) {
    fs::create_directories(root_ / folder, error);
    if (error)
      throw IoError("cannot create cache folder: " + error.message(), {(root_ / folder).string()});
  }
  RemoveStalePartials(root_ / "tmp");
  const fs::path map_path = root_ / kUrlMapName;
  if (!fs::exists(map_path, error)) return;
  std::ifstream in(map_path, std::ios::binary);
  if (!in) throw IoError("cannot open the cache's URL map", {map_path.string()});
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw IoError("cannot read the cache's URL map", {map_path.string()});
  by_url_ = ParseUrlMap(text.str(), &skipped_lines_);
}

std::map<std::string, DownloadCache::Entry> DownloadCache::ParseUrlMap(std::string_view text,
                                                                       size_t* skipped_lines) {
  std::map<std::string, Entry> by_url;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(start, end - start);
    start = end + 1;
    if (line.find_first_not_of(" \t\r") == std::string_view::npos) continue;
    try {
      const nlohmann::json record = ParseJson(line, {});
      Entry entry;
      const std::string url = record.at("url").get<std::string>();
      entry.sha256 = record.at("sha256").get<std::string>();
      // get<int64_t>() on 1e300 would be an undefined conversion, on -1 a nonsense size.
      const nlohmann::json& bytes = record.at("bytes");
      const bool valid_size =
          bytes.is_number_unsigned()
              ? bytes.get<uint64_t>() <= uint64_t{std::numeric_limits<int64_t>::max()}
              : bytes.is_number_integer() && bytes.get<int64_t>() >= 0;
      if (!valid_size) throw std::runtime_error("bad size");
      entry.bytes = bytes.get<int64_t>();
      if (record.contains("content_type"))
        entry.content_type = record["content_type"].get<std::string>();
      if (url.empty() || !IsSha256Hex(entry.sha256)) throw std::runtime_error("bad entry");
      entry.sha256 = ToLower(entry.sha256);
      by_url[url] = entry;
    } catch (const std::exception&) {
      // A torn line of a killed run, or a hand edit gone wrong.
      if (skipped_lines != nullptr) ++*skipped_lines;
    }
  }
  return by_url;
}

fs::path CacheBlobPath(const fs::path& cache_root, std::string_view sha256) {
  const std::string hex = ToLower(std::string(sha256));
  WOC_CHECK(IsSha256Hex(hex), "blob name is not a SHA-256");
  return cache_root / "sha256" / hex.substr(0, 2) / hex;
}

bool DownloadCache::HasBlob(std::string_view sha256) const {
  if (!IsSha256Hex(sha256)) return false;
  std::error_code error;
  return fs::is_regular_file(BlobPath(sha256), error);
}

std::optional<DownloadCache::Entry> DownloadCache::Find(const std::string& url) const {
  std::optional<Entry> entry;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = by_url_.find(url);
    if (it != by_url_.end()) entry = it->second;
  }
  if (entry && !HasBlob(entry->sha256)) return std::nullopt;
  return entry;
}

fs::path DownloadCache::NewTemporaryPath() {
  // One counter for every cache object of the process, so two objects on one folder never
  // hand out the same name.
  static std::atomic<unsigned> counter{0};
  return root_ / "tmp" / (std::to_string(::getpid()) + "-" + std::to_string(counter++) + ".part");
}

void DownloadCache::Add(const std::string& url, const fs::path& temporary, const Entry& entry) {
  const fs::path blob = BlobPath(entry.sha256);
  std::error_code error;
  fs::create_directories(blob.parent_path(), error);
  if (error)
    throw IoError("cannot create cache folder: " + error.message(), {blob.parent_path().string()});
  if (fs::is_regular_file(blob, error)) {
    fs::remove(temporary, error);
  } else {
    fs::rename(temporary, blob, error);
    if (error)
      throw IoError("cannot move the download into the cache: " + error.message(), {blob.string()});
  }
  nlohmann::ordered_json record;
  record["url"] = url;
  record["sha256"] = entry.sha256;
  record["bytes"] = entry.bytes;
  record["content_type"] = entry.content_type;
  const std::string line =
      record.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  std::lock_guard<std::mutex> lock(mutex_);
  const fs::path map_path = root_ / kUrlMapName;
  // One append of the whole line: a kill leaves at most a torn last line, which is skipped.
  const int fd = ::open(map_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) throw IoError("cannot open the cache's URL map: " + ErrnoText(), {map_path.string()});
  const ssize_t written = ::write(fd, line.data(), line.size());
  const int saved_errno = errno;
  ::close(fd);
  if (written != static_cast<ssize_t>(line.size())) {
    errno = saved_errno;
    throw IoError("cannot append to the cache's URL map: " + ErrnoText(), {map_path.string()});
  }
  by_url_[url] = entry;
}

size_t DownloadCache::entries() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return by_url_.size();
}

FetchSummary FetchUrls(const std::vector<FetchRequest>& requests,
                       DownloadCache& cache,
                       const FetchOptions& options,
                       ProgressReporter* progress,
                       const CancellationToken* cancel) {
  options.Check();
  InitCurlOnce();
  const internal::Stopwatch elapsed;
  FetchSummary summary;
  summary.results.resize(requests.size());
  std::vector<Job> jobs;
  std::map<std::string, size_t> job_of_url;
  for (size_t i = 0; i < requests.size(); ++i) {
    const FetchRequest& request = requests[i];
    FetchResult& result = summary.results[i];
    result.url = request.url;
    const auto fail = [&result, &summary](FailureReason reason, std::string detail) {
      result.failure = Failure{reason, std::move(detail)};
      ++summary.failed;
    };
    std::optional<DownloadCache::Entry> cached;
    if (!request.expected_sha256.empty() && cache.HasBlob(request.expected_sha256)) {
      cached = DownloadCache::Entry{ToLower(request.expected_sha256),
                                    FileSizeOr(cache.BlobPath(request.expected_sha256), 0),
                                    ""};
    } else {
      cached = cache.Find(request.url);
    }
    if (cached) {
      result.entry = *cached;
      result.from_cache = true;
      ++summary.from_cache;
      if (!request.expected_sha256.empty() && ToLower(request.expected_sha256) != cached->sha256) {
        fail(FailureReason::kSha256Mismatch,
             "the cached download of this URL is " +
                 ExpectedFound(ToLower(request.expected_sha256), cached->sha256));
      } else {
        result.ok = true;
      }
      continue;
    }
    if (options.offline) {
      fail(FailureReason::kNotCached, "offline, and the URL is not in the cache");
      continue;
    }
    const std::string scheme = SchemeOf(request.url);
    if (scheme == "file" && !options.allow_file_urls) {
      fail(FailureReason::kBadUrl, "file URLs are only fetched when allowed (--allow-file-urls)");
      continue;
    }
    if (scheme != "http" && scheme != "https" && scheme != "file") {
      fail(FailureReason::kBadUrl, "only http and https URLs are fetched");
      continue;
    }
    const std::optional<std::string> host = HostKey(request.url);
    if (!host) {
      fail(FailureReason::kBadUrl, "libcurl cannot parse the URL");
      continue;
    }
    const auto [it, inserted] = job_of_url.emplace(request.url, jobs.size());
    if (inserted) jobs.push_back(Job{request.url, *host, {}, 0, 0, -1});
    jobs[it->second].requests.push_back(i);
  }
  if (!jobs.empty()) {
    if (progress != nullptr) progress->Start("download", jobs.size());
    {
      Fetcher fetcher(jobs, cache, options, summary, progress, cancel);
      fetcher.Run();
    }
    if (progress != nullptr) progress->Finish();
    for (const Job& job : jobs) {
      for (const size_t index : job.requests) {
        FetchResult& result = summary.results[index];
        const std::string& expected = requests[index].expected_sha256;
        if (result.ok && !expected.empty() && ToLower(expected) != result.entry.sha256) {
          result.ok = false;
          result.failure =
              Failure{FailureReason::kSha256Mismatch,
                      "the download is " + ExpectedFound(ToLower(expected), result.entry.sha256)};
        }
        if (!result.ok) ++summary.failed;
      }
    }
  }
  summary.seconds = elapsed.Seconds();
  return summary;
}

}  // namespace woc
