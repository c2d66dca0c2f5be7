// The obstacle classifier a truck runs: a loaded model bundle that turns a feature vector (or a
// crop, through a FeatureExtractor) into forklift / pallet / human / ... with its scores,
// optionally restricted by the size prior of the paper's Table 1.
//
// Threads: every method of Classifier is const and thread-safe, so one Classifier serves all
// threads. A FeatureExtractor is not thread-safe: give each thread its own extractor (e.g.
// CreateFeatureExtractor once per worker thread) and pass it to ClassifyCrop(s) from that
// thread only.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/classification/linear_classifier.h"
#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/feature_extractor.h"

namespace woc {

struct ClassifierOptions {
  double min_probability = 0;  // With Platt sigmoids: "unknown" when the winner's probability
                               // is below this; 0 turns the threshold off.
  // Throws UsageError unless 0 <= min_probability < 1.
  void Check() const;
};

// Extent of an obstacle in metres, as the size filter defines it (size_filter.h).
struct ObjectSize {
  double width_m = 0;
  double height_m = 0;
};

struct Classification {
  int class_index = -1;               // Index into Classifier::class_names(); -1 for unknown.
  std::string class_name;             // The class, or Classifier::kUnknownClass.
  double score = 0;                   // The winner's probability when the model has Platt
                                      // sigmoids, else its share of the votes (one-vs-one:
                                      // votes / (candidates - 1)) or its decision value
                                      // (one-vs-rest); 0 for unknown.
  std::vector<int> candidates;        // Classes the size prior allowed (all without a size).
  LinearPrediction details;           // Votes, decision values and probabilities.
};

class Classifier {
 public:
  static constexpr const char* kUnknownClass = "unknown";

  // Throws InputError when a class is called "unknown", and UsageError for bad options.
  explicit Classifier(ModelBundle bundle, ClassifierOptions options = {});
  // Loads and verifies a bundle folder (LoadModelBundle).
  static Classifier Load(const std::filesystem::path& bundle_folder, ClassifierOptions options = {});

  const ModelBundle& bundle() const { return bundle_; }
  const std::vector<std::string>& class_names() const { return bundle_.classifier.class_names(); }
  const FeatureIdentity& feature_identity() const { return bundle_.feature; }
  const ClassifierOptions& options() const { return options_; }

  // Indices (into class_names()) of the classes the size prior allows for an obstacle of this
  // size: those whose size-table range contains it, plus every class the table has no range for
  // (it has no size constraint). Not SizeTable::CandidateClasses, which names only the classes
  // with a range.
  std::vector<int> AllowedClassIndices(const ObjectSize& size) const;

  // Classifies a ready 1 x D CV_32F feature vector of the bundle's features. With `size`, only
  // the candidate classes may win and "unknown" comes back when none fits. Throws InputError
  // for a vector of the wrong dimension or type.
  Classification Classify(const cv::Mat& feature,
                          const std::optional<ObjectSize>& size = std::nullopt) const;

  // Throws InputError, naming each field that differs, unless the extractor's identity equals
  // the bundle's feature identity.
  void CheckExtractor(const FeatureExtractor& extractor) const;

  // Extracts the features of one crop with `extractor` (CheckExtractor first) and classifies
  // them.
  Classification ClassifyCrop(FeatureExtractor& extractor, const cv::Mat& crop,
                              const std::optional<ObjectSize>& size = std::nullopt) const;
  // The same for several crops in one extraction batch; `sizes` is empty or one per crop.
  std::vector<Classification> ClassifyCrops(
      FeatureExtractor& extractor, const std::vector<cv::Mat>& crops,
      const std::vector<std::optional<ObjectSize>>& sizes = {}) const;

 private:
  Classification Finish(LinearPrediction prediction, std::vector<int> candidates) const;

  ModelBundle bundle_;
  ClassifierOptions options_;
};

}  // namespace woc
