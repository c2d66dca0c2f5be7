#include "woc/runtime/features/dnn_feature_extractor.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/threading.h"

namespace woc {
namespace {

std::string FormatNumber(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.9g", value);
  return text;
}

std::string ShapeText(const std::vector<int>& shape) {
  std::string text;
  for (const int dim : shape) text += (text.empty() ? "" : "x") + std::to_string(dim);
  return text.empty() ? "(empty)" : text;
}

std::vector<int> ShapeOf(const cv::Mat& blob) {
  std::vector<int> shape;
  for (int i = 0; i < blob.dims; ++i) shape.push_back(blob.size[i]);
  return shape;
}

std::string OneLine(std::string text) {
  for (char& c : text) {
    if (c == '\n') c = ' ';
  }
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

// An 8-bit BGR copy (or view) of a crop; throws naming the crop for anything else.
cv::Mat ToBgr(const cv::Mat& crop, size_t index) {
  const ErrorContext context("", 0, "crop " + std::to_string(index));
  if (crop.empty()) throw InputError("the crop is an empty image", context);
  if (crop.depth() != CV_8U || (crop.channels() != 1 && crop.channels() != 3 && crop.channels() != 4)) {
    throw InputError(ExpectedFound("an 8-bit image with 1, 3 or 4 channels",
                                   cv::typeToString(crop.type())),
                     context);
  }
  if (crop.channels() == 3) return crop;
  cv::Mat bgr;
  cv::cvtColor(crop, bgr, crop.channels() == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_BGRA2BGR);
  return bgr;
}

cv::Mat ResizeCrop(const cv::Mat& bgr, ResizePolicy policy, int width, int height) {
  cv::Mat resized;
  if (policy == ResizePolicy::kStretch) {
    cv::resize(bgr, resized, cv::Size(width, height), 0, 0, cv::INTER_LINEAR);
    return resized;
  }
  const double scale = std::max(static_cast<double>(width) / bgr.cols,
                                static_cast<double>(height) / bgr.rows);
  const int scaled_width = std::max(width, static_cast<int>(std::lround(bgr.cols * scale)));
  const int scaled_height = std::max(height, static_cast<int>(std::lround(bgr.rows * scale)));
  cv::resize(bgr, resized, cv::Size(scaled_width, scaled_height), 0, 0, cv::INTER_LINEAR);
  const cv::Rect centre((scaled_width - width) / 2, (scaled_height - height) / 2, width, height);
  return resized(centre).clone();
}

// Writes one BGR crop, resized, into sample `sample` of `blob`.
void PreprocessInto(const cv::Mat& bgr, const Preprocessing& preprocessing, int width, int height,
                    cv::Mat& blob, int sample) {
  const cv::Mat resized = ResizeCrop(bgr, preprocessing.resize, width, height);
  const bool rgb = preprocessing.channel_order == ChannelOrder::kRgb;
  for (int c = 0; c < 3; ++c) {
    // Network channel c is BGR channel c, or 2 - c when the network wants RGB.
    const int source_channel = rgb ? 2 - c : c;
    const float mean = static_cast<float>(preprocessing.mean[c]);
    const float scale = static_cast<float>(preprocessing.scale);
    float* plane = blob.ptr<float>(sample, c);
    for (int y = 0; y < height; ++y) {
      const uint8_t* row = resized.ptr<uint8_t>(y);
      for (int x = 0; x < width; ++x) {
        plane[y * width + x] = (static_cast<float>(row[3 * x + source_channel]) - mean) * scale;
      }
    }
  }
}

// Fills blob rows [0, end - begin) from crops [begin, end), and with `mirrors` rows
// [end - begin, 2 * (end - begin)) from their horizontal mirror images; error messages use the
// crop's index in the caller's list.
cv::Mat Preprocess(const std::vector<cv::Mat>& crops, size_t begin, size_t end,
                   const Preprocessing& preprocessing, int width, int height,
                   bool mirrors = false) {
  const int count = static_cast<int>(end - begin);
  const int sizes[] = {mirrors ? 2 * count : count, 3, height, width};
  cv::Mat blob(4, sizes, CV_32F);
  for (size_t i = begin; i < end; ++i) {
    const cv::Mat bgr = ToBgr(crops[i], i);
    const int sample = static_cast<int>(i - begin);
    PreprocessInto(bgr, preprocessing, width, height, blob, sample);
    if (!mirrors) continue;
    cv::Mat mirrored;
    cv::flip(bgr, mirrored, 1);
    PreprocessInto(mirrored, preprocessing, width, height, blob, count + sample);
  }
  return blob;
}

// The first `count` samples of a continuous blob, without a copy.
cv::Mat FirstSamples(const cv::Mat& blob, int count) {
  std::vector<int> sizes(blob.size.p, blob.size.p + blob.dims);
  sizes[0] = count;
  return cv::Mat(blob.dims, sizes.data(), blob.type(), const_cast<uchar*>(blob.data));
}

// The mean of rows [0, n) and rows [n, 2n): each crop's values with its mirror image's.
cv::Mat AverageWithMirrors(const cv::Mat& pooled) {
  const int count = pooled.rows / 2;
  cv::Mat average;
  cv::addWeighted(pooled.rowRange(0, count), 0.5, pooled.rowRange(count, 2 * count), 0.5, 0,
                  average);
  return average;
}

// The OpenCV layer for a described blob: the exact layer name, or for ONNX the one layer that
// OpenCV 4.6 named "<prefix>!<blob>" after the node or its output.
std::string FindOpenCvLayer(const cv::dnn::Net& net, const std::string& blob) {
  if (net.getLayerId(blob) >= 0) return blob;
  std::string match;
  for (const std::string& name : net.getLayerNames()) {
    const auto bang = name.rfind('!');
    if (bang != std::string::npos && name.compare(bang + 1, std::string::npos, blob) == 0) {
      if (!match.empty()) return {};  // Ambiguous: let the caller report it.
      match = name;
    }
  }
  return match;
}

std::string LayerList(const cv::dnn::Net& net) {
  const std::vector<std::string> names = net.getLayerNames();
  std::string list;
  const size_t shown = std::min<size_t>(names.size(), 60);
  for (size_t i = 0; i < shown; ++i) list += (list.empty() ? "" : ", ") + names[i];
  if (shown < names.size()) list += ", ... (" + std::to_string(names.size()) + " in all)";
  return list;
}

// Where a layer's blob name comes from in the description, for messages.
std::string BlobKey(const ModelDescription& description, const ModelVariant& variant,
                    const std::string& layer_name) {
  size_t index = 0;
  while (index < description.layers.size() && description.layers[index].name != layer_name) ++index;
  const bool overridden = variant.name != "primary" &&
                          variant.blobs.at(layer_name) != description.layers[index].blob;
  return overridden ? variant.json_key + ".blobs." + layer_name
                    : "layers[" + std::to_string(index) + "].blob";
}

}  // namespace

struct DnnFeatureExtractor::Network {
  cv::dnn::Net net;
};

void DnnExtractorOptions::Check() const {
  if (batch_size < 1 || batch_size > 4096) {
    throw UsageError(ExpectedFound("a batch size in [1, 4096]", std::to_string(batch_size)));
  }
  if (threads < 0) {
    throw UsageError(ExpectedFound("a thread count >= 0 (0 = all cores)", std::to_string(threads)));
  }
  for (const std::string& layer : layers) {
    if (layer.empty()) {
      throw UsageError(ExpectedFound("layer or recipe names", "an empty name"));
    }
  }
  if (int8 && engine == InferenceEngine::kOpenCv) {
    throw UsageError("int8 features run on the oneDNN engine only, not on engine opencv");
  }
}

cv::Mat PreprocessCrops(const std::vector<cv::Mat>& crops, const Preprocessing& preprocessing,
                        int input_width, int input_height) {
  WOC_CHECK(input_width > 0 && input_height > 0, "input size must be positive");
  return Preprocess(crops, 0, crops.size(), preprocessing, input_width, input_height);
}

namespace {

// The part of the identity text that every feature of a network input shares.
std::string InputText(const Preprocessing& preprocessing, int input_width, int input_height) {
  return "input=" + std::to_string(input_width) + "x" + std::to_string(input_height) +
         " resize=" + std::string(ToString(preprocessing.resize)) +
         " interpolation=linear channel_order=" + std::string(ToString(preprocessing.channel_order)) +
         " mean=" + FormatNumber(preprocessing.mean[0]) + "," + FormatNumber(preprocessing.mean[1]) +
         "," + FormatNumber(preprocessing.mean[2]) + " scale=" + FormatNumber(preprocessing.scale);
}

}  // namespace

std::string CanonicalPreprocessing(const Preprocessing& preprocessing, int input_width,
                                   int input_height, const std::string& blob,
                                   const FeaturePooling& pooling) {
  return InputText(preprocessing, input_width, input_height) + " blob=" + blob +
         " pooling=" + LayerPoolingText(pooling);
}

std::string CanonicalRecipe(const FeatureRecipe& recipe, const ModelVariant& variant) {
  std::string parts;
  for (const RecipePart& part : recipe.parts) {
    parts += (parts.empty() ? "" : "|") + variant.blobs.at(part.layer) + ":" +
             ToString(part.pooling) + (part.l2 ? ":l2" : "");
  }
  return "recipe=" + recipe.name + " parts=" + parts +
         " flip_average=" + (recipe.flip_average ? "1" : "0");
}

std::string CanonicalPreprocessing(const Preprocessing& preprocessing, const ModelVariant& variant,
                                   const FeatureRecipe& recipe) {
  if (recipe.is_layer) {
    const RecipePart& part = recipe.parts.front();
    return CanonicalPreprocessing(preprocessing, variant.input_width, variant.input_height,
                                  variant.blobs.at(part.layer), part.pooling);
  }
  return InputText(preprocessing, variant.input_width, variant.input_height) + " " +
         CanonicalRecipe(recipe, variant);
}

namespace {

// Reads the network from the resolved files' content (the bytes that were hashed).
cv::dnn::Net ReadNetwork(const ModelVariant& variant, const ResolvedFile* config,
                         const ResolvedFile& weights, const std::string& files_text) {
  cv::dnn::Net net;
  try {
    const std::string& w = weights.content;
    switch (variant.framework) {
      case ModelFramework::kCaffe:
        net = cv::dnn::readNetFromCaffe(config->content.data(), config->content.size(), w.data(),
                                        w.size());
        break;
      case ModelFramework::kOnnx:
        net = cv::dnn::readNetFromONNX(w.data(), w.size());
        break;
      case ModelFramework::kTensorflow:
        net = cv::dnn::readNetFromTensorflow(
            w.data(), w.size(), config != nullptr ? config->content.data() : nullptr,
            config != nullptr ? config->content.size() : 0);
        break;
      case ModelFramework::kDarknet:
        net = cv::dnn::readNetFromDarknet(config->content.data(), config->content.size(),
                                          w.data(), w.size());
        break;
    }
  } catch (const cv::Exception& error) {
    // OpenCV names the text parser when the config is at fault; otherwise blame the weights.
    const std::string message = OneLine(error.msg);
    const bool config_at_fault = config != nullptr && message.find("Text") != std::string::npos;
    throw InputError("OpenCV cannot read the " + std::string(ToString(variant.framework)) +
                         " network from " + files_text + " (is a file truncated or of another "
                         "format?): " + message,
                     {(config_at_fault ? config : &weights)->path.string()});
  }
  if (net.empty()) {
    throw InputError("OpenCV read no layers from " + files_text, {weights.path.string()});
  }
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  return net;
}

// "layers[2]": where a layer is in the description, for messages.
std::string LayerKey(const ModelDescription& description, const std::string& layer_name) {
  size_t index = 0;
  while (index < description.layers.size() && description.layers[index].name != layer_name) ++index;
  return "layers[" + std::to_string(index) + "]";
}

}  // namespace

DnnFeatureExtractor::DnnFeatureExtractor(ResolvedModel model, DnnExtractorOptions options)
    : model_(std::move(model)), options_(std::move(options)), net_(std::make_unique<Network>()) {
  options_.Check();
  threads_ = ResolveThreadCount(options_.threads);
  const ModelDescription& description = model_.description;
  const ModelVariant& variant = model_.variant();
  if (options_.layers.empty()) options_.layers.push_back(description.default_layer);
  for (const std::string& name : options_.layers) {
    recipes_.push_back(description.Recipe(name));
    mirrors_ = mirrors_ || recipes_.back().flip_average;
  }

  const ResolvedFile* config = model_.File(ModelFileRole::kConfig);
  const ResolvedFile* weights = model_.File(ModelFileRole::kWeights);
  WOC_CHECK(weights != nullptr, "a resolved model has a weights file");
  const std::string files_text =
      (config != nullptr ? config->path.string() + " + " : std::string()) + weights->path.string();
  const internal::Stopwatch load_time;
  net_->net = ReadNetwork(variant, config, *weights, files_text);
  load_seconds_ = load_time.Seconds();
  const std::filesystem::path structure = (config != nullptr ? config : weights)->path;
  for (ResolvedFile& file : model_.files) std::string().swap(file.content);

  const std::string description_file = description.source.filename().string();
  FindBlobs(description_file, structure);
  ChooseEngine(files_text, structure);

  // One pass on a gray crop proves every blob exists with the described size, before any real
  // crop is spent on a wrong description.
  const internal::Stopwatch check_time;
  const std::vector<cv::Mat> gray = {cv::Mat(variant.input_height, variant.input_width, CV_8UC3,
                                             cv::Scalar(128, 128, 128))};
  std::vector<cv::Mat> outputs;
  try {
    outputs = Forward(Preprocess(gray, 0, 1, description.preprocessing, variant.input_width,
                                 variant.input_height));
  } catch (const cv::Exception& error) {
    throw InputError("the network in " + files_text + " fails on a " +
                         std::to_string(variant.input_width) + "x" +
                         std::to_string(variant.input_height) + " input (" + description_file +
                         " input): " + OneLine(error.msg),
                     {structure.string()});
  }
  check_seconds_ = check_time.Seconds();
  for (const cv::Mat& output : outputs) blob_shapes_.push_back(ShapeOf(output));
  CheckRecipes(description_file, structure);
}

void DnnFeatureExtractor::FindBlobs(const std::string& description_file,
                                    const std::filesystem::path& structure) {
  const ModelDescription& description = model_.description;
  const ModelVariant& variant = model_.variant();
  for (const FeatureRecipe& recipe : recipes_) {
    std::vector<size_t> indices;
    for (const RecipePart& part : recipe.parts) {
      const std::string& blob = variant.blobs.at(part.layer);
      const auto known = std::find(blobs_.begin(), blobs_.end(), blob);
      indices.push_back(static_cast<size_t>(known - blobs_.begin()));
      if (known != blobs_.end()) continue;
      const std::string opencv_layer = FindOpenCvLayer(net_->net, blob);
      if (opencv_layer.empty()) {
        throw InputError("layer \"" + part.layer + "\"" +
                             (recipe.is_layer ? "" : " (in recipe \"" + recipe.name + "\")") +
                             " reads blob \"" + blob + "\" (" + description_file + " " +
                             BlobKey(description, variant, part.layer) +
                             "), which the network does not have (or has more than once); its "
                             "layers: " + LayerList(net_->net),
                         {structure.string()});
      }
      blobs_.push_back(blob);
      opencv_layers_.push_back(opencv_layer);
    }
    part_blobs_.push_back(indices);
  }
}

namespace {

// 'recipe "x"' or 'layer "x"', as messages name what was asked for.
std::string Named(const FeatureRecipe& recipe) {
  return (recipe.is_layer ? "layer \"" : "recipe \"") + recipe.name + "\"";
}

// The length that the parts of `recipe` give on blobs of `shapes` (part p reads blob
// part_blobs[p]), and in *parts_text how. Throws InputError at `structure` naming the recipe,
// the part and `key` (its place in the description) when a pooling does not fit its blob.
int PartsDimension(const FeatureRecipe& recipe, const std::vector<size_t>& part_blobs,
                   const std::vector<std::string>& blobs,
                   const std::vector<std::vector<int>>& shapes, const std::string& key,
                   const std::filesystem::path& structure, std::string* parts_text) {
  int dimension = 0;
  for (size_t p = 0; p < recipe.parts.size(); ++p) {
    const RecipePart& part = recipe.parts[p];
    const size_t blob = part_blobs[p];
    const std::string part_key = recipe.is_layer ? key : key + ".parts[" + std::to_string(p) + "]";
    try {
      dimension += PooledDimension(part.pooling, shapes[blob]);
    } catch (const InputError& error) {
      throw InputError(Named(recipe) +
                           (recipe.is_layer ? "" : " part " + std::to_string(p) + " (layer \"" +
                                                       part.layer + "\")") +
                           " reads blob \"" + blobs[blob] + "\" (" + part_key +
                           ".pooling): " + error.reason(),
                       {structure.string()});
    }
    *parts_text += (parts_text->empty() ? "" : " + ") + ("blob \"" + blobs[blob]) +
                   "\" of shape " + ShapeText(shapes[blob]) + " with pooling " +
                   (recipe.is_layer ? LayerPoolingText(part.pooling) : ToString(part.pooling));
  }
  return dimension;
}

}  // namespace

void DnnFeatureExtractor::CheckRecipes(const std::string& description_file,
                                       const std::filesystem::path& structure) {
  const ModelDescription& description = model_.description;
  const ModelVariant& variant = model_.variant();
  for (size_t r = 0; r < recipes_.size(); ++r) {
    const FeatureRecipe& recipe = recipes_[r];
    const std::string key = description_file + " " +
                            (recipe.is_layer ? LayerKey(description, recipe.name)
                                             : "recipes." + recipe.name);
    std::string parts_text;
    const int dimension =
        PartsDimension(recipe, part_blobs_[r], blobs_, blob_shapes_, key, structure, &parts_text);
    if (dimension != recipe.dimension) {
      throw InputError(ExpectedFound(std::to_string(recipe.dimension) + " values for " +
                                         Named(recipe) + " (" + key + ".dimension)",
                                     std::to_string(dimension) + " from " + parts_text),
                       {structure.string()});
    }
    FeatureIdentity identity;
    identity.model_name = description.name;
    identity.model_sha256 = model_.model_sha256;
    identity.layer = recipe.is_layer ? variant.blobs.at(recipe.parts.front().layer) : recipe.name;
    identity.preprocessing = CanonicalPreprocessing(description.preprocessing, variant, recipe);
    if (options_.int8) identity.preprocessing += " int8=" + Int8Digest(*options_.int8);
    identity.dimension = recipe.dimension;
    identities_.push_back(identity);
  }
}

DnnFeatureExtractor::~DnnFeatureExtractor() = default;

void DnnFeatureExtractor::ChooseEngine(const std::string& files_text,
                                       const std::filesystem::path& structure) {
  const InferenceEngine wanted = options_.engine.value_or(model_.description.engine);
  if (wanted == InferenceEngine::kOpenCv) return;
  const ModelVariant& variant = model_.variant();
  std::string unsupported;
  onednn_ = OneDnnNetwork::Create(net_->net, {1, 3, variant.input_height, variant.input_width},
                                  opencv_layers_, &unsupported);
  if (onednn_ != nullptr) {
    unsupported = EngineDisagreement();
    if (unsupported.empty()) {
      if (options_.int8) UseInt8(files_text, structure);
      // oneDNN holds its own copy of the weights.
      if (!options_.keep_opencv_network) net_->net = cv::dnn::Net();
      return;
    }
    onednn_.reset();
  }
  if (options_.int8) {
    throw InputError("int8 features need the oneDNN engine, which cannot run the network in " +
                         files_text + ": " + unsupported,
                     {structure.string()});
  }
  if (wanted == InferenceEngine::kOneDnn) {
    throw InputError("engine onednn cannot run the network in " + files_text + ": " + unsupported,
                     {structure.string()});
  }
  engine_note_ = unsupported;
  // Once per model and reason in a process: workers each build an extractor.
  static std::mutex mutex;
  static std::set<std::string> told;
  const std::string message = "model " + model_.description.name +
                              ": OpenCV dnn runs the network, since oneDNN cannot: " + unsupported;
  const std::lock_guard<std::mutex> lock(mutex);
  if (told.insert(message).second) LogInfo(message);
}

void DnnFeatureExtractor::UseInt8(const std::string& files_text,
                                  const std::filesystem::path& structure) {
  const ModelVariant& variant = model_.variant();
  std::string unsupported;
  try {
    onednn_ = OneDnnNetwork::Create(net_->net, {1, 3, variant.input_height, variant.input_width},
                                    opencv_layers_, &unsupported, &*options_.int8);
  } catch (const InputError& error) {
    throw InputError("int8 calibration does not fit the network in " + files_text + ": " +
                         error.reason(),
                     {structure.string()});
  }
  if (onednn_ == nullptr) {
    throw InputError("oneDNN cannot run the network in " + files_text + " on int8: " + unsupported,
                     {structure.string()});
  }
}

Int8Calibration DnnFeatureExtractor::CalibrateInt8(const std::vector<cv::Mat>& crops) {
  if (onednn_ == nullptr || onednn_->int8()) {
    throw InputError("int8 calibration runs the FP32 oneDNN network, and this extractor runs " +
                     engine() + (engine_note_.empty() ? "" : " (" + engine_note_ + ")"));
  }
  WOC_CHECK(options_.keep_opencv_network, "int8 calibration needs keep_opencv_network");
  WOC_CHECK(!crops.empty(), "int8 calibration needs crops");
  Int8Calibration calibration;
  const size_t batch = static_cast<size_t>(options_.batch_size);
  for (size_t begin = 0; begin < crops.size(); begin += batch) {
    const size_t end = std::min(crops.size(), begin + batch);
    onednn_->Calibrate(PassInput(crops, begin, end), options_.threads, &calibration);
  }
  ChooseFp32Steps(crops, &calibration);
  return calibration;
}

cv::Mat DnnFeatureExtractor::PassInput(const std::vector<cv::Mat>& crops, size_t begin,
                                       size_t end) const {
  const ModelVariant& variant = model_.variant();
  return Preprocess(crops, begin, end, model_.description.preprocessing, variant.input_width,
                    variant.input_height, mirrors_);
}

std::vector<cv::Mat> DnnFeatureExtractor::PooledFeatures(const std::vector<cv::Mat>& outputs,
                                                         int crops) const {
  std::vector<cv::Mat> features;
  for (size_t r = 0; r < recipes_.size(); ++r) {
    const FeatureRecipe& recipe = recipes_[r];
    std::vector<cv::Mat> parts;
    for (size_t p = 0; p < recipe.parts.size(); ++p) {
      const RecipePart& part = recipe.parts[p];
      const cv::Mat& blob = outputs[part_blobs_[r][p]];
      // Mirrors are averaged before the L2 step: the part is one vector per crop by then.
      cv::Mat pooled = recipe.flip_average
                           ? AverageWithMirrors(PoolBlob(blob, part.pooling))
                           : PoolBlob(mirrors_ ? FirstSamples(blob, crops) : blob, part.pooling);
      if (part.l2) pooled = L2NormalizedRows(pooled);
      parts.push_back(pooled);
    }
    features.push_back(ConcatenateParts(parts));
    WOC_CHECK(features.back().rows == crops && features.back().cols == recipe.dimension,
              "a checked recipe keeps its dimension");
  }
  return features;
}

namespace {

// Mean over rows and layers of |b - a| / |a| (L2, per feature vector).
double MeanRelativeError(const std::vector<cv::Mat>& expected, const std::vector<cv::Mat>& actual) {
  double sum = 0;
  int count = 0;
  for (size_t i = 0; i < expected.size(); ++i) {
    for (int row = 0; row < expected[i].rows; ++row) {
      const double norm = std::max(cv::norm(expected[i].row(row)), 1e-30);
      sum += cv::norm(expected[i].row(row), actual[i].row(row)) / norm;
      ++count;
    }
  }
  return count > 0 ? sum / count : 0.0;
}

}  // namespace

double DnnFeatureExtractor::Int8FeatureError(const cv::Mat& blob,
                                             const std::vector<cv::Mat>& reference,
                                             const Int8Calibration& calibration) {
  const ModelVariant& variant = model_.variant();
  std::string unsupported;
  const auto network =
      OneDnnNetwork::Create(net_->net, {1, 3, variant.input_height, variant.input_width},
                            opencv_layers_, &unsupported, &calibration);
  if (network == nullptr) throw InputError("oneDNN cannot run the network on int8: " + unsupported);
  return MeanRelativeError(reference, PooledFeatures(network->Forward(blob, options_.threads),
                                                     reference.front().rows));
}

void DnnFeatureExtractor::ChooseFp32Steps(const std::vector<cv::Mat>& crops,
                                          Int8Calibration* calibration) {
  std::vector<cv::Mat> trial;
  const size_t count = std::min(crops.size(), kInt8TrialCrops);
  for (size_t i = 0; i < count; ++i) trial.push_back(crops[i * crops.size() / count]);
  const cv::Mat blob = PassInput(trial, 0, trial.size());
  const std::vector<cv::Mat> reference =
      PooledFeatures(onednn_->Forward(blob, options_.threads), static_cast<int>(trial.size()));
  const std::vector<std::string> steps = onednn_->QuantizableSteps();
  const std::set<std::string> all(steps.begin(), steps.end());
  std::vector<std::pair<double, std::string>> by_error;
  for (const std::string& step : steps) {
    Int8Calibration alone = *calibration;
    alone.fp32_steps = all;
    alone.fp32_steps.erase(step);
    const double error = Int8FeatureError(blob, reference, alone);
    calibration->step_errors[step] = static_cast<float>(error);
    by_error.emplace_back(error, step);
  }
  std::sort(by_error.begin(), by_error.end());
  std::vector<std::string> chosen;  // Least sensitive first.
  double squares = 0;
  for (const auto& [error, step] : by_error) {
    if (std::sqrt(squares + error * error) > kInt8FeatureErrorBudget) break;
    squares += error * error;
    chosen.push_back(step);
  }
  // The quadrature sum is an estimate: the network with every chosen step decides.
  while (true) {
    calibration->fp32_steps = all;
    for (const std::string& step : chosen) calibration->fp32_steps.erase(step);
    calibration->feature_error = chosen.empty() ? 0.0f : static_cast<float>(
        Int8FeatureError(blob, reference, *calibration));
    if (calibration->feature_error <= kInt8FeatureErrorBudget || chosen.empty()) break;
    chosen.pop_back();
  }
}

std::string DnnFeatureExtractor::EngineDisagreement() {
  // A blurred noise crop: unlike a flat one it drives every channel, so a wrong weight layout
  // or padding shows.
  const ModelVariant& variant = model_.variant();
  cv::Mat crop(variant.input_height, variant.input_width, CV_8UC3);
  cv::RNG random(20261216);
  random.fill(crop, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(crop, crop, cv::Size(5, 5), 1.5);
  const cv::Mat blob = Preprocess({crop}, 0, 1, model_.description.preprocessing,
                                  variant.input_width, variant.input_height);
  std::vector<cv::Mat> expected;
  try {
    net_->net.setInput(blob);
    net_->net.forward(expected, std::vector<cv::String>(opencv_layers_.begin(), opencv_layers_.end()));
  } catch (const cv::Exception& error) {
    return "OpenCV fails on the network's input: " + OneLine(error.msg);
  }
  const std::vector<cv::Mat> actual = onednn_->Forward(blob, options_.threads);
  for (size_t i = 0; i < expected.size(); ++i) {
    const double scale = std::max(cv::norm(expected[i], cv::NORM_INF), 1e-30);
    const double difference =
        cv::norm(expected[i].reshape(1, 1), actual[i].reshape(1, 1), cv::NORM_INF) / scale;
    if (!(difference <= kEngineAgreement)) {
      return "its blob " + opencv_layers_[i] + " differs from OpenCV's by " +
             FormatNumber(difference) + " (relative; at most " + FormatNumber(kEngineAgreement) +
             " is the same feature)";
    }
  }
  return "";
}

std::string DnnFeatureExtractor::engine() const {
  if (onednn_ != nullptr && onednn_->int8()) return "onednn-int8";
  return std::string(ToString(onednn_ != nullptr ? InferenceEngine::kOneDnn : InferenceEngine::kOpenCv));
}

std::vector<cv::Mat> DnnFeatureExtractor::Forward(const cv::Mat& blob) {
  if (onednn_ != nullptr) return onednn_->Forward(blob, options_.threads);
  // OpenCV's thread count is the process's (its owner sets it, SetLibraryThreadCount): setting
  // it here would change every other OpenCV user's, and re-create the pool under them.
  net_->net.setInput(blob);
  std::vector<cv::Mat> outputs;
  const std::vector<cv::String> names(opencv_layers_.begin(), opencv_layers_.end());
  net_->net.forward(outputs, names);
  WOC_CHECK(outputs.size() == names.size(), "one output per requested layer");
  return outputs;
}

cv::Mat DnnFeatureExtractor::Extract(const std::vector<cv::Mat>& crops) {
  return ExtractLayers(crops).front();
}

std::vector<cv::Mat> DnnFeatureExtractor::ExtractLayers(const std::vector<cv::Mat>& crops) {
  std::vector<cv::Mat> features;
  for (const FeatureRecipe& recipe : recipes_) {
    features.emplace_back(static_cast<int>(crops.size()), recipe.dimension, CV_32F);
  }
  const size_t batch = static_cast<size_t>(options_.batch_size);
  for (size_t begin = 0; begin < crops.size(); begin += batch) {
    const size_t end = std::min(crops.size(), begin + batch);
    const std::vector<cv::Mat> pooled =
        PooledFeatures(Forward(PassInput(crops, begin, end)), static_cast<int>(end - begin));
    ++forward_passes_;
    for (size_t r = 0; r < recipes_.size(); ++r) {
      pooled[r].copyTo(features[r].rowRange(static_cast<int>(begin), static_cast<int>(end)));
    }
  }
  return features;
}

}  // namespace woc
