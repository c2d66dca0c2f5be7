#include "woc/toolkit/support/image_check.h"

#include <algorithm>
#include <cctype>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

uint32_t Byte(std::string_view data, size_t at) { return static_cast<unsigned char>(data[at]); }

uint32_t BigEndian16(std::string_view data, size_t at) {
  return Byte(data, at) << 8 | Byte(data, at + 1);
}

uint32_t BigEndian32(std::string_view data, size_t at) {
  return BigEndian16(data, at) << 16 | BigEndian16(data, at + 2);
}

uint32_t LittleEndian16(std::string_view data, size_t at) {
  return Byte(data, at) | Byte(data, at + 1) << 8;
}

uint32_t LittleEndian24(std::string_view data, size_t at) {
  return LittleEndian16(data, at) | Byte(data, at + 2) << 16;
}

uint32_t LittleEndian32(std::string_view data, size_t at) {
  return LittleEndian16(data, at) | LittleEndian16(data, at + 2) << 16;
}

bool StartsWith(std::string_view data, std::string_view prefix) {
  return data.substr(0, prefix.size()) == prefix;
}

ImageProbe Fail(ImageProbe probe, FailureReason reason, std::string detail) {
  probe.failure = Failure{reason, std::move(detail)};
  return probe;
}

ImageProbe Truncated(ImageProbe probe, std::string_view where) {
  return Fail(std::move(probe),
              FailureReason::kTruncated,
              std::string(ToString(probe.header.format)) + " data ends " + std::string(where));
}

ImageProbe Damaged(ImageProbe probe, std::string_view what) {
  return Fail(std::move(probe),
              FailureReason::kDecodeFailed,
              std::string(ToString(probe.header.format)) + ": " + std::string(what));
}

// PNG: the IHDR chunk gives the size; the chunks must run on to IEND.
ImageProbe ProbePng(std::string_view data, ImageProbe probe) {
  if (data.size() < 24) return Truncated(std::move(probe), "inside the header");
  if (BigEndian32(data, 8) != 13 || data.substr(12, 4) != "IHDR") {
    return Damaged(std::move(probe), "first chunk is not IHDR");
  }
  probe.header.width = BigEndian32(data, 16);
  probe.header.height = BigEndian32(data, 20);
  uint64_t at = 8;
  while (at + 8 <= data.size()) {
    const uint64_t length = BigEndian32(data, at);
    if (data.substr(at + 4, 4) == "IEND" && at + 12 <= data.size()) return probe;
    at += 12 + length;  // Length, type, data, CRC.
  }
  return Truncated(std::move(probe), "before the IEND chunk");
}

bool IsJpegFrameMarker(uint32_t marker) {
  return marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
}

// JPEG: walk the marker segments to the frame header (size) and the first scan; the end-of-image
// marker must follow. Inside entropy-coded data 0xFF is always followed by 0x00 or a restart
// marker, so the first FF D9 after the scan header is the real end.
ImageProbe ProbeJpeg(std::string_view data, ImageProbe probe) {
  size_t at = 2;
  bool have_frame = false;
  while (true) {
    if (at >= data.size()) return Truncated(std::move(probe), "inside the header");
    if (Byte(data, at) != 0xFF) {
      return Damaged(std::move(probe), "expected a marker at byte " + std::to_string(at));
    }
    while (at < data.size() && Byte(data, at) == 0xFF) ++at;
    if (at >= data.size()) return Truncated(std::move(probe), "inside the header");
    const uint32_t marker = Byte(data, at++);
    if (marker == 0x01 || marker == 0xD8 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (marker == 0xD9) return Damaged(std::move(probe), "end of image before any scan");
    if (at + 2 > data.size()) return Truncated(std::move(probe), "inside the header");
    const uint32_t length = BigEndian16(data, at);
    if (length < 2) return Damaged(std::move(probe), "segment length below 2");
    if (IsJpegFrameMarker(marker)) {
      if (at + 7 > data.size()) return Truncated(std::move(probe), "inside the frame header");
      probe.header.height = BigEndian16(data, at + 3);
      probe.header.width = BigEndian16(data, at + 5);
      have_frame = true;
    }
    if (marker == 0xDA) {
      if (!have_frame) return Damaged(std::move(probe), "scan before the frame header");
      if (data.find("\xFF\xD9", at + length) == std::string_view::npos) {
        return Truncated(std::move(probe), "before the end-of-image marker");
      }
      return probe;
    }
    at += length;
  }
}

// Netpbm: "P<n>", white space and comments, width, height.
ImageProbe ProbePnm(std::string_view data, ImageProbe probe) {
  size_t at = 2;
  int64_t values[2] = {0, 0};
  for (int64_t& value : values) {
    while (at < data.size()) {
      if (data[at] == '#') {
        while (at < data.size() && data[at] != '\n') ++at;
      } else if (std::isspace(static_cast<unsigned char>(data[at]))) {
        ++at;
      } else {
        break;
      }
    }
    if (at >= data.size()) return Truncated(std::move(probe), "inside the header");
    if (!std::isdigit(static_cast<unsigned char>(data[at]))) {
      return Damaged(std::move(probe), "expected a number in the header");
    }
    while (at < data.size() && std::isdigit(static_cast<unsigned char>(data[at]))) {
      value = value * 10 + (data[at++] - '0');
      if (value > (int64_t{1} << 31)) return Damaged(std::move(probe), "absurd dimension");
    }
  }
  probe.header.width = values[0];
  probe.header.height = values[1];
  return probe;
}

ImageProbe ProbeTiff(std::string_view data, ImageProbe probe) {
  const bool little = data[0] == 'I';
  const auto u16 = [&](size_t at) {
    return little ? LittleEndian16(data, at) : BigEndian16(data, at);
  };
  const auto u32 = [&](size_t at) {
    return little ? LittleEndian32(data, at) : BigEndian32(data, at);
  };
  if (data.size() < 8) return Truncated(std::move(probe), "inside the header");
  const uint64_t directory = u32(4);
  if (directory + 2 > data.size()) return Truncated(std::move(probe), "before the first IFD");
  const uint32_t entries = u16(directory);
  for (uint32_t i = 0; i < entries; ++i) {
    const uint64_t entry = directory + 2 + 12 * uint64_t{i};
    if (entry + 12 > data.size()) return Truncated(std::move(probe), "inside the first IFD");
    const uint32_t tag = u16(entry);
    const uint32_t type = u16(entry + 2);
    const int64_t value = type == 3 ? u16(entry + 8) : type == 4 ? u32(entry + 8) : -1;
    if (tag == 256) probe.header.width = value;
    if (tag == 257) probe.header.height = value;
  }
  return probe;
}

ImageProbe ProbeDimensions(std::string_view data, ImageProbe probe) {
  switch (probe.header.format) {
    case ImageFormat::kPng:
      return ProbePng(data, std::move(probe));
    case ImageFormat::kJpeg:
      return ProbeJpeg(data, std::move(probe));
    case ImageFormat::kGif:
      if (data.size() < 10) return Truncated(std::move(probe), "inside the header");
      probe.header.width = LittleEndian16(data, 6);
      probe.header.height = LittleEndian16(data, 8);
      return probe;
    case ImageFormat::kBmp: {
      if (data.size() < 26) return Truncated(std::move(probe), "inside the header");
      if (LittleEndian32(data, 14) == 12) {  // OS/2 core header: 16-bit sizes.
        probe.header.width = LittleEndian16(data, 18);
        probe.header.height = LittleEndian16(data, 20);
      } else {
        probe.header.width = static_cast<int32_t>(LittleEndian32(data, 18));
        probe.header.height = static_cast<int32_t>(LittleEndian32(data, 22));
        if (probe.header.height < 0) probe.header.height = -probe.header.height;  // Top-down.
      }
      return probe;
    }
    case ImageFormat::kWebp: {
      if (data.size() < 30) return Truncated(std::move(probe), "inside the header");
      const std::string_view chunk = data.substr(12, 4);
      if (chunk == "VP8 ") {
        probe.header.width = LittleEndian16(data, 26) & 0x3FFF;
        probe.header.height = LittleEndian16(data, 28) & 0x3FFF;
      } else if (chunk == "VP8L") {
        const uint32_t bits = LittleEndian32(data, 21);
        probe.header.width = (bits & 0x3FFF) + 1;
        probe.header.height = ((bits >> 14) & 0x3FFF) + 1;
      } else if (chunk == "VP8X") {
        probe.header.width = LittleEndian24(data, 24) + 1;
        probe.header.height = LittleEndian24(data, 27) + 1;
      } else {
        return Damaged(std::move(probe), "unknown first chunk");
      }
      return probe;
    }
    case ImageFormat::kTiff:
      return ProbeTiff(data, std::move(probe));
    case ImageFormat::kPnm:
      return ProbePnm(data, std::move(probe));
    case ImageFormat::kUnknown:
      break;
  }
  return probe;
}

}  // namespace

std::string_view ToString(ImageFormat format) {
  switch (format) {
    case ImageFormat::kUnknown:
      return "unknown";
    case ImageFormat::kJpeg:
      return "jpeg";
    case ImageFormat::kPng:
      return "png";
    case ImageFormat::kGif:
      return "gif";
    case ImageFormat::kBmp:
      return "bmp";
    case ImageFormat::kWebp:
      return "webp";
    case ImageFormat::kTiff:
      return "tiff";
    case ImageFormat::kPnm:
      return "pnm";
  }
  return "unknown";
}

ImageFormat SniffImageFormat(std::string_view head) {
  if (StartsWith(head, "\xFF\xD8\xFF")) return ImageFormat::kJpeg;
  if (StartsWith(head, "\x89PNG\r\n\x1A\n")) return ImageFormat::kPng;
  if (StartsWith(head, "GIF87a") || StartsWith(head, "GIF89a")) return ImageFormat::kGif;
  if (StartsWith(head, "BM") && head.size() >= 14) return ImageFormat::kBmp;
  if (StartsWith(head, "RIFF") && head.size() >= 12 && head.substr(8, 4) == "WEBP") {
    return ImageFormat::kWebp;
  }
  if (StartsWith(head, std::string_view("II*\0", 4)) ||
      StartsWith(head, std::string_view("MM\0*", 4))) {
    return ImageFormat::kTiff;
  }
  if (head.size() >= 3 && head[0] == 'P' && head[1] >= '1' && head[1] <= '6' &&
      std::isspace(static_cast<unsigned char>(head[2]))) {
    return ImageFormat::kPnm;
  }
  return ImageFormat::kUnknown;
}

bool LooksLikeHtml(std::string_view head) {
  if (StartsWith(head, "\xEF\xBB\xBF")) head.remove_prefix(3);
  while (!head.empty() && std::isspace(static_cast<unsigned char>(head.front()))) {
    head.remove_prefix(1);
  }
  if (head.empty() || head.front() != '<') return false;
  std::string lower(head.substr(0, 1024));
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const char* start : {"<!doctype html", "<html", "<head", "<body", "<title"}) {
    if (StartsWith(lower, start)) return true;
  }
  return (StartsWith(lower, "<?xml") || StartsWith(lower, "<!--")) &&
         lower.find("<html") != std::string::npos;
}

std::optional<Failure> CheckImageMagic(std::string_view head) {
  if (SniffImageFormat(head) != ImageFormat::kUnknown) return std::nullopt;
  if (head.empty()) return Failure{FailureReason::kNotAnImage, "empty"};
  if (LooksLikeHtml(head)) return Failure{FailureReason::kHtmlPage, "an HTML page, not an image"};
  // No byte of the file goes into the message: reports are shared, and the file may be any file.
  return Failure{FailureReason::kNotAnImage,
                 "unknown signature: not a JPEG, PNG, GIF, BMP, WebP, TIFF or PNM file"};
}

ImageProbe ProbeImage(std::string_view bytes) {
  ImageProbe probe;
  if (const std::optional<Failure> magic = CheckImageMagic(bytes.substr(0, 1024))) {
    probe.failure = magic;
    return probe;
  }
  probe.header.format = SniffImageFormat(bytes);
  probe = ProbeDimensions(bytes, std::move(probe));
  if (!probe.failure && (probe.header.width <= 0 || probe.header.height <= 0)) {
    return Damaged(std::move(probe), "no valid width and height in the header");
  }
  return probe;
}

void ImageLimits::Check() const {
  if (min_width_px < 1 || min_height_px < 1) {
    throw UsageError(
        ExpectedFound("a minimum image size of at least 1x1 pixels",
                      std::to_string(min_width_px) + "x" + std::to_string(min_height_px)));
  }
  if (max_pixels < int64_t{min_width_px} * min_height_px) {
    throw UsageError(ExpectedFound("a pixel limit of at least the minimum size's " +
                                       std::to_string(int64_t{min_width_px} * min_height_px),
                                   std::to_string(max_pixels)));
  }
}

std::optional<Failure> CheckPixelLimit(const ImageHeader& header, int64_t max_pixels) {
  // Division, not width * height: header dimensions up to 2^32 would overflow the product.
  if (header.width <= 0 || header.height <= 0 || header.width <= max_pixels / header.height) {
    return std::nullopt;
  }
  const double pixels = static_cast<double>(header.width) * static_cast<double>(header.height);
  std::string size = NumberText(pixels / 1e6) + " Mpx";
  std::string limit = NumberText(static_cast<double>(max_pixels) / 1e6) + " Mpx";
  constexpr int64_t k32Bits = int64_t{1} << 32;  // As in every format's header: no overflow.
  if (size == limit && header.width < k32Bits && header.height < k32Bits) {
    // Just above the limit, megapixels read as equal.
    const uint64_t exact =
        static_cast<uint64_t>(header.width) * static_cast<uint64_t>(header.height);
    size = std::to_string(exact) + " pixels";
    limit = std::to_string(max_pixels) + " pixels";
  }
  return Failure{FailureReason::kTooLargePixels,
                 "image is " + std::to_string(header.width) + "x" + std::to_string(header.height) +
                     " (" + size + "), above the limit of " + limit + " (--max-pixels)"};
}

ImageProbe ProbeImageWithin(std::string_view bytes, int64_t max_pixels) {
  ImageProbe probe = ProbeImage(bytes);
  if (!probe.failure) probe.failure = CheckPixelLimit(probe.header, max_pixels);
  return probe;
}

DecodedImage DecodeImageWithin(std::string_view bytes, int64_t max_pixels, int imread_flags) {
  DecodedImage result;
  const ImageProbe probe = ProbeImageWithin(bytes, max_pixels);
  result.header = probe.header;
  if (probe.failure) {
    result.failure = probe.failure;
    return result;
  }
  const std::string described = std::string(ToString(probe.header.format)) + " " +
                                std::to_string(probe.header.width) + "x" +
                                std::to_string(probe.header.height);
  if (bytes.size() > static_cast<size_t>(std::numeric_limits<int>::max())) {
    result.failure = Failure{FailureReason::kTooLarge,
                             described + ": " + std::to_string(bytes.size()) +
                                 " bytes, more than OpenCV can decode from memory"};
    return result;
  }
  try {
    const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
    result.image = cv::imdecode(buffer, imread_flags);
  } catch (const cv::Exception&) {
    // OpenCV's message names its own source lines; the user needs to know the file is bad.
    result.image.release();
  }
  if (result.image.empty()) {
    if (probe.header.format == ImageFormat::kGif) {
      result.failure = Failure{FailureReason::kUnsupportedFormat,
                               "this OpenCV (" CV_VERSION ") cannot decode GIF"};
    } else {
      result.failure = Failure{FailureReason::kDecodeFailed,
                               described + ": OpenCV could not decode it (corrupt data?)"};
    }
  }
  return result;
}

DecodedImage DecodeImageChecked(std::string_view bytes,
                                const ImageLimits& limits,
                                bool apply_exif_orientation) {
  int flags = cv::IMREAD_COLOR;
  if (!apply_exif_orientation) flags |= cv::IMREAD_IGNORE_ORIENTATION;
  DecodedImage result = DecodeImageWithin(bytes, limits.max_pixels, flags);
  if (result.ok() &&
      (result.image.cols < limits.min_width_px || result.image.rows < limits.min_height_px)) {
    result.failure =
        Failure{FailureReason::kTooSmall,
                std::to_string(result.image.cols) + "x" + std::to_string(result.image.rows) +
                    " is below the minimum " + std::to_string(limits.min_width_px) + "x" +
                    std::to_string(limits.min_height_px)};
    result.image.release();
  }
  return result;
}

}  // namespace woc
