#include "woc/toolkit/training/bundle_export.h"

#include <optional>
#include <set>
#include <sstream>

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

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

namespace {

// A bundle folder written before folders had records: its manifest and weights load and verify.
std::optional<std::set<std::string>> RecogniseEarlierBundle(const std::filesystem::path& folder,
                                                            bool with_training_summary) {
  try {
    LoadModelBundle(folder);
  } catch (const Error&) {
    return std::nullopt;
  }
  std::set<std::string> files = {ModelBundle::kManifestFileName, ModelBundle::kWeightsFileName};
  if (with_training_summary) files.insert(kTrainingSummaryFileName);
  return files;
}

}  // namespace

OutputFolderOptions ModelFolderOptions(const std::string& command, bool force) {
  OutputFolderOptions options;
  options.command = command;
  options.force = force;
  // The files every bundle has: a user's file of that name is refused before any work.
  options.expected_files = {ModelBundle::kManifestFileName, ModelBundle::kWeightsFileName};
  const bool with_training_summary = command == "train";
  options.recognise_earlier = [with_training_summary](const std::filesystem::path& folder) {
    return RecogniseEarlierBundle(folder, with_training_summary);
  };
  return options;
}

void WriteModelBundle(const ModelBundle& bundle,
                      OutputFolder& folder,
                      const std::map<std::string, std::string>& extra_files) {
  const SerializedModelBundle serialized = SerializeModelBundle(bundle);
  std::vector<std::pair<std::string, std::string_view>> files;
  // The manifest last: a reader that finds it finds the files it names.
  files.emplace_back(ModelBundle::kWeightsFileName, serialized.weights);
  for (const auto& [name, content] : extra_files) {
    WOC_CHECK(name.find('/') == std::string::npos && name != ModelBundle::kManifestFileName &&
                  name != ModelBundle::kWeightsFileName,
              "extra bundle file with a reserved or nested name");
    files.emplace_back(name, content);
  }
  files.emplace_back(ModelBundle::kManifestFileName, serialized.manifest);
  if (folder.CanReplaceWhole()) {
    std::vector<std::string> names;
    for (const auto& file : files) names.push_back(file.first);
    folder.ReplaceWhole(names, [&](const std::filesystem::path& staging) {
      for (const auto& [name, content] : files) WriteFileAtomically(staging / name, content);
    });
    return;
  }
  // The user's files share the folder, so it cannot be swapped whole: file by file, the
  // manifest last. In between, a reader finds the old manifest with the new weights, which the
  // loader refuses (their SHA-256 differ), never a bundle that mixes the two.
  for (const auto& [name, content] : files) WriteFileAtomically(folder.Claim(name), content);
  folder.Finish();
}

void WriteModelBundle(const ModelBundle& bundle,
                      const std::filesystem::path& folder,
                      const std::map<std::string, std::string>& extra_files,
                      bool force) {
  // Serialised first, so a bundle that cannot be written leaves no folder behind.
  SerializeModelBundle(bundle);
  OutputFolder out(folder, ModelFolderOptions("export", force));
  WriteModelBundle(bundle, out, extra_files);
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
  OutputFolderOptions where = ModelFolderOptions("export", options.force);
  where.inputs = {{model}, {options.size_table}};
  OutputFolder folder(out, std::move(where));
  ModelBundle bundle = LoadModelBundle(model);
  if (!options.size_table.empty()) bundle.size_table = LoadSizeTable(options.size_table);
  WriteModelBundle(bundle, folder);
  // Read back by its absolute path: `out` may be relative to a folder that was swapped.
  const ModelBundle copy = LoadModelBundle(folder.path());
  WOC_CHECK(copy.weights_sha256 == bundle.weights_sha256, "the exported weights changed");
  return DescribeModelBundle(copy, out);
}

BundleDescription CheckModelBundle(const std::filesystem::path& bundle) {
  return DescribeModelBundle(LoadModelBundle(bundle), bundle);
}

}  // namespace woc
