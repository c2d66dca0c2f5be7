// Model descriptions: one JSON file per feature network (models/<name>.json) that says which
// files make the network, how to verify them, how to preprocess a crop, which layers to read and
// which recipes (features of several pooled, concatenated parts) to make of them.
//
// A description, e.g. models/tiny-darknet.json:
//
//   {
//     "name": "tiny-darknet",                 // must equal the file name without ".json"
//     "summary": "Tiny Darknet, ImageNet-1k",  // optional, one line
//     "framework": "darknet",                 // caffe | onnx | tensorflow | darknet
//     "files": [                              // the primary files
//       {"role": "config", "file": "tiny.cfg", "sha256": "5473...", "size": 1751,
//        "url": "https://..."},               // url optional ("" = fetch by hand / shipped)
//       {"role": "weights", "file": "tiny.weights", "sha256": "f1c3...", "size": 4185968},
//       {"role": "labels", "file": "imagenet.shortnames.list", "sha256": "6ba7..."}
//     ],
//     "input": {"width": 224, "height": 224},
//     "preprocessing": {"resize": "stretch", "mean": [0, 0, 0], "scale": 0.00392156862745098,
//                       "channel_order": "rgb"},
//     "layers": [
//       {"name": "leaky_18", "blob": "leaky_18", "pooling": "spatial_mean", "dimension": 512,
//        "note": "optional text"}
//     ],
//     "recipes": {                            // optional: features made of several parts
//       "leaky18+avgpool20": {
//         "parts": [{"layer": "leaky_18", "pooling": "mean", "l2": true},
//                   {"layer": "avgpool_20", "pooling": "none", "l2": true}],
//         "flip_average": false, "dimension": 1512, "note": "optional text"}
//     },
//     "default_layer": "leaky_18",            // a layer or a recipe
//     "engine": "auto",                       // optional: auto | opencv | onednn
//     "alternatives": [                       // optional: other copies of the same network
//       {"name": "onnx", "framework": "onnx", "files": [...],
//        "input": {"width": 224, "height": 224},   // optional, default: the primary input
//        "blobs": {"leaky_18": "..."}}              // optional per-layer blob names
//     ]
//   }
//
// Meaning of the fields:
//  * files[].role: "config" (Caffe prototxt, Darknet cfg, TensorFlow pbtxt), "weights"
//    (caffemodel, Darknet weights, ONNX model, TensorFlow pb) or "labels" (class names, one per
//    line; never needed for features). Caffe and Darknet need a config and a weights file, ONNX a
//    weights file only, TensorFlow a weights file and optionally a config.
//  * files[].file: a bare file name (no folders). Files are looked up by this name in the model
//    search path, never by a fixed location.
//  * files[].sha256: 64 hex digits, or "unknown" when no SHA-256 has been published. A file with
//    an unknown SHA-256 is checked against files[].sha1 when given (some model zoos publish only
//    SHA-1) and loading logs a warning that names the file and its actual SHA-256.
//  * files[].size: bytes, optional; checked before hashing so a truncated file fails fast.
//  * preprocessing: the crop is resized to input width x height ("stretch": plain resize, aspect
//    ratio not kept; "shorter_side_center_crop": scaled so it covers the input, then the centre
//    cut out), bilinear interpolation; channels put in channel_order ("bgr" as OpenCV decodes,
//    or "rgb"); then each value becomes (value - mean[c]) * scale, with mean given per channel in
//    the network's channel order (Caffe's BGR mean 104/117/123 is [104, 117, 123] with "bgr").
//  * layers[].name is what users say (--layer fc7); layers[].blob is the OpenCV layer whose
//    output is read. They differ where OpenCV and the original framework disagree: Caffe's
//    in-place ReLU overwrites blob "fc7", so Caffe's fc7 features are after the ReLU, which OpenCV
//    gives as the output of layer "relu7" (its "fc7" output is before the ReLU). For ONNX a blob
//    may also be given as the node's output name (OpenCV 4.6 calls the layer
//    "onnx_node_output_0!<output>" or "onnx_node!<node name>").
//  * layers[].pooling (and recipes' parts[].pooling): how each sample of a N x C x H x W blob
//    becomes a vector (a N x D blob counts as N x D x 1 x 1):
//      "none"      the blob flattened in C,H,W order (C*H*W values);
//      "mean"      the mean over H and W, one value per channel (C); "spatial_mean" is the same;
//      "max"       the maximum over H and W (C); "spatial_max" is the same;
//      "mean+max"  the C means, then the C maxima (2*C);
//      "pyramid:L1,L2,..."  for each level L in the order given, H and W cut into L x L cells
//                  (row i spans floor(i*H/L) .. floor((i+1)*H/L), columns alike) and the mean of
//                  each cell per channel; values ordered by level, then cell (row-major), then
//                  channel (C * sum of L^2). Every cell must hold a value: L <= min(H, W), checked
//                  when the network is loaded.
//    dimension is the resulting length; the network's own output is checked against it at load.
//  * recipes: a feature made of parts that one forward pass gives. Each part reads the blob of a
//    layer in "layers" (so alternatives' blob names apply), pools it as its "pooling" says
//    (whatever the layer's own pooling is) and, with "l2": true, scales each sample's values to
//    unit L2 norm (a zero vector stays zero); the parts are concatenated in order. With
//    "flip_average": true each crop's horizontal mirror image runs in the same batch and each
//    part is the mean of the crop's and the mirror's values before its L2 step: twice the CNN
//    work. "dimension" (required) is the concatenated length, checked when the network is
//    loaded. A recipe name follows the rule of kFeatureNameRule and is not a layer's name.
//    Wherever a layer or recipe is asked for by name (--layer, default_layer), a layer counts as
//    a one-part recipe: its own pooling, no L2, no flip.
//  * engine: which inference engine runs the network (see onednn_network.h). "auto" (the
//    default) uses oneDNN when it can run every layer the described blobs need and OpenCV dnn
//    otherwise; "opencv" always uses OpenCV dnn; "onednn" refuses a network it cannot run.
//    Both engines give the same features to rounding (1e-4 relative per vector), so the engine
//    is not part of a feature's identity.
//  * alternatives: the same network in another format, used when the primary files are missing
//    or OpenCV cannot read their framework (OpenCV 5 has no Caffe importer). An alternative has
//    its own framework, files and optionally input size and blob names; layers, dimensions and
//    preprocessing are shared.
// Keys "summary" and "note" take free text; any other unknown key is an error (a typo must not
// silently change the features).
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace woc {

enum class ModelFramework { kCaffe, kOnnx, kTensorflow, kDarknet };
enum class ModelFileRole { kConfig, kWeights, kLabels };
enum class ResizePolicy { kStretch, kShorterSideCenterCrop };
enum class ChannelOrder { kBgr, kRgb };
enum class InferenceEngine { kAuto, kOpenCv, kOneDnn };

// How each sample of a blob is reduced to a vector (see "layers[].pooling" above; the arithmetic
// is in feature_pooling.h). A Kind converts implicitly: PoolBlob(blob, FeaturePooling::kMean).
struct FeaturePooling {
  enum Kind { kNone, kMean, kMax, kMeanMax, kPyramid };
  // The names of kMean and kMax before recipes existed, as layer identities still spell them.
  static constexpr Kind kSpatialMean = kMean;
  static constexpr Kind kSpatialMax = kMax;

  // Implicit: a Kind is a pooling.
  FeaturePooling(Kind kind = kNone, std::vector<int> pyramid_levels = {})  // NOLINT
      : kind(kind), pyramid_levels(std::move(pyramid_levels)) {}

  Kind kind;
  std::vector<int> pyramid_levels;  // kPyramid only: the grid sizes L in order, each >= 1.
};
bool operator==(const FeaturePooling& a, const FeaturePooling& b);
inline bool operator!=(const FeaturePooling& a, const FeaturePooling& b) { return !(a == b); }

// "caffe", "onnx", "tensorflow", "darknet" and back; parsing throws InputError listing the valid
// values. The same holds for the other enums: "config" | "weights" | "labels", "stretch" |
// "shorter_side_center_crop", "bgr" | "rgb", "auto" | "opencv" | "onednn".
std::string_view ToString(ModelFramework framework);
std::string_view ToString(ModelFileRole role);
std::string_view ToString(ResizePolicy policy);
std::string_view ToString(ChannelOrder order);
std::string_view ToString(InferenceEngine engine);
ModelFramework ParseModelFramework(std::string_view text);
ModelFileRole ParseModelFileRole(std::string_view text);
ResizePolicy ParseResizePolicy(std::string_view text);
ChannelOrder ParseChannelOrder(std::string_view text);
InferenceEngine ParseInferenceEngine(std::string_view text);

// "none", "mean", "max", "mean+max" or "pyramid:1,2": the canonical text of a pooling.
std::string ToString(const FeaturePooling& pooling);
// What a plain layer's identity and `woc model check` call it: as ToString, except that mean
// and max keep their old names "spatial_mean" and "spatial_max", so caches and bundles made
// before recipes existed keep their identity text.
std::string LayerPoolingText(const FeaturePooling& pooling);
// The inverse of ToString; also takes "spatial_mean" and "spatial_max". Throws InputError
// listing the valid forms for anything else, including a pyramid without levels, a level < 1
// or > 64, or a level given twice.
FeaturePooling ParseFeaturePooling(std::string_view text);

// Whether this build of OpenCV can read networks of `framework` (OpenCV 5 dropped Caffe).
bool FrameworkSupported(ModelFramework framework);

struct ModelFile {
  ModelFileRole role = ModelFileRole::kWeights;
  std::string file_name;   // Bare file name, looked up in the model search path.
  std::string sha256;      // 64 lower-case hex digits; "" when the description says "unknown".
  std::string sha1;        // Published SHA-1 (40 hex digits), or "".
  int64_t size_bytes = 0;  // Expected size; 0 when not given.
  std::string url;         // Where `woc model fetch` downloads it; "" when it cannot.
};

struct Preprocessing {
  int input_width = 0;   // Network input in pixels.
  int input_height = 0;
  ResizePolicy resize = ResizePolicy::kStretch;
  ChannelOrder channel_order = ChannelOrder::kBgr;
  double mean[3] = {0, 0, 0};  // Subtracted per channel, in the network's channel order.
  double scale = 1.0;          // Multiplied after the mean is subtracted.
};

struct LayerDescription {
  std::string name;   // What users ask for, e.g. "fc7".
  std::string blob;   // The OpenCV layer whose output is read, e.g. "relu7".
  FeaturePooling pooling = FeaturePooling::kNone;
  int dimension = 0;  // Length of the feature vector after pooling.
  std::string note;
};

// The rule for recipe names, in words: like the file name rule (names.h) with '+' allowed too,
// since a recipe often joins parts ("leaky18+avgpool20").
inline constexpr const char* kFeatureNameRule =
    "1-128 characters of A-Z a-z 0-9 . _ - +, not starting with '.'";

// One part of a recipe.
struct RecipePart {
  std::string layer;       // A name in "layers": the blob it reads (per variant).
  FeaturePooling pooling;  // Applied to that blob (not the layer's own pooling).
  bool l2 = false;         // Each sample's pooled values scaled to unit L2 norm.
};

// A feature as the extractor makes it: the parts of one forward pass, concatenated.
struct FeatureRecipe {
  std::string name;  // What users ask for: a recipe's name, or a layer's for a plain layer.
  std::vector<RecipePart> parts;
  bool flip_average = false;  // Each part averaged over the crop and its mirror image.
  int dimension = 0;          // Length of the concatenated vector.
  std::string note;
  // True for a plain layer seen as a recipe (one part, its own pooling): its features keep a
  // layer's identity (blob name and pooling), not a recipe's.
  bool is_layer = false;
};

// One concrete set of files for the network: the primary one or an alternative.
struct ModelVariant {
  std::string name;  // "primary", or the alternative's name.
  ModelFramework framework = ModelFramework::kCaffe;
  std::vector<ModelFile> files;
  int input_width = 0;  // Network input of this variant, in pixels.
  int input_height = 0;
  std::map<std::string, std::string> blobs;  // Layer name -> blob, for every layer.
  std::string json_key;  // Where it is in the description: "files" or "alternatives[i]".

  // The file with `role`, or nullptr. A variant has at most one file per role.
  const ModelFile* File(ModelFileRole role) const;
};

struct ModelDescription {
  std::string name;
  std::string summary;
  std::filesystem::path source;  // The JSON file it was read from ("" when parsed from text).
  Preprocessing preprocessing;   // Input size of the primary variant.
  std::vector<LayerDescription> layers;
  std::vector<FeatureRecipe> recipes;  // The "recipes" object, in name order.
  std::string default_layer;           // A layer's or a recipe's name.
  InferenceEngine engine = InferenceEngine::kAuto;
  std::vector<ModelVariant> variants;  // variants[0] is the primary, then the alternatives.

  // The layer called `name`; "" means the default layer. Throws UsageError listing the layers
  // (and the recipes: the default or the name may be a recipe, which this does not give).
  const LayerDescription& Layer(std::string_view name) const;
  // What to extract for a name users give (--layer): the recipe called `name`, or a layer as a
  // one-part recipe (is_layer); "" means default_layer. Throws UsageError listing the layers
  // and the recipes when there is neither.
  FeatureRecipe Recipe(std::string_view name) const;
  // Every name Recipe() takes: the layers in file order, then the recipes.
  std::vector<std::string> FeatureNames() const;
};

// Parses and validates a description. `source` names the file in error messages. Throws
// InputError with the file and the JSON key (e.g. "layers[2].dimension") for malformed JSON,
// unknown or missing keys, wrong types and values out of range.
ModelDescription ParseModelDescription(std::string_view json_text, const std::string& source);

// Reads and parses a description file; IoError when it cannot be read.
ModelDescription LoadModelDescription(const std::filesystem::path& path);

// The model search path: each of `model_dirs` (the caller's folders, e.g. the command line's),
// then each folder of the environment variable WOC_MODEL_PATH (separated by ':'), then "models"
// (relative, so in the working directory at the time of the lookup), then ShippedModelFolder()
// when there is one. Relative folders stay relative.
std::vector<std::filesystem::path> DefaultModelSearchPath(
    const std::vector<std::filesystem::path>& model_dirs = {});

// The model descriptions this woc ships: the source tree's models/ folder when the library runs
// from its build tree, else <prefix>/share/woc/models of the installation the library was loaded
// from (found from the library file's own location, so a moved installation still finds its
// descriptions). Empty when the library's location cannot be found.
std::filesystem::path ShippedModelFolder();

// The first "<name>.json" in `search_dirs`. Throws InputError for a name that is not a plain
// name, IoError naming the folders searched (and the descriptions found there) when none has it.
std::filesystem::path FindModelDescription(const std::string& name,
                                           const std::vector<std::filesystem::path>& search_dirs);

// A file found in the search path and verified.
struct ResolvedFile {
  ModelFile spec;
  std::filesystem::path path;
  std::string sha256;        // Computed from the content.
  std::string verified_by;   // "sha256", "sha1" (published SHA-1 matched) or "size" / "none".
  std::string content;       // The bytes hashed; the network is loaded from them, not re-read.
};

struct ResolvedModel {
  ModelDescription description;
  size_t variant_index = 0;          // Index into description.variants.
  std::vector<ResolvedFile> files;   // Config and weights, and labels when found.
  std::string model_sha256;          // See ModelSha256.
  std::vector<std::string> warnings;  // E.g. files whose SHA-256 the description does not know.

  const ModelVariant& variant() const { return description.variants[variant_index]; }
  // The file with `role`, or nullptr.
  const ResolvedFile* File(ModelFileRole role) const;
};

// Reads `path` once, checks its size and digest against `spec` (SHA-256, or the published SHA-1
// when the SHA-256 is unknown; a warning is logged and appended to `warnings` then) and returns
// it with its content. `spec_key` is where `spec` is in the description (e.g. "files[1]"), for
// messages. Throws InputError naming the file, the key and expected vs found on a mismatch,
// IoError when it cannot be read.
ResolvedFile VerifyModelFile(const ModelFile& spec, const std::filesystem::path& path,
                             const ModelDescription& description, const std::string& spec_key,
                             std::vector<std::string>* warnings = nullptr);

// SHA-256 over the digests of the files that determine the features (config and weights, not
// labels): the hash of "config <sha256>\n" (when there is a config) followed by
// "weights <sha256>\n".
std::string ModelSha256(const std::vector<ResolvedFile>& files);

// Chooses the variant to load (the first whose framework this OpenCV reads and whose config and
// weights files are all found in `search_dirs`; the first folder holding a file name wins), then
// reads each of its files once, checks size and SHA-256 (or the published SHA-1) and keeps the
// content in memory. Labels are verified when found and skipped when not.
// Throws IoError naming the description, the missing files and the folders searched when no
// variant is complete; InputError naming the file, the description key and expected vs found
// for a size or digest mismatch.
ResolvedModel ResolveModel(const ModelDescription& description,
                           const std::vector<std::filesystem::path>& search_dirs);

// SHA-1 (FIPS 180-4) of a byte string as 40 lower-case hex digits: only to check files whose
// publisher gives no SHA-256.
std::string Sha1Hex(std::string_view data);

}  // namespace woc
