// Checking untrusted image bytes before and while decoding them: the format from the magic bytes
// (an HTML error page served with status 200 is told apart from an image), the dimensions from
// the header without decoding any pixel (so a decompression bomb is refused before it costs
// memory), the end marker of PNG and JPEG data (a truncated download is caught even where the
// decoder would fill the rest with grey), then the decode itself with OpenCV.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string_view>

#include "woc/toolkit/support/failure_reason.h"

namespace woc {

enum class ImageFormat { kUnknown, kJpeg, kPng, kGif, kBmp, kWebp, kTiff, kPnm };

// "unknown", "jpeg", "png", "gif", "bmp", "webp", "tiff", "pnm".
std::string_view ToString(ImageFormat format);

// The format the first bytes announce (16 bytes are enough for every format), or kUnknown.
ImageFormat SniffImageFormat(std::string_view head);

// True when the first bytes are an HTML page (after an optional byte-order mark and white space:
// "<!doctype html", "<html", "<head", "<body", "<title", or XML that holds "<html").
bool LooksLikeHtml(std::string_view head);

// What the first bytes of a body say: nullopt when they start a known image format; else a
// kHtmlPage or kNotAnImage failure (kNotAnImage with "empty" for no bytes). The detail never
// quotes the bytes.
std::optional<Failure> CheckImageMagic(std::string_view head);

struct ImageHeader {
  ImageFormat format = ImageFormat::kUnknown;
  int64_t width = 0;   // Pixels, from the header.
  int64_t height = 0;  // Pixels, from the header.
};

struct ImageProbe {
  ImageHeader header;
  std::optional<Failure> failure;  // Set when the bytes cannot be a complete image.
};

// Reads the format and the dimensions from the header, without decoding pixels. Fails with
// kHtmlPage / kNotAnImage for unknown bytes, kTruncated when the data ends inside the header or
// (PNG, JPEG) before the end marker (IEND, EOI), and kDecodeFailed for a damaged header or zero
// dimensions. Never throws.
ImageProbe ProbeImage(std::string_view bytes);

// The pixel limit (width x height) of every image woc decodes unless told otherwise
// (`--max-pixels`): far above a camera frame or a photo, far below what a decompression bomb
// announces (a 900 KB PNG can claim 30000x30000 pixels, 2.7 GB decoded).
inline constexpr int64_t kDefaultMaxPixels = 64'000'000;

// A kTooLargePixels failure when header.width x header.height exceeds `max_pixels` (compared
// without overflow for any dimensions), e.g. "image is 30000x30000 (900 Mpx), above the limit of
// 64 Mpx (--max-pixels)"; nullopt otherwise.
std::optional<Failure> CheckPixelLimit(const ImageHeader& header, int64_t max_pixels);

// ProbeImage, then CheckPixelLimit: the check every reader runs on untrusted bytes before it
// decodes them. Never throws.
ImageProbe ProbeImageWithin(std::string_view bytes, int64_t max_pixels);

struct ImageLimits {
  int min_width_px = 32;                   // Narrower images (and crops) are refused as too small.
  int min_height_px = 32;                  // Lower images (and crops) are refused as too small.
  int64_t max_pixels = kDefaultMaxPixels;  // Width x height above this is refused before decoding.

  // Throws UsageError for a minimum below 1 or a pixel limit below the minimum's area.
  void Check() const;
};

struct DecodedImage {
  cv::Mat image;  // 8-bit BGR (DecodeImageChecked) or as the flags say; empty on failure.
  ImageHeader header;
  std::optional<Failure> failure;

  bool ok() const { return !failure.has_value(); }
};

// Decodes `bytes` with cv::imdecode and `imread_flags` (e.g. cv::IMREAD_UNCHANGED to keep a 16-bit
// depth image) after ProbeImageWithin(bytes, max_pixels) has passed, so no pixel of a refused
// image is ever allocated. Failures are returned, never thrown: the probe's, kTooLargePixels,
// kUnsupportedFormat (a format this OpenCV cannot decode, e.g. GIF) and kDecodeFailed; their
// details are woc's words, never OpenCV's raw message.
DecodedImage DecodeImageWithin(std::string_view bytes, int64_t max_pixels, int imread_flags);

// Probes the bytes (see ProbeImage), refuses more than limits.max_pixels from the header's
// dimensions, decodes to 8-bit BGR with OpenCV and refuses images below the minimum size.
// `apply_exif_orientation` rotates JPEGs as their EXIF tag says; crop boxes refer to the stored
// pixels, so callers with boxes pass false. Failures are returned, never thrown: kTooLargePixels,
// kTooSmall, kUnsupportedFormat (a format this OpenCV cannot decode, e.g. GIF), kDecodeFailed.
DecodedImage DecodeImageChecked(std::string_view bytes,
                                const ImageLimits& limits,
                                bool apply_exif_orientation = true);

}  // namespace woc
