#include "woc/toolkit/features/model_check.h"

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <sstream>
#include <utility>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/features/dnn_feature_extractor.h"
#include "woc/runtime/features/feature_pooling.h"

namespace woc {
namespace {

// "1x512x14x14", as the runtime's error messages write a blob shape.
std::string ShapeText(const std::vector<int>& shape) {
  std::string text;
  for (const int dim : shape) text += (text.empty() ? "" : "x") + std::to_string(dim);
  return text.empty() ? "(empty)" : text;
}

// The shape of the blob `layer` reads in `extractor`'s forward pass.
std::vector<int> BlobShape(const DnnFeatureExtractor& extractor, const std::string& layer) {
  const std::string& blob = extractor.model().variant().blobs.at(layer);
  const std::vector<std::string>& names = extractor.blob_names();
  const auto found = std::find(names.begin(), names.end(), blob);
  const size_t index = static_cast<size_t>(found - names.begin());
  WOC_CHECK(index < names.size(), "every described layer was read");
  return extractor.blob_shapes()[index];
}

ModelCheckSummary::Recipe DescribeRecipe(const DnnFeatureExtractor& extractor,
                                         const FeatureRecipe& recipe) {
  ModelCheckSummary::Recipe described;
  described.name = recipe.name;
  described.flip_average = recipe.flip_average;
  described.dimension = recipe.dimension;
  for (const RecipePart& part : recipe.parts) {
    const std::vector<int> shape = BlobShape(extractor, part.layer);
    described.parts.push_back({part.layer, extractor.model().variant().blobs.at(part.layer),
                               ToString(part.pooling), part.l2, shape,
                               PooledDimension(part.pooling, shape)});
  }
  return described;
}

}  // namespace

std::string ModelCheckSummary::BriefReport() const {
  std::ostringstream out;
  out << "model " << model << " (" << variant << ", " << framework << ") from "
      << description.string() << "\n";
  for (const File& file : files) {
    out << "  " << file.role << " " << file.file_name << ": " << file.size_bytes
        << " bytes, sha256 " << file.sha256.substr(0, 16) << "..., verified by " << file.verified_by
        << " (" << file.path.string() << ")\n";
  }
  out << "input " << input_width << "x" << input_height << ", model sha256 "
      << model_sha256.substr(0, 16) << "...\n";
  out << "engine " << engine;
  if (!engine_note.empty()) out << " (oneDNN cannot run it: " << engine_note << ")";
  out << "\n";
  for (const Layer& layer : layers) {
    out << "  layer " << layer.name << ": blob " << layer.blob << " output "
        << ShapeText(layer.blob_shape) << ", " << layer.pooling << " -> " << layer.dimension
        << " values\n";
  }
  for (const Recipe& recipe : recipes) {
    out << "  recipe " << recipe.name << ": " << recipe.dimension << " values =";
    for (size_t i = 0; i < recipe.parts.size(); ++i) {
      const RecipePart& part = recipe.parts[i];
      out << (i == 0 ? " " : " + ") << part.layer << " " << part.pooling << (part.l2 ? " l2" : "")
          << " (" << part.dimension << ")";
    }
    out << (recipe.flip_average ? ", averaged with the mirror image" : "") << "\n";
  }
  char times[192];
  std::snprintf(times,
                sizeof(times),
                "verify %.2f s, load %.2f s, forward %.1f ms (1 crop%s, %d thread%s)\n",
                verify_seconds,
                load_seconds,
                forward_seconds * 1000,
                forward_mirrored ? " and its mirror image" : "",
                threads,
                threads == 1 ? "" : "s");
  out << times;  // Warnings went to the log when they arose; the JSON keeps them too.
  return out.str();
}

std::string ModelCheckSummary::ToJson() const {
  nlohmann::json json;
  json["model"] = model;
  json["description"] = Utf8ForJson(description.string());
  json["variant"] = variant;
  json["framework"] = framework;
  json["model_sha256"] = model_sha256;
  json["engine"] = engine;
  json["engine_note"] = Utf8ForJson(engine_note);
  json["input"] = {{"width", input_width}, {"height", input_height}};
  json["files"] = nlohmann::json::array();
  for (const File& file : files) {
    json["files"].push_back({{"role", file.role},
                             {"file", file.file_name},
                             {"path", Utf8ForJson(file.path.string())},
                             {"size", file.size_bytes},
                             {"sha256", file.sha256},
                             {"verified_by", file.verified_by}});
  }
  json["layers"] = nlohmann::json::array();
  for (const Layer& layer : layers) {
    json["layers"].push_back({{"name", layer.name},
                              {"blob", layer.blob},
                              {"pooling", layer.pooling},
                              {"blob_shape", layer.blob_shape},
                              {"dimension", layer.dimension}});
  }
  json["recipes"] = nlohmann::json::array();
  for (const Recipe& recipe : recipes) {
    nlohmann::json parts = nlohmann::json::array();
    for (const RecipePart& part : recipe.parts) {
      parts.push_back({{"layer", part.layer},
                       {"blob", part.blob},
                       {"pooling", part.pooling},
                       {"l2", part.l2},
                       {"blob_shape", part.blob_shape},
                       {"dimension", part.dimension}});
    }
    json["recipes"].push_back({{"name", recipe.name},
                               {"parts", parts},
                               {"flip_average", recipe.flip_average},
                               {"dimension", recipe.dimension}});
  }
  json["warnings"] = nlohmann::json::array();
  for (const std::string& warning : warnings) json["warnings"].push_back(Utf8ForJson(warning));
  json["verify_seconds"] = verify_seconds;
  json["load_seconds"] = load_seconds;
  json["forward_seconds"] = forward_seconds;
  json["forward_mirrored"] = forward_mirrored;
  json["threads"] = threads;
  return json.dump(2);
}

ModelCheckSummary CheckModel(const std::string& name,
                             const std::vector<std::filesystem::path>& search_dirs,
                             int threads,
                             std::optional<InferenceEngine> engine) {
  const internal::Stopwatch verify_time;
  const std::filesystem::path path = FindModelDescription(name, search_dirs);
  const ModelDescription description = LoadModelDescription(path);
  ResolvedModel resolved = ResolveModel(description, search_dirs);
  ModelCheckSummary summary;
  summary.verify_seconds = verify_time.Seconds();
  summary.model = description.name;
  summary.description = path;
  summary.variant = resolved.variant().name;
  summary.framework = std::string(ToString(resolved.variant().framework));
  summary.model_sha256 = resolved.model_sha256;
  summary.input_width = resolved.variant().input_width;
  summary.input_height = resolved.variant().input_height;
  summary.warnings = resolved.warnings;
  for (const ResolvedFile& file : resolved.files) {
    summary.files.push_back({std::string(ToString(file.spec.role)),
                             file.spec.file_name,
                             file.path,
                             static_cast<int64_t>(file.content.size()),
                             file.sha256,
                             file.verified_by});
  }

  DnnExtractorOptions options;
  options.layers = description.FeatureNames();
  options.batch_size = 1;
  options.threads = threads;
  options.engine = engine;
  DnnFeatureExtractor extractor(std::move(resolved), options);
  summary.engine = extractor.engine();
  summary.engine_note = extractor.engine_note();
  summary.load_seconds = extractor.load_seconds();
  summary.threads = extractor.threads();

  // The checking pass allocated the buffers; time a second pass as a user's forward would run.
  const cv::Mat gray(summary.input_height, summary.input_width, CV_8UC3, cv::Scalar(128, 128, 128));
  const internal::Stopwatch forward_time;
  extractor.ExtractLayers({gray});
  summary.forward_seconds = forward_time.Seconds();
  for (const FeatureRecipe& recipe : extractor.recipes()) {
    summary.forward_mirrored = summary.forward_mirrored || recipe.flip_average;
    if (!recipe.is_layer) {
      summary.recipes.push_back(DescribeRecipe(extractor, recipe));
      continue;
    }
    const RecipePart& part = recipe.parts.front();
    summary.layers.push_back({recipe.name,
                              extractor.model().variant().blobs.at(part.layer),
                              LayerPoolingText(part.pooling),
                              BlobShape(extractor, part.layer),
                              recipe.dimension});
  }
  return summary;
}

}  // namespace woc
