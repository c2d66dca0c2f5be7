// One libcurl transfer under the policy of woc/toolkit/support/http_download.h (internal to woc::toolkit).
// DownloadOverHttp runs one with curl_easy_perform; the dataset fetcher (fetch.cc) adds many to a
// curl multi handle. Either way the handle is set up, fed and judged here, so the two downloads
// cannot drift apart.
#pragma once

#include <cstdint>
#include <curl/curl.h>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "woc/toolkit/support/failure_reason.h"
#include "woc/toolkit/support/http_download.h"
#include "woc/toolkit/support/progress.h"

namespace woc::internal {

// curl_global_init, once per process; before any curl handle is made.
void InitCurl();

class HttpTransfer {
 public:
  // Sees each piece of the body before it is written; a Failure stops the transfer with it.
  using BodyCheck = std::function<std::optional<Failure>(std::string_view piece)>;

  // Opens `partial` for writing, appending when `resume_from` (its size) is above 0 and
  // truncating it otherwise, and sets up a handle for `url` under `options` (already checked).
  // Throws IoError when the file cannot be opened.
  HttpTransfer(const std::string& url,
               std::filesystem::path partial,
               const HttpDownloadOptions& options,
               int64_t resume_from);
  // Cleans up the handle (a multi handle must have let go of it) and closes the file, which
  // stays on disk.
  ~HttpTransfer();
  HttpTransfer(const HttpTransfer&) = delete;
  HttpTransfer& operator=(const HttpTransfer&) = delete;

  CURL* handle() const { return easy_; }
  const std::filesystem::path& partial() const { return partial_; }
  void SetBodyCheck(BodyCheck check) { body_check_ = std::move(check); }
  void SetProgress(DownloadProgress progress) { progress_ = std::move(progress); }
  // Aborts the transfer when `cancel` fires (for a blocking curl_easy_perform).
  void SetCancel(const CancellationToken* cancel) { cancel_ = cancel; }

  // What the transfer came to, once libcurl reported `code` for it. A complete file is flushed
  // to disk and closed; when that fails, the result is a kIoError failure.
  HttpDownloadResult Finish(CURLcode code);

  // After Finish: the server could not continue the partial file, so it is to be fetched whole.
  bool resume_refused() const { return resume_refused_; }

 private:
  static size_t OnHeader(char* data, size_t size, size_t count, void* self);
  static size_t OnBody(char* data, size_t size, size_t count, void* self);
  static int OnProgress(void* self, curl_off_t, curl_off_t received, curl_off_t, curl_off_t);
  size_t Header(std::string_view line);
  size_t Receive(std::string_view piece);
  bool CheckAnswer();
  bool Write(std::string_view piece);
  bool Stalled(curl_off_t received);
  void Classify(CURLcode code, HttpDownloadResult& result) const;
  bool CloseFile(bool flush);

  CURL* easy_ = nullptr;
  int fd_ = -1;
  std::filesystem::path partial_;
  int64_t max_bytes_ = 0;
  long max_redirects_ = 0;
  int64_t resume_from_ = 0;
  int64_t bytes_received_ = 0;
  int64_t content_length_ = -1;  // Of the answer whose headers are coming in; -1 = none.
  BodyCheck body_check_;
  DownloadProgress progress_;
  const CancellationToken* cancel_ = nullptr;
  bool answer_checked_ = false;
  bool bad_status_ = false;  // A non-2xx answer: its body is not wanted.
  bool resume_refused_ = false;
  std::optional<Failure> abort_;  // Why a callback stopped the transfer.
  double stall_seconds_ = 0;
  double started_ = 0;        // MonotonicSeconds() when the transfer was set up.
  double last_activity_ = 0;  // MonotonicSeconds() when body bytes last arrived.
  curl_off_t last_received_ = 0;
  char error_[CURL_ERROR_SIZE] = "";
};

}  // namespace woc::internal
