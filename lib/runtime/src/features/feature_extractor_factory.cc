#include "woc/runtime/features/feature_extractor_factory.h"

#include <algorithm>

#include "woc/runtime/base/error.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/hog_feature_extractor.h"
#include "woc/runtime/features/model_description.h"

namespace woc {

void FeatureExtractorOptions::Check() const {
  if (model.empty()) {
    throw UsageError(ExpectedFound("a model name (a description in the model search path, or "
                                   "\"hog\")",
                                   "\"\""));
  }
  if (model == "hog" && int8) throw UsageError("int8 applies to CNN features, not to hog");
  if (model == "hog" && !layer.empty() && layer != "hog") {
    throw UsageError("model hog has one layer, \"hog\": " + ExpectedFound("\"\" or \"hog\"",
                                                                           "\"" + layer + "\""));
  }
  if (batch_size < 1 || batch_size > 4096) {
    throw UsageError(ExpectedFound("a batch size in [1, 4096]", std::to_string(batch_size)));
  }
  if (threads < 0) {
    throw UsageError(ExpectedFound("a thread count >= 0 (0 = all cores)", std::to_string(threads)));
  }
}

std::unique_ptr<FeatureExtractor> CreateFeatureExtractor(const FeatureExtractorOptions& options) {
  options.Check();
  if (options.model == "hog") return std::make_unique<HogFeatureExtractor>();
  return CreateDnnFeatureExtractor(options, {options.layer});
}

std::unique_ptr<DnnFeatureExtractor> CreateDnnFeatureExtractor(
    const FeatureExtractorOptions& options, const std::vector<std::string>& names) {
  options.Check();
  if (options.model == "hog") {
    throw UsageError("model hog has one feature; several layers or recipes need a CNN model");
  }
  if (names.empty()) throw UsageError(ExpectedFound("a layer or recipe name", "none"));
  const std::filesystem::path path = FindModelDescription(options.model, options.model_search_path);
  const ModelDescription description = LoadModelDescription(path);
  DnnExtractorOptions dnn_options;
  for (const std::string& name : names) {
    // An unknown name is a usage error before any hashing.
    const std::string resolved = description.Recipe(name).name;
    for (const std::string& earlier : dnn_options.layers) {
      if (description.Recipe(earlier).name == resolved) {
        throw UsageError("the feature '" + resolved + "' is asked for twice");
      }
    }
    dnn_options.layers.push_back(name.empty() ? resolved : name);
  }
  dnn_options.batch_size = options.batch_size;
  dnn_options.threads = options.threads;
  dnn_options.engine = options.engine;
  dnn_options.int8 = options.int8;
  dnn_options.keep_opencv_network = options.keep_opencv_network;
  return std::make_unique<DnnFeatureExtractor>(
      ResolveModel(description, options.model_search_path), dnn_options);
}

namespace {

// The recipe part of an identity's preprocessing text ("recipe=... flip_average=0"), or "".
std::string RecipeText(const std::string& preprocessing) {
  const size_t begin = preprocessing.find(" recipe=");
  if (begin == std::string::npos) return "";
  const size_t end = preprocessing.find(" int8=", begin);
  return preprocessing.substr(begin + 1, end == std::string::npos ? std::string::npos
                                                                  : end - begin - 1);
}

// The names in `description` whose features could be `identity`'s: the recipe it names, and
// the layers whose blob (in any variant) or name it is.
std::vector<std::string> Candidates(const ModelDescription& description,
                                    const FeatureIdentity& identity) {
  std::vector<std::string> names;
  for (const FeatureRecipe& recipe : description.recipes) {
    if (recipe.name == identity.layer) names.push_back(recipe.name);
  }
  // A bundle trained on an alternative (e.g. the ONNX copy) names that variant's blob.
  for (const LayerDescription& layer : description.layers) {
    const bool reads = layer.name == identity.layer || layer.blob == identity.layer ||
                       std::any_of(description.variants.begin(), description.variants.end(),
                                   [&](const ModelVariant& variant) {
                                     return variant.blobs.at(layer.name) == identity.layer;
                                   });
    if (reads) names.push_back(layer.name);
  }
  return names;
}

[[noreturn]] void ThrowNoCandidate(const ModelDescription& description,
                                   const FeatureIdentity& identity) {
  std::string names;
  for (const LayerDescription& layer : description.layers) {
    names += (names.empty() ? "" : ", ") + layer.name + " (" + layer.blob + ")";
  }
  std::string recipes;
  for (const FeatureRecipe& recipe : description.recipes) {
    recipes += (recipes.empty() ? "" : ", ") + recipe.name;
  }
  throw InputError(ExpectedFound("a layer named or reading '" + identity.layer +
                                     "', or a recipe of that name, in model " + identity.model_name,
                                 "layers " + names +
                                     (recipes.empty() ? "" : "; recipes " + recipes)));
}

}  // namespace

std::unique_ptr<FeatureExtractor> CreateFeatureExtractorFor(
    const FeatureIdentity& identity,
    const std::vector<std::filesystem::path>& model_search_path,
    int batch_size,
    int threads,
    std::optional<InferenceEngine> engine,
    std::optional<Int8Calibration> int8) {
  FeatureExtractorOptions options;
  options.engine = engine;
  options.int8 = std::move(int8);
  options.model = identity.model_name;
  options.model_search_path = model_search_path;
  options.batch_size = batch_size;
  options.threads = threads;
  std::string mismatches;
  const auto try_name = [&](const std::string& name) -> std::unique_ptr<FeatureExtractor> {
    options.layer = name;
    std::unique_ptr<FeatureExtractor> extractor = CreateFeatureExtractor(options);
    const std::string mismatch = DescribeIdentityMismatch(identity, extractor->identity());
    if (mismatch.empty()) return extractor;
    // A changed recipe is said first, both ways, before the field-by-field comparison.
    const std::string made_with = RecipeText(identity.preprocessing);
    const std::string described = RecipeText(extractor->identity().preprocessing);
    std::string recipe_change;
    if (!made_with.empty() && !described.empty() && made_with != described) {
      recipe_change = "the features were made with recipe '" + made_with +
                      "', the description's recipe is now '" + described + "'; ";
    }
    mismatches += (mismatches.empty() ? "" : "; ") +
                  std::string(described.empty() ? "layer " : "recipe ") +
                  (name.empty() ? "(default)" : name) + ": " + recipe_change + mismatch;
    return nullptr;
  };
  if (identity.model_name == "hog") {
    if (auto extractor = try_name("")) return extractor;
  } else {
    const ModelDescription description =
        LoadModelDescription(FindModelDescription(identity.model_name, model_search_path));
    const std::vector<std::string> candidates = Candidates(description, identity);
    if (candidates.empty()) ThrowNoCandidate(description, identity);
    for (const std::string& name : candidates) {
      if (auto extractor = try_name(name)) return extractor;
    }
  }
  throw InputError("no extractor of model " + identity.model_name + " gives the features " +
                   ToString(identity) + ": " + mismatches);
}

}  // namespace woc
