// Checking untrusted image bytes: formats from magic bytes, HTML pages, dimensions from headers
// (a decompression bomb is refused from its header alone), truncated and corrupt data, limits.
#include "woc/toolkit/support/image_check.h"

#include <gtest/gtest.h>
#include <random>

#include "image_bombs.h"
#include "synthetic_images.h"

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

using testing::EncodeJpeg;
using testing::EncodePng;
using testing::PatternImage;

std::string BigEndian32(uint32_t value) {
  return {static_cast<char>(value >> 24),
          static_cast<char>(value >> 16),
          static_cast<char>(value >> 8),
          static_cast<char>(value)};
}

// A PNG that is only an IHDR claiming `width` x `height` and an IEND: valid structure, no pixels.
std::string PngHeaderOnly(uint32_t width, uint32_t height) {
  std::string png = "\x89PNG\r\n\x1A\n";
  png += BigEndian32(13) + "IHDR" + BigEndian32(width) + BigEndian32(height);
  png += std::string("\x08\x02\x00\x00\x00", 5) + BigEndian32(0);  // Depth, colour, ..., CRC.
  png += BigEndian32(0) + "IEND" + BigEndian32(0xAE426082);
  return png;
}

TEST(ImageCheckTest, SniffsFormatsFromMagicBytes) {
  const cv::Mat image = PatternImage(1, 64, 48);
  EXPECT_EQ(SniffImageFormat(EncodePng(image)), ImageFormat::kPng);
  EXPECT_EQ(SniffImageFormat(EncodeJpeg(image)), ImageFormat::kJpeg);
  EXPECT_EQ(SniffImageFormat(testing::Encode(image, ".bmp")), ImageFormat::kBmp);
  EXPECT_EQ(SniffImageFormat(testing::Encode(image, ".ppm")), ImageFormat::kPnm);
  EXPECT_EQ(SniffImageFormat("GIF89a\x40\x00\x30\x00"), ImageFormat::kGif);
  EXPECT_EQ(SniffImageFormat(std::string("RIFF\0\0\0\0WEBPVP8 ", 16)), ImageFormat::kWebp);
  EXPECT_EQ(SniffImageFormat(std::string("II*\0\x08\0\0\0", 8)), ImageFormat::kTiff);
  EXPECT_EQ(SniffImageFormat("<html>"), ImageFormat::kUnknown);
  EXPECT_EQ(SniffImageFormat(""), ImageFormat::kUnknown);
  EXPECT_EQ(ToString(ImageFormat::kJpeg), "jpeg");
}

TEST(ImageCheckTest, TellsHtmlPagesFromOtherText) {
  EXPECT_TRUE(LooksLikeHtml("\xEF\xBB\xBF  \n<!DOCTYPE html><html><body>404</body></html>"));
  EXPECT_TRUE(LooksLikeHtml("<HTML><HEAD><TITLE>Error</TITLE>"));
  EXPECT_TRUE(LooksLikeHtml("<?xml version=\"1.0\"?>\n<!DOCTYPE x><html xmlns=\"...\">"));
  EXPECT_FALSE(LooksLikeHtml("<svg xmlns=\"http://www.w3.org/2000/svg\"></svg>"));
  EXPECT_FALSE(LooksLikeHtml("{\"error\": \"not found\"}"));

  auto failure = CheckImageMagic("<!doctype html><p>Photo not available</p>");
  ASSERT_TRUE(failure.has_value());
  EXPECT_EQ(failure->reason, FailureReason::kHtmlPage);
  failure = CheckImageMagic("{\"error\": 1}");
  ASSERT_TRUE(failure.has_value());
  EXPECT_EQ(failure->reason, FailureReason::kNotAnImage);
  // No byte of the input in the message (issue 10, D8: it went into reports, as hex).
  EXPECT_EQ(failure->detail.find("7b226572"), std::string::npos) << failure->detail;
  EXPECT_EQ(failure->detail.find("error"), std::string::npos) << failure->detail;
  EXPECT_NE(failure->detail.find("unknown signature"), std::string::npos) << failure->detail;
  failure = CheckImageMagic("");
  ASSERT_TRUE(failure.has_value());
  EXPECT_EQ(failure->reason, FailureReason::kNotAnImage);
  EXPECT_FALSE(CheckImageMagic(EncodePng(PatternImage(2))).has_value());
}

TEST(ImageCheckTest, ReadsDimensionsFromHeadersWithoutDecoding) {
  const cv::Mat image = PatternImage(3, 75, 41);
  for (const char* extension : {".png", ".jpg", ".bmp", ".ppm", ".webp", ".tiff"}) {
    if (!cv::haveImageWriter(extension)) continue;
    const ImageProbe probe = ProbeImage(testing::Encode(image, extension));
    ASSERT_FALSE(probe.failure.has_value()) << extension << ": " << probe.failure->detail;
    EXPECT_EQ(probe.header.width, 75) << extension;
    EXPECT_EQ(probe.header.height, 41) << extension;
  }
  const ImageProbe gif = ProbeImage(std::string("GIF89a\x40\x01\x30\x00", 10));
  ASSERT_FALSE(gif.failure.has_value());
  EXPECT_EQ(gif.header.width, 320);
  EXPECT_EQ(gif.header.height, 48);
}

TEST(ImageCheckTest, RefusesTruncatedData) {
  const cv::Mat image = PatternImage(4, 120, 90);
  for (const std::string& full : {EncodePng(image), EncodeJpeg(image)}) {
    for (const size_t keep : {size_t{10}, full.size() / 2, full.size() - 3}) {
      const ImageProbe probe = ProbeImage(full.substr(0, keep));
      ASSERT_TRUE(probe.failure.has_value()) << keep << " of " << full.size();
      EXPECT_EQ(probe.failure->reason, FailureReason::kTruncated) << probe.failure->detail;
      const DecodedImage decoded = DecodeImageChecked(full.substr(0, keep), ImageLimits{});
      EXPECT_FALSE(decoded.ok());
      EXPECT_TRUE(decoded.image.empty());
    }
    EXPECT_FALSE(ProbeImage(full).failure.has_value());
  }
}

TEST(ImageCheckTest, RefusesCorruptData) {
  std::string png = EncodePng(PatternImage(5, 100, 80));
  // Overwrite the middle of the compressed data; the chunk structure stays intact.
  for (size_t i = png.size() / 2; i < png.size() / 2 + 40; ++i) png[i] = static_cast<char>(0x5A);
  const DecodedImage decoded = DecodeImageChecked(png, ImageLimits{});
  ASSERT_FALSE(decoded.ok());
  EXPECT_EQ(decoded.failure->reason, FailureReason::kDecodeFailed) << decoded.failure->detail;

  std::string jpeg = EncodeJpeg(PatternImage(5, 100, 80));
  jpeg[2] = 0x00;  // No marker after SOI.
  EXPECT_EQ(DecodeImageChecked(jpeg, ImageLimits{}).failure->reason, FailureReason::kNotAnImage);
  jpeg = EncodeJpeg(PatternImage(5, 100, 80));
  jpeg[3] = static_cast<char>(0xD9);  // End of image before any scan.
  EXPECT_EQ(DecodeImageChecked(jpeg, ImageLimits{}).failure->reason, FailureReason::kDecodeFailed);
  EXPECT_EQ(ProbeImage(PngHeaderOnly(0, 10)).failure->reason, FailureReason::kDecodeFailed);
}

TEST(ImageCheckTest, RefusesADecompressionBombFromItsHeader) {
  // 100000 x 100000 pixels would need 30 GB decoded; the header alone must be refused.
  const std::string bomb = PngHeaderOnly(100000, 100000);
  const ImageProbe probe = ProbeImage(bomb);
  ASSERT_FALSE(probe.failure.has_value());
  EXPECT_EQ(probe.header.width, 100000);
  const DecodedImage decoded = DecodeImageChecked(bomb, ImageLimits{});
  ASSERT_FALSE(decoded.ok());
  EXPECT_EQ(decoded.failure->reason, FailureReason::kTooLargePixels);
  EXPECT_NE(decoded.failure->detail.find("100000x100000"), std::string::npos);

  ImageLimits small_limit;
  small_limit.max_pixels = 100 * 100;
  const DecodedImage real = DecodeImageChecked(EncodeJpeg(PatternImage(6, 101, 100)), small_limit);
  ASSERT_FALSE(real.ok());
  EXPECT_EQ(real.failure->reason, FailureReason::kTooLargePixels);
}

TEST(ImageCheckTest, ReadsTheSizeOfPngAndJpegBombsFromTheHeader) {
  const ImageProbe png = ProbeImage(testing::PngBomb(30000, 30000));
  ASSERT_FALSE(png.failure.has_value()) << png.failure->detail;
  EXPECT_EQ(png.header.format, ImageFormat::kPng);
  EXPECT_EQ(png.header.width, 30000);
  EXPECT_EQ(png.header.height, 30000);
  const ImageProbe jpeg = ProbeImage(testing::JpegBomb(65535, 40000));
  ASSERT_FALSE(jpeg.failure.has_value()) << jpeg.failure->detail;
  EXPECT_EQ(jpeg.header.format, ImageFormat::kJpeg);
  EXPECT_EQ(jpeg.header.width, 65535);
  EXPECT_EQ(jpeg.header.height, 40000);
}

TEST(ImageCheckTest, PixelLimitMessageNamesSizeLimitAndOption) {
  const std::optional<Failure> failure =
      CheckPixelLimit({ImageFormat::kPng, 30000, 30000}, kDefaultMaxPixels);
  ASSERT_TRUE(failure.has_value());
  EXPECT_EQ(failure->reason, FailureReason::kTooLargePixels);
  EXPECT_EQ(failure->detail,
            "image is 30000x30000 (900 Mpx), above the limit of 64 Mpx (--max-pixels)");
  EXPECT_FALSE(CheckPixelLimit({ImageFormat::kPng, 8000, 8000}, kDefaultMaxPixels));
  // Just above the limit, megapixels would read as equal: the message gives pixels.
  const std::optional<Failure> close =
      CheckPixelLimit({ImageFormat::kPng, 64'000'001, 1}, kDefaultMaxPixels);
  ASSERT_TRUE(close.has_value());
  EXPECT_NE(close->detail.find("(64000001 pixels), above the limit of 64000000 pixels"),
            std::string::npos)
      << close->detail;
}

TEST(ImageCheckTest, PixelLimitHoldsForDimensionsWhoseProductOverflows) {
  // 4294967295^2 wraps around in 64 bits; the limit must still refuse it.
  const std::string png = testing::PngBomb(0xFFFFFFFFu, 0xFFFFFFFFu);
  const ImageProbe probe = ProbeImageWithin(png, kDefaultMaxPixels);
  ASSERT_TRUE(probe.failure.has_value());
  EXPECT_EQ(probe.failure->reason, FailureReason::kTooLargePixels) << probe.failure->detail;
  EXPECT_EQ(DecodeImageChecked(png, ImageLimits{}).failure->reason, FailureReason::kTooLargePixels);
  EXPECT_EQ(DecodeImageWithin(png, kDefaultMaxPixels, cv::IMREAD_UNCHANGED).failure->reason,
            FailureReason::kTooLargePixels);
}

TEST(ImageCheckTest, ProbeWithinRefusesTruncatedAndGarbageHeaders) {
  const std::string png = testing::PngBomb(30000, 30000);
  const std::string jpeg = testing::JpegBomb(30000, 30000);
  for (const std::string& cut : {png.substr(0, 20),
                                 png.substr(0, png.size() - 6),
                                 jpeg.substr(0, 5),
                                 jpeg.substr(0, jpeg.size() / 2)}) {
    const ImageProbe probe = ProbeImageWithin(cut, kDefaultMaxPixels);
    ASSERT_TRUE(probe.failure.has_value()) << cut.size();
    EXPECT_EQ(probe.failure->reason, FailureReason::kTruncated) << probe.failure->detail;
  }
  std::string not_ihdr = png;
  not_ihdr[12] = 'X';
  EXPECT_EQ(ProbeImageWithin(not_ihdr, kDefaultMaxPixels).failure->reason,
            FailureReason::kDecodeFailed);
  for (const std::string& garbage :
       {std::string("\0\1\2\3garbage", 11), std::string(), std::string("<html>no image</html>")}) {
    const DecodedImage decoded = DecodeImageWithin(garbage, kDefaultMaxPixels, cv::IMREAD_COLOR);
    ASSERT_FALSE(decoded.ok());
    EXPECT_TRUE(decoded.failure->reason == FailureReason::kNotAnImage ||
                decoded.failure->reason == FailureReason::kHtmlPage)
        << decoded.failure->detail;
  }
}

TEST(ImageCheckTest, DecodeWithinKeepsDepthImagesAndHidesOpenCvMessages) {
  const cv::Mat depth(30, 40, CV_16UC1, cv::Scalar(4321));
  DecodedImage decoded =
      DecodeImageWithin(EncodePng(depth), kDefaultMaxPixels, cv::IMREAD_UNCHANGED);
  ASSERT_TRUE(decoded.ok()) << decoded.failure->detail;
  EXPECT_EQ(decoded.image.type(), CV_16UC1);
  EXPECT_EQ(decoded.image.at<uint16_t>(5, 5), 4321);
  EXPECT_EQ(decoded.header.width, 40);

  decoded = DecodeImageWithin(EncodePng(depth), 40 * 30 - 1, cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(decoded.ok());
  EXPECT_EQ(decoded.failure->reason, FailureReason::kTooLargePixels);
  EXPECT_TRUE(decoded.image.empty());

  // The header is fine, the data is not: woc's words, not an OpenCV exception text.
  decoded = DecodeImageWithin(testing::PngBomb(64, 64), kDefaultMaxPixels, cv::IMREAD_COLOR);
  ASSERT_FALSE(decoded.ok());
  EXPECT_EQ(decoded.failure->reason, FailureReason::kDecodeFailed);
  EXPECT_EQ(decoded.failure->detail.find("OpenCV("), std::string::npos) << decoded.failure->detail;
  EXPECT_NE(decoded.failure->detail.find("png 64x64"), std::string::npos)
      << decoded.failure->detail;
}

TEST(ImageCheckTest, DecodesAndAppliesTheMinimumSize) {
  const cv::Mat image = PatternImage(7, 64, 40);
  DecodedImage decoded = DecodeImageChecked(EncodePng(image), ImageLimits{});
  ASSERT_TRUE(decoded.ok()) << decoded.failure->detail;
  EXPECT_EQ(decoded.image.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(decoded.image, image, cv::NORM_INF), 0);

  ImageLimits limits;
  limits.min_width_px = 65;
  decoded = DecodeImageChecked(EncodePng(image), limits);
  ASSERT_FALSE(decoded.ok());
  EXPECT_EQ(decoded.failure->reason, FailureReason::kTooSmall);
  EXPECT_NE(decoded.failure->detail.find("64x40"), std::string::npos) << decoded.failure->detail;

  // A valid GIF header: this OpenCV cannot decode GIF, and says so.
  const std::string gif = std::string("GIF89a\x40\x00\x40\x00\x00\x00\x00", 13) + ";";
  decoded = DecodeImageChecked(gif, ImageLimits{});
  ASSERT_FALSE(decoded.ok());
  EXPECT_TRUE(decoded.failure->reason == FailureReason::kUnsupportedFormat ||
              decoded.failure->reason == FailureReason::kDecodeFailed);
}

// Hostile bytes: flipped, cut, repeated or inserted bytes in real PNG, JPEG and BMP files must
// end in a failure or a decoded image, never in an exception or a crash.
TEST(ImageCheckTest, MutatedFilesNeverThrow) {
  const cv::Mat image = PatternImage(8, 96, 64);
  const std::vector<std::string> originals = {
      EncodePng(image), EncodeJpeg(image), testing::Encode(image, ".bmp")};
  std::mt19937 random(42);
  size_t decoded = 0, refused = 0;
  for (int round = 0; round < 300; ++round) {
    std::string bytes = originals[round % originals.size()];
    const int edits = 1 + static_cast<int>(random() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = random() % bytes.size();
      switch (random() % 4) {
        case 0:
          bytes[at] = static_cast<char>(random() & 0xFF);
          break;
        case 1:
          bytes.resize(at + 1);
          break;
        case 2:
          bytes.insert(at, std::string(1 + random() % 16, static_cast<char>(random() & 0xFF)));
          break;
        default:
          bytes.erase(at, std::min<size_t>(1 + random() % 64, bytes.size() - at));
          if (bytes.empty()) bytes = "x";
      }
    }
    DecodedImage result;
    ASSERT_NO_THROW(result = DecodeImageChecked(bytes, ImageLimits{})) << "round " << round;
    if (result.ok()) {
      EXPECT_FALSE(result.image.empty());
      EXPECT_EQ(result.image.type(), CV_8UC3);
      ++decoded;
    } else {
      EXPECT_TRUE(result.image.empty());
      EXPECT_FALSE(result.failure->detail.empty());
      ++refused;
    }
  }
  EXPECT_GT(refused, 100u);
}

TEST(ImageCheckTest, LimitsCheckSaysWhatIsWrong) {
  ImageLimits limits;
  EXPECT_NO_THROW(limits.Check());
  limits.min_width_px = 0;
  EXPECT_THROW(limits.Check(), UsageError);
  limits = ImageLimits{};
  limits.max_pixels = 10;
  try {
    limits.Check();
    FAIL() << "no error";
  } catch (const UsageError& error) {
    EXPECT_NE(std::string(error.what()).find("pixel limit"), std::string::npos) << error.what();
  }
}

TEST(ImageCheckTest, FailureReasonsConvertBothWays) {
  for (const FailureReason reason : {FailureReason::kHttp404,
                                     FailureReason::kStalled,
                                     FailureReason::kHtmlPage,
                                     FailureReason::kTooLargePixels,
                                     FailureReason::kSha256Mismatch,
                                     FailureReason::kIoError}) {
    EXPECT_EQ(FailureReasonFromString(ToString(reason)), reason);
  }
  try {
    FailureReasonFromString("http_418");
    FAIL() << "no error";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("http_404"), std::string::npos) << error.what();
  }
}

}  // namespace
}  // namespace woc
