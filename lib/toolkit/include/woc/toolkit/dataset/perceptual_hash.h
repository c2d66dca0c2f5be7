// Perceptual hashes for finding near-duplicate images: a resized, recompressed or slightly
// brightened copy of an image hashes to (almost) the same 64 bits, a different image to about
// half of them different.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <string_view>

namespace woc {

// The DCT hash ("pHash"): the image in grey, shrunk to 32x32, its 8x8 lowest DCT frequencies,
// each bit set when its coefficient is above the median of the 63 non-DC ones. Bit 8*u+v is
// frequency (u vertical, v horizontal). Accepts 8-bit grey, BGR or BGRA images; throws
// InputError for an empty image or another type.
uint64_t PerceptualHash(const cv::Mat& image);

// The difference hash ("dHash"): the image in grey, shrunk to 9x8, each bit set when a pixel is
// brighter than its right neighbour. Cheaper and less robust than PerceptualHash.
uint64_t DifferenceHash(const cv::Mat& image);

// Number of differing bits, 0..64.
int HammingDistance(uint64_t a, uint64_t b);

// 16 lower-case hex digits, and back (ParseHash throws InputError for anything else).
std::string FormatHash(uint64_t hash);
uint64_t ParseHash(std::string_view text);

}  // namespace woc
