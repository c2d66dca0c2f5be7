// HOG features: the OpenCV descriptor on one stretched window, options checks, identity.
#include "woc/runtime/features/hog_feature_extractor.h"

#include <functional>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "error_message.h"
#include "test_support.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

cv::Mat RandomImage(int width, int height, int type, uint32_t seed) {
  cv::Mat image(height, width, type);
  cv::RNG(seed).fill(image, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(image, image, cv::Size(5, 5), 1.5);  // Some structure, not only noise.
  return image;
}

TEST(HogOptionsTest, DefaultsAreOpenCvsPersonWindow) {
  const HogOptions options;
  EXPECT_NO_THROW(options.Check());
  EXPECT_EQ(options.Dimension(), 3780);  // 7 x 15 blocks x 4 cells x 9 bins.
  HogOptions small;
  small.window_width = 32;
  small.window_height = 32;
  EXPECT_EQ(small.Dimension(), 3 * 3 * 4 * 9);
}

TEST(HogOptionsTest, CheckRefusesWindowsThatDoNotTile) {
  const std::vector<std::pair<std::function<void(HogOptions&)>, std::string>> cases = {
      {[](HogOptions& o) { o.window_width = 60; }, "window_width - block_size"},
      {[](HogOptions& o) { o.cell_size = 6; }, "block_size (in cells)"},
      {[](HogOptions& o) { o.block_stride = 12; }, "block_stride (in cells)"},
      {[](HogOptions& o) { o.bins = 1; }, "bins"},
      {[](HogOptions& o) { o.window_height = 0; }, "window_height"},
      {[](HogOptions& o) { o.l2_hys_threshold = 0; }, "l2_hys_threshold"},
  };
  for (const auto& [edit, expected] : cases) {
    HogOptions options;
    edit(options);
    EXPECT_THROW(options.Check(), UsageError) << expected;
    const std::string message = testing::ErrorMessage([&] { options.Check(); });
    EXPECT_NE(message.find(expected), std::string::npos) << message;
    EXPECT_THROW(HogFeatureExtractor{options}, UsageError) << expected;
  }
}

TEST(HogFeatureExtractorTest, IsOpenCvsDescriptorOfTheStretchedCrop) {
  HogFeatureExtractor extractor;
  const cv::Mat window = RandomImage(64, 128, CV_8UC3, 1);
  const cv::Mat large = RandomImage(100, 90, CV_8UC3, 2);
  const cv::Mat features = extractor.Extract({window, large});
  ASSERT_EQ(features.rows, 2);
  ASSERT_EQ(features.cols, 3780);
  ASSERT_EQ(features.type(), CV_32F);

  const cv::HOGDescriptor reference;  // OpenCV's defaults.
  std::vector<float> expected;
  reference.compute(window, expected);
  ASSERT_EQ(expected.size(), 3780u);
  for (int j = 0; j < 3780; ++j) EXPECT_FLOAT_EQ(features.at<float>(0, j), expected[j]);

  cv::Mat stretched;
  cv::resize(large, stretched, cv::Size(64, 128), 0, 0, cv::INTER_LINEAR);
  reference.compute(stretched, expected);
  for (int j = 0; j < 3780; ++j) EXPECT_FLOAT_EQ(features.at<float>(1, j), expected[j]);
  // A structured image gives a non-trivial descriptor.
  EXPECT_GT(cv::norm(features.row(0)), 1.0);
}

TEST(HogFeatureExtractorTest, GrayscaleOptionAndPixelTypes) {
  HogOptions gray_options;
  gray_options.grayscale = true;
  HogFeatureExtractor gray(gray_options);
  HogFeatureExtractor color;
  const cv::Mat bgr = RandomImage(64, 128, CV_8UC3, 3);
  cv::Mat bgra, luminance;
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  cv::cvtColor(bgr, luminance, cv::COLOR_BGR2GRAY);
  EXPECT_LT(cv::norm(color.Extract({bgr}), color.Extract({bgra}), cv::NORM_INF), 1e-6);
  EXPECT_LT(cv::norm(gray.Extract({bgr}), color.Extract({luminance}), cv::NORM_INF), 1e-6);
  EXPECT_GT(cv::norm(gray.Extract({bgr}), color.Extract({bgr}), cv::NORM_INF), 1e-3);

  for (const cv::Mat& bad : {cv::Mat(), cv::Mat(10, 10, CV_32FC3), cv::Mat(10, 10, CV_8UC2)}) {
    EXPECT_THROW(color.Extract({bgr, bad}), InputError);
    const std::string message = testing::ErrorMessage([&] { color.Extract({bgr, bad}); });
    EXPECT_NE(message.find("crop 1"), std::string::npos) << message;
  }
}

TEST(HogFeatureExtractorTest, IdentityCarriesTheParameters) {
  HogOptions options;
  HogFeatureExtractor extractor(options);
  const FeatureIdentity& identity = extractor.identity();
  EXPECT_EQ(identity.model_name, "hog");
  EXPECT_EQ(identity.layer, "hog");
  EXPECT_EQ(identity.model_sha256, "");
  EXPECT_EQ(identity.dimension, 3780);
  EXPECT_EQ(identity.preprocessing,
            "window=64x128 block=16 stride=8 cell=8 bins=9 signed=0 gamma=1 l2hys=0.2 color=bgr "
            "resize=stretch interpolation=linear");
  options.signed_gradient = true;
  EXPECT_FALSE(HogFeatureExtractor(options).identity() == identity);
}

}  // namespace
}  // namespace woc
