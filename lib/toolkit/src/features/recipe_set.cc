#include "woc/toolkit/features/recipe_set.h"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <string_view>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"

namespace woc {
namespace {

constexpr std::string_view kPrefix = "recipes:";

std::string JoinNames(const std::vector<std::string>& names) {
  std::string joined;
  for (const std::string& name : names) joined += (joined.empty() ? "" : ", ") + name;
  return joined;
}

// The part `index` of `parts` as a FeatureSet: the same rows, its columns, its identity.
FeatureSet PartOf(const FeatureSet& set, const std::vector<FeatureIdentity>& parts,
                  size_t index) {
  int first_column = 0;
  for (size_t i = 0; i < index; ++i) first_column += parts[i].dimension;
  FeatureSet part;
  part.identity = parts[index];
  part.class_names = set.class_names;
  part.rows = set.rows;
  part.int8 = set.int8;
  part.features =
      set.features.colRange(first_column, first_column + parts[index].dimension).clone();
  return part;
}

}  // namespace

bool IsRecipeSet(const FeatureIdentity& identity) {
  return identity.layer.compare(0, kPrefix.size(), kPrefix) == 0;
}

FeatureIdentity CombineRecipeIdentities(const std::vector<FeatureIdentity>& parts) {
  WOC_CHECK(parts.size() >= 2, "a recipe set needs at least two recipes");
  FeatureIdentity combined;
  combined.model_name = parts.front().model_name;
  combined.model_sha256 = parts.front().model_sha256;
  combined.layer = std::string(kPrefix);
  nlohmann::json list = nlohmann::json::array();
  for (size_t i = 0; i < parts.size(); ++i) {
    const FeatureIdentity& part = parts[i];
    WOC_CHECK(part.model_name == combined.model_name && part.model_sha256 == combined.model_sha256,
              "the recipes of a set come from one network");
    combined.layer += (i == 0 ? "" : ",") + part.layer;
    combined.dimension += part.dimension;
    list.push_back(
        {{"layer", part.layer}, {"preprocessing", part.preprocessing}, {"dimension", part.dimension}});
  }
  combined.preprocessing = list.dump();
  return combined;
}

std::vector<FeatureIdentity> RecipeSetParts(const FeatureIdentity& identity,
                                            const std::string& source) {
  if (!IsRecipeSet(identity)) return {identity};
  const ErrorContext where(source, 0, "feature identity (" + identity.layer + ")");
  const nlohmann::json list = ParseJson(identity.preprocessing, where);
  std::vector<FeatureIdentity> parts;
  int dimension = 0;
  if (list.is_array()) {
    for (const nlohmann::json& entry : list) {
      if (!entry.is_object() || !entry.contains("layer") || !entry["layer"].is_string() ||
          !entry.contains("preprocessing") || !entry["preprocessing"].is_string() ||
          !entry.contains("dimension") || !entry["dimension"].is_number_integer() ||
          entry["dimension"].get<int64_t>() < 1 || entry["dimension"].get<int64_t>() > (1 << 24)) {
        parts.clear();
        break;
      }
      FeatureIdentity part{identity.model_name, identity.model_sha256,
                           entry["layer"].get<std::string>(),
                           entry["preprocessing"].get<std::string>(),
                           entry["dimension"].get<int>()};
      dimension += part.dimension;
      parts.push_back(std::move(part));
    }
  }
  if (parts.size() < 2 || dimension != identity.dimension) {
    throw InputError(ExpectedFound("a list of two or more recipes {layer, preprocessing, "
                                   "dimension} whose dimensions add up to " +
                                       std::to_string(identity.dimension),
                                   DescribeJson(list)),
                     where);
  }
  return parts;
}

std::vector<std::string> RecipeNames(const FeatureSet& set, const std::string& source) {
  std::vector<std::string> names;
  for (const FeatureIdentity& part : RecipeSetParts(set.identity, source)) {
    names.push_back(part.layer);
  }
  return names;
}

FeatureSet SelectRecipe(const FeatureSet& set, const std::string& name,
                        const std::string& source) {
  const std::vector<FeatureIdentity> parts = RecipeSetParts(set.identity, source);
  if (!IsRecipeSet(set.identity) && (name.empty() || name == set.identity.layer)) return set;
  for (size_t i = 0; i < parts.size(); ++i) {
    if (parts[i].layer == name) return PartOf(set, parts, i);
  }
  const std::string held = JoinNames(RecipeNames(set, source));
  if (name.empty()) {
    throw UsageError(ExpectedFound("a recipe to train on (--recipe NAME, or --select-recipe)",
                                   "a cache of " + std::to_string(parts.size()) +
                                       " recipes: " + held),
                     {source});
  }
  throw UsageError(ExpectedFound("one of the cache's recipes (" + held + ")", "'" + name + "'"),
                   {source});
}

std::optional<FeatureSet> SelectRecipeByIdentity(const FeatureSet& set,
                                                 const FeatureIdentity& identity,
                                                 const std::string& source) {
  if (set.identity == identity) return set;
  if (!IsRecipeSet(set.identity)) return std::nullopt;
  const std::vector<FeatureIdentity> parts = RecipeSetParts(set.identity, source);
  for (size_t i = 0; i < parts.size(); ++i) {
    if (parts[i] == identity) return PartOf(set, parts, i);
  }
  return std::nullopt;
}

RecipeSetExtractor::RecipeSetExtractor(std::unique_ptr<DnnFeatureExtractor> extractor)
    : extractor_(std::move(extractor)),
      identity_(CombineRecipeIdentities(extractor_->layer_identities())) {
  // Each recipe is bounded where it is described; side by side they must fit one crop's budget
  // too, checked before a crop is computed.
  constexpr int64_t kMaxSetDimension = int64_t{1} << 20;
  int64_t dimension = 0;
  for (const FeatureIdentity& part : extractor_->layer_identities()) dimension += part.dimension;
  if (dimension > kMaxSetDimension) {
    char cost[96];
    std::snprintf(cost,
                  sizeof(cost),
                  "%lld floats = %.1f MB per crop",
                  static_cast<long long>(dimension),
                  4.0 * static_cast<double>(dimension) / 1e6);
    throw UsageError(ExpectedFound("recipes (--layer) of at most " +
                                       std::to_string(kMaxSetDimension) +
                                       " floats together (4.2 MB per crop in a feature cache)",
                                   cost));
  }
}

cv::Mat RecipeSetExtractor::Extract(const std::vector<cv::Mat>& crops) {
  if (crops.empty()) return cv::Mat(0, identity_.dimension, CV_32F);
  cv::Mat joined;
  cv::hconcat(extractor_->ExtractLayers(crops), joined);
  return joined;
}

std::unique_ptr<FeatureExtractor> CreateRecipeSetExtractor(const FeatureExtractorOptions& options,
                                                           const std::vector<std::string>& names) {
  if (names.size() == 1) {
    FeatureExtractorOptions single = options;
    single.layer = names.front();
    return CreateFeatureExtractor(single);
  }
  return std::make_unique<RecipeSetExtractor>(CreateDnnFeatureExtractor(options, names));
}

}  // namespace woc
