// Measuring a network's int8 ranges (woc/runtime/features/int8_calibration.h) on a dataset's training
// crops: what `woc features --int8` runs before it extracts. Only the training split is read,
// so the test split stays unseen by everything that shapes the features.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/runtime/features/int8_calibration.h"
#include "woc/toolkit/dataset/image_dataset.h"
#include "woc/toolkit/support/image_check.h"

namespace woc {

struct Int8DatasetCalibrationOptions {
  std::filesystem::path dataset;
  ImageDatasetOptions dataset_options;
  std::string split = "train";  // Images of this split only.
  // At most this many images, spread evenly over the split in id order (all when it has fewer).
  int64_t max_images = 1000;
  int64_t max_pixels = kDefaultMaxPixels;  // As in feature extraction: larger images are skipped.

  void Check() const;  // Throws UsageError.
};

struct Int8DatasetCalibration {
  Int8Calibration calibration;
  int64_t images_used = 0;     // Decoded and run.
  int64_t images_skipped = 0;  // Unreadable, undecodable or too large: extraction lists them.
};

// Reads the dataset, decodes the chosen images and measures the ranges with an FP32 oneDNN
// extractor made from `extractor` (its int8 field is ignored; its engine must allow oneDNN).
// Throws UsageError for bad options or engine opencv; InputError naming the dataset when the split has no image
// that decodes (listing the splits it has), or when oneDNN cannot run the network in FP32.
Int8DatasetCalibration CalibrateInt8OnDataset(const Int8DatasetCalibrationOptions& options,
                                              FeatureExtractorOptions extractor);

}  // namespace woc
