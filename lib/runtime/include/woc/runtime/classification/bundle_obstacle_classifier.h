// The pipeline's classification step from a model bundle: each obstacle's ROI is cut from the
// RGB frame, turned into a feature vector by the bundle's feature extractor (the same model,
// layer and preprocessing it was trained on) and classified by the bundle's linear SVMs with
// the size prior of the bundle's size table.
//
//   Pipeline pipeline(calibration);
//   pipeline.SetClassifier(BundleObstacleClassifier::Load("bundle/", {"models"}));
//   FrameResult result = pipeline.Process(rgb, depth);  // obstacles[i].class_name, .scores
//
// Only obstacles with a visible ROI and at least one candidate class (from the pipeline's size
// filter) are classified; the others keep an empty class. An obstacle whose size fits no class
// of the bundle's size table gets Classifier::kUnknownClass.
#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/classification/classifier.h"
#include "woc/runtime/features/feature_extractor.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/perception/pipeline.h"

namespace woc {

class BundleObstacleClassifier : public ObstacleClassifier {
 public:
  // Throws InputError naming each differing field when the extractor's features are not the
  // bundle's.
  BundleObstacleClassifier(Classifier classifier, std::unique_ptr<FeatureExtractor> extractor);

  // Loads and verifies the bundle (Classifier::Load) and makes the extractor of its features
  // with CreateFeatureExtractorFor from `model_search_path`; a bundle trained on int8 features
  // gets the int8 network of its calibration.
  // `threads` is the extractor's thread count (0 = all cores); `engine` its inference engine
  // (unset = the model description's "engine"; HOG runs none). Fails as those do, e.g. with
  // InputError when engine kOneDnn cannot run the bundle's network.
  static std::shared_ptr<BundleObstacleClassifier> Load(
      const std::filesystem::path& bundle_folder,
      const std::vector<std::filesystem::path>& model_search_path,
      ClassifierOptions options = {},
      int threads = 0,
      std::optional<InferenceEngine> engine = std::nullopt);

  const Classifier& classifier() const { return classifier_; }
  const FeatureExtractor& extractor() const { return *extractor_; }
  // The engine that computes the features: "opencv" or "onednn", "" for HOG (FeatureExtractor).
  std::string engine() const { return extractor_->engine(); }
  // Why "auto" left a CNN to OpenCV (FeatureExtractor::engine_note); "" otherwise.
  std::string engine_note() const { return extractor_->engine_note(); }

  // All eligible ROIs go through the extractor as one batch. Scores: per class the Platt
  // probability when the bundle has sigmoids, else the one-vs-one vote share (one-vs-rest: the
  // winner's decision value for the winner, 0 for the others).
  ClassificationTimings Classify(const cv::Mat& rgb, std::vector<Obstacle>& obstacles) override;

 private:
  Classifier classifier_;
  std::unique_ptr<FeatureExtractor> extractor_;
};

}  // namespace woc
