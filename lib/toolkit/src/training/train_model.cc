#include "woc/toolkit/training/train_model.h"

#include <algorithm>
#include <iomanip>
#include <memory>
#include <optional>
#include <sstream>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/features/recipe_set.h"

namespace woc {

nlohmann::json TrainModelSummary::ToJson() const {
  nlohmann::json json = {{"cache", Utf8ForJson(cache.string())},
                         {"cache_sha256", cache_sha256},
                         {"model", Utf8ForJson(model.string())},
                         {"training", training.ToJson()}};
  if (!candidates.empty()) {
    nlohmann::json list = nlohmann::json::array();
    for (const FeatureCandidate& candidate : candidates) {
      list.push_back({{"cache", Utf8ForJson(candidate.cache.string())},
                      {"feature", Utf8ForJson(ToString(candidate.identity))},
                      {"c", candidate.cross_validation.c},
                      {"cv_accuracy", candidate.cross_validation.accuracy},
                      {"cv_balanced_accuracy", candidate.cross_validation.balanced_accuracy},
                      {"fold_accuracy", candidate.cross_validation.fold_accuracy}});
    }
    json["feature_selection"] = {{"candidates", list},
                                 {"chosen", chosen_candidate},
                                 {"by", "cross-validated balanced accuracy (training split)"}};
  }
  return json;
}

namespace {

bool IsUtf8(const std::string& text) {
  try {
    nlohmann::json(text).dump();
    return true;
  } catch (const nlohmann::json::type_error&) {
    return false;
  }
}

// The manifest is JSON and must name the classes and features exactly as the cache does (an
// escaped name would match nothing), so a name that is not UTF-8 is refused before training.
void RequireUtf8Names(const FeatureSet& set, const std::filesystem::path& cache) {
  const auto require = [&](const std::string& name,
                           const std::string& what,
                           const std::string& remedy) {
    if (IsUtf8(name)) return;
    throw InputError(what + " \"" + Utf8ForJson(name) +
                         "\" is not valid UTF-8 (each such byte shown as \\xHH), which a model's "
                         "manifest.json needs" +
                         remedy,
                     {cache.string()});
  };
  for (const std::string& name : set.class_names) {
    require(name, "class name", ": rename its folder and run woc features again");
  }
  require(set.identity.model_name, "feature model name", "");
  require(set.identity.layer, "feature layer", "");
  require(set.identity.preprocessing, "feature preprocessing", "");
}

// A cache read for training, and the classifier trained on its training split.
struct TrainedCache {
  FeatureSet set;
  FeatureCacheInfo info;
  std::string sha256;
  TrainedClassifier trained;
};

// A whole cache read for training: its rows, provenance and digest.
TrainedCache ReadCache(const std::filesystem::path& cache) {
  TrainedCache result;
  result.set = LoadFeatureCache(cache, &result.info);
  result.sha256 = Sha256OfFile(cache);
  return result;
}

// One recipe of a cache read by ReadCache (recipe_set.h: "" for a cache of one recipe).
TrainedCache RecipeOf(const TrainedCache& whole,
                      const std::filesystem::path& cache,
                      const std::string& recipe) {
  TrainedCache result;
  result.info = whole.info;
  result.sha256 = whole.sha256;
  result.set = SelectRecipe(whole.set, recipe, cache.string());
  RequireUtf8Names(result.set, cache);
  return result;
}

// The model folder, checked before any cache is read: never one of the caches' folders.
std::unique_ptr<OutputFolder> OpenModelFolder(const std::vector<std::filesystem::path>& caches,
                                              const ModelOutput& out) {
  OutputFolderOptions where = ModelFolderOptions("train", out.force);
  where.expected_files.push_back(kTrainingSummaryFileName);
  for (const std::filesystem::path& cache : caches) where.inputs.push_back({cache});
  return std::make_unique<OutputFolder>(out.folder, std::move(where));
}

TrainModelSummary WriteTrainedModel(const TrainedCache& cache,
                                    const std::filesystem::path& path,
                                    OutputFolder& out,
                                    TrainModelSummary summary) {
  summary.cache = path;
  summary.cache_sha256 = cache.sha256;
  summary.training = cache.trained.summary;
  // The engine is provenance read from the file: shown escaped rather than refused.
  std::optional<std::string> engine = cache.info.engine;
  if (engine) engine = Utf8ForJson(*engine);
  const ModelBundle bundle = MakeTrainedModel(
      cache.trained, cache.set.identity, {path.string(), cache.sha256, engine, cache.set.int8});
  WriteModelBundle(bundle, out, {{kTrainingSummaryFileName, summary.ToJson().dump(2) + "\n"}});
  return summary;
}

// The ids of the rows in `split`, sorted: what must agree for two caches to be compared fairly.
std::vector<std::string> SplitIds(const FeatureSet& set, const std::string& split) {
  std::vector<std::string> ids;
  for (const FeatureRow& row : set.rows) {
    if (row.split == split) ids.push_back(row.id);
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

const CrossValidationPoint& ChosenPoint(const TrainingSummary& training) {
  for (const CrossValidationPoint& point : training.cross_validation) {
    if (point.c == training.chosen_c) return point;
  }
  throw InternalError("the chosen C " + std::to_string(training.chosen_c) +
                      " has no cross-validation point");
}

}  // namespace

TrainModelSummary TrainModelFromCache(const std::filesystem::path& cache,
                                      const ModelOutput& out,
                                      const TrainingOptions& options,
                                      ProgressReporter* progress,
                                      const CancellationToken* cancel,
                                      const std::string& recipe) {
  options.Check();
  const std::unique_ptr<OutputFolder> folder = OpenModelFolder({cache}, out);
  TrainedCache input = RecipeOf(ReadCache(cache), cache, recipe);
  RequireDerivedRows(input.set, options.augment, cache.string());
  input.trained = TrainLinearSvm(input.set, options, cache.string(), progress, cancel);
  TrainModelSummary summary;
  summary.model = out.folder;
  return WriteTrainedModel(input, cache, *folder, std::move(summary));
}

namespace {

// Every (cache, recipe) to choose among: each recipe of each cache, in the order given.
std::vector<std::pair<std::filesystem::path, std::string>> FeatureChoices(
    const std::vector<std::filesystem::path>& caches) {
  std::vector<std::pair<std::filesystem::path, std::string>> choices;
  for (const std::filesystem::path& cache : caches) {
    const FeatureIdentity identity = ReadFeatureCacheInfo(cache).identity;
    for (const FeatureIdentity& part : RecipeSetParts(identity, cache.string())) {
      choices.emplace_back(cache, IsRecipeSet(identity) ? part.layer : "");
    }
  }
  return choices;
}

}  // namespace

TrainModelSummary TrainModelSelectingFeatures(const std::vector<std::filesystem::path>& caches,
                                              const ModelOutput& out,
                                              const TrainingOptions& options,
                                              ProgressReporter* progress,
                                              const CancellationToken* cancel) {
  options.Check();
  if (options.folds < 2) {
    throw UsageError(ExpectedFound("cross-validation (--folds 2 or more) to choose the features",
                                   "--folds " + std::to_string(options.folds)));
  }
  const auto choices = FeatureChoices(caches);
  if (choices.size() < 2) {
    throw UsageError(ExpectedFound("at least two feature caches or recipes to choose from",
                                   std::to_string(choices.size())));
  }
  const std::unique_ptr<OutputFolder> folder = OpenModelFolder(caches, out);
  TrainModelSummary summary;
  summary.model = out.folder;
  std::optional<TrainedCache> best;
  std::vector<std::string> first_ids;
  std::optional<TrainedCache> whole;  // The cache the current choice is in, read once.
  for (size_t i = 0; i < choices.size(); ++i) {
    const std::filesystem::path& cache = choices[i].first;
    if (i == 0 || cache != choices[i - 1].first) whole = ReadCache(cache);
    TrainedCache candidate = RecipeOf(*whole, cache, choices[i].second);
    RequireDerivedRows(candidate.set, options.augment, cache.string());
    const std::vector<std::string> ids = SplitIds(candidate.set, options.split);
    if (i == 0) first_ids = ids;
    if (ids != first_ids) {
      throw InputError(ExpectedFound("the same " + std::to_string(first_ids.size()) + " '" +
                                         options.split + "' images as " + choices[0].first.string(),
                                     std::to_string(ids.size()) + " images, not all the same"),
                       {cache.string()});
    }
    candidate.trained = TrainLinearSvm(candidate.set, options, cache.string(), progress, cancel);
    const CrossValidationPoint& point = ChosenPoint(candidate.trained.summary);
    summary.candidates.push_back({cache, candidate.set.identity, point});
    const double best_score =
        summary.candidates[summary.chosen_candidate].cross_validation.balanced_accuracy;
    if (!best || point.balanced_accuracy > best_score) {
      summary.chosen_candidate = i;
      best = std::move(candidate);
    }
  }
  return WriteTrainedModel(
      *best, choices[summary.chosen_candidate].first, *folder, std::move(summary));
}

std::string TrainModelSummary::SelectionReport() const {
  if (candidates.empty()) return "";
  std::ostringstream out;
  out << "features chosen by cross-validated balanced accuracy on the training split:\n";
  for (size_t i = 0; i < candidates.size(); ++i) {
    const FeatureCandidate& candidate = candidates[i];
    out << (i == chosen_candidate ? "  * " : "    ") << candidate.identity.layer << " ("
        << candidate.identity.dimension << "-d, " << candidate.cache.string() << "): balanced "
        << std::fixed << std::setprecision(3) << candidate.cross_validation.balanced_accuracy
        << ", accuracy " << candidate.cross_validation.accuracy << " at C " << std::defaultfloat
        << candidate.cross_validation.c << "\n";
  }
  return out.str();
}

}  // namespace woc
