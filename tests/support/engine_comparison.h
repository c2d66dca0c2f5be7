// What the tests comparing feature engines share: the real crops they run, the per-vector error
// they judge by, and CaffeNet with random weights (BVLC's cannot be downloaded here).
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <vector>

#include "woc/runtime/features/model_description.h"

namespace woc::testing {

// The first `count` PNG crops of a folder, in file-name order (deterministic). A file that does
// not decode is a test failure (ADD_FAILURE) and is left out.
std::vector<cv::Mat> LoadCrops(const std::filesystem::path& dir, size_t count);

// The worst over samples (rows of the first dimension) of max |expected - actual| over
// max |expected|: the "relative error per vector" the engines must keep under 1e-4.
double MaxRelativeErrorPerSample(const cv::Mat& expected, const cv::Mat& actual);

// models/caffenet.json's primary variant resolved with the shipped prototxt from `models_dir`
// and RandomCaffeNetWeights() in place of the caffemodel (path "(random weights)").
ResolvedModel CaffeNetWithRandomWeights(const std::filesystem::path& models_dir);

}  // namespace woc::testing
