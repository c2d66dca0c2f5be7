// The pipeline's classification step from a model bundle: each obstacle's ROI is cut from the
// RGB frame, turned into a feature vector by the bundle's feature extractor (the same model,
// layer and preprocessing it was trained on) and classified by the bundle's linear SVMs with
// the size prior of the bundle's size table.
//
// A truck does not plug it in by hand: MakeBundlePipeline (bundle_pipeline.h) loads it and gives
// the pipeline the bundle's size table and, with tracking, the kind of its scores.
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
#include "woc/runtime/perception/size_filter.h"
#include "woc/runtime/perception/tracker.h"

namespace woc {

// How BundleObstacleClassifier::Load builds the classifier and its feature extractor. The
// features themselves (network, recipe, preprocessing, int8 ranges) always come from the bundle.
struct BundleClassifierOptions {
  // Where the bundle's model description and network files are looked up.
  std::vector<std::filesystem::path> model_search_path = DefaultModelSearchPath();
  int threads = 0;                        // The extractor's threads; 0 = all cores.
  std::optional<InferenceEngine> engine;  // Unset: the model description's "engine".
  int batch_size = 8;                     // Crops per forward pass; more go in further passes.
  // Replaces the bundle's size table as the classifier's size prior (and, through
  // MakeBundlePipeline, as the pipeline's size filter). Refused by Load unless it fits the
  // bundle (CheckSizeTableForBundle). Unset: the bundle's own table.
  std::optional<SizeTable> size_table;
  ClassifierOptions classifier;  // E.g. the minimum Platt probability.

  // Throws UsageError naming the option for threads < 0, batch_size < 1 or a bad classifier
  // option.
  void Check() const;
};

// Threads: not thread-safe, since Classify runs its own feature extractor; one per pipeline
// (Pipeline, pipeline.h). Two cameras each get their own, e.g. Load twice, or construct each from
// a copy of one loaded Classifier (read-only, thread-safe) and its own extractor.
class BundleObstacleClassifier : public ObstacleClassifier {
 public:
  // Throws InputError naming each differing field when the extractor's features are not the
  // bundle's.
  BundleObstacleClassifier(Classifier classifier, std::unique_ptr<FeatureExtractor> extractor);

  // Loads and verifies the bundle (LoadModelBundle), puts options.size_table in place of its
  // size table when given, and makes the extractor of its features with
  // CreateFeatureExtractorFor from options.model_search_path; a bundle trained on int8 features
  // gets the int8 network of its calibration. HOG runs no engine, so options.engine changes
  // nothing for it. Throws UsageError for bad options, InputError naming the class when
  // options.size_table does not fit the bundle, and fails as CreateFeatureExtractorFor does,
  // e.g. with InputError when engine kOneDnn cannot run the bundle's network.
  static std::shared_ptr<BundleObstacleClassifier> Load(
      const std::filesystem::path& bundle_folder, const BundleClassifierOptions& options = {});

  const Classifier& classifier() const { return classifier_; }
  const FeatureExtractor& extractor() const { return *extractor_; }
  // The engine that computes the features: "opencv" or "onednn", "" for HOG (FeatureExtractor).
  std::string engine() const { return extractor_->engine(); }
  // Why "auto" left a CNN to OpenCV (FeatureExtractor::engine_note); "" otherwise.
  std::string engine_note() const { return extractor_->engine_note(); }
  // What the scores Classify writes are, for the tracker's fusion: kProbability when the bundle
  // has Platt sigmoids, else kDecisionValue (vote shares or decision values).
  ScoreKind score_kind() const;

  // All eligible ROIs go to the extractor in one call (a forward pass per batch_size of them,
  // BundleClassifierOptions). Scores: per class the Platt
  // probability when the bundle has sigmoids, else the one-vs-one vote share (one-vs-rest: the
  // winner's decision value for the winner, 0 for the others).
  ClassificationTimings Classify(const cv::Mat& rgb, std::vector<Obstacle>& obstacles) override;

 private:
  Classifier classifier_;
  std::unique_ptr<FeatureExtractor> extractor_;
};

}  // namespace woc
