// Perceptual hashes: a resized, recompressed or brightened copy is a near duplicate; a different
// image is not.
#include "woc/toolkit/dataset/perceptual_hash.h"

#include <gtest/gtest.h>

#include "synthetic_images.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

using testing::PatternImage;

cv::Mat Decode(const std::string& bytes) {
  return cv::imdecode(
      cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data())),
      cv::IMREAD_COLOR);
}

// A copy as the web makes them: shrunk to 70 %, stored as a low-quality JPEG.
cv::Mat WebCopy(const cv::Mat& image) {
  cv::Mat small;
  cv::resize(image, small, cv::Size(), 0.7, 0.7, cv::INTER_AREA);
  return Decode(testing::EncodeJpeg(small, 60));
}

TEST(PerceptualHashTest, ResizedRecompressedCopiesAreNearDuplicates) {
  for (uint32_t seed = 1; seed <= 10; ++seed) {
    const cv::Mat image = PatternImage(seed, 200, 150);
    const uint64_t hash = PerceptualHash(image);
    EXPECT_LE(HammingDistance(hash, PerceptualHash(WebCopy(image))), 4) << "seed " << seed;
    cv::Mat brighter;
    image.convertTo(brighter, -1, 1.0, 20);
    EXPECT_LE(HammingDistance(hash, PerceptualHash(brighter)), 4) << "seed " << seed;
    cv::Mat grey;
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
    EXPECT_EQ(PerceptualHash(grey), hash) << "grey and colour hash alike";
    EXPECT_LE(HammingDistance(DifferenceHash(image), DifferenceHash(WebCopy(image))), 6);
  }
}

TEST(PerceptualHashTest, DifferentImagesAreFarApart) {
  int closest = 64;
  for (uint32_t a = 1; a <= 12; ++a) {
    for (uint32_t b = a + 1; b <= 12; ++b) {
      const int distance = HammingDistance(PerceptualHash(PatternImage(a, 200, 150)),
                                           PerceptualHash(PatternImage(b, 200, 150)));
      closest = std::min(closest, distance);
    }
  }
  EXPECT_GT(closest, 12) << "two different patterns hash within " << closest << " bits";
  // A mirrored image is a different picture to the hash.
  cv::Mat mirrored;
  const cv::Mat image = PatternImage(3, 200, 150);
  cv::flip(image, mirrored, 1);
  EXPECT_GT(HammingDistance(PerceptualHash(image), PerceptualHash(mirrored)), 12);
}

TEST(PerceptualHashTest, HashTextRoundTripsAndRefusesJunk) {
  const uint64_t hash = PerceptualHash(PatternImage(9));
  EXPECT_EQ(ParseHash(FormatHash(hash)), hash);
  EXPECT_EQ(FormatHash(0x0123456789abcdefULL), "0123456789abcdef");
  EXPECT_EQ(ParseHash("FFFFFFFFFFFFFFFF"), ~uint64_t{0});
  EXPECT_THROW(ParseHash("123"), InputError);
  EXPECT_THROW(ParseHash("0123456789abcdeg"), InputError);
  EXPECT_EQ(HammingDistance(0, ~uint64_t{0}), 64);
}

TEST(PerceptualHashTest, RefusesEmptyAndUnsupportedImages) {
  EXPECT_THROW(PerceptualHash(cv::Mat()), InputError);
  EXPECT_THROW(PerceptualHash(cv::Mat(10, 10, CV_32FC1, cv::Scalar(0))), InputError);
  EXPECT_NO_THROW(PerceptualHash(cv::Mat(10, 10, CV_8UC4, cv::Scalar(1, 2, 3, 4))));
}

}  // namespace
}  // namespace woc
