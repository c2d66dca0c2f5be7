#include "woc/toolkit/training/bundle_export.h"

#include <fcntl.h>
#include <stdio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <iomanip>
#include <optional>
#include <sstream>

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/features/recipe_set.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

// A rename is only durable once the folder holding the entry is synced.
void SyncFolder(const std::filesystem::path& folder) {
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;  // Best effort: some file systems refuse to open folders.
  ::fsync(fd);
  ::close(fd);
}

void MoveIntoPlace(const std::filesystem::path& temporary, const std::filesystem::path& folder) {
  std::error_code error;
  if (!std::filesystem::exists(folder)) {
    std::filesystem::rename(temporary, folder, error);
    if (error) {
      throw IoError("cannot move " + temporary.string() + " into place: " + error.message(),
                    {folder.string()});
    }
    return;
  }
  // Swap the folders in one step where the kernel allows it; the old bundle is then at
  // `temporary` and removed.
  if (::renameat2(AT_FDCWD, temporary.c_str(), AT_FDCWD, folder.c_str(), RENAME_EXCHANGE) == 0) {
    std::filesystem::remove_all(temporary, error);
    return;
  }
  const std::filesystem::path old = TemporaryPathFor(folder).string() + ".old";
  std::filesystem::rename(folder, old, error);
  if (error) throw IoError("cannot move the old bundle aside: " + error.message(), {folder.string()});
  std::filesystem::rename(temporary, folder, error);
  if (error) {
    std::error_code ignored;
    std::filesystem::rename(old, folder, ignored);
    throw IoError("cannot move " + temporary.string() + " into place: " + error.message(),
                  {folder.string()});
  }
  std::filesystem::remove_all(old, error);
}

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
  const auto require = [&](const std::string& name, const std::string& what,
                           const std::string& remedy) {
    if (IsUtf8(name)) return;
    throw InputError(what + " \"" + Utf8ForJson(name) +
                         "\" is not valid UTF-8 (each such byte shown as \\xHH), which a model's "
                         "manifest.json needs" + remedy,
                     {cache.string()});
  };
  for (const std::string& name : set.class_names) {
    require(name, "class name", ": rename its folder and run woc features again");
  }
  require(set.identity.model_name, "feature model name", "");
  require(set.identity.layer, "feature layer", "");
  require(set.identity.preprocessing, "feature preprocessing", "");
}

std::string Join(const std::vector<std::string>& parts) {
  std::string text;
  for (const std::string& part : parts) text += (text.empty() ? "" : ", ") + part;
  return text;
}

}  // namespace

nlohmann::json TrainingRecord(const TrainingSummary& summary, const DataSource& data) {
  nlohmann::json per_class = nlohmann::json::object();
  for (size_t c = 0; c < summary.class_names.size(); ++c) {
    per_class[Utf8ForJson(summary.class_names[c])] = summary.rows_per_class[c];
  }
  nlohmann::json cv = nlohmann::json::array();
  for (const CrossValidationPoint& point : summary.cross_validation) {
    cv.push_back({{"c", point.c},
                  {"accuracy", point.accuracy},
                  {"balanced_accuracy", point.balanced_accuracy}});
  }
  const BuildInfo& build = GetBuildInfo();
  return {{"data",
           {{"path", Utf8ForJson(data.path)},
            {"sha256", data.sha256},
            {"split", Utf8ForJson(summary.options.split)},
            {"rows", summary.rows},
            {"rows_per_class", per_class}}},
          {"trainer", ToString(summary.options.trainer)},
          {"options", summary.options.ToJson()},
          {"chosen_c", summary.chosen_c},
          {"cross_validation", cv},
          {"support_vectors", summary.support_vectors},
          {"trained_by", {{"woc_version", build.version}, {"woc_commit", build.git_commit}}}};
}

ModelBundle MakeTrainedModel(const TrainedClassifier& trained, const FeatureIdentity& feature,
                             const DataSource& data, SizeTable size_table) {
  ModelBundle bundle;
  bundle.classifier = trained.classifier;
  bundle.feature = feature;
  bundle.feature_engine = data.engine;
  bundle.feature_int8 = data.int8;
  bundle.size_table = std::move(size_table);
  bundle.training = TrainingRecord(trained.summary, data);
  return bundle;
}

void WriteModelBundle(const ModelBundle& bundle, const std::filesystem::path& folder,
                      const std::map<std::string, std::string>& extra_files) {
  const SerializedModelBundle serialized = SerializeModelBundle(bundle);
  std::error_code error;
  if (std::filesystem::exists(folder)) {
    if (!std::filesystem::is_directory(folder)) {
      throw IoError("exists and is not a folder; refusing to replace it with a model bundle",
                    {folder.string()});
    }
    if (!std::filesystem::is_empty(folder) &&
        !std::filesystem::exists(folder / ModelBundle::kManifestFileName)) {
      throw IoError(std::string("exists and is not a model bundle (no ") +
                        ModelBundle::kManifestFileName + "); refusing to replace it",
                    {folder.string()});
    }
  }
  const std::filesystem::path absolute = std::filesystem::absolute(folder).lexically_normal();
  const std::filesystem::path target =
      absolute.has_filename() ? absolute : absolute.parent_path();
  std::filesystem::create_directories(target.parent_path(), error);
  if (error) throw IoError("cannot create folder: " + error.message(), {target.parent_path().string()});
  const std::filesystem::path temporary = TemporaryPathFor(target);
  try {
    std::filesystem::create_directory(temporary, error);
    if (error) throw IoError("cannot create folder: " + error.message(), {temporary.string()});
    WriteFileAtomically(temporary / ModelBundle::kWeightsFileName, serialized.weights);
    for (const auto& [name, content] : extra_files) {
      WOC_CHECK(name.find('/') == std::string::npos && name != ModelBundle::kManifestFileName &&
                    name != ModelBundle::kWeightsFileName,
                "extra bundle file with a reserved or nested name");
      WriteFileAtomically(temporary / name, content);
    }
    // The manifest last: a folder with a manifest has all its files.
    WriteFileAtomically(temporary / ModelBundle::kManifestFileName, serialized.manifest);
    SyncFolder(temporary);
    MoveIntoPlace(temporary, target);
    SyncFolder(target.parent_path());
  } catch (...) {
    std::filesystem::remove_all(temporary, error);
    throw;
  }
}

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
TrainedCache RecipeOf(const TrainedCache& whole, const std::filesystem::path& cache,
                      const std::string& recipe) {
  TrainedCache result;
  result.info = whole.info;
  result.sha256 = whole.sha256;
  result.set = SelectRecipe(whole.set, recipe, cache.string());
  RequireUtf8Names(result.set, cache);
  return result;
}

TrainModelSummary WriteTrainedModel(const TrainedCache& cache, const std::filesystem::path& path,
                                    const std::filesystem::path& out,
                                    TrainModelSummary summary) {
  summary.cache = path;
  summary.cache_sha256 = cache.sha256;
  summary.model = out;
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
                                      const std::filesystem::path& out,
                                      const TrainingOptions& options, ProgressReporter* progress,
                                      const CancellationToken* cancel,
                                      const std::string& recipe) {
  options.Check();
  TrainedCache input = RecipeOf(ReadCache(cache), cache, recipe);
  input.trained = TrainLinearSvm(input.set, options, cache.string(), progress, cancel);
  return WriteTrainedModel(input, cache, out, {});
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
                                              const std::filesystem::path& out,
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
  TrainModelSummary summary;
  std::optional<TrainedCache> best;
  std::vector<std::string> first_ids;
  std::optional<TrainedCache> whole;  // The cache the current choice is in, read once.
  for (size_t i = 0; i < choices.size(); ++i) {
    const std::filesystem::path& cache = choices[i].first;
    if (i == 0 || cache != choices[i - 1].first) whole = ReadCache(cache);
    TrainedCache candidate = RecipeOf(*whole, cache, choices[i].second);
    const std::vector<std::string> ids = SplitIds(candidate.set, options.split);
    if (i == 0) first_ids = ids;
    if (ids != first_ids) {
      throw InputError(ExpectedFound("the same " + std::to_string(first_ids.size()) + " '" +
                                         options.split + "' images as " +
                                         choices[0].first.string(),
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
  return WriteTrainedModel(*best, choices[summary.chosen_candidate].first, out,
                           std::move(summary));
}

std::string TrainModelSummary::SelectionReport() const {
  if (candidates.empty()) return "";
  std::ostringstream out;
  out << "features chosen by cross-validated balanced accuracy on the training split:\n";
  for (size_t i = 0; i < candidates.size(); ++i) {
    const FeatureCandidate& candidate = candidates[i];
    out << (i == chosen_candidate ? "  * " : "    ") << candidate.identity.layer << " ("
        << candidate.identity.dimension << "-d, " << candidate.cache.string()
        << "): balanced " << std::fixed << std::setprecision(3)
        << candidate.cross_validation.balanced_accuracy << ", accuracy "
        << candidate.cross_validation.accuracy << " at C " << std::defaultfloat
        << candidate.cross_validation.c << "\n";
  }
  return out.str();
}

void ExportOptions::Check() const {
  if (!size_table.empty() && !std::filesystem::is_regular_file(size_table)) {
    throw UsageError(ExpectedFound("a size-table JSON file", "no file '" + size_table + "'"));
  }
}

BundleDescription DescribeModelBundle(const ModelBundle& bundle, const std::filesystem::path& folder) {
  BundleDescription description;
  description.folder = folder;
  description.classes = bundle.classifier.class_names();
  description.feature = bundle.feature;
  description.feature_engine = bundle.feature_engine;
  description.feature_int8 = bundle.feature_int8;
  description.scheme = std::string(ToString(bundle.classifier.scheme()));
  description.normalization = std::string(ToString(bundle.classifier.normalizer().method()));
  description.probability = bundle.classifier.has_probabilities();
  description.weights_sha256 = bundle.weights_sha256;
  description.created_by = bundle.created_by_version + " (" + bundle.created_by_commit + ")";
  for (const std::string& name : description.classes) {
    if (bundle.size_table.Find(name) == nullptr) description.classes_without_size.push_back(name);
  }
  description.size_table = bundle.size_table.ToJson();
  description.training = bundle.training;
  return description;
}

std::string BundleDescription::BriefReport() const {
  std::ostringstream out;
  out << folder.string() << ": verified (weights sha256 " << weights_sha256 << ")\n"
      << "  classes " << Join(classes) << "; " << scheme << ", " << normalization
      << " normalisation" << (probability ? ", Platt probabilities" : "") << "\n"
      << "  features " << ToString(feature) << ", engine " << DescribeFeatureEngine(feature_engine)
      << ", " << DescribePrecision(feature_int8) << "\n"
      << "  written by woc " << created_by << "\n";
  if (training.is_object() && training.contains("data") && training["data"].is_object()) {
    out << "  trained on " << training["data"].value("path", std::string("?")) << " (split '"
        << training["data"].value("split", std::string("?")) << "', "
        << training["data"].value("rows", 0) << " rows)\n";
  }
  if (!classes_without_size.empty()) {
    out << "  note: the size table has no range for " << Join(classes_without_size)
        << " (always a candidate)\n";
  }
  return out.str();
}

nlohmann::json BundleDescription::ToJson() const {
  return {{"folder", Utf8ForJson(folder.string())},
          {"classes", classes},
          {"feature",
           {{"model_name", feature.model_name},
            {"model_sha256", feature.model_sha256},
            {"layer", feature.layer},
            {"preprocessing", feature.preprocessing},
            {"dimension", feature.dimension},
            {"engine",
             feature_engine ? nlohmann::json(Utf8ForJson(*feature_engine)) : nlohmann::json()},
            {"int8_calibration",
             feature_int8 ? Int8CalibrationToJson(*feature_int8) : nlohmann::json()}}},
          {"scheme", scheme},
          {"normalization", normalization},
          {"probability", probability},
          {"weights_sha256", weights_sha256},
          {"created_by", created_by},
          {"classes_without_size", classes_without_size},
          {"size_table", size_table},
          {"training", training}};
}

BundleDescription ExportModelBundle(const std::filesystem::path& model,
                                    const std::filesystem::path& out, const ExportOptions& options) {
  options.Check();
  ModelBundle bundle = LoadModelBundle(model);
  if (!options.size_table.empty()) bundle.size_table = LoadSizeTable(options.size_table);
  WriteModelBundle(bundle, out);
  const ModelBundle copy = LoadModelBundle(out);
  WOC_CHECK(copy.weights_sha256 == bundle.weights_sha256, "the exported weights changed");
  return DescribeModelBundle(copy, out);
}

BundleDescription CheckModelBundle(const std::filesystem::path& bundle) {
  return DescribeModelBundle(LoadModelBundle(bundle), bundle);
}

}  // namespace woc
