#include "woc/runtime/features/hog_feature_extractor.h"

#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

void RequireRange(const char* name, int value, int min, int max) {
  if (value < min || value > max) {
    throw UsageError(std::string("HOG ") + name + ": " +
                     ExpectedFound("a value in [" + std::to_string(min) + ", " +
                                       std::to_string(max) + "]",
                                   std::to_string(value)));
  }
}

void RequireMultiple(const std::string& what, int value, int divisor) {
  if (value % divisor != 0) {
    throw UsageError("HOG " + what + ": " +
                     ExpectedFound("a multiple of " + std::to_string(divisor),
                                   std::to_string(value)));
  }
}

}  // namespace

void HogOptions::Check() const {
  RequireRange("window_width", window_width, 8, 4096);
  RequireRange("window_height", window_height, 8, 4096);
  RequireRange("block_size", block_size, 2, std::min(window_width, window_height));
  RequireRange("block_stride", block_stride, 1, block_size);
  RequireRange("cell_size", cell_size, 1, block_size);
  RequireRange("bins", bins, 2, 180);
  RequireMultiple("block_size (in cells)", block_size, cell_size);
  RequireMultiple("block_stride (in cells)", block_stride, cell_size);
  RequireMultiple("window_width - block_size (in block strides)", window_width - block_size,
                  block_stride);
  RequireMultiple("window_height - block_size (in block strides)", window_height - block_size,
                  block_stride);
  if (!(l2_hys_threshold > 0 && l2_hys_threshold <= 1)) {
    throw UsageError("HOG l2_hys_threshold: " +
                     ExpectedFound("a value in (0, 1]", NumberText(l2_hys_threshold)));
  }
}

int HogOptions::Dimension() const {
  const int blocks_x = (window_width - block_size) / block_stride + 1;
  const int blocks_y = (window_height - block_size) / block_stride + 1;
  const int cells_per_block = (block_size / cell_size) * (block_size / cell_size);
  return blocks_x * blocks_y * cells_per_block * bins;
}

std::string CanonicalHogParameters(const HogOptions& options) {
  char threshold[32];
  std::snprintf(threshold, sizeof(threshold), "%.9g", options.l2_hys_threshold);
  return "window=" + std::to_string(options.window_width) + "x" +
         std::to_string(options.window_height) + " block=" + std::to_string(options.block_size) +
         " stride=" + std::to_string(options.block_stride) +
         " cell=" + std::to_string(options.cell_size) + " bins=" + std::to_string(options.bins) +
         " signed=" + (options.signed_gradient ? "1" : "0") +
         " gamma=" + (options.gamma_correction ? "1" : "0") + " l2hys=" + threshold +
         " color=" + (options.grayscale ? "gray" : "bgr") + " resize=stretch interpolation=linear";
}

HogFeatureExtractor::HogFeatureExtractor(HogOptions options) : options_(options) {
  options_.Check();
  identity_.model_name = "hog";
  identity_.layer = "hog";
  identity_.preprocessing = CanonicalHogParameters(options_);
  identity_.dimension = options_.Dimension();
}

cv::Mat HogFeatureExtractor::Extract(const std::vector<cv::Mat>& crops) {
  const cv::Size window(options_.window_width, options_.window_height);
  const cv::HOGDescriptor hog(window, cv::Size(options_.block_size, options_.block_size),
                              cv::Size(options_.block_stride, options_.block_stride),
                              cv::Size(options_.cell_size, options_.cell_size), options_.bins,
                              /*_derivAperture=*/1, /*_winSigma=*/-1, cv::HOGDescriptor::L2Hys,
                              options_.l2_hys_threshold, options_.gamma_correction,
                              cv::HOGDescriptor::DEFAULT_NLEVELS, options_.signed_gradient);
  cv::Mat features(static_cast<int>(crops.size()), identity_.dimension, CV_32F);
  std::vector<float> descriptor;
  for (size_t i = 0; i < crops.size(); ++i) {
    const cv::Mat& crop = crops[i];
    const ErrorContext context("", 0, "crop " + std::to_string(i));
    if (crop.empty()) throw InputError("the crop is an empty image", context);
    if (crop.depth() != CV_8U ||
        (crop.channels() != 1 && crop.channels() != 3 && crop.channels() != 4)) {
      throw InputError(ExpectedFound("an 8-bit image with 1, 3 or 4 channels",
                                     cv::typeToString(crop.type())),
                       context);
    }
    cv::Mat image = crop;
    if (options_.grayscale && crop.channels() != 1) {
      cv::cvtColor(crop, image, crop.channels() == 3 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGRA2GRAY);
    } else if (!options_.grayscale && crop.channels() == 4) {
      cv::cvtColor(crop, image, cv::COLOR_BGRA2BGR);
    }
    cv::Mat resized;
    cv::resize(image, resized, window, 0, 0, cv::INTER_LINEAR);
    hog.compute(resized, descriptor);
    WOC_CHECK(static_cast<int>(descriptor.size()) == identity_.dimension,
              "HOG descriptor length matches HogOptions::Dimension()");
    std::copy(descriptor.begin(), descriptor.end(), features.ptr<float>(static_cast<int>(i)));
  }
  return features;
}

}  // namespace woc
