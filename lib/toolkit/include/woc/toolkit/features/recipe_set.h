// Several feature recipes of one network in one cache: one forward pass per crop computes them
// all (DnnFeatureExtractor::ExtractLayers), and their vectors are stored side by side, so that
// comparing recipes costs one extraction (`woc features --layer A --layer B ...`).
//
// Such a cache is an ordinary feature cache whose identity is a recipe set: its layer is
// "recipes:A,B,..." and its preprocessing text a JSON list of the parts' own identities
// ({"layer", "preprocessing", "dimension"}, in column order), so everything that keeps caches
// consistent (incremental runs, the journal, shards, merges) works unchanged. Training and
// evaluation take one recipe out of it (SelectRecipe): a model is always trained on one recipe
// and its bundle names that recipe alone.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_extractor.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/features/feature_set.h"

namespace woc {

// True when `identity` is a recipe set (its layer starts with "recipes:").
bool IsRecipeSet(const FeatureIdentity& identity);

// The identity of the recipes side by side. All parts must be of one model (the same name and
// model SHA-256; a broken invariant otherwise) and there must be at least two.
FeatureIdentity CombineRecipeIdentities(const std::vector<FeatureIdentity>& parts);

// The parts of a recipe set in column order; {identity} for any other identity. Throws
// InputError naming `source` when the set's text is not a list of parts whose dimensions add up
// to its dimension (an edited cache).
std::vector<FeatureIdentity> RecipeSetParts(const FeatureIdentity& identity,
                                            const std::string& source);

// The names of the recipes a set holds ({identity.layer} for a single recipe).
std::vector<std::string> RecipeNames(const FeatureSet& set, const std::string& source);

// The rows of `set` with the columns and identity of recipe `name` alone. A set of one recipe is
// returned as it is when `name` is "" or its layer. `name` "" on a recipe set, or a name the set
// does not hold, is a UsageError listing the recipes it holds.
FeatureSet SelectRecipe(const FeatureSet& set, const std::string& name, const std::string& source);

// The part of `set` whose identity equals `identity` (e.g. a model bundle's): the set itself when
// it is that recipe, else the matching part of a recipe set; nullopt when none matches.
std::optional<FeatureSet> SelectRecipeByIdentity(const FeatureSet& set,
                                                 const FeatureIdentity& identity,
                                                 const std::string& source);

// A FeatureExtractor over several recipes of one CNN: Extract returns their vectors side by
// side, from one forward pass, under the combined identity.
class RecipeSetExtractor : public FeatureExtractor {
 public:
  explicit RecipeSetExtractor(std::unique_ptr<DnnFeatureExtractor> extractor);

  const FeatureIdentity& identity() const override { return identity_; }
  std::string engine() const override { return extractor_->engine(); }
  std::string engine_note() const override { return extractor_->engine_note(); }
  const Int8Calibration* int8_calibration() const override {
    return extractor_->int8_calibration();
  }
  cv::Mat Extract(const std::vector<cv::Mat>& crops) override;

 private:
  std::unique_ptr<DnnFeatureExtractor> extractor_;
  FeatureIdentity identity_;
};

// CreateFeatureExtractor(options) for one name (options.layer is then ignored); a
// RecipeSetExtractor for two or more. Fails as CreateDnnFeatureExtractor does.
std::unique_ptr<FeatureExtractor> CreateRecipeSetExtractor(const FeatureExtractorOptions& options,
                                                           const std::vector<std::string>& names);

}  // namespace woc
