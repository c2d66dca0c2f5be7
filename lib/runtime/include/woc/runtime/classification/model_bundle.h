// The model bundle a truck loads: a folder holding
//
//   manifest.json  format version, classes, scheme, the feature identity (model name, model
//                  SHA-256, layer, preprocessing, dimension) and, optionally, the inference
//                  engine that computed the training features, the normalisation, the weights
//                  file's name, size and SHA-256, the size table, a record of the training
//                  (data, summary) and the woc version and commit that wrote it;
//   weights.bin    the collapsed linear model in little-endian binary (layout below).
//
// `woc train` writes its trained model in this same format (a bundle whose size table is the
// paper's by default); `woc export` verifies one and writes a copy, optionally with another size
// table. Loading verifies the weights' SHA-256 and every count and dimension against the
// manifest and refuses a bundle that disagrees, naming the file and the field.
//
// weights.bin layout, all little-endian:
//   offset  0  8 bytes  magic "WOCLINW\0"
//           8  uint32   layout version (1)
//          12  uint32   classes K
//          16  uint32   binary classifiers M (K(K-1)/2 one-vs-one, K one-vs-rest)
//          20  uint32   feature dimension D
//          24  uint32   scheme (0 one_vs_one, 1 one_vs_rest)
//          28  uint32   normalisation (0 none, 1 l2, 2 standardize)
//          32  uint32   flags (bit 0: Platt sigmoids present)
//          36  uint32   reserved, 0
//          40  float32  weights[M][D], row by row
//              float64  bias[M]
//              float32  mean[D], stddev[D]     (standardize only)
//              float64  platt_a[M], platt_b[M]  (with Platt sigmoids only)
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "woc/runtime/classification/linear_classifier.h"
#include "woc/runtime/features/feature_extractor.h"
#include "woc/runtime/features/int8_calibration.h"
#include "woc/runtime/perception/size_filter.h"

namespace woc {

// Threads: a loaded bundle is plain data without caches; once loaded it may be read by any number
// of threads at once (e.g. by several cameras' classifiers), as long as none modifies it.
struct ModelBundle {
  static constexpr int kFormatVersion = 1;                       // manifest.json's layout.
  static constexpr const char* kManifestFileName = "manifest.json";
  static constexpr const char* kWeightsFileName = "weights.bin";

  LinearClassifier classifier;                     // Classes, scheme, normalisation, weights.
  FeatureIdentity feature;                         // The features the classifier takes.
  // Provenance, not identity: the inference engine(s) that computed the training features, as
  // the feature cache recorded them ("onednn", "opencv", "onednn+opencv", "" for none, e.g.
  // HOG); nullopt = unknown. Stored as manifest field feature.engine, omitted when unknown, so
  // bundles written before woc recorded it load with nullopt.
  std::optional<std::string> feature_engine;
  // The int8 ranges the training features were computed with (int8_calibration.h), stored as
  // feature.int8_calibration; nullopt for FP32 features. Part of what the features are: the
  // identity's preprocessing names its digest, and loading refuses a bundle where the two
  // disagree.
  std::optional<Int8Calibration> feature_int8;
  SizeTable size_table = SizeTable::PaperTable();  // The size prior (Table 1 by default).
  nlohmann::json training = nlohmann::json::object();  // How it was trained: free-form record
                                                       // the toolkit writes (data, summary).
  // Filled when loading: the woc build that wrote the bundle and the weights' SHA-256 (the
  // bundle's identity in reports). Writing records the writer's own build instead.
  std::string created_by_version;
  std::string created_by_commit;
  std::string weights_sha256;
};

// The two files of a bundle, as bytes.
struct SerializedModelBundle {
  std::string manifest;  // manifest.json, pretty-printed.
  std::string weights;   // weights.bin.
};

// Encodes a bundle, recording GetBuildInfo() as the writer. Throws InputError when the feature
// identity's dimension differs from the classifier's or the classifier is empty.
SerializedModelBundle SerializeModelBundle(const ModelBundle& bundle);

// Decodes and verifies a bundle's two files; `folder` names them in error messages. Throws
// InputError naming the file and field for a wrong format version, a missing or mistyped field,
// a weights SHA-256 or size that differs from the manifest, a header, count or dimension that
// disagrees with the manifest, or a truncated weights file.
ModelBundle ParseModelBundle(std::string_view manifest, std::string_view weights,
                             const std::filesystem::path& folder);

// Reads and verifies a bundle folder (ParseModelBundle). Throws IoError naming the file when
// the folder or one of its files cannot be read.
ModelBundle LoadModelBundle(const std::filesystem::path& folder);

// Throws InputError, naming `table_source` (where `table` comes from) and the class, unless `table`
// can replace `bundle`'s size table: each of its classes must be a class of the bundle (a range
// for another class could never be chosen), and each class the bundle's own table gives a range
// must keep one (the pipeline's size filter offers only classes with a range, so a class left
// without one would reach the classifier only beside another class).
void CheckSizeTableForBundle(const SizeTable& table,
                             const ModelBundle& bundle,
                             const std::string& table_source);

// weights.bin's bytes for a classifier, and back. Decoding checks the magic, layout version and
// exact length, naming `source` in errors; the class names come from the manifest.
std::string EncodeLinearWeights(const LinearClassifier& classifier);
LinearClassifier DecodeLinearWeights(std::string_view bytes, std::vector<std::string> class_names,
                                     const std::string& source);

}  // namespace woc
