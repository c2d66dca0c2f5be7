#include "woc/toolkit/bundle_export.h"

#include <fcntl.h>
#include <stdio.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>

#include "woc/runtime/build_info.h"
#include "woc/runtime/error.h"
#include "woc/runtime/json_input.h"
#include "woc/runtime/sha256.h"
#include "woc/toolkit/atomic_file.h"
#include "woc/toolkit/feature_cache.h"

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
  return {{"cache", Utf8ForJson(cache.string())},
          {"cache_sha256", cache_sha256},
          {"model", Utf8ForJson(model.string())},
          {"training", training.ToJson()}};
}

TrainModelSummary TrainModelFromCache(const std::filesystem::path& cache,
                                      const std::filesystem::path& out,
                                      const TrainingOptions& options, ProgressReporter* progress,
                                      const CancellationToken* cancel) {
  options.Check();
  FeatureCacheInfo info;
  const FeatureSet set = LoadFeatureCache(cache, &info);
  RequireUtf8Names(set, cache);
  TrainModelSummary summary;
  summary.cache = cache;
  summary.cache_sha256 = Sha256OfFile(cache);
  summary.model = out;
  TrainedClassifier trained = TrainLinearSvm(set, options, cache.string(), progress, cancel);
  summary.training = trained.summary;
  // The engine is provenance read from the file: shown escaped rather than refused.
  std::optional<std::string> engine = info.engine;
  if (engine) engine = Utf8ForJson(*engine);
  const ModelBundle bundle =
      MakeTrainedModel(trained, set.identity, {cache.string(), summary.cache_sha256, engine, set.int8});
  WriteModelBundle(bundle, out, {{kTrainingSummaryFileName, summary.ToJson().dump(2) + "\n"}});
  return summary;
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
