#include "woc/toolkit/features/int8_dataset_calibration.h"

#include <map>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/features/dnn_feature_extractor.h"

namespace woc {
namespace {

// Every k-th image of the split, so that all classes (sorted ids often group them) are seen.
std::vector<const DatasetImage*> ChooseImages(const ImageDataset& dataset, const std::string& split,
                                              int64_t max_images) {
  std::vector<const DatasetImage*> in_split;
  for (const DatasetImage& image : dataset.images) {
    if (image.split == split) in_split.push_back(&image);
  }
  if (static_cast<int64_t>(in_split.size()) <= max_images) return in_split;
  std::vector<const DatasetImage*> chosen;
  for (int64_t i = 0; i < max_images; ++i) {
    chosen.push_back(in_split[static_cast<size_t>(i * static_cast<int64_t>(in_split.size()) / max_images)]);
  }
  return chosen;
}

std::string SplitList(const ImageDataset& dataset) {
  std::map<std::string, size_t> counts;
  for (const DatasetImage& image : dataset.images) ++counts[image.split];
  std::string text;
  for (const auto& [split, count] : counts) {
    text += (text.empty() ? "" : ", ") + (split.empty() ? std::string("(none)") : "'" + split + "'") +
            " x " + std::to_string(count);
  }
  return text.empty() ? "no images" : text;
}

}  // namespace

void Int8DatasetCalibrationOptions::Check() const {
  if (dataset.empty()) throw UsageError(ExpectedFound("a dataset to calibrate on", "none"));
  if (split.empty()) throw UsageError(ExpectedFound("a split to calibrate on", "\"\""));
  if (max_images < 1) {
    throw UsageError(ExpectedFound("at least 1 calibration image", std::to_string(max_images)));
  }
  if (max_pixels < 1) throw UsageError(ExpectedFound("a pixel limit >= 1", std::to_string(max_pixels)));
}

Int8DatasetCalibration CalibrateInt8OnDataset(const Int8DatasetCalibrationOptions& options,
                                              FeatureExtractorOptions extractor) {
  options.Check();
  if (extractor.engine == InferenceEngine::kOpenCv) {
    throw UsageError("int8 features run on the oneDNN engine only, not on engine opencv");
  }
  const ImageDataset dataset = ReadImageDataset(options.dataset, options.dataset_options);
  Int8DatasetCalibration result;
  std::vector<cv::Mat> crops;
  for (const DatasetImage* image : ChooseImages(dataset, options.split, options.max_images)) {
    try {
      DecodedImage decoded = DecodeImageWithin(
          ReadFile(image->path, kMaxImageFileBytes), options.max_pixels, cv::IMREAD_COLOR);
      if (decoded.ok()) {
        crops.push_back(std::move(decoded.image));
        continue;
      }
    } catch (const Error&) {
      // Unreadable: feature extraction reports it with its reason.
    }
    ++result.images_skipped;
  }
  if (crops.empty()) {
    throw InputError("int8 calibration needs images of split '" + options.split +
                         "' that decode; the dataset has " + SplitList(dataset),
                     {options.dataset.string()});
  }
  extractor.int8.reset();
  extractor.keep_opencv_network = true;
  if (!extractor.engine) extractor.engine = InferenceEngine::kOneDnn;
  const std::unique_ptr<FeatureExtractor> made = CreateFeatureExtractor(extractor);
  auto* dnn = dynamic_cast<DnnFeatureExtractor*>(made.get());
  if (dnn == nullptr) throw InputError("int8 applies to CNN features, not to " + extractor.model);
  result.calibration = dnn->CalibrateInt8(crops);
  result.images_used = static_cast<int64_t>(crops.size());
  return result;
}

}  // namespace woc
