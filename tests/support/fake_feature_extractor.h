// A small deterministic FeatureExtractor for the feature cache tests, and images to feed it.
// Its features are simple statistics a test can recompute on its own.
#pragma once

#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <thread>
#include <vector>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/features/feature_extractor.h"

namespace woc::testing {

// Crops of these widths make the fake fail, so tests can plant bad images.
constexpr int kThrowingWidth = 13;   // Extract() throws InputError.
constexpr int kNonFiniteWidth = 17;  // Extract() returns a NaN.

// Features of one crop: mean and standard deviation per BGR channel, rows, cols.
inline std::vector<float> FakeFeatures(const cv::Mat& crop) {
  cv::Scalar mean, stddev;
  cv::meanStdDev(crop, mean, stddev);
  std::vector<float> values;
  for (int c = 0; c < 3; ++c) values.push_back(static_cast<float>(mean[c]));
  for (int c = 0; c < 3; ++c) values.push_back(static_cast<float>(stddev[c]));
  values.push_back(static_cast<float>(crop.rows));
  values.push_back(static_cast<float>(crop.cols));
  return values;
}

class FakeFeatureExtractor : public FeatureExtractor {
 public:
  static constexpr int kDimension = 8;

  explicit FakeFeatureExtractor(std::string layer = "stats", int delay_ms_per_batch = 0)
      : delay_ms_per_batch_(delay_ms_per_batch) {
    identity_.model_name = "fake";
    identity_.model_sha256 = Sha256Hex("fake model v1");
    identity_.layer = std::move(layer);
    identity_.preprocessing = "none";
    identity_.dimension = kDimension;
  }

  const FeatureIdentity& identity() const override { return identity_; }

  cv::Mat Extract(const std::vector<cv::Mat>& crops) override {
    if (delay_ms_per_batch_ > 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms_per_batch_));
    }
    cv::Mat features(static_cast<int>(crops.size()), kDimension, CV_32F);
    for (size_t i = 0; i < crops.size(); ++i) {
      if (crops[i].empty() || crops[i].cols == kThrowingWidth) {
        throw InputError("the fake extractor refuses this crop",
                         {"", 0, "crop " + std::to_string(i)});
      }
      const std::vector<float> values = FakeFeatures(crops[i]);
      for (int j = 0; j < kDimension; ++j) features.at<float>(static_cast<int>(i), j) = values[j];
      if (crops[i].cols == kNonFiniteWidth) {
        features.at<float>(static_cast<int>(i), 0) = std::numeric_limits<float>::quiet_NaN();
      }
    }
    return features;
  }

 private:
  FeatureIdentity identity_;
  int delay_ms_per_batch_;
};

// A random 8-bit BGR image from `seed`, written as PNG at `path` (folders created).
inline void WriteRandomPng(const std::filesystem::path& path,
                           uint64_t seed,
                           int width = 24,
                           int height = 20) {
  cv::RNG rng(seed);
  cv::Mat image(height, width, CV_8UC3);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  std::filesystem::create_directories(path.parent_path());
  if (!cv::imwrite(path.string(), image)) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace woc::testing
