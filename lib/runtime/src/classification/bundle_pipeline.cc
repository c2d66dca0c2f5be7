#include "woc/runtime/classification/bundle_pipeline.h"

#include <utility>

#include "woc/runtime/base/error.h"

namespace woc {

Pipeline MakeBundlePipeline(const std::filesystem::path& bundle_folder,
                            Calibration calibration,
                            const BundlePipelineOptions& options) {
  return MakeBundlePipeline(BundleObstacleClassifier::Load(bundle_folder, options.classifier),
                            std::move(calibration),
                            options.pipeline);
}

Pipeline MakeBundlePipeline(std::shared_ptr<BundleObstacleClassifier> classifier,
                            Calibration calibration,
                            PipelineOptions pipeline) {
  WOC_CHECK(classifier != nullptr, "MakeBundlePipeline needs a classifier");
  const SizeTable& bundle_table = classifier->classifier().bundle().size_table;
  // A table the caller set here would filter the candidates while the classifier's prior kept
  // the bundle's: two tables for one decision. Only the untouched default may be replaced.
  const nlohmann::json given = pipeline.size_table.ToJson();
  if (given != SizeTable::PaperTable().ToJson() && given != bundle_table.ToJson()) {
    throw InputError(ExpectedFound("the default size table (replaced by the model bundle's) or "
                                   "the bundle's own",
                                   "another table; give it as the bundle classifier's "
                                   "size_table, so that the classifier's size prior uses it too"),
                     {"", 0, "pipeline options: size_table"});
  }
  pipeline.size_table = bundle_table;
  if (pipeline.tracking) pipeline.tracking->score_kind = classifier->score_kind();
  Pipeline result(std::move(calibration), std::move(pipeline));
  result.SetClassifier(std::move(classifier));
  return result;
}

}  // namespace woc
