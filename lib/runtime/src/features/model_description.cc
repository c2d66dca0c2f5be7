#include "woc/runtime/features/model_description.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <dlfcn.h>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core/version.hpp>
#include <set>
#include <sstream>

#include "woc/internal/json_object_reader.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/names.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace {

using Json = nlohmann::json;
using internal::EnumNames;
using internal::ObjectReader;

constexpr EnumNames<ModelFramework, 4> kFrameworkNames{{{ModelFramework::kCaffe, "caffe"},
                                                        {ModelFramework::kOnnx, "onnx"},
                                                        {ModelFramework::kTensorflow, "tensorflow"},
                                                        {ModelFramework::kDarknet, "darknet"}}};
constexpr EnumNames<ModelFileRole, 3> kRoleNames{{{ModelFileRole::kConfig, "config"},
                                                  {ModelFileRole::kWeights, "weights"},
                                                  {ModelFileRole::kLabels, "labels"}}};
constexpr EnumNames<ResizePolicy, 2> kResizeNames{
    {{ResizePolicy::kStretch, "stretch"},
     {ResizePolicy::kShorterSideCenterCrop, "shorter_side_center_crop"}}};
constexpr EnumNames<ChannelOrder, 2> kChannelNames{{{ChannelOrder::kBgr, "bgr"},
                                                    {ChannelOrder::kRgb, "rgb"}}};
constexpr EnumNames<FeaturePooling::Kind, 6> kPoolingNames{
    {{FeaturePooling::kNone, "none"},
     {FeaturePooling::kMean, "mean"},
     {FeaturePooling::kMax, "max"},
     {FeaturePooling::kMeanMax, "mean+max"},
     {FeaturePooling::kMean, "spatial_mean"},
     {FeaturePooling::kMax, "spatial_max"}}};
constexpr const char* kPoolingForms =
    "a pooling (none | mean | max | mean+max | pyramid:L1,L2,... such as pyramid:1,2 | "
    "spatial_mean | spatial_max)";
constexpr std::string_view kPyramidPrefix = "pyramid:";
constexpr int kMaxPyramidLevel = 64;
constexpr EnumNames<InferenceEngine, 3> kEngineNames{{{InferenceEngine::kAuto, "auto"},
                                                      {InferenceEngine::kOpenCv, "opencv"},
                                                      {InferenceEngine::kOneDnn, "onednn"}}};

bool IsHex(std::string_view text, size_t length) {
  return text.size() == length && std::all_of(text.begin(), text.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
         });
}

std::string Lower(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

std::string Indexed(const std::string& key, size_t index) {
  return key + "[" + std::to_string(index) + "]";
}

ModelFile ParseFile(const Json& value, const std::string& key, const std::string& source) {
  ObjectReader reader(value, {source, 0, key},
                      {"role", "file", "sha256", "sha1", "size", "url", "note"});
  ModelFile file;
  file.role = reader.ParseEnum("role", kRoleNames, "a file role");
  file.file_name = reader.String("file", true);
  if (!IsSafeName(file.file_name)) {
    reader.Fail(reader.Child("file"),
                ExpectedFound("a bare file name (letters, digits, '.', '_', '-'; no folders)",
                              "\"" + file.file_name + "\""));
  }
  const std::string sha256 = reader.String("sha256", true);
  if (sha256 != "unknown") {
    if (!IsHex(sha256, 64)) {
      reader.Fail(reader.Child("sha256"),
                  ExpectedFound("64 hex digits or \"unknown\"", "\"" + sha256 + "\""));
    }
    file.sha256 = Lower(sha256);
  }
  file.sha1 = Lower(reader.String("sha1", false));
  if (!file.sha1.empty() && !IsHex(file.sha1, 40)) {
    reader.Fail(reader.Child("sha1"), ExpectedFound("40 hex digits", "\"" + file.sha1 + "\""));
  }
  if (reader.Has("size")) file.size_bytes = reader.Integer("size", 1, int64_t{1} << 50);
  file.url = reader.String("url", false);
  if (!file.url.empty() && file.url.find("://") == std::string::npos) {
    reader.Fail(reader.Child("url"),
                ExpectedFound("a URL such as https://host/path", "\"" + file.url + "\""));
  }
  return file;
}

std::vector<ModelFile> ParseFiles(const ObjectReader& parent, ModelFramework framework) {
  const Json& array = parent.Array("files");
  const std::string key = parent.Child("files");
  std::vector<ModelFile> files;
  for (size_t i = 0; i < array.size(); ++i) {
    files.push_back(ParseFile(array[i], Indexed(key, i), parent.source()));
  }
  std::set<std::string> names;
  int count[3] = {0, 0, 0};
  for (size_t i = 0; i < files.size(); ++i) {
    if (!names.insert(files[i].file_name).second) {
      parent.Fail(Indexed(key, i) + ".file", "file \"" + files[i].file_name + "\" listed twice");
    }
    if (++count[static_cast<int>(files[i].role)] > 1) {
      parent.Fail(Indexed(key, i) + ".role",
                  "more than one file with role \"" + std::string(ToString(files[i].role)) + "\"");
    }
  }
  const std::string framework_name(ToString(framework));
  if (count[static_cast<int>(ModelFileRole::kWeights)] == 0) {
    parent.Fail(key, "a " + framework_name + " network needs a file with role \"weights\"");
  }
  const int configs = count[static_cast<int>(ModelFileRole::kConfig)];
  if (configs == 0 && (framework == ModelFramework::kCaffe || framework == ModelFramework::kDarknet)) {
    parent.Fail(key, "a " + framework_name + " network needs a file with role \"config\" (" +
                         (framework == ModelFramework::kCaffe ? "the deploy prototxt" : "the cfg") +
                         ")");
  }
  if (configs > 0 && framework == ModelFramework::kOnnx) {
    parent.Fail(key, "an onnx network is one file with role \"weights\"; it takes no \"config\"");
  }
  return files;
}

void ParseInput(const ObjectReader& parent, int& width, int& height) {
  const ObjectReader input = parent.Object("input", {"width", "height"});
  width = static_cast<int>(input.Integer("width", 1, 8192));
  height = static_cast<int>(input.Integer("height", 1, 8192));
}

Preprocessing ParsePreprocessing(const ObjectReader& parent) {
  const ObjectReader reader =
      parent.Object("preprocessing", {"resize", "mean", "scale", "channel_order", "note"});
  Preprocessing preprocessing;
  preprocessing.resize = reader.ParseEnum("resize", kResizeNames, "a resize policy");
  preprocessing.channel_order = reader.ParseEnum("channel_order", kChannelNames, "a channel order");
  const Json& mean = reader.Required("mean");
  if (!mean.is_array() || mean.size() != 3) {
    reader.Fail("preprocessing.mean", ExpectedFound("an array of 3 numbers (one per channel)",
                                                    DescribeJson(mean)));
  }
  for (size_t c = 0; c < 3; ++c) {
    preprocessing.mean[c] = reader.NumberAt(mean[c], Indexed("preprocessing.mean", c));
  }
  preprocessing.scale = reader.Number("scale");
  if (preprocessing.scale <= 0) {
    reader.Fail("preprocessing.scale",
                ExpectedFound("a number > 0", DescribeJson(reader.Required("scale"))));
  }
  return preprocessing;
}

FeaturePooling ReadPooling(const ObjectReader& reader) {
  const std::string text = reader.String("pooling", true);
  try {
    return ParseFeaturePooling(text);
  } catch (const InputError& error) {
    reader.Fail(reader.Child("pooling"), error.reason());
  }
}

// What one crop may cost in a feature cache: a recipe of many unpooled blobs once wrote 13 MB per
// crop (40 parts), or ran out of memory (2600 parts). 2^20 floats (4 MiB per crop) is over 100
// times the largest shipped recipe and still fills a disk with a few thousand crops.
constexpr int64_t kMaxFeatureDimension = int64_t{1} << 20;
constexpr size_t kMaxRecipeParts = 64;  // The shipped recipes have at most 2.

// 3500000 as "3,500,000".
std::string WithThousands(int64_t value) {
  std::string digits = std::to_string(value);
  for (int i = static_cast<int>(digits.size()) - 3; i > 0; i -= 3) digits.insert(i, ",");
  return digits;
}

// Reads "dimension" and refuses one whose cost per crop no cache should carry.
int ReadFeatureDimension(const ObjectReader& reader) {
  const int64_t dimension = reader.Integer("dimension", 1, 1 << 28);
  if (dimension > kMaxFeatureDimension) {
    char cost[64];
    std::snprintf(cost, sizeof(cost), "%.1f MB", 4.0 * static_cast<double>(dimension) / 1e6);
    reader.Fail(
        reader.Child("dimension"),
        ExpectedFound("at most " + WithThousands(kMaxFeatureDimension) +
                          " floats (4.2 MB per crop in a feature cache)",
                      "dimension " + WithThousands(dimension) + " floats = " + cost + " per crop"));
  }
  return static_cast<int>(dimension);
}

LayerDescription ParseLayer(const Json& value, const std::string& key, const std::string& source) {
  ObjectReader reader(value, {source, 0, key}, {"name", "blob", "pooling", "dimension", "note"});
  LayerDescription layer;
  layer.name = reader.String("name", true);
  if (layer.name.empty()) reader.Fail(reader.Child("name"), ExpectedFound("a layer name", "\"\""));
  layer.blob = reader.String("blob", true);
  if (layer.blob.empty()) reader.Fail(reader.Child("blob"), ExpectedFound("a blob name", "\"\""));
  layer.pooling = ReadPooling(reader);
  layer.dimension = ReadFeatureDimension(reader);
  layer.note = reader.String("note", false);
  return layer;
}

// kFeatureNameRule: the file name rule with '+' allowed too.
bool IsFeatureName(std::string_view name) {
  std::string as_file_name(name);
  std::replace(as_file_name.begin(), as_file_name.end(), '+', '_');
  return IsSafeName(as_file_name);
}

std::string LayerNames(const std::vector<LayerDescription>& layers) {
  std::string names;
  for (const LayerDescription& layer : layers) names += (names.empty() ? "" : ", ") + layer.name;
  return names;
}

RecipePart ParseRecipePart(const Json& value, const std::string& key, const std::string& source,
                           const std::string& recipe, size_t index,
                           const std::vector<LayerDescription>& layers) {
  ObjectReader reader(value, {source, 0, key}, {"layer", "pooling", "l2", "note"});
  RecipePart part;
  part.layer = reader.String("layer", true);
  const bool known = std::any_of(layers.begin(), layers.end(), [&](const LayerDescription& layer) {
    return layer.name == part.layer;
  });
  if (!known) {
    reader.Fail(reader.Child("layer"),
                "recipe \"" + recipe + "\" part " + std::to_string(index) + " names layer \"" +
                    part.layer + "\", which is not in \"layers\" (layers: " + LayerNames(layers) +
                    ")");
  }
  part.pooling = ReadPooling(reader);
  if (reader.Has("l2")) part.l2 = reader.Boolean("l2");
  return part;
}

FeatureRecipe ParseRecipe(const ObjectReader& recipes, const std::string& name,
                          const std::vector<LayerDescription>& layers) {
  const std::string key = recipes.Child(name);
  if (!IsFeatureName(name)) {
    recipes.Fail(key, ExpectedFound(std::string("a recipe name of ") + kFeatureNameRule,
                                    "\"" + Utf8ForJson(name) + "\""));
  }
  for (const LayerDescription& layer : layers) {
    if (layer.name == name) {
      recipes.Fail(key, "recipe \"" + name + "\" has the name of a layer; a name users ask for "
                        "must say which one it means");
    }
  }
  const ObjectReader reader = recipes.Object(name, {"parts", "flip_average", "dimension", "note"});
  FeatureRecipe recipe;
  recipe.name = name;
  const Json& parts = reader.Array("parts");
  if (parts.empty()) reader.Fail(reader.Child("parts"), ExpectedFound("at least one part", "[]"));
  // Checked before the parts are read: each part is one more blob copied per crop.
  if (parts.size() > kMaxRecipeParts) {
    reader.Fail(reader.Child("parts"),
                ExpectedFound("at most " + std::to_string(kMaxRecipeParts) +
                                  " parts (each one more blob per crop in the cache)",
                              std::to_string(parts.size()) + " parts"));
  }
  for (size_t i = 0; i < parts.size(); ++i) {
    recipe.parts.push_back(ParseRecipePart(parts[i], Indexed(reader.Child("parts"), i),
                                           recipes.source(), name, i, layers));
  }
  if (reader.Has("flip_average")) recipe.flip_average = reader.Boolean("flip_average");
  recipe.dimension = ReadFeatureDimension(reader);
  recipe.note = reader.String("note", false);
  return recipe;
}

std::vector<FeatureRecipe> ParseRecipes(const ObjectReader& top,
                                        const std::vector<LayerDescription>& layers) {
  std::vector<FeatureRecipe> recipes;
  if (!top.Has("recipes")) return recipes;
  const ObjectReader reader = top.Object("recipes");
  for (const auto& item : reader.value().items()) {
    recipes.push_back(ParseRecipe(reader, item.key(), layers));
  }
  return recipes;
}

FeatureRecipe LayerAsRecipe(const LayerDescription& layer) {
  FeatureRecipe recipe;
  recipe.name = layer.name;
  recipe.parts.push_back({layer.name, layer.pooling, false});
  recipe.dimension = layer.dimension;
  recipe.note = layer.note;
  recipe.is_layer = true;
  return recipe;
}

ModelVariant ParseAlternative(const Json& value, const std::string& key,
                              const ModelDescription& description) {
  const std::string source = description.source.string();
  ObjectReader reader(value, {source, 0, key},
                      {"name", "framework", "files", "input", "blobs", "note", "summary"});
  ModelVariant variant;
  variant.json_key = key;
  variant.name = reader.String("name", true);
  if (!IsSafeName(variant.name) || variant.name == "primary") {
    reader.Fail(reader.Child("name"),
                ExpectedFound("a plain name other than \"primary\"", "\"" + variant.name + "\""));
  }
  variant.framework = reader.ParseEnum("framework", kFrameworkNames, "a framework");
  variant.files = ParseFiles(reader, variant.framework);
  variant.input_width = description.preprocessing.input_width;
  variant.input_height = description.preprocessing.input_height;
  if (reader.Has("input")) ParseInput(reader, variant.input_width, variant.input_height);
  for (const LayerDescription& layer : description.layers) variant.blobs[layer.name] = layer.blob;
  if (reader.Has("blobs")) {
    const Json& blobs = reader.Required("blobs");
    if (!blobs.is_object()) {
      reader.Fail(reader.Child("blobs"),
                  ExpectedFound("an object {layer: blob}", internal::JsonTypeName(blobs)));
    }
    for (const auto& item : blobs.items()) {
      const std::string item_key = reader.Child("blobs") + "." + item.key();
      if (variant.blobs.count(item.key()) == 0) {
        reader.Fail(item_key, ExpectedFound("the name of a layer in \"layers\"",
                                            "\"" + item.key() + "\""));
      }
      if (!item.value().is_string() || item.value().get<std::string>().empty()) {
        reader.Fail(item_key, ExpectedFound("a blob name", DescribeJson(item.value())));
      }
      variant.blobs[item.key()] = item.value().get<std::string>();
    }
  }
  return variant;
}

std::optional<std::filesystem::path> FindFile(const std::string& file_name,
                                              const std::vector<std::filesystem::path>& dirs) {
  for (const auto& dir : dirs) {
    std::error_code error;
    const std::filesystem::path candidate = dir / file_name;
    if (std::filesystem::is_regular_file(candidate, error)) return candidate;
  }
  return std::nullopt;
}

// A relative folder is shown with the working directory it was searched in: a batch job's
// working directory is often not the one its author expects.
std::string JoinPaths(const std::vector<std::filesystem::path>& dirs) {
  if (dirs.empty()) return "(no folders)";
  std::string text;
  for (const auto& dir : dirs) {
    text += (text.empty() ? "" : ", ") + dir.string();
    std::error_code error;
    const std::filesystem::path absolute = std::filesystem::absolute(dir, error);
    if (dir.is_relative() && !error) text += " (" + absolute.string() + ")";
  }
  return text;
}

// The folder of the file this function was loaded from (the woc_runtime library, or the
// executable when linked statically); empty when the loader cannot tell.
std::filesystem::path LibraryFolder() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<void*>(&LibraryFolder), &info) == 0 || info.dli_fname == nullptr) {
    return {};
  }
  std::error_code error;
  const std::filesystem::path file = std::filesystem::canonical(info.dli_fname, error);
  return error ? std::filesystem::path() : file.parent_path();
}

bool SameFolder(const std::filesystem::path& a, const std::filesystem::path& b) {
  std::error_code error;
  return std::filesystem::equivalent(a, b, error) && !error;
}

// Reads, sizes and hashes one file of the chosen variant.
ResolvedFile VerifyFile(const ModelFile& spec, const std::filesystem::path& path,
                        const std::string& spec_key, const ModelDescription& description,
                        std::vector<std::string>* warnings) {
  const std::string where = description.source.filename().string() + " " + spec_key;
  ResolvedFile resolved;
  resolved.spec = spec;
  resolved.path = path;
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  if (error) throw IoError("cannot read file size: " + error.message(), {path.string()});
  if (spec.size_bytes > 0 && static_cast<int64_t>(size) != spec.size_bytes) {
    throw InputError(ExpectedFound(std::to_string(spec.size_bytes) + " bytes (" + where + ".size)",
                                   std::to_string(size) + " bytes") +
                         ": the file is truncated or not the described one; replace it with the "
                         "file " +
                         description.source.filename().string() + " describes",
                     {path.string()});
  }
  resolved.content = ReadFile(path);
  resolved.sha256 = Sha256Hex(resolved.content);
  if (!spec.sha256.empty()) {
    if (resolved.sha256 != spec.sha256) {
      throw InputError(
          ExpectedFound("SHA-256 " + spec.sha256 + " (" + where + ".sha256)", resolved.sha256) +
              ": the file is corrupt, truncated or another version; replace it with "
              "the file " +
              description.source.filename().string() + " describes",
          {path.string()});
    }
    resolved.verified_by = "sha256";
    return resolved;
  }
  std::string warning = description.source.string() + ": " + spec_key +
                        ".sha256 is \"unknown\"; " + path.string() + " has SHA-256 " +
                        resolved.sha256;
  if (!spec.sha1.empty()) {
    const std::string sha1 = Sha1Hex(resolved.content);
    if (sha1 != spec.sha1) {
      throw InputError(ExpectedFound("SHA-1 " + spec.sha1 + " (" + where + ".sha1)", sha1) +
                           ": the file is corrupt, truncated or another version",
                       {path.string()});
    }
    resolved.verified_by = "sha1";
    warning += " (its SHA-1 matches the published one); write that SHA-256 into the description "
               "to pin the file";
  } else {
    resolved.verified_by = spec.size_bytes > 0 ? "size" : "none";
    warning += ", which nothing published verifies";
  }
  if (warnings != nullptr) warnings->push_back(warning);
  LogWarning(warning);
  return resolved;
}

uint32_t RotateLeft(uint32_t x, int n) { return (x << n) | (x >> (32 - n)); }

}  // namespace

std::string_view ToString(ModelFramework framework) { return kFrameworkNames.Name(framework); }
std::string_view ToString(ModelFileRole role) { return kRoleNames.Name(role); }
std::string_view ToString(ResizePolicy policy) { return kResizeNames.Name(policy); }
std::string_view ToString(ChannelOrder order) { return kChannelNames.Name(order); }
std::string_view ToString(InferenceEngine engine) { return kEngineNames.Name(engine); }

ModelFramework ParseModelFramework(std::string_view text) {
  return kFrameworkNames.Parse(text, "a framework");
}
ModelFileRole ParseModelFileRole(std::string_view text) {
  return kRoleNames.Parse(text, "a file role");
}
ResizePolicy ParseResizePolicy(std::string_view text) {
  return kResizeNames.Parse(text, "a resize policy");
}
ChannelOrder ParseChannelOrder(std::string_view text) {
  return kChannelNames.Parse(text, "a channel order");
}
bool operator==(const FeaturePooling& a, const FeaturePooling& b) {
  return a.kind == b.kind && a.pyramid_levels == b.pyramid_levels;
}

std::string ToString(const FeaturePooling& pooling) {
  if (pooling.kind != FeaturePooling::kPyramid) {
    return std::string(kPoolingNames.Name(pooling.kind));
  }
  std::string text(kPyramidPrefix);
  for (size_t i = 0; i < pooling.pyramid_levels.size(); ++i) {
    text += (i == 0 ? "" : ",") + std::to_string(pooling.pyramid_levels[i]);
  }
  return text;
}

std::string LayerPoolingText(const FeaturePooling& pooling) {
  if (pooling.kind == FeaturePooling::kMean) return "spatial_mean";
  if (pooling.kind == FeaturePooling::kMax) return "spatial_max";
  return ToString(pooling);
}

FeaturePooling ParseFeaturePooling(std::string_view text) {
  const std::string quoted = "\"" + std::string(text) + "\"";
  if (text.substr(0, kPyramidPrefix.size()) != kPyramidPrefix) {
    for (const auto& [kind, name] : kPoolingNames.entries) {
      if (name == text) return kind;
    }
    throw InputError(ExpectedFound(kPoolingForms, quoted));
  }
  const auto refuse = [&](const std::string& why) {
    throw InputError(ExpectedFound(std::string(kPoolingForms) + "; " + why, quoted));
  };
  FeaturePooling pooling(FeaturePooling::kPyramid);
  std::string_view rest = text.substr(kPyramidPrefix.size());
  while (true) {
    const size_t comma = rest.find(',');
    const std::string_view item = rest.substr(0, comma);
    const bool digits = !item.empty() && item.size() <= 2 &&
                        std::all_of(item.begin(), item.end(),
                                    [](char c) { return c >= '0' && c <= '9'; });
    const int level = digits ? std::stoi(std::string(item)) : 0;
    if (level < 1 || level > kMaxPyramidLevel) {
      refuse("a pyramid level is a grid size from 1 to " + std::to_string(kMaxPyramidLevel));
    }
    if (std::find(pooling.pyramid_levels.begin(), pooling.pyramid_levels.end(), level) !=
        pooling.pyramid_levels.end()) {
      refuse("pyramid level " + std::to_string(level) + " is given twice");
    }
    pooling.pyramid_levels.push_back(level);
    if (comma == std::string_view::npos) break;
    rest = rest.substr(comma + 1);
  }
  return pooling;
}
InferenceEngine ParseInferenceEngine(std::string_view text) {
  return kEngineNames.Parse(text, "an inference engine");
}

bool FrameworkSupported(ModelFramework framework) {
#if CV_VERSION_MAJOR >= 5
  return framework != ModelFramework::kCaffe;
#else
  (void)framework;
  return true;
#endif
}

const ModelFile* ModelVariant::File(ModelFileRole role) const {
  for (const ModelFile& file : files) {
    if (file.role == role) return &file;
  }
  return nullptr;
}

namespace {

[[noreturn]] void ThrowUnknownFeature(const ModelDescription& description, std::string_view wanted,
                                      const char* what) {
  std::string recipes;
  for (const FeatureRecipe& recipe : description.recipes) {
    recipes += (recipes.empty() ? "" : ", ") + recipe.name;
  }
  throw UsageError("model " + description.name + " (" + description.source.string() + ") has no " +
                   what + " \"" + std::string(wanted) + "\" (layers: " +
                   LayerNames(description.layers) +
                   (recipes.empty() ? std::string() : "; recipes: " + recipes) + ")");
}

}  // namespace

const LayerDescription& ModelDescription::Layer(std::string_view layer_name) const {
  const std::string_view wanted = layer_name.empty() ? std::string_view(default_layer) : layer_name;
  for (const LayerDescription& layer : layers) {
    if (layer.name == wanted) return layer;
  }
  ThrowUnknownFeature(*this, wanted, "layer");
}

FeatureRecipe ModelDescription::Recipe(std::string_view recipe_name) const {
  const std::string_view wanted =
      recipe_name.empty() ? std::string_view(default_layer) : recipe_name;
  for (const FeatureRecipe& recipe : recipes) {
    if (recipe.name == wanted) return recipe;
  }
  for (const LayerDescription& layer : layers) {
    if (layer.name == wanted) return LayerAsRecipe(layer);
  }
  ThrowUnknownFeature(*this, wanted, "layer or recipe");
}

std::vector<std::string> ModelDescription::FeatureNames() const {
  std::vector<std::string> names;
  for (const LayerDescription& layer : layers) names.push_back(layer.name);
  for (const FeatureRecipe& recipe : recipes) names.push_back(recipe.name);
  return names;
}

ModelDescription ParseModelDescription(std::string_view json_text, const std::string& source) {
  const Json json = ParseJson(json_text, {source});
  ObjectReader top(json, {source},
                   {"name", "summary", "note", "framework", "files", "input", "preprocessing",
                    "layers", "recipes", "default_layer", "engine", "alternatives"});
  ModelDescription description;
  description.source = source;
  description.name = top.String("name", true);
  if (!IsSafeName(description.name)) {
    top.Fail("name", ExpectedFound("a plain name (letters, digits, '.', '_', '-')",
                                   "\"" + description.name + "\""));
  }
  const std::filesystem::path source_path(source);
  if (source_path.extension() == ".json" && source_path.stem().string() != description.name) {
    top.Fail("name", ExpectedFound("\"" + source_path.stem().string() + "\" (the file's name)",
                                   "\"" + description.name + "\""));
  }
  description.summary = top.String("summary", false);

  ModelVariant primary;
  primary.name = "primary";
  primary.json_key = "files";
  primary.framework = top.ParseEnum("framework", kFrameworkNames, "a framework");
  primary.files = ParseFiles(top, primary.framework);
  description.preprocessing = ParsePreprocessing(top);
  ParseInput(top, description.preprocessing.input_width, description.preprocessing.input_height);
  primary.input_width = description.preprocessing.input_width;
  primary.input_height = description.preprocessing.input_height;

  const Json& layers = top.Array("layers");
  if (layers.empty()) top.Fail("layers", ExpectedFound("at least one layer", "[]"));
  for (size_t i = 0; i < layers.size(); ++i) {
    description.layers.push_back(ParseLayer(layers[i], Indexed("layers", i), source));
    for (size_t j = 0; j < i; ++j) {
      if (description.layers[j].name == description.layers[i].name) {
        top.Fail(Indexed("layers", i) + ".name",
                 "layer \"" + description.layers[i].name + "\" listed twice");
      }
    }
  }
  for (const LayerDescription& layer : description.layers) primary.blobs[layer.name] = layer.blob;

  description.recipes = ParseRecipes(top, description.layers);

  description.default_layer = top.String("default_layer", true);
  const bool default_is_recipe = std::any_of(
      description.recipes.begin(), description.recipes.end(),
      [&](const FeatureRecipe& recipe) { return recipe.name == description.default_layer; });
  if (primary.blobs.count(description.default_layer) == 0 && !default_is_recipe) {
    top.Fail("default_layer", ExpectedFound("the name of a layer in \"layers\" or of a recipe",
                                            "\"" + description.default_layer + "\""));
  }
  if (top.Has("engine")) {
    description.engine = top.ParseEnum("engine", kEngineNames, "an inference engine");
  }
  description.variants.push_back(std::move(primary));

  if (top.Has("alternatives")) {
    const Json& alternatives = top.Array("alternatives");
    for (size_t i = 0; i < alternatives.size(); ++i) {
      ModelVariant variant = ParseAlternative(alternatives[i], Indexed("alternatives", i), description);
      for (const ModelVariant& other : description.variants) {
        if (other.name == variant.name) {
          top.Fail(Indexed("alternatives", i) + ".name",
                   "alternative \"" + variant.name + "\" listed twice");
        }
      }
      description.variants.push_back(std::move(variant));
    }
  }
  return description;
}

ModelDescription LoadModelDescription(const std::filesystem::path& path) {
  return ParseModelDescription(ReadFile(path, kMaxSettingsFileBytes), path.string());
}

std::vector<std::filesystem::path> DefaultModelSearchPath(
    const std::vector<std::filesystem::path>& model_dirs) {
  std::vector<std::filesystem::path> path = model_dirs;
  if (const char* variable = std::getenv("WOC_MODEL_PATH")) {
    std::stringstream entries{std::string(variable)};
    for (std::string entry; std::getline(entries, entry, ':');) {
      if (!entry.empty()) path.emplace_back(entry);
    }
  }
  path.emplace_back("models");
  const std::filesystem::path shipped = ShippedModelFolder();
  if (!shipped.empty()) path.push_back(shipped);
  return path;
}

std::filesystem::path ShippedModelFolder() {
  const std::filesystem::path library = LibraryFolder();
  if (library.empty()) return {};
  if (SameFolder(library, WOC_BUILD_LIBRARY_DIR)) return WOC_SOURCE_MODELS_DIR;
  return (library / WOC_MODELS_FROM_LIBRARY_DIR).lexically_normal();
}

std::filesystem::path FindModelDescription(const std::string& name,
                                           const std::vector<std::filesystem::path>& search_dirs) {
  if (!IsSafeName(name)) {
    throw InputError(ExpectedFound("a model name such as \"caffenet\" (letters, digits, '.', '_', '-')",
                                   "\"" + name + "\""));
  }
  if (const auto path = FindFile(name + ".json", search_dirs)) return *path;
  std::set<std::string> known;
  for (const auto& dir : search_dirs) {
    std::error_code error;
    for (std::filesystem::directory_iterator it(dir, error), end; !error && it != end;
         it.increment(error)) {
      if (it->path().extension() == ".json") known.insert(it->path().stem().string());
    }
  }
  std::string known_list;
  for (const std::string& entry : known) known_list += (known_list.empty() ? "" : ", ") + entry;
  throw IoError("no model description " + name + ".json in the model search path (" +
                JoinPaths(search_dirs) + "); descriptions there: " +
                (known_list.empty() ? "none" : known_list) + ", or \"hog\"");
}

const ResolvedFile* ResolvedModel::File(ModelFileRole role) const {
  for (const ResolvedFile& file : files) {
    if (file.spec.role == role) return &file;
  }
  return nullptr;
}

ResolvedFile VerifyModelFile(const ModelFile& spec, const std::filesystem::path& path,
                             const ModelDescription& description, const std::string& spec_key,
                             std::vector<std::string>* warnings) {
  return VerifyFile(spec, path, spec_key, description, warnings);
}

std::string ModelSha256(const std::vector<ResolvedFile>& files) {
  std::string text;
  for (const ModelFileRole role : {ModelFileRole::kConfig, ModelFileRole::kWeights}) {
    for (const ResolvedFile& file : files) {
      if (file.spec.role == role) text += std::string(ToString(role)) + " " + file.sha256 + "\n";
    }
  }
  return Sha256Hex(text);
}

ResolvedModel ResolveModel(const ModelDescription& description,
                           const std::vector<std::filesystem::path>& search_dirs) {
  std::string problems;
  for (size_t v = 0; v < description.variants.size(); ++v) {
    const ModelVariant& variant = description.variants[v];
    const std::string label = variant.name == "primary" ? std::string("primary files")
                                                        : "alternative \"" + variant.name + "\"";
    if (!FrameworkSupported(variant.framework)) {
      problems += "; " + label + ": this OpenCV (" CV_VERSION ") cannot read " +
                  std::string(ToString(variant.framework)) + " networks";
      continue;
    }
    std::vector<std::string> missing;
    std::vector<std::optional<std::filesystem::path>> paths;
    for (const ModelFile& file : variant.files) {
      paths.push_back(FindFile(file.file_name, search_dirs));
      if (!paths.back() && file.role != ModelFileRole::kLabels) missing.push_back(file.file_name);
    }
    if (!missing.empty()) {
      std::string list;
      for (const std::string& name : missing) list += (list.empty() ? "" : ", ") + name;
      problems += "; " + label + ": " + list + " not found";
      continue;
    }
    ResolvedModel resolved;
    resolved.description = description;
    resolved.variant_index = v;
    for (size_t i = 0; i < variant.files.size(); ++i) {
      if (!paths[i]) continue;
      const std::string key = variant.json_key == "files"
                                  ? Indexed("files", i)
                                  : variant.json_key + "." + Indexed("files", i);
      resolved.files.push_back(
          VerifyFile(variant.files[i], *paths[i], key, description, &resolved.warnings));
    }
    resolved.model_sha256 = ModelSha256(resolved.files);
    return resolved;
  }
  throw IoError("no complete set of files for model " + description.name + problems +
                    " (searched: " + JoinPaths(search_dirs) +
                    "); the files must be in one of the folders of the model search path",
                {description.source.string()});
}

std::string Sha1Hex(std::string_view data) {
  uint32_t state[5] = {0x67452301, 0xEFCDAB89, 0x98BADCFE, 0x10325476, 0xC3D2E1F0};
  const auto process = [&state](const uint8_t* block) {
    uint32_t w[80];
    for (int i = 0; i < 16; ++i) {
      w[i] = (uint32_t{block[4 * i]} << 24) | (uint32_t{block[4 * i + 1]} << 16) |
             (uint32_t{block[4 * i + 2]} << 8) | uint32_t{block[4 * i + 3]};
    }
    for (int i = 16; i < 80; ++i) w[i] = RotateLeft(w[i - 3] ^ w[i - 8] ^ w[i - 14] ^ w[i - 16], 1);
    uint32_t a = state[0], b = state[1], c = state[2], d = state[3], e = state[4];
    for (int i = 0; i < 80; ++i) {
      uint32_t f, k;
      if (i < 20) {
        f = (b & c) | (~b & d);
        k = 0x5A827999;
      } else if (i < 40) {
        f = b ^ c ^ d;
        k = 0x6ED9EBA1;
      } else if (i < 60) {
        f = (b & c) | (b & d) | (c & d);
        k = 0x8F1BBCDC;
      } else {
        f = b ^ c ^ d;
        k = 0xCA62C1D6;
      }
      const uint32_t temp = RotateLeft(a, 5) + f + e + k + w[i];
      e = d;
      d = c;
      c = RotateLeft(b, 30);
      b = a;
      a = temp;
    }
    state[0] += a;
    state[1] += b;
    state[2] += c;
    state[3] += d;
    state[4] += e;
  };
  const size_t full_blocks = data.size() / 64;
  const auto* bytes = reinterpret_cast<const uint8_t*>(data.data());
  for (size_t i = 0; i < full_blocks; ++i) process(bytes + 64 * i);
  // The tail, the 0x80 marker and the big-endian bit length fill one or two more blocks.
  std::string tail(data.substr(full_blocks * 64));
  tail.push_back(static_cast<char>(0x80));
  while (tail.size() % 64 != 56) tail.push_back('\0');
  const uint64_t bit_length = static_cast<uint64_t>(data.size()) * 8;
  for (int i = 7; i >= 0; --i) tail.push_back(static_cast<char>(bit_length >> (8 * i)));
  for (size_t offset = 0; offset < tail.size(); offset += 64) {
    process(reinterpret_cast<const uint8_t*>(tail.data() + offset));
  }
  static const char kHex[] = "0123456789abcdef";
  std::string hex;
  for (const uint32_t word : state) {
    for (int shift = 28; shift >= 0; shift -= 4) hex.push_back(kHex[(word >> shift) & 0xF]);
  }
  return hex;
}

}  // namespace woc
