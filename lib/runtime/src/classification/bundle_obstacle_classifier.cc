#include "woc/runtime/classification/bundle_obstacle_classifier.h"

#include <string>
#include <utility>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/classification/model_bundle.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/runtime/perception/obstacle.h"

namespace woc {
namespace {

std::vector<ClassScore> ScoresOf(const Classification& result,
                                 const std::vector<std::string>& class_names) {
  std::vector<ClassScore> scores;
  const LinearPrediction& details = result.details;
  const int candidates = static_cast<int>(result.candidates.size());
  for (const int index : result.candidates) {
    const size_t i = static_cast<size_t>(index);
    double score = 0;
    if (!details.probabilities.empty()) {
      score = details.probabilities[i];
    } else if (index == result.class_index) {
      score = result.score;
    } else if (candidates > 1 && i < details.votes.size()) {
      score = static_cast<double>(details.votes[i]) / (candidates - 1);
    }
    scores.push_back({class_names[i], score});
  }
  return scores;
}

}  // namespace

void BundleClassifierOptions::Check() const {
  if (threads < 0) {
    throw UsageError(ExpectedFound("threads >= 0 (0 = all cores)", std::to_string(threads)),
                     {"", 0, "bundle classifier options"});
  }
  if (batch_size < 1) {
    throw UsageError(
        ExpectedFound("batch_size >= 1 (crops per forward pass)", std::to_string(batch_size)),
        {"", 0, "bundle classifier options"});
  }
  classifier.Check();
}

BundleObstacleClassifier::BundleObstacleClassifier(Classifier classifier,
                                                   std::unique_ptr<FeatureExtractor> extractor)
    : classifier_(std::move(classifier)), extractor_(std::move(extractor)) {
  WOC_CHECK(extractor_ != nullptr, "BundleObstacleClassifier needs an extractor");
  classifier_.CheckExtractor(*extractor_);
}

std::shared_ptr<BundleObstacleClassifier> BundleObstacleClassifier::Load(
    const std::filesystem::path& bundle_folder, const BundleClassifierOptions& options) {
  options.Check();
  ModelBundle bundle = LoadModelBundle(bundle_folder);
  if (options.size_table) {
    CheckSizeTableForBundle(
        *options.size_table, bundle, "size table given for " + bundle_folder.string());
    bundle.size_table = *options.size_table;
  }
  Classifier classifier(std::move(bundle), options.classifier);
  std::unique_ptr<FeatureExtractor> extractor =
      CreateFeatureExtractorFor(classifier.feature_identity(),
                                options.model_search_path,
                                options.batch_size,
                                options.threads,
                                options.engine,
                                classifier.bundle().feature_int8);
  return std::make_shared<BundleObstacleClassifier>(std::move(classifier), std::move(extractor));
}

ScoreKind BundleObstacleClassifier::score_kind() const {
  return classifier_.bundle().classifier.has_probabilities() ? ScoreKind::kProbability
                                                             : ScoreKind::kDecisionValue;
}

ClassificationTimings BundleObstacleClassifier::Classify(const cv::Mat& rgb,
                                                         std::vector<Obstacle>& obstacles) {
  ClassificationTimings timings;
  std::vector<size_t> chosen;
  std::vector<cv::Mat> crops;
  for (size_t i = 0; i < obstacles.size(); ++i) {
    if (!IsClassifiable(obstacles[i])) continue;
    chosen.push_back(i);
    crops.push_back(rgb(obstacles[i].roi.rect & cv::Rect(0, 0, rgb.cols, rgb.rows)));
  }
  if (crops.empty()) return timings;

  const internal::Stopwatch feature_time;
  const cv::Mat features = extractor_->Extract(crops);
  timings.feature_ms = feature_time.Milliseconds();
  WOC_CHECK(features.rows == static_cast<int>(crops.size()),
            "extractor returned another row count");

  const internal::Stopwatch decision_time;
  for (size_t k = 0; k < chosen.size(); ++k) {
    Obstacle& obstacle = obstacles[chosen[k]];
    const ObjectSize size{obstacle.cluster.width_m, obstacle.cluster.height_m};
    const Classification result = classifier_.Classify(features.row(static_cast<int>(k)), size);
    obstacle.class_name = result.class_name;
    obstacle.scores = ScoresOf(result, classifier_.class_names());
  }
  timings.decision_ms = decision_time.Milliseconds();
  return timings;
}

}  // namespace woc
