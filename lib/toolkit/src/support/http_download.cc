#include "woc/toolkit/support/http_download.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <mutex>
#include <unistd.h>
#include <utility>

#include "support/http_transfer.h"

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using internal::MonotonicSeconds;

std::string ErrnoText() { return std::strerror(errno); }

int64_t FileSizeOr0(const fs::path& path) {
  std::error_code error;
  const auto size = fs::file_size(path, error);
  return error ? 0 : static_cast<int64_t>(size);
}

bool IsSuccessStatus(long status) { return status == 0 || (status >= 200 && status < 300); }

// 1xx and followed 3xx answers come before the one whose body is wanted.
bool IsInterimStatus(long status) {
  return (status >= 100 && status < 200) || (status >= 300 && status < 400);
}

// The value of a Content-Length header line, or nullopt for another line or a bad value.
std::optional<int64_t> ContentLength(std::string_view line) {
  constexpr std::string_view kName = "content-length:";
  if (line.size() < kName.size()) return std::nullopt;
  for (size_t i = 0; i < kName.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(line[i])) != kName[i]) return std::nullopt;
  }
  const std::string value(line.substr(kName.size()));
  char* end = nullptr;
  errno = 0;
  const long long length = std::strtoll(value.c_str(), &end, 10);
  if (errno != 0 || end == value.c_str() || length < 0) return std::nullopt;
  return static_cast<int64_t>(length);
}

void ClassifyStatus(HttpDownloadResult& result) {
  const long status = result.http_status;
  Failure failure{FailureReason::kHttpStatus, "HTTP " + std::to_string(status)};
  if (status == 404) {
    failure.reason = FailureReason::kHttp404;
  } else if (status == 429) {
    failure.reason = FailureReason::kRateLimited;
    result.retryable = true;
  } else {
    result.retryable = status == 408 || (status >= 500 && status <= 599 && status != 501);
  }
  result.failure = std::move(failure);
}

// The reason for a libcurl error, and whether another try may succeed.
std::pair<FailureReason, bool> ReasonOf(CURLcode code, const std::string& message) {
  switch (code) {
    case CURLE_UNSUPPORTED_PROTOCOL:
    case CURLE_URL_MALFORMAT:
      return {FailureReason::kBadUrl, false};
    case CURLE_OPERATION_TIMEDOUT:
      // libcurl reports its low-speed abort as "Operation too slow. Less than ..."; every other
      // timeout (connect, overall) is worded differently.
      return {message.find("too slow") != std::string::npos ? FailureReason::kStalled
                                                            : FailureReason::kTimeout,
              false};
    case CURLE_PARTIAL_FILE:
      return {FailureReason::kTruncated, true};
    case CURLE_RECV_ERROR:
    case CURLE_SEND_ERROR:
    case CURLE_GOT_NOTHING:
    case CURLE_HTTP2:
    case CURLE_HTTP2_STREAM:
      return {FailureReason::kConnectionFailed, true};
    case CURLE_COULDNT_RESOLVE_HOST:
    case CURLE_COULDNT_RESOLVE_PROXY:
      return {FailureReason::kHostNotFound, false};
    case CURLE_PEER_FAILED_VERIFICATION:
    case CURLE_SSL_CONNECT_ERROR:
    case CURLE_SSL_CERTPROBLEM:
    case CURLE_SSL_CIPHER:
    case CURLE_SSL_CACERT_BADFILE:
      return {FailureReason::kTlsError, false};
    case CURLE_FILE_COULDNT_READ_FILE:
      return {FailureReason::kMissingFile, false};
    case CURLE_WRITE_ERROR:
      return {FailureReason::kIoError, false};
    default:
      return {FailureReason::kConnectionFailed, false};
  }
}

void CheckPositive(double value, const char* name) {
  if (!(value > 0) || !std::isfinite(value)) {
    throw UsageError(ExpectedFound(std::string(name) + " above 0", NumberText(value)));
  }
}

bool IsSchemeText(const std::string& text) {
  if (text.empty() || !std::isalpha(static_cast<unsigned char>(text[0]))) return false;
  for (const char c : text) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '+' && c != '-' && c != '.') {
      return false;
    }
  }
  return true;
}

}  // namespace

namespace internal {

void InitCurl() {
  static std::once_flag once;
  std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
}

HttpTransfer::HttpTransfer(const std::string& url,
                           fs::path partial,
                           const HttpDownloadOptions& options,
                           int64_t resume_from)
    : partial_(std::move(partial)),
      max_bytes_(options.max_bytes),
      max_redirects_(options.max_redirects),
      resume_from_(resume_from),
      stall_seconds_(static_cast<double>(options.stall_timeout_seconds)) {
  easy_ = curl_easy_init();
  WOC_CHECK(easy_ != nullptr, "curl_easy_init");
  fd_ = ::open(partial_.c_str(),
               O_WRONLY | O_CREAT | O_CLOEXEC | (resume_from_ > 0 ? O_APPEND : O_TRUNC),
               0644);
  if (fd_ < 0) {
    const std::string reason = "cannot open the download file: " + ErrnoText();
    curl_easy_cleanup(easy_);
    throw IoError(reason, {partial_.string()});
  }
  const std::string user_agent =
      options.user_agent.empty() ? DefaultUserAgent() : options.user_agent;
  curl_easy_setopt(easy_, CURLOPT_URL, url.c_str());
  curl_easy_setopt(
      easy_, CURLOPT_PROTOCOLS_STR, options.allow_file_urls ? "http,https,file" : "http,https");
  curl_easy_setopt(easy_, CURLOPT_REDIR_PROTOCOLS_STR, "http,https");
  curl_easy_setopt(easy_, CURLOPT_FOLLOWLOCATION, 1L);
  curl_easy_setopt(easy_, CURLOPT_MAXREDIRS, options.max_redirects);
  curl_easy_setopt(easy_, CURLOPT_NOSIGNAL, 1L);
  curl_easy_setopt(easy_, CURLOPT_USERAGENT, user_agent.c_str());
  curl_easy_setopt(easy_, CURLOPT_ERRORBUFFER, error_);
  curl_easy_setopt(
      easy_, CURLOPT_CONNECTTIMEOUT_MS, static_cast<long>(options.connect_timeout_seconds * 1000));
  if (options.transfer_timeout_seconds > 0) {
    curl_easy_setopt(
        easy_, CURLOPT_TIMEOUT_MS, static_cast<long>(options.transfer_timeout_seconds * 1000));
  }
  curl_easy_setopt(easy_, CURLOPT_LOW_SPEED_LIMIT, 1L);
  curl_easy_setopt(easy_, CURLOPT_LOW_SPEED_TIME, options.stall_timeout_seconds);
  if (resume_from_ > 0) {
    curl_easy_setopt(easy_, CURLOPT_RESUME_FROM_LARGE, static_cast<curl_off_t>(resume_from_));
  }
  // Not CURLOPT_MAXFILESIZE: libcurl applies it to every answer, redirects and error pages too.
  curl_easy_setopt(easy_, CURLOPT_HEADERFUNCTION, OnHeader);
  curl_easy_setopt(easy_, CURLOPT_HEADERDATA, this);
  curl_easy_setopt(easy_, CURLOPT_WRITEFUNCTION, OnBody);
  curl_easy_setopt(easy_, CURLOPT_WRITEDATA, this);
  curl_easy_setopt(easy_, CURLOPT_NOPROGRESS, 0L);
  curl_easy_setopt(easy_, CURLOPT_XFERINFOFUNCTION, OnProgress);
  curl_easy_setopt(easy_, CURLOPT_XFERINFODATA, this);
  started_ = last_activity_ = MonotonicSeconds();
}

HttpTransfer::~HttpTransfer() {
  curl_easy_cleanup(easy_);
  CloseFile(false);
}

size_t HttpTransfer::OnBody(char* data, size_t size, size_t count, void* self) {
  return static_cast<HttpTransfer*>(self)->Receive(std::string_view(data, size * count));
}

size_t HttpTransfer::OnHeader(char* data, size_t size, size_t count, void* self) {
  return static_cast<HttpTransfer*>(self)->Header(std::string_view(data, size * count));
}

size_t HttpTransfer::Header(std::string_view line) {
  if (line.rfind("HTTP/", 0) == 0) {
    content_length_ = -1;  // Each answer of a redirect chain has its own.
  } else if (std::optional<int64_t> length = ContentLength(line)) {
    content_length_ = *length;
  } else if (line == "\r\n" || line == "\n") {
    long status = 0;
    curl_easy_getinfo(easy_, CURLINFO_RESPONSE_CODE, &status);
    // The end of the final answer's headers: a body that is too large is refused before it comes.
    if (!IsInterimStatus(status) && !CheckAnswer()) return 0;
  }
  return line.size();
}

size_t HttpTransfer::Receive(std::string_view piece) {
  if (!answer_checked_) {
    long status = 0;
    curl_easy_getinfo(easy_, CURLINFO_RESPONSE_CODE, &status);
    // The body of a redirect that libcurl follows is not the one wanted; skip it.
    if (IsInterimStatus(status)) return piece.size();
    if (!CheckAnswer()) return 0;  // A file URL, which has no headers.
  }
  // An error page's body is of no use; stopping here keeps its status and Retry-After.
  if (bad_status_) return 0;
  if (resume_from_ + bytes_received_ + static_cast<int64_t>(piece.size()) > max_bytes_) {
    abort_ = Failure{FailureReason::kTooLarge,
                     "the file exceeds the cap of " + std::to_string(max_bytes_) + " bytes"};
    return 0;
  }
  if (body_check_) {
    if (std::optional<Failure> failure = body_check_(piece)) {
      abort_ = std::move(failure);
      return 0;
    }
  }
  if (!Write(piece)) return 0;
  bytes_received_ += static_cast<int64_t>(piece.size());
  if (progress_) progress_(resume_from_ + bytes_received_);
  return piece.size();
}

// The final answer, once: its status, and its Content-Length against the cap.
bool HttpTransfer::CheckAnswer() {
  if (answer_checked_) return true;
  answer_checked_ = true;
  long status = 0;
  curl_easy_getinfo(easy_, CURLINFO_RESPONSE_CODE, &status);
  bad_status_ = !IsSuccessStatus(status);
  if (bad_status_ || content_length_ < 0) return true;
  // 206 continues the partial file; any other answer is the whole file.
  const int64_t file_bytes = status == 206 ? resume_from_ + content_length_ : content_length_;
  if (file_bytes <= max_bytes_) return true;
  abort_ = Failure{FailureReason::kTooLarge,
                   "Content-Length " + std::to_string(file_bytes) + " exceeds the cap of " +
                       std::to_string(max_bytes_) + " bytes"};
  return false;
}

bool HttpTransfer::Write(std::string_view piece) {
  while (!piece.empty()) {
    const ssize_t n = ::write(fd_, piece.data(), piece.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      abort_ = Failure{FailureReason::kIoError,
                       "cannot write " + partial_.string() + ": " + ErrnoText()};
      return false;
    }
    piece.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

int HttpTransfer::OnProgress(void* self, curl_off_t, curl_off_t received, curl_off_t, curl_off_t) {
  HttpTransfer& transfer = *static_cast<HttpTransfer*>(self);
  if (transfer.cancel_ != nullptr && transfer.cancel_->IsCancelled()) return 1;
  return transfer.Stalled(received) ? 1 : 0;
}

// libcurl's low-speed check averages over a window of several seconds, so a server that sends a
// little and then nothing is caught late; this watches for the last byte itself. Time spent
// connecting is the connect timeout's business, not a stall.
bool HttpTransfer::Stalled(curl_off_t received) {
  const double now = MonotonicSeconds();
  if (received != last_received_) {
    last_received_ = received;
    last_activity_ = now;
    return false;
  }
  curl_off_t connect_us = 0;
  curl_easy_getinfo(easy_, CURLINFO_CONNECT_TIME_T, &connect_us);
  if (connect_us <= 0) return false;
  const double since = std::max(last_activity_, started_ + static_cast<double>(connect_us) * 1e-6);
  if (now - since < stall_seconds_) return false;
  abort_ = Failure{FailureReason::kStalled,
                   "nothing received for " + std::to_string(static_cast<long>(now - since)) +
                       " s after " + std::to_string(received) + " bytes"};
  return true;
}

HttpDownloadResult HttpTransfer::Finish(CURLcode code) {
  HttpDownloadResult result;
  curl_easy_getinfo(easy_, CURLINFO_RESPONSE_CODE, &result.http_status);
  curl_off_t retry_after = 0;
  curl_easy_getinfo(easy_, CURLINFO_RETRY_AFTER, &retry_after);
  result.retry_after_seconds = static_cast<double>(retry_after);
  char* content_type = nullptr;
  curl_easy_getinfo(easy_, CURLINFO_CONTENT_TYPE, &content_type);
  result.content_type = content_type != nullptr ? content_type : "";
  curl_off_t connect_us = 0;
  curl_easy_getinfo(easy_, CURLINFO_CONNECT_TIME_T, &connect_us);
  result.connected = connect_us > 0 || bytes_received_ > 0;
  result.resumed_from = resume_from_;
  result.bytes_received = bytes_received_;
  // libcurl passes a 416 answer to a range request as success, with no body.
  resume_refused_ =
      resume_from_ > 0 &&
      (code == CURLE_RANGE_ERROR || code == CURLE_BAD_DOWNLOAD_RESUME || result.http_status == 416);
  Classify(code, result);
  if (!CloseFile(!result.failure) && !result.failure) {
    result.failure =
        Failure{FailureReason::kIoError, "cannot flush " + partial_.string() + ": " + ErrnoText()};
  }
  return result;
}

void HttpTransfer::Classify(CURLcode code, HttpDownloadResult& result) const {
  if (abort_) {
    result.failure = abort_;
  } else if (bad_status_ || (code == CURLE_OK && !IsSuccessStatus(result.http_status))) {
    ClassifyStatus(result);
  } else if (code == CURLE_TOO_MANY_REDIRECTS) {
    result.failure = Failure{FailureReason::kRedirectLoop,
                             "more than " + std::to_string(max_redirects_) + " redirects"};
  } else if (code != CURLE_OK) {
    const std::string message = error_[0] != '\0' ? error_ : curl_easy_strerror(code);
    const auto [reason, retryable] = ReasonOf(code, message);
    result.failure = Failure{reason, message};
    result.retryable = retryable;
  }
}

bool HttpTransfer::CloseFile(bool flush) {
  if (fd_ < 0) return true;
  const bool flushed = !flush || ::fsync(fd_) == 0;
  const int fsync_errno = errno;
  const bool closed = ::close(fd_) == 0;
  fd_ = -1;
  if (!flushed) errno = fsync_errno;
  return flushed && closed;
}

}  // namespace internal

void HttpDownloadOptions::Check() const {
  CheckPositive(connect_timeout_seconds, "connect_timeout_seconds");
  if (stall_timeout_seconds < 1) {
    throw UsageError(ExpectedFound("stall_timeout_seconds of at least 1 (whole seconds)",
                                   std::to_string(stall_timeout_seconds)));
  }
  if (!(transfer_timeout_seconds >= 0) || !std::isfinite(transfer_timeout_seconds)) {
    throw UsageError(ExpectedFound("transfer_timeout_seconds of at least 0 (0 = no limit)",
                                   NumberText(transfer_timeout_seconds)));
  }
  if (max_bytes < 1) {
    throw UsageError(ExpectedFound("max_bytes of at least 1", std::to_string(max_bytes)));
  }
  if (max_redirects < 0) {
    throw UsageError(ExpectedFound("max_redirects of at least 0", std::to_string(max_redirects)));
  }
}

std::string DefaultUserAgent() {
  return "woc/" + GetBuildInfo().version + " (libcurl/" +
         curl_version_info(CURLVERSION_NOW)->version + ")";
}

std::optional<Failure> CheckDownloadUrl(const std::string& url, bool allow_file_urls) {
  const std::string allowed = allow_file_urls ? "http, https, file" : "http, https";
  const auto colon = url.find(':');
  std::string scheme = colon == std::string::npos ? "" : url.substr(0, colon);
  for (char& c : scheme) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (scheme == "http" || scheme == "https" || (allow_file_urls && scheme == "file")) {
    return std::nullopt;
  }
  if (!IsSchemeText(scheme)) {
    return Failure{FailureReason::kBadUrl, "not a URL with a scheme (allowed: " + allowed + ")"};
  }
  return Failure{FailureReason::kBadUrl,
                 "the scheme \"" + scheme + "\" is not downloaded (allowed: " + allowed + ")"};
}

HttpDownloadResult DownloadOverHttp(const std::string& url,
                                    const fs::path& partial,
                                    const HttpDownloadOptions& options,
                                    const DownloadProgress& progress,
                                    const CancellationToken* cancel) {
  options.Check();
  HttpDownloadResult result;
  result.failure = CheckDownloadUrl(url, options.allow_file_urls);
  if (result.failure) return result;
  internal::InitCurl();
  int64_t resume_from = options.resume ? FileSizeOr0(partial) : 0;
  // A second request only when the server cannot continue the partial file.
  for (int request = 0; request < 2; ++request) {
    internal::HttpTransfer transfer(url, partial, options, resume_from);
    transfer.SetProgress(progress);
    transfer.SetCancel(cancel);
    result = transfer.Finish(curl_easy_perform(transfer.handle()));
    if (cancel != nullptr) {
      cancel->ThrowIfCancelled("the download of " + url + " stopped; " +
                               std::to_string(FileSizeOr0(partial)) + " bytes are kept in " +
                               partial.string() + (options.resume ? "; run again to resume" : ""));
    }
    if (!transfer.resume_refused()) break;
    resume_from = 0;
  }
  return result;
}

}  // namespace woc
