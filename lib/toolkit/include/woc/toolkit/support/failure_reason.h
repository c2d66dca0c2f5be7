// Why one image of a dataset could not be fetched, read or used. The fixed set of reasons that
// `woc dataset fetch` counts in its summary (success rates per source and per reason) and writes
// beside each failed record.
#pragma once

#include <string>
#include <string_view>

namespace woc {

enum class FailureReason {
  kHttp404,            // "http_404": the server answered 404 Not Found.
  kHttpStatus,         // "http_status": another error status (4xx, or 5xx after the retries).
  kRateLimited,        // "rate_limited": 429 after the retries, or a Retry-After beyond the limit.
  kTimeout,            // "timeout": no connection in time, or the transfer took too long overall.
  kStalled,            // "stalled": the transfer received (almost) nothing for the stall time.
  kConnectionFailed,   // "connection_failed": refused, reset or closed without an answer.
  kHostNotFound,       // "host_not_found": the host name does not resolve.
  kTlsError,           // "tls_error": the TLS handshake or certificate check failed.
  kTooLarge,           // "too_large": the body or file exceeds the size cap.
  kRedirectLoop,       // "redirect_loop": more redirects than allowed.
  kBadUrl,             // "bad_url": malformed, or a scheme that is not allowed (file without flag).
  kTruncated,          // "truncated": the body or the image data ends early.
  kNotAnImage,         // "not_an_image": the bytes are no image format woc knows (or empty).
  kHtmlPage,           // "html_page": an HTML (error or landing) page instead of an image.
  kUnsupportedFormat,  // "unsupported_format": an image format OpenCV cannot decode (e.g. GIF).
  kDecodeFailed,       // "decode_failed": the image is corrupt; OpenCV could not decode it.
  kTooSmall,           // "too_small": the image or crop is below the minimum size.
  kTooLargePixels,     // "too_large_pixels": more pixels than the limit (decompression bomb).
  kBadCrop,            // "bad_crop": a crop box lies outside the image.
  kSha256Mismatch,     // "sha256_mismatch": the content differs from the manifest's SHA-256.
  kNotCached,          // "not_cached": --offline and the URL is not in the download cache.
  kMissingFile,        // "missing_file": a local file, archive or archive member is not there.
  kIoError,            // "io_error": a local file could not be read or written.
};

// The snake_case name shown in summaries, e.g. "http_404".
std::string_view ToString(FailureReason reason);

// The inverse of ToString; throws InputError listing the valid names.
FailureReason FailureReasonFromString(std::string_view text);

// A failure with what went wrong in words (e.g. "HTTP 503 after 4 attempts").
struct Failure {
  FailureReason reason = FailureReason::kIoError;
  std::string detail;
};

}  // namespace woc
