// Decompression bombs for the tests: small, well-formed files whose header announces a huge
// image. A reader that trusts the header allocates width x height pixels before it finds that
// the compressed data is short; a reader that checks the header first refuses them at once.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>
#include <string_view>

#include "synthetic_images.h"

namespace woc::testing {

// CRC-32 (ISO 3309, the one PNG chunks carry), bit by bit: the tests hash a few bytes only.
inline uint32_t Crc32(std::string_view bytes) {
  uint32_t crc = 0xFFFFFFFFu;
  for (const char c : bytes) {
    crc ^= static_cast<unsigned char>(c);
    for (int bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return crc ^ 0xFFFFFFFFu;
}

inline void PutBigEndian(std::string& bytes, size_t at, uint64_t value, int size) {
  for (int i = 0; i < size; ++i) {
    bytes[at + static_cast<size_t>(i)] = static_cast<char>(value >> (8 * (size - 1 - i)));
  }
}

// An 8-bit RGB PNG whose IHDR announces width x height (CRC fixed, so the chunk is valid) and
// whose data is that of an 8x8 image: under 100 bytes, 2.7 GB decoded at 30000x30000.
inline std::string PngBomb(uint32_t width, uint32_t height) {
  std::string png = EncodePng(cv::Mat(8, 8, CV_8UC3, cv::Scalar::all(0)));
  // Signature (8), IHDR length (4), "IHDR" at 12, width at 16, height at 20, CRC at 29.
  PutBigEndian(png, 16, width, 4);
  PutBigEndian(png, 20, height, 4);
  PutBigEndian(png, 29, Crc32(std::string_view(png).substr(12, 17)), 4);
  return png;
}

// A baseline JPEG of an 8x8 image whose frame header (SOF0) announces width x height.
inline std::string JpegBomb(uint16_t width, uint16_t height) {
  std::string jpeg = EncodeJpeg(cv::Mat(8, 8, CV_8UC3, cv::Scalar::all(128)));
  size_t at = 2;  // After SOI, every segment is FF, marker, 16-bit length (itself included).
  while (at + 9 <= jpeg.size() && static_cast<unsigned char>(jpeg[at + 1]) != 0xC0) {
    at += 2 + (static_cast<unsigned char>(jpeg[at + 2]) << 8 |
               static_cast<unsigned char>(jpeg[at + 3]));
  }
  if (at + 9 > jpeg.size()) throw std::runtime_error("the encoded JPEG has no SOF0 segment");
  // FF C0, length (2), precision (1), height (2), width (2).
  PutBigEndian(jpeg, at + 5, height, 2);
  PutBigEndian(jpeg, at + 7, width, 2);
  return jpeg;
}

}  // namespace woc::testing
