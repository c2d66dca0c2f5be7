#include "woc/runtime/classification/model_bundle.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

#include "woc/internal/json_object_reader.h"
#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

constexpr char kMagic[8] = {'W', 'O', 'C', 'L', 'I', 'N', 'W', '\0'};
constexpr uint32_t kWeightsLayoutVersion = 1;
constexpr size_t kHeaderBytes = 40;
constexpr const char* kFormatName = "woc-model-bundle";

// Explicit little-endian encoding, so a bundle written on one machine reads on any other.
class ByteWriter {
 public:
  void U32(uint32_t value) {
    for (int i = 0; i < 4; ++i) bytes_.push_back(static_cast<char>((value >> (8 * i)) & 0xff));
  }
  void U64(uint64_t value) {
    for (int i = 0; i < 8; ++i) bytes_.push_back(static_cast<char>((value >> (8 * i)) & 0xff));
  }
  void F32(float value) { U32(std::bit_cast<uint32_t>(value)); }
  void F64(double value) { U64(std::bit_cast<uint64_t>(value)); }
  void Raw(const char* data, size_t size) { bytes_.append(data, size); }
  std::string Take() { return std::move(bytes_); }

 private:
  std::string bytes_;
};

class ByteReader {
 public:
  explicit ByteReader(std::string_view bytes) : bytes_(bytes) {}
  uint32_t U32() {
    uint32_t value = 0;
    for (int i = 0; i < 4; ++i) value |= static_cast<uint32_t>(Byte()) << (8 * i);
    return value;
  }
  uint64_t U64() {
    uint64_t value = 0;
    for (int i = 0; i < 8; ++i) value |= static_cast<uint64_t>(Byte()) << (8 * i);
    return value;
  }
  float F32() { return std::bit_cast<float>(U32()); }
  double F64() { return std::bit_cast<double>(U64()); }
  std::string_view Raw(size_t size) {
    WOC_CHECK(offset_ + size <= bytes_.size(), "read past the end of the weights");
    const std::string_view part = bytes_.substr(offset_, size);
    offset_ += size;
    return part;
  }

 private:
  uint8_t Byte() {
    WOC_CHECK(offset_ < bytes_.size(), "read past the end of the weights");
    return static_cast<uint8_t>(bytes_[offset_++]);
  }
  std::string_view bytes_;
  size_t offset_ = 0;
};

uint32_t SchemeCode(ClassifierScheme scheme) {
  return scheme == ClassifierScheme::kOneVsOne ? 0 : 1;
}

uint32_t NormalizationCode(FeatureNormalization normalization) {
  switch (normalization) {
    case FeatureNormalization::kNone:
      return 0;
    case FeatureNormalization::kL2:
      return 1;
    case FeatureNormalization::kStandardize:
      return 2;
  }
  return 0;
}

void CheckEqual(const internal::ObjectReader& reader,
                const std::string& field,
                const std::string& manifest,
                const std::string& weights,
                const std::string& weights_file) {
  if (manifest != weights) {
    throw InputError(ExpectedFound(manifest + " (as the manifest says)",
                                   weights + " in " + weights_file),
                     reader.Where(field));
  }
}

// The weights file is named by the manifest: a plain name inside the bundle folder, never a
// path that leads out of it.
bool IsFileNameInsideBundle(const std::string& name) {
  return !name.empty() && name.find('/') == std::string::npos && name != "." && name != "..";
}

}  // namespace

std::string EncodeLinearWeights(const LinearClassifier& classifier) {
  WOC_CHECK(classifier.num_classes() >= 2, "encoding an empty classifier");
  const int m = classifier.num_binary();
  const int d = classifier.dimension();
  ByteWriter out;
  out.Raw(kMagic, sizeof(kMagic));
  out.U32(kWeightsLayoutVersion);
  out.U32(static_cast<uint32_t>(classifier.num_classes()));
  out.U32(static_cast<uint32_t>(m));
  out.U32(static_cast<uint32_t>(d));
  out.U32(SchemeCode(classifier.scheme()));
  out.U32(NormalizationCode(classifier.normalizer().method()));
  out.U32(classifier.has_probabilities() ? 1u : 0u);
  out.U32(0);
  for (int r = 0; r < m; ++r) {
    for (int c = 0; c < d; ++c) out.F32(classifier.weights()(r, c));
  }
  for (int r = 0; r < m; ++r) out.F64(classifier.bias()(r));
  if (classifier.normalizer().method() == FeatureNormalization::kStandardize) {
    for (const float v : classifier.normalizer().mean()) out.F32(v);
    for (const float v : classifier.normalizer().stddev()) out.F32(v);
  }
  if (classifier.has_probabilities()) {
    for (const PlattSigmoid& s : classifier.platt()) out.F64(s.a);
    for (const PlattSigmoid& s : classifier.platt()) out.F64(s.b);
  }
  return out.Take();
}

LinearClassifier DecodeLinearWeights(std::string_view bytes, std::vector<std::string> class_names,
                                     const std::string& source) {
  if (bytes.size() < kHeaderBytes || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0) {
    throw InputError(ExpectedFound("a woc linear weights file (magic WOCLINW)",
                                   bytes.size() < kHeaderBytes
                                       ? std::to_string(bytes.size()) + " bytes"
                                       : "other content"),
                     {source});
  }
  ByteReader in(bytes);
  in.Raw(sizeof(kMagic));
  const uint32_t version = in.U32();
  if (version != kWeightsLayoutVersion) {
    throw InputError(ExpectedFound("layout version " + std::to_string(kWeightsLayoutVersion),
                                   std::to_string(version)),
                     {source, 0, "header"});
  }
  const uint32_t k = in.U32();
  const uint32_t m = in.U32();
  const uint32_t d = in.U32();
  const uint32_t scheme_code = in.U32();
  const uint32_t normalization_code = in.U32();
  const uint32_t flags = in.U32();
  in.U32();  // Reserved.
  if (k != class_names.size()) {
    throw InputError(ExpectedFound(std::to_string(class_names.size()) + " classes (as manifest.json lists)",
                                   std::to_string(k)),
                     {source, 0, "header.classes"});
  }
  if (scheme_code > 1) {
    throw InputError(ExpectedFound("scheme 0 or 1", std::to_string(scheme_code)),
                     {source, 0, "header.scheme"});
  }
  if (normalization_code > 2) {
    throw InputError(ExpectedFound("normalisation 0, 1 or 2", std::to_string(normalization_code)),
                     {source, 0, "header.normalization"});
  }
  if (flags > 1) {
    throw InputError(ExpectedFound("flags 0 or 1", std::to_string(flags)), {source, 0, "header.flags"});
  }
  const ClassifierScheme scheme =
      scheme_code == 0 ? ClassifierScheme::kOneVsOne : ClassifierScheme::kOneVsRest;
  const FeatureNormalization normalization = normalization_code == 0   ? FeatureNormalization::kNone
                                             : normalization_code == 1 ? FeatureNormalization::kL2
                                                 : FeatureNormalization::kStandardize;
  // Counted, not listed: a forged class count must not cost k^2 memory before the size check.
  const size_t expected_m = scheme == ClassifierScheme::kOneVsOne
                                ? static_cast<size_t>(k) * (static_cast<size_t>(k) - 1) / 2
                                : static_cast<size_t>(k);
  if (m != expected_m) {
    throw InputError(ExpectedFound(std::to_string(expected_m) + " binary classifiers for " +
                                       std::to_string(k) + " classes",
                                   std::to_string(m)),
                     {source, 0, "header.binary_classifiers"});
  }
  const bool platt = (flags & 1u) != 0;
  const uint64_t expected_bytes =
      kHeaderBytes + uint64_t{m} * d * 4 + uint64_t{m} * 8 +
      (normalization == FeatureNormalization::kStandardize ? uint64_t{d} * 8 : 0) +
      (platt ? uint64_t{m} * 16 : 0);
  if (d == 0 || bytes.size() != expected_bytes) {
    throw InputError(ExpectedFound(std::to_string(expected_bytes) + " bytes for " +
                                       std::to_string(m) + " x " + std::to_string(d) + " weights",
                                   std::to_string(bytes.size()) + " bytes"),
                     {source});
  }
  LinearClassifier::WeightMatrix weights(m, d);
  for (uint32_t r = 0; r < m; ++r) {
    for (uint32_t c = 0; c < d; ++c) weights(r, c) = in.F32();
  }
  Eigen::VectorXd bias(m);
  for (uint32_t r = 0; r < m; ++r) bias(r) = in.F64();
  FeatureNormalizer normalizer;
  if (normalization == FeatureNormalization::kL2) normalizer = FeatureNormalizer::L2();
  try {
    if (normalization == FeatureNormalization::kStandardize) {
      std::vector<float> mean(d), stddev(d);
      for (float& v : mean) v = in.F32();
      for (float& v : stddev) v = in.F32();
      normalizer = FeatureNormalizer::Standardize(std::move(mean), std::move(stddev));
    }
    std::vector<PlattSigmoid> sigmoids;
    if (platt) {
      sigmoids.resize(m);
      for (PlattSigmoid& s : sigmoids) s.a = in.F64();
      for (PlattSigmoid& s : sigmoids) s.b = in.F64();
    }
    return LinearClassifier(std::move(class_names), scheme, std::move(normalizer),
                            std::move(weights), std::move(bias), std::move(sigmoids));
  } catch (const InputError& error) {
    throw InputError(error.reason(), {source, 0, error.context().record});
  }
}

SerializedModelBundle SerializeModelBundle(const ModelBundle& bundle) {
  const LinearClassifier& classifier = bundle.classifier;
  if (classifier.num_classes() < 2) throw InputError("the bundle has no trained classifier");
  if (bundle.feature.dimension != classifier.dimension()) {
    throw InputError(ExpectedFound("a feature dimension equal to the weights' (" +
                                       std::to_string(classifier.dimension()) + ")",
                                   std::to_string(bundle.feature.dimension)),
                     {"", 0, "feature.dimension"});
  }
  SerializedModelBundle serialized;
  serialized.weights = EncodeLinearWeights(classifier);
  const BuildInfo& build = GetBuildInfo();

  nlohmann::ordered_json manifest;
  manifest["format"] = kFormatName;
  manifest["format_version"] = ModelBundle::kFormatVersion;
  manifest["classes"] = classifier.class_names();
  manifest["scheme"] = std::string(ToString(classifier.scheme()));
  nlohmann::ordered_json binaries = nlohmann::ordered_json::array();
  for (const BinaryProblem& problem : classifier.binary_problems()) {
    binaries.push_back({classifier.class_names()[problem.positive],
                        problem.negative < 0 ? std::string("rest")
                                             : classifier.class_names()[problem.negative]});
  }
  manifest["binary_classifiers"] = binaries;
  manifest["feature"] = {{"model_name", bundle.feature.model_name},
                         {"model_sha256", bundle.feature.model_sha256},
                         {"layer", bundle.feature.layer},
                         {"preprocessing", bundle.feature.preprocessing},
                         {"dimension", bundle.feature.dimension}};
  if (bundle.feature_engine) manifest["feature"]["engine"] = *bundle.feature_engine;
  if (bundle.feature_int8) {
    manifest["feature"]["int8_calibration"] =
        nlohmann::ordered_json::parse(Int8CalibrationToJson(*bundle.feature_int8).dump());
  }
  manifest["normalization"] = std::string(ToString(classifier.normalizer().method()));
  manifest["probability"] = classifier.has_probabilities();
  manifest["weights"] = {{"file", ModelBundle::kWeightsFileName},
                         {"sha256", Sha256Hex(serialized.weights)},
                         {"bytes", serialized.weights.size()}};
  manifest["size_table"] = nlohmann::ordered_json::parse(bundle.size_table.ToJson().dump());
  manifest["training"] = nlohmann::ordered_json::parse(bundle.training.dump());
  manifest["created_by"] = {{"woc_version", build.version}, {"woc_commit", build.git_commit}};
  serialized.manifest = manifest.dump(2) + "\n";
  return serialized;
}

namespace {

void CheckFormat(const internal::ObjectReader& reader) {
  if (const std::string format = reader.String("format", true); format != kFormatName) {
    reader.Fail("format", ExpectedFound(std::string("'") + kFormatName + "'", "'" + format + "'"));
  }
  if (const int64_t version = reader.Integer("format_version");
      version != ModelBundle::kFormatVersion) {
    reader.Fail("format_version", ExpectedFound(std::to_string(ModelBundle::kFormatVersion) +
                                                    " (this woc reads only that version)",
                                                std::to_string(version)));
  }
}

std::vector<std::string> ReadClassNames(const internal::ObjectReader& reader) {
  std::vector<std::string> class_names;
  for (const nlohmann::json& name : reader.Array("classes")) {
    if (!name.is_string()) reader.Fail("classes", ExpectedFound("class names", DescribeJson(name)));
    class_names.push_back(name.get<std::string>());
  }
  return class_names;
}

// Checks that `weights` are the file the manifest names (name, SHA-256, size) before anything
// in them is believed; returns the weights file's path for messages and their SHA-256.
std::pair<std::string, std::string> VerifyWeights(const internal::ObjectReader& reader,
                                                  std::string_view weights,
                                                  const std::filesystem::path& folder,
                                                  const std::string& manifest_file) {
  const internal::ObjectReader weights_entry = reader.Object("weights");
  const std::string weights_name = weights_entry.String("file", true);
  if (!IsFileNameInsideBundle(weights_name)) {
    reader.Fail("weights.file",
                ExpectedFound("a file name inside the bundle", "'" + weights_name + "'"));
  }
  const std::string weights_file = (folder / weights_name).string();
  const std::string expected_sha = weights_entry.String("sha256", true);
  if (!IsSha256Hex(expected_sha)) {
    reader.Fail("weights.sha256", ExpectedFound("64 hex digits", "'" + expected_sha + "'"));
  }
  const std::string actual_sha = Sha256Hex(weights);
  if (actual_sha != expected_sha) {
    throw InputError("SHA-256 of the weights is " + actual_sha + " but " + manifest_file +
                         " (weights.sha256) says " + expected_sha +
                         ": the file was altered or belongs to another bundle",
                     {weights_file});
  }
  const int64_t weights_bytes = weights_entry.Integer("bytes");
  CheckEqual(reader, "weights.bytes", std::to_string(weights_bytes), std::to_string(weights.size()),
             weights_file);
  return {weights_file, actual_sha};
}

// The manifest's description of the classifier must match the weights it came with.
void CheckClassifierMatches(const internal::ObjectReader& reader,
                            const LinearClassifier& classifier,
                            const std::string& weights_file) {
  CheckEqual(reader, "scheme", reader.String("scheme", true),
             std::string(ToString(classifier.scheme())), weights_file);
  CheckEqual(reader, "normalization", reader.String("normalization", true),
             std::string(ToString(classifier.normalizer().method())), weights_file);
  CheckEqual(reader, "probability", reader.Boolean("probability") ? "true" : "false",
             classifier.has_probabilities() ? "true" : "false", weights_file);
}

// The features the bundle was trained on ("feature"), with their int8 ranges where there are.
void ReadFeature(const internal::ObjectReader& reader,
                 const std::string& weights_file,
                 ModelBundle& bundle) {
  const internal::ObjectReader feature = reader.Object("feature");
  bundle.feature.model_name = feature.String("model_name", true);
  bundle.feature.model_sha256 = feature.String("model_sha256", true);
  bundle.feature.layer = feature.String("layer", true);
  bundle.feature.preprocessing = feature.String("preprocessing", true);
  const int64_t dimension = feature.Integer("dimension");
  CheckEqual(reader,
             "feature.dimension",
             std::to_string(dimension),
             std::to_string(bundle.classifier.dimension()),
             weights_file);
  bundle.feature.dimension = static_cast<int>(dimension);
  if (!bundle.feature.model_sha256.empty() && !IsSha256Hex(bundle.feature.model_sha256)) {
    reader.Fail("feature.model_sha256",
                ExpectedFound("64 hex digits or \"\"", "'" + bundle.feature.model_sha256 + "'"));
  }
  // Provenance only: any name a newer woc may write is accepted.
  if (feature.Has("engine")) bundle.feature_engine = feature.String("engine", true);
  const ErrorContext int8_where = reader.Where("feature.int8_calibration");
  if (feature.Has("int8_calibration")) {
    bundle.feature_int8 = Int8CalibrationFromJson(feature.Required("int8_calibration"), int8_where);
  }
  CheckInt8Identity(bundle.feature.preprocessing, bundle.feature_int8, int8_where);
}

// "binary_classifiers", where present, must list the weights' pairs of classes in their order.
void CheckBinaryClassifiers(const internal::ObjectReader& reader,
                            const LinearClassifier& classifier,
                            const std::vector<std::string>& class_names) {
  if (!reader.Has("binary_classifiers")) return;
  const nlohmann::json& listed = reader.Required("binary_classifiers");
  const auto problems = classifier.binary_problems();
  if (!listed.is_array() || listed.size() != problems.size()) {
    reader.Fail("binary_classifiers",
                ExpectedFound(std::to_string(problems.size()) + " pairs (the weights')",
                              DescribeJson(listed)));
  }
  for (size_t i = 0; i < problems.size(); ++i) {
    const nlohmann::json expected = {
        class_names[problems[i].positive],
        problems[i].negative < 0 ? std::string("rest") : class_names[problems[i].negative]};
    if (listed[i] != expected) {
      reader.Fail("binary_classifiers[" + std::to_string(i) + "]",
                  ExpectedFound(DescribeJson(expected), DescribeJson(listed[i])));
    }
  }
}

}  // namespace

ModelBundle ParseModelBundle(std::string_view manifest_text,
                             std::string_view weights,
                             const std::filesystem::path& folder) {
  const std::string manifest_file = (folder / ModelBundle::kManifestFileName).string();
  const nlohmann::json root = ParseJson(manifest_text, {manifest_file});
  // Open to keys this woc does not know: a newer woc may add provenance to a bundle.
  const internal::ObjectReader reader(root, {manifest_file});
  CheckFormat(reader);
  const std::vector<std::string> class_names = ReadClassNames(reader);
  const auto [weights_file, weights_sha256] = VerifyWeights(reader, weights, folder, manifest_file);

  ModelBundle bundle;
  bundle.weights_sha256 = weights_sha256;
  bundle.classifier = DecodeLinearWeights(weights, class_names, weights_file);
  CheckClassifierMatches(reader, bundle.classifier, weights_file);
  ReadFeature(reader, weights_file, bundle);
  CheckBinaryClassifiers(reader, bundle.classifier, class_names);
  bundle.size_table = SizeTable::FromJson(reader.Required("size_table"), manifest_file);
  if (reader.Has("training")) bundle.training = reader.Required("training");
  if (reader.Has("created_by")) {
    const internal::ObjectReader created_by = reader.Object("created_by");
    bundle.created_by_version = created_by.String("woc_version", true);
    bundle.created_by_commit = created_by.String("woc_commit", true);
  }
  return bundle;
}

void CheckSizeTableForBundle(const SizeTable& table,
                             const ModelBundle& bundle,
                             const std::string& table_source) {
  const std::vector<std::string>& classes = bundle.classifier.class_names();
  std::string class_list;
  for (const std::string& name : classes) class_list += (class_list.empty() ? "" : ", ") + name;
  for (const SizeRange& range : table.ranges()) {
    if (std::find(classes.begin(), classes.end(), range.class_name) == classes.end()) {
      throw InputError(
          ExpectedFound("size ranges for the model bundle's classes (" + class_list + ") only",
                        "a range for \"" + range.class_name + "\""),
          {table_source});
    }
  }
  for (const SizeRange& range : bundle.size_table.ranges()) {
    if (table.Find(range.class_name) == nullptr) {
      throw InputError(ExpectedFound("a size range for \"" + range.class_name +
                                         "\", which the model bundle's own size table has",
                                     "none"),
                       {table_source});
    }
  }
}

ModelBundle LoadModelBundle(const std::filesystem::path& folder) {
  if (!std::filesystem::is_directory(folder)) {
    throw IoError(ExpectedFound("a model bundle folder", "no folder"), {folder.string()});
  }
  const std::string manifest = ReadFile(folder / ModelBundle::kManifestFileName, kMaxJsonFileBytes);
  // The weights file's name comes from the manifest; parse just enough to find it.
  std::string weights_name = ModelBundle::kWeightsFileName;
  try {
    const nlohmann::json root = ParseJson(manifest, {});
    if (root.is_object() && root.contains("weights") && root["weights"].is_object() &&
        root["weights"].contains("file") && root["weights"]["file"].is_string()) {
      weights_name = root["weights"]["file"].get<std::string>();
    }
  } catch (const std::exception&) {
    // ParseModelBundle reports the parse error with its location.
  }
  // A name that leaves the folder is not read; ParseModelBundle refuses it.
  std::string weights;
  if (IsFileNameInsideBundle(weights_name)) weights = ReadFile(folder / weights_name);
  return ParseModelBundle(manifest, weights, folder);
}

}  // namespace woc
