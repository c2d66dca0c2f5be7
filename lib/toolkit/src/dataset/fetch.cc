#include "woc/toolkit/dataset/fetch.h"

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
#include <signal.h>
#include <sstream>
#include <unistd.h>

#include "support/http_transfer.h"

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/support/image_check.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

constexpr char kUrlMapName[] = "urls.jsonl";
// Enough for every format's magic bytes and for LooksLikeHtml to see past a doctype.
constexpr size_t kHeadBytes = 64;

using internal::MonotonicSeconds;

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

// The dataset fetch's limits as the transfer policy of http_download.h.
HttpDownloadOptions TransferPolicy(const FetchOptions& options) {
  HttpDownloadOptions policy;
  policy.connect_timeout_seconds = options.connect_timeout_seconds;
  policy.stall_timeout_seconds = options.stall_timeout_seconds;
  policy.transfer_timeout_seconds = options.transfer_timeout_seconds;
  policy.max_bytes = options.max_bytes;
  policy.max_redirects = options.max_redirects;
  policy.allow_file_urls = options.allow_file_urls;
  policy.user_agent = options.user_agent.empty() ? DefaultUserAgent() : options.user_agent;
  return policy;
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
  fs::path temporary;
  std::unique_ptr<internal::HttpTransfer> http;
  Sha256 hash;
  std::string head;
  bool head_checked = false;

  // Each piece of the body: the image check on the first bytes, and the hash that names the blob.
  std::optional<Failure> Take(std::string_view piece) {
    if (!head_checked) {
      head.append(piece.data(), std::min(piece.size(), kHeadBytes - head.size()));
      if (head.size() >= kHeadBytes) {
        head_checked = true;
        if (std::optional<Failure> failure = CheckImageMagic(head)) return failure;
      }
    }
    hash.Update(piece);
    return std::nullopt;
  }
};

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
        policy_(TransferPolicy(options)) {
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
    Transfer* raw = transfer.get();
    transfer->job = &job;
    transfer->temporary = cache_.NewTemporaryPath();
    transfer->http =
        std::make_unique<internal::HttpTransfer>(job.url, transfer->temporary, policy_, 0);
    transfer->http->SetBodyCheck([raw](std::string_view piece) { return raw->Take(piece); });
    CURL* easy = transfer->http->handle();
    curl_easy_setopt(easy, CURLOPT_PRIVATE, raw);
    if (job.first_start < 0) job.first_start = MonotonicSeconds();
    ++job.attempts;
    ++summary_.transfers;
    if (job.attempts > 1) ++summary_.retries;
    ++per_host_active_[job.host];
    const CURLMcode added = curl_multi_add_handle(multi_, easy);
    WOC_CHECK(added == CURLM_OK, curl_multi_strerror(added));
    active_.push_back(std::move(transfer));
  }

  // Ends the transfer and removes its partial file.
  void Discard(Transfer& transfer) {
    if (transfer.http != nullptr) {
      curl_multi_remove_handle(multi_, transfer.http->handle());
      transfer.http.reset();
    }
    std::error_code ignored;
    fs::remove(transfer.temporary, ignored);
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
    curl_multi_remove_handle(multi_, easy);
    HttpDownloadResult result = transfer->http->Finish(code);
    transfer->http.reset();
    // A body shorter than kHeadBytes is checked once it is complete.
    if (!result.failure && !transfer->head_checked) {
      result.failure = CheckImageMagic(transfer->head);
    }
    if (!result.failure) {
      Store(*transfer, result);
      return;
    }
    Discard(*transfer);
    if (result.retryable && job.attempts < options_.attempts &&
        result.retry_after_seconds <= options_.max_retry_after_seconds) {
      Retry(job, result.failure->reason == FailureReason::kRateLimited, result.retry_after_seconds);
      return;
    }
    Failure failure = *result.failure;
    if (job.attempts > 1) failure.detail += " after " + std::to_string(job.attempts) + " attempts";
    if (result.retryable && result.retry_after_seconds > options_.max_retry_after_seconds) {
      failure.detail += "; Retry-After " +
                        std::to_string(static_cast<long>(result.retry_after_seconds)) +
                        " s exceeds the limit of " +
                        std::to_string(static_cast<long>(options_.max_retry_after_seconds)) + " s";
    }
    Report(job, result.http_status, nullptr, &failure);
  }

  // Puts the job back in the queue after the back-off (at least `retry_after_seconds`); a rate
  // limit holds back the whole host.
  void Retry(Job& job, bool rate_limited, double retry_after_seconds) {
    const double backoff = std::min(options_.max_backoff_seconds,
                                    options_.backoff_seconds * std::pow(2.0, job.attempts - 1));
    job.not_before = MonotonicSeconds() + std::max(backoff, retry_after_seconds);
    if (rate_limited) {
      host_not_before_[job.host] = std::max(HostNotBefore(job.host), job.not_before);
    }
    waiting_.push_back(&job);
  }

  void Store(Transfer& transfer, const HttpDownloadResult& result) {
    Job& job = *transfer.job;
    DownloadCache::Entry entry;
    entry.sha256 = transfer.hash.HexDigest();
    entry.bytes = result.bytes_received;
    entry.content_type = result.content_type;
    try {
      cache_.Add(job.url, transfer.temporary, entry);
    } catch (...) {
      std::error_code ignored;
      fs::remove(transfer.temporary, ignored);
      throw;
    }
    ++summary_.downloaded;
    summary_.bytes_downloaded += entry.bytes;
    Report(job, result.http_status, &entry, nullptr);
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
  const HttpDownloadOptions policy_;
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
  // An overall limit is optional for one download, not for a batch from unknown hosts.
  CheckPositive(transfer_timeout_seconds, "transfer_timeout_seconds");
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
  TransferPolicy(*this).Check();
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
  // The map grows by a line per download: its cap is the general one, not a list's.
  by_url_ = ParseUrlMap(ReadFile(map_path), &skipped_lines_);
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
  internal::InitCurl();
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
    if (std::optional<Failure> refused = CheckDownloadUrl(request.url, options.allow_file_urls)) {
      if (SchemeOf(request.url) == "file") refused->detail += "; file URLs need --allow-file-urls";
      fail(refused->reason, refused->detail);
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
