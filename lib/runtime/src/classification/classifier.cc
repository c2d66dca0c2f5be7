#include "woc/runtime/classification/classifier.h"

#include <cmath>

#include "woc/runtime/base/error.h"

namespace woc {

void ClassifierOptions::Check() const {
  if (!(min_probability >= 0 && min_probability < 1)) {
    throw UsageError(ExpectedFound("min_probability in [0, 1)", NumberText(min_probability)));
  }
}

Classifier::Classifier(ModelBundle bundle, ClassifierOptions options)
    : bundle_(std::move(bundle)), options_(options) {
  options_.Check();
  if (bundle_.classifier.num_classes() < 2) throw InputError("the bundle has no classifier");
  if (bundle_.classifier.ClassIndex(kUnknownClass) >= 0) {
    throw InputError(std::string("a class may not be called '") + kUnknownClass +
                     "': the classifier reports that name when no class fits");
  }
  if (bundle_.feature.dimension != bundle_.classifier.dimension()) {
    throw InputError(ExpectedFound("feature dimension " + std::to_string(bundle_.classifier.dimension()),
                                   std::to_string(bundle_.feature.dimension)),
                     {"", 0, "feature.dimension"});
  }
}

Classifier Classifier::Load(const std::filesystem::path& bundle_folder, ClassifierOptions options) {
  return Classifier(LoadModelBundle(bundle_folder), options);
}

std::vector<int> Classifier::AllowedClassIndices(const ObjectSize& size) const {
  std::vector<int> candidates;
  for (int c = 0; c < bundle_.classifier.num_classes(); ++c) {
    const SizeRange* range = bundle_.size_table.Find(class_names()[c]);
    if (range == nullptr || range->Contains(size.width_m, size.height_m)) candidates.push_back(c);
  }
  return candidates;
}

Classification Classifier::Classify(const cv::Mat& feature,
                                    const std::optional<ObjectSize>& size) const {
  std::vector<int> candidates;
  if (size) {
    candidates = AllowedClassIndices(*size);
  } else {
    for (int c = 0; c < bundle_.classifier.num_classes(); ++c) candidates.push_back(c);
  }
  LinearPrediction prediction = bundle_.classifier.Predict(feature, size ? &candidates : nullptr);
  return Finish(std::move(prediction), std::move(candidates));
}

Classification Classifier::Finish(LinearPrediction prediction, std::vector<int> candidates) const {
  Classification result;
  result.class_index = prediction.class_index;
  if (result.class_index >= 0) {
    if (!prediction.probabilities.empty()) {
      result.score = prediction.probabilities[result.class_index];
      if (result.score < options_.min_probability) result.class_index = -1;
    } else if (bundle_.classifier.scheme() == ClassifierScheme::kOneVsOne) {
      result.score = candidates.size() > 1 ? static_cast<double>(prediction.votes[result.class_index]) /
                                                 static_cast<double>(candidates.size() - 1)
                                           : 1.0;
    } else {
      result.score = prediction.decision_values[result.class_index];
    }
  }
  if (result.class_index < 0) result.score = 0;
  result.class_name = result.class_index >= 0 ? class_names()[result.class_index] : kUnknownClass;
  result.candidates = std::move(candidates);
  result.details = std::move(prediction);
  return result;
}

void Classifier::CheckExtractor(const FeatureExtractor& extractor) const {
  const std::string mismatch = DescribeIdentityMismatch(bundle_.feature, extractor.identity());
  if (mismatch.empty()) return;
  throw InputError("the feature extractor " + ToString(extractor.identity()) +
                   " does not make the features this bundle was trained on (" +
                   ToString(bundle_.feature) + "): " + mismatch);
}

Classification Classifier::ClassifyCrop(FeatureExtractor& extractor, const cv::Mat& crop,
                                        const std::optional<ObjectSize>& size) const {
  std::vector<std::optional<ObjectSize>> sizes;
  sizes.push_back(size);
  return ClassifyCrops(extractor, {crop}, sizes).front();
}

std::vector<Classification> Classifier::ClassifyCrops(
    FeatureExtractor& extractor, const std::vector<cv::Mat>& crops,
    const std::vector<std::optional<ObjectSize>>& sizes) const {
  CheckExtractor(extractor);
  if (!sizes.empty() && sizes.size() != crops.size()) {
    throw InputError(ExpectedFound("no sizes or one per crop (" + std::to_string(crops.size()) + ")",
                                   std::to_string(sizes.size()) + " sizes"));
  }
  std::vector<Classification> results;
  if (crops.empty()) return results;
  const cv::Mat features = extractor.Extract(crops);
  WOC_CHECK(features.rows == static_cast<int>(crops.size()), "extractor returned another row count");
  results.reserve(crops.size());
  for (size_t i = 0; i < crops.size(); ++i) {
    results.push_back(Classify(features.row(static_cast<int>(i)),
                               sizes.empty() ? std::nullopt : sizes[i]));
  }
  return results;
}

}  // namespace woc
