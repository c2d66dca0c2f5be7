// The arithmetic of recipes: each pooling against values worked out by hand on small generated
// blobs, pyramid cells whose bounds do not divide evenly, L2 rows, concatenation order.
#include "woc/runtime/features/feature_pooling.h"

#include <gtest/gtest.h>

#include <vector>

#include "error_message.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// A N x C x H x W blob whose value at (n, c, y, x) is 100 n + (c H + y) W + x: sample 0 holds
// 0, 1, 2, ... in C,H,W order, and sample n the same plus 100 n.
cv::Mat CountingBlob(int samples, int channels, int height, int width) {
  const int sizes[] = {samples, channels, height, width};
  cv::Mat blob(4, sizes, CV_32F);
  float* values = blob.ptr<float>();
  const int per_sample = channels * height * width;
  for (int n = 0; n < samples; ++n) {
    for (int i = 0; i < per_sample; ++i) values[n * per_sample + i] = 100.0f * n + i;
  }
  return blob;
}

void ExpectRow(const cv::Mat& rows, int row, const std::vector<float>& expected) {
  ASSERT_EQ(rows.type(), CV_32F);
  ASSERT_EQ(rows.cols, static_cast<int>(expected.size()));
  for (int j = 0; j < rows.cols; ++j) {
    EXPECT_FLOAT_EQ(rows.at<float>(row, j), expected[j]) << "row " << row << " column " << j;
  }
}

std::vector<float> Plus(std::vector<float> values, float offset) {
  for (float& value : values) value += offset;
  return values;
}

// Channel 0 of the 2 x 4 x 4 sample holds 0..15, channel 1 holds 16..31.
TEST(FeaturePoolingTest, EachPoolingOfATwoChannelBlobByHand) {
  const cv::Mat blob = CountingBlob(2, 2, 4, 4);

  const cv::Mat none = PoolBlob(blob, FeaturePooling::kNone);
  ASSERT_EQ(none.cols, 32);
  for (int j = 0; j < 32; ++j) {
    EXPECT_FLOAT_EQ(none.at<float>(0, j), j);
    EXPECT_FLOAT_EQ(none.at<float>(1, j), 100.0f + j);
  }

  // Means of 0..15 and of 16..31; maxima 15 and 31.
  ExpectRow(PoolBlob(blob, FeaturePooling::kMean), 0, {7.5f, 23.5f});
  ExpectRow(PoolBlob(blob, FeaturePooling::kMax), 1, {115.0f, 131.0f});
  const cv::Mat mean_max = PoolBlob(blob, FeaturePooling::kMeanMax);
  ExpectRow(mean_max, 0, {7.5f, 23.5f, 15.0f, 31.0f});
  ExpectRow(mean_max, 1, {107.5f, 123.5f, 115.0f, 131.0f});

  // Level 1: the two channel means. Level 2: cells (0,0) = {0, 1, 4, 5}, (0,1) = {2, 3, 6, 7},
  // (1,0) = {8, 9, 12, 13}, (1,1) = {10, 11, 14, 15} in channel 0, and 16 more in channel 1;
  // channels innermost.
  const std::vector<float> pyramid = {7.5f, 23.5f, 2.5f, 18.5f, 4.5f, 20.5f,
                                      10.5f, 26.5f, 12.5f, 28.5f};
  const cv::Mat pooled = PoolBlob(blob, FeaturePooling(FeaturePooling::kPyramid, {1, 2}));
  ExpectRow(pooled, 0, pyramid);
  ExpectRow(pooled, 1, Plus(pyramid, 100.0f));

  // Levels come in the order given.
  ExpectRow(PoolBlob(blob, FeaturePooling(FeaturePooling::kPyramid, {2, 1})), 0,
            {2.5f, 18.5f, 4.5f, 20.5f, 10.5f, 26.5f, 12.5f, 28.5f, 7.5f, 23.5f});
}

TEST(FeaturePoolingTest, DimensionsFollowTheShape) {
  const std::vector<int> shape = {1, 512, 14, 14};
  EXPECT_EQ(PooledDimension(FeaturePooling::kNone, shape), 512 * 14 * 14);
  EXPECT_EQ(PooledDimension(FeaturePooling::kMean, shape), 512);
  EXPECT_EQ(PooledDimension(FeaturePooling::kMax, shape), 512);
  EXPECT_EQ(PooledDimension(FeaturePooling::kMeanMax, shape), 1024);
  EXPECT_EQ(PooledDimension(FeaturePooling(FeaturePooling::kPyramid, {1, 2}), shape), 2560);
  EXPECT_EQ(PooledDimension(FeaturePooling(FeaturePooling::kPyramid, {1, 2, 3}), {1, 256, 6, 6}),
            256 * 14);
  const cv::Mat blob = CountingBlob(3, 2, 4, 4);
  for (const FeaturePooling& pooling :
       {FeaturePooling(FeaturePooling::kNone), FeaturePooling(FeaturePooling::kMeanMax),
        FeaturePooling(FeaturePooling::kPyramid, {4, 1})}) {
    const cv::Mat pooled = PoolBlob(blob, pooling);
    EXPECT_EQ(pooled.rows, 3) << ToString(pooling);
    EXPECT_EQ(pooled.cols, PooledDimension(pooling, {3, 2, 4, 4})) << ToString(pooling);
  }
}

// H = 5 and W = 3 do not divide by 2 or 3: rows span floor(i H / L) .. floor((i + 1) H / L).
TEST(FeaturePoolingTest, PyramidCellsWhenTheSizeDoesNotDivide) {
  const cv::Mat blob = CountingBlob(1, 1, 5, 3);  // Row y holds 3y, 3y + 1, 3y + 2.
  // L = 2: rows {0, 1} and {2, 3, 4}, columns {0} and {1, 2}.
  ExpectRow(PoolBlob(blob, FeaturePooling(FeaturePooling::kPyramid, {2})), 0,
            {(0 + 3) / 2.0f, (1 + 2 + 4 + 5) / 4.0f, (6 + 9 + 12) / 3.0f,
             (7 + 8 + 10 + 11 + 13 + 14) / 6.0f});
  // L = 3: rows {0}, {1, 2}, {3, 4}; columns {0}, {1}, {2}.
  ExpectRow(PoolBlob(blob, FeaturePooling(FeaturePooling::kPyramid, {3})), 0,
            {0.0f, 1.0f, 2.0f, 4.5f, 5.5f, 6.5f, 10.5f, 11.5f, 12.5f});

  // L = 4 would leave a column of cells empty: refused, with the sizes.
  const FeaturePooling too_fine(FeaturePooling::kPyramid, {1, 4});
  EXPECT_THROW(PoolBlob(blob, too_fine), InputError);
  const std::string message =
      testing::ErrorMessage([&] { PooledDimension(too_fine, {1, 1, 5, 3}); });
  EXPECT_NE(message.find("level 4"), std::string::npos) << message;
  EXPECT_NE(message.find("1x1x5x3"), std::string::npos) << message;
}

// A N x D output (an inner product) is D channels of 1 x 1.
TEST(FeaturePoolingTest, TwoDimensionalBlobsAreChannelsOfOnePixel) {
  cv::Mat blob = (cv::Mat_<float>(2, 3) << 1, -2, 3, 4, 5, -6);
  ExpectRow(PoolBlob(blob, FeaturePooling::kNone), 1, {4, 5, -6});
  ExpectRow(PoolBlob(blob, FeaturePooling::kMean), 0, {1, -2, 3});
  ExpectRow(PoolBlob(blob, FeaturePooling::kMeanMax), 1, {4, 5, -6, 4, 5, -6});
  ExpectRow(PoolBlob(blob, FeaturePooling(FeaturePooling::kPyramid, {1})), 0, {1, -2, 3});
  EXPECT_THROW(PooledDimension(FeaturePooling(FeaturePooling::kPyramid, {2}), {2, 3}), InputError);
}

TEST(FeaturePoolingTest, L2RowsKeepZeroRowsZero) {
  const cv::Mat rows = (cv::Mat_<float>(3, 2) << 3, 4, 0, 0, 0, -2);
  const cv::Mat normalized = L2NormalizedRows(rows);
  ExpectRow(normalized, 0, {0.6f, 0.8f});
  ExpectRow(normalized, 1, {0.0f, 0.0f});
  ExpectRow(normalized, 2, {0.0f, -1.0f});
  EXPECT_FLOAT_EQ(rows.at<float>(0, 0), 3.0f);  // A copy: the input is left alone.
}

TEST(FeaturePoolingTest, ConcatenationKeepsPartOrder) {
  const cv::Mat first = (cv::Mat_<float>(2, 1) << 1, 2);
  const cv::Mat second = (cv::Mat_<float>(2, 3) << 10, 11, 12, 20, 21, 22);
  const cv::Mat joined = ConcatenateParts({first, second});
  ExpectRow(joined, 0, {1, 10, 11, 12});
  ExpectRow(joined, 1, {2, 20, 21, 22});
  ExpectRow(ConcatenateParts({second, first}), 1, {20, 21, 22, 2});
  EXPECT_THROW(ConcatenateParts({first, cv::Mat(3, 1, CV_32F)}), InternalError);
}

// A pyramid of 64 levels over 32768 channels would be 2.9e9 values: refused, not wrapped round.
TEST(FeaturePoolingTest, ADimensionBeyondAnIntIsRefused) {
  std::vector<int> levels;
  for (int level = 1; level <= 64; ++level) levels.push_back(level);
  const FeaturePooling pyramid(FeaturePooling::kPyramid, levels);
  const std::string message =
      testing::ErrorMessage([&] { PooledDimension(pyramid, {1, 32768, 64, 64}); });
  EXPECT_NE(message.find("2930769920"), std::string::npos) << message;
  EXPECT_NE(message.find("at most 2147483647 values"), std::string::npos) << message;
  EXPECT_EQ(PooledDimension(pyramid, {1, 2, 64, 64}), 2 * 89440);  // Sum of L^2 for L <= 64.
}

}  // namespace
}  // namespace woc
