// Writing trained models and vehicle bundles (model_bundle.h describes the format).
//
// A trained model (`woc train ... --out models/trained/NAME`) and a bundle (`woc export`) are
// the same format: manifest.json + weights.bin. The trained model also holds
// training_summary.json (the full TrainingSummary); its manifest's "training" record names the
// feature cache (path and SHA-256) and summarises the training; its feature.engine says which
// inference engine computed the cache's features (the cache's "engine" attribute). `woc export`
// loads and verifies a trained model, optionally replaces its size table, writes the bundle and
// verifies the copy.
//
// Training itself, which writes such a folder, is train_model.h.
#pragma once

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "woc/runtime/classification/model_bundle.h"
#include "woc/toolkit/support/output_folder.h"
#include "woc/toolkit/training/svm_training.h"

namespace woc {

constexpr const char* kTrainingSummaryFileName = "training_summary.json";

// The data a model was trained on.
struct DataSource {
  std::string path;    // The feature cache.
  std::string sha256;  // Its SHA-256.
  // The engine(s) that computed its features (FeatureCacheInfo::engine); nullopt = unknown.
  // The initialiser lets callers that know no engine leave it out of a {path, sha256} list.
  std::optional<std::string> engine = std::nullopt;
  // The int8 calibration of its features (FeatureSet::int8); nullopt for FP32 features.
  std::optional<Int8Calibration> int8 = std::nullopt;
};

// The manifest's "training" record: data (path, SHA-256, split, rows per class), the chosen C
// and CV accuracy per C, the options, and the woc build that trained.
nlohmann::json TrainingRecord(const TrainingSummary& summary, const DataSource& data);

// A bundle of a freshly trained classifier with the given features and size table; its
// feature_engine is data.engine.
ModelBundle MakeTrainedModel(const TrainedClassifier& trained, const FeatureIdentity& feature,
                             const DataSource& data, SizeTable size_table = SizeTable::PaperTable());

// What a model folder's OutputFolder (output_folder.h) needs: `command` ("train", "export") in
// its record; manifest.json and weights.bin expected; a bundle written before records existed
// (one that LoadModelBundle accepts) recognised as the command's own.
OutputFolderOptions ModelFolderOptions(const std::string& command, bool force = false);

// Writes a bundle into `folder`, with `extra_files` (name -> content) alongside. Where the folder
// holds nothing but its command's files it is replaced whole in one rename
// (OutputFolder::ReplaceWhole), so readers see the old bundle or the new one, never a mix; beside
// the user's files (which are kept) the files are replaced one by one, the manifest last, and a
// reader in between finds a manifest whose weights do not match, which LoadModelBundle refuses.
// The earlier bundle's files that are not written again are removed. Throws InputError when the
// bundle does not serialise, IoError when a file cannot be written.
void WriteModelBundle(const ModelBundle& bundle,
                      OutputFolder& folder,
                      const std::map<std::string, std::string>& extra_files = {});

// The same into the folder at `folder`, opened as `woc export` opens it (ModelFolderOptions):
// throws UsageError, before writing anything, when the folder holds files woc did not write
// there and `force` is false.
void WriteModelBundle(const ModelBundle& bundle,
                      const std::filesystem::path& folder,
                      const std::map<std::string, std::string>& extra_files = {},
                      bool force = false);

struct ExportOptions {
  std::string size_table;  // JSON size table (SizeTable::ToJson form) to use; "" keeps the model's.
  bool force = false;      // Write beside files woc did not write in the bundle folder (kept).

  // Throws UsageError when size_table names no readable file.
  void Check() const;
};

// What a verified bundle holds.
struct BundleDescription {
  std::filesystem::path folder;
  std::vector<std::string> classes;
  FeatureIdentity feature;
  std::optional<std::string> feature_engine;  // ModelBundle::feature_engine; nullopt = unknown.
  std::optional<Int8Calibration> feature_int8;  // ModelBundle::feature_int8; nullopt = FP32.
  std::string scheme;
  std::string normalization;
  bool probability = false;
  std::string weights_sha256;
  std::string created_by;                          // "version (commit)".
  std::vector<std::string> classes_without_size;   // Classes the size table has no range for.
  nlohmann::json size_table;
  nlohmann::json training;

  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

BundleDescription DescribeModelBundle(const ModelBundle& bundle, const std::filesystem::path& folder);

// Loads and verifies the model at `model`, writes it to `out` (WriteModelBundle) with the size
// table of options.size_table if given, and loads the copy back to verify it. Returns the copy's
// description. Throws UsageError before reading the model when `out` is the model folder, lies
// inside it or holds it, or is a folder woc may not write (output_folder.h); fails as
// LoadModelBundle, LoadSizeTable and WriteModelBundle do.
BundleDescription ExportModelBundle(const std::filesystem::path& model,
                                    const std::filesystem::path& out, const ExportOptions& options);

// Loads and verifies a bundle (LoadModelBundle) and describes it.
BundleDescription CheckModelBundle(const std::filesystem::path& bundle);

}  // namespace woc
