// Generated test images: random shapes on a random background with a fixed seed, so every test
// makes the images it needs (and different seeds give clearly different images).
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace woc::testing {

// A BGR image of a few filled rectangles and circles, slightly blurred.
inline cv::Mat PatternImage(uint32_t seed, int width = 160, int height = 120) {
  std::mt19937 random(seed);
  const auto uniform = [&random](int low, int high) {
    return std::uniform_int_distribution<int>(low, high)(random);
  };
  cv::Mat image(
      height, width, CV_8UC3, cv::Scalar(uniform(0, 255), uniform(0, 255), uniform(0, 255)));
  for (int i = 0; i < 8; ++i) {
    const cv::Scalar colour(uniform(0, 255), uniform(0, 255), uniform(0, 255));
    const cv::Point a(uniform(0, width - 1), uniform(0, height - 1));
    if (i % 2 == 0) {
      const cv::Point b(uniform(0, width - 1), uniform(0, height - 1));
      cv::rectangle(image, a, b, colour, cv::FILLED);
    } else {
      cv::circle(image, a, uniform(width / 10, width / 3), colour, cv::FILLED);
    }
  }
  cv::GaussianBlur(image, image, cv::Size(3, 3), 0);
  return image;
}

inline std::string Encode(const cv::Mat& image,
                          const std::string& extension,
                          const std::vector<int>& parameters = {}) {
  std::vector<uchar> bytes;
  if (!cv::imencode(extension, image, bytes, parameters)) {
    throw std::runtime_error("cannot encode " + extension);
  }
  return std::string(bytes.begin(), bytes.end());
}

inline std::string EncodePng(const cv::Mat& image) { return Encode(image, ".png"); }

inline std::string EncodeJpeg(const cv::Mat& image, int quality = 90) {
  return Encode(image, ".jpg", {cv::IMWRITE_JPEG_QUALITY, quality});
}

// A PNG of PatternImage(seed, width, height).
inline std::string PatternPng(uint32_t seed, int width = 160, int height = 120) {
  return EncodePng(PatternImage(seed, width, height));
}

}  // namespace woc::testing
