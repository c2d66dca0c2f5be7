#include "woc/toolkit/dataset/perceptual_hash.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

constexpr int kDctInput = 32;
constexpr int kDctKept = 8;

cv::Mat GreyFloat(const cv::Mat& image, cv::Size size) {
  if (image.empty()) throw InputError(ExpectedFound("an image to hash", "an empty one"));
  if (image.depth() != CV_8U ||
      (image.channels() != 1 && image.channels() != 3 && image.channels() != 4)) {
    throw InputError(ExpectedFound("an 8-bit grey, BGR or BGRA image to hash",
                                   "type " + cv::typeToString(image.type())));
  }
  cv::Mat grey;
  if (image.channels() == 3) {
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  } else {
    grey = image;
  }
  cv::Mat small;
  // INTER_AREA averages every source pixel, so the result does not depend on how sharp the copy
  // is; a point sampler would alias differently for each size.
  cv::resize(grey, small, size, 0, 0, cv::INTER_AREA);
  cv::Mat result;
  small.convertTo(result, CV_64F);
  return result;
}

// Rows 0..7 of the orthonormal DCT-II matrix of size 32.
const std::array<std::array<double, kDctInput>, kDctKept>& DctRows() {
  static const auto rows = [] {
    std::array<std::array<double, kDctInput>, kDctKept> table{};
    for (int k = 0; k < kDctKept; ++k) {
      const double scale = std::sqrt((k == 0 ? 1.0 : 2.0) / kDctInput);
      for (int n = 0; n < kDctInput; ++n) {
        table[k][n] = scale * std::cos(M_PI * (2 * n + 1) * k / (2.0 * kDctInput));
      }
    }
    return table;
  }();
  return rows;
}

}  // namespace

uint64_t PerceptualHash(const cv::Mat& image) {
  const cv::Mat pixels = GreyFloat(image, cv::Size(kDctInput, kDctInput));
  const auto& dct = DctRows();
  // Separable transform: first along rows (horizontal frequency v), then along columns (u).
  double horizontal[kDctInput][kDctKept] = {};
  for (int y = 0; y < kDctInput; ++y) {
    const double* row = pixels.ptr<double>(y);
    for (int v = 0; v < kDctKept; ++v) {
      double sum = 0;
      for (int x = 0; x < kDctInput; ++x) sum += dct[v][x] * row[x];
      horizontal[y][v] = sum;
    }
  }
  std::array<double, kDctKept * kDctKept> coefficients{};
  for (int u = 0; u < kDctKept; ++u) {
    for (int v = 0; v < kDctKept; ++v) {
      double sum = 0;
      for (int y = 0; y < kDctInput; ++y) sum += dct[u][y] * horizontal[y][v];
      coefficients[u * kDctKept + v] = sum;
    }
  }
  // The DC term only says how bright the image is; leaving it out of the median keeps the
  // threshold about structure.
  std::array<double, kDctKept * kDctKept - 1> ac{};
  std::copy(coefficients.begin() + 1, coefficients.end(), ac.begin());
  std::nth_element(ac.begin(), ac.begin() + ac.size() / 2, ac.end());
  const double median = ac[ac.size() / 2];
  uint64_t hash = 0;
  for (size_t i = 0; i < coefficients.size(); ++i) {
    if (coefficients[i] > median) hash |= uint64_t{1} << i;
  }
  return hash;
}

uint64_t DifferenceHash(const cv::Mat& image) {
  const cv::Mat pixels = GreyFloat(image, cv::Size(9, 8));
  uint64_t hash = 0;
  for (int y = 0; y < 8; ++y) {
    const double* row = pixels.ptr<double>(y);
    for (int x = 0; x < 8; ++x) {
      if (row[x] > row[x + 1]) hash |= uint64_t{1} << (y * 8 + x);
    }
  }
  return hash;
}

int HammingDistance(uint64_t a, uint64_t b) { return std::popcount(a ^ b); }

std::string FormatHash(uint64_t hash) {
  static const char kHex[] = "0123456789abcdef";
  std::string text(16, '0');
  for (int i = 15; i >= 0; --i) {
    text[i] = kHex[hash & 15];
    hash >>= 4;
  }
  return text;
}

uint64_t ParseHash(std::string_view text) {
  if (text.size() != 16) {
    throw InputError(ExpectedFound("16 hex digits", "'" + std::string(text) + "'"));
  }
  uint64_t hash = 0;
  for (const char c : text) {
    int digit = -1;
    if (c >= '0' && c <= '9') digit = c - '0';
    if (c >= 'a' && c <= 'f') digit = c - 'a' + 10;
    if (c >= 'A' && c <= 'F') digit = c - 'A' + 10;
    if (digit < 0) throw InputError(ExpectedFound("16 hex digits", "'" + std::string(text) + "'"));
    hash = hash << 4 | static_cast<uint64_t>(digit);
  }
  return hash;
}

}  // namespace woc
