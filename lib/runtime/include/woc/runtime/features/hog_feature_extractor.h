// HOG features (OpenCV's HOGDescriptor) on one fixed window: needs no weights, so it is the
// default back end on a machine with no network downloaded and a classical baseline to report
// beside the CNN features.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "woc/runtime/features/feature_extractor.h"

namespace woc {

struct HogOptions {
  int window_width = 64;         // Pixels; each crop is resized (stretched) to the window.
  int window_height = 128;       // Pixels (OpenCV's default 64x128 person window).
  int block_size = 16;           // Pixels per side of a normalisation block.
  int block_stride = 8;          // Pixels between blocks.
  int cell_size = 8;             // Pixels per side of a histogram cell.
  int bins = 9;                  // Orientation bins per cell.
  bool signed_gradient = false;  // Orientations over 360 degrees instead of 180.
  bool gamma_correction = true;  // Square-root gamma before the gradients (OpenCV's default).
  double l2_hys_threshold = 0.2;  // Clipping in the L2-Hys block normalisation.
  bool grayscale = false;  // Convert to gray first; otherwise OpenCV takes the strongest
                           // gradient over the colour channels.

  // Throws UsageError when the window, blocks and cells do not tile (the window minus a block
  // must be a multiple of the block stride, the block a multiple of the cell, the stride a
  // multiple of the cell) or a value is out of range.
  void Check() const;
  // Length of the descriptor: blocks x cells per block x bins (3780 for the defaults).
  int Dimension() const;
};

// Canonical text of the HOG parameters, e.g. "window=64x128 block=16 stride=8 cell=8 bins=9
// signed=0 gamma=1 l2hys=0.2 color=bgr resize=stretch interpolation=linear".
std::string CanonicalHogParameters(const HogOptions& options);

// Threads: as FeatureExtractor, one per thread; HOG runs on the calling thread (and OpenCV's
// process-wide pool for resizing).
class HogFeatureExtractor : public FeatureExtractor {
 public:
  // Throws UsageError when options.Check() fails.
  explicit HogFeatureExtractor(HogOptions options = {});

  // model_name "hog", model_sha256 "", layer "hog", preprocessing = CanonicalHogParameters.
  const FeatureIdentity& identity() const override { return identity_; }
  // One row per crop; crops are 8-bit grayscale, BGR or BGRA of any size. Throws InputError
  // naming the crop's index for an empty crop or another pixel type.
  cv::Mat Extract(const std::vector<cv::Mat>& crops) override;

 private:
  HogOptions options_;
  FeatureIdentity identity_;
};

}  // namespace woc
