#include "woc/toolkit/support/failure_reason.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

struct ReasonName {
  FailureReason reason;
  std::string_view name;
};

constexpr ReasonName kReasonNames[] = {
    {FailureReason::kHttp404, "http_404"},
    {FailureReason::kHttpStatus, "http_status"},
    {FailureReason::kRateLimited, "rate_limited"},
    {FailureReason::kTimeout, "timeout"},
    {FailureReason::kStalled, "stalled"},
    {FailureReason::kConnectionFailed, "connection_failed"},
    {FailureReason::kHostNotFound, "host_not_found"},
    {FailureReason::kTlsError, "tls_error"},
    {FailureReason::kTooLarge, "too_large"},
    {FailureReason::kRedirectLoop, "redirect_loop"},
    {FailureReason::kBadUrl, "bad_url"},
    {FailureReason::kTruncated, "truncated"},
    {FailureReason::kNotAnImage, "not_an_image"},
    {FailureReason::kHtmlPage, "html_page"},
    {FailureReason::kUnsupportedFormat, "unsupported_format"},
    {FailureReason::kDecodeFailed, "decode_failed"},
    {FailureReason::kTooSmall, "too_small"},
    {FailureReason::kTooLargePixels, "too_large_pixels"},
    {FailureReason::kBadCrop, "bad_crop"},
    {FailureReason::kSha256Mismatch, "sha256_mismatch"},
    {FailureReason::kNotCached, "not_cached"},
    {FailureReason::kMissingFile, "missing_file"},
    {FailureReason::kIoError, "io_error"},
};

}  // namespace

std::string_view ToString(FailureReason reason) {
  for (const ReasonName& entry : kReasonNames) {
    if (entry.reason == reason) return entry.name;
  }
  return "unknown";
}

FailureReason FailureReasonFromString(std::string_view text) {
  std::string valid;
  for (const ReasonName& entry : kReasonNames) {
    if (entry.name == text) return entry.reason;
    valid += (valid.empty() ? "" : ", ") + std::string(entry.name);
  }
  throw InputError(
      ExpectedFound("a failure reason (" + valid + ")", "'" + std::string(text) + "'"));
}

}  // namespace woc
