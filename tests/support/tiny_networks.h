// Small networks with known weights, written by the tests themselves in the file formats OpenCV
// reads: a Caffe prototxt + caffemodel and an ONNX model of the same net, plus a reference
// forward pass in plain loops to check what OpenCV computes.
//
// The protocol-buffer files are written with a minimal wire-format encoder (no protobuf
// library): varints, fixed 32-bit floats, length-delimited strings and sub-messages, packed
// repeated fields. Field numbers are those of caffe.proto and onnx.proto.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace woc::testing {

// Protocol-buffer wire format, enough for NetParameter / LayerParameter / BlobProto and
// ModelProto / GraphProto / NodeProto / TensorProto.
class ProtoWriter {
 public:
  void Varint(int field, uint64_t value);
  void Float(int field, float value);                     // Wire type 5 (fixed 32 bits).
  void Bytes(int field, std::string_view bytes);          // Strings and embedded messages.
  void Message(int field, const ProtoWriter& message) { Bytes(field, message.str()); }
  void PackedFloats(int field, const std::vector<float>& values);
  void PackedVarints(int field, const std::vector<int64_t>& values);

  const std::string& str() const { return bytes_; }

 private:
  void Tag(int field, int wire_type);
  void RawVarint(uint64_t value);

  std::string bytes_;
};

// Outputs of TinyNetwork::Forward, each as a flat vector in C,H,W order.
struct TinyNetworkOutputs {
  std::vector<float> conv1;  // conv_filters x height x width, before the ReLU.
  std::vector<float> relu1;  // max(0, conv1).
  std::vector<float> fc7;    // fc7_outputs, the inner product before the ReLU.
  std::vector<float> relu7;  // max(0, fc7): what Caffe's blob "fc7" holds after a forward pass.
  std::vector<float> fc8;    // fc8_outputs.
  std::vector<float> prob;   // softmax(fc8).
};

// data (channels x height x width)
//   -> conv1 (3x3, stride 1, pad 1, conv_filters) -> relu1 (in place)
//   -> fc7 (inner product, fc7_outputs) -> relu7 (in place)
//   -> fc8 (inner product, fc8_outputs) -> prob (softmax)
//
// In the ONNX form the values are named the way Caffe2's exporter names them, so a model
// description has to map layer names to other blob names: conv1_1 (Conv), conv1_2 (Relu),
// flat_1 (Flatten), fc7_1 (Gemm), fc7_2 (Relu), fc8_1 (Gemm), prob_1 (Softmax).
struct TinyNetwork {
  int channels = 3;
  int height = 6;
  int width = 6;
  int conv_filters = 4;
  int fc7_outputs = 5;
  int fc8_outputs = 3;
  std::vector<float> conv_weights;  // conv_filters x channels x 3 x 3.
  std::vector<float> conv_bias;     // conv_filters.
  std::vector<float> fc7_weights;   // fc7_outputs x (conv_filters * height * width).
  std::vector<float> fc7_bias;      // fc7_outputs.
  std::vector<float> fc8_weights;   // fc8_outputs x fc7_outputs.
  std::vector<float> fc8_bias;      // fc8_outputs.

  // Weights drawn uniformly from [-0.5, 0.5] with a fixed seed.
  static TinyNetwork Random(uint32_t seed);

  int fc7_inputs() const { return conv_filters * height * width; }

  // The deploy prototxt. Without fc7, the net ends at relu1 (for "prototxt without the layer").
  std::string CaffePrototxt(bool with_fc7 = true) const;
  // The binary NetParameter with every layer's blobs.
  std::string CaffeModel() const;
  // The same net as an ONNX model (opset 11). The batch dimension is symbolic ("N").
  std::string Onnx() const;

  // Reference forward pass in plain loops on one input in C,H,W order (already preprocessed).
  TinyNetworkOutputs Forward(const std::vector<float>& input_chw) const;
};

// Writes `content` to `path` in binary mode, creating parent folders.
void WriteBinaryFile(const std::filesystem::path& path, std::string_view content);

// The files of a tiny model written by WriteTinyModel.
struct TinyModelFiles {
  std::filesystem::path dir;
  std::filesystem::path prototxt;     // <name>.prototxt
  std::filesystem::path caffemodel;   // <name>.caffemodel
  std::filesystem::path onnx;         // <name>.onnx
  std::filesystem::path description;  // <name>.json
};

// Preprocessing of the tiny model's description: input = (pixel - mean[c]) * kTinyScale, with
// channels in BGR order.
inline constexpr float kTinyMean[3] = {10.0f, 20.0f, 30.0f};
inline constexpr float kTinyScale = 0.01f;

// The model description of the files in `files` (SHA-256 and sizes of the files as they are on
// disk now): Caffe primary, ONNX alternative "onnx", input width x height of `net`, stretch, BGR,
// mean kTinyMean, scale kTinyScale, and these layers:
//   fc7 (blob relu7, 5, default), fc7_pre_relu (blob fc7, 5), conv1 (relu1, none, 144),
//   conv1_mean / conv1_max (relu1, spatial_mean / spatial_max, 4), prob (prob, 3);
// the ONNX alternative maps them to fc7_2, fc7_1, conv1_2 and prob_1.
nlohmann::json TinyModelDescription(const TinyModelFiles& files, const TinyNetwork& net,
                                    const std::string& name = "tiny");

// `json` (a TinyModelDescription) with four recipes on the tiny network's blobs (relu1 is
// 4 x 6 x 6, relu7 has 5 values), in name order:
//   conv1+fc7      conv1_max as pyramid:1,2 with l2, then fc7 as none (25), note "a test";
//   conv1-meanmax  conv1 as mean+max (8);
//   fc7-flip       fc7 as none, "l2": false written out, flip_average (5);
//   fc7-flip-l2    fc7 as none with l2, flip_average (5).
nlohmann::json WithTinyRecipes(nlohmann::json json);

// Writes <name>.prototxt, <name>.caffemodel, <name>.onnx and <name>.json into `dir`.
TinyModelFiles WriteTinyModel(const std::filesystem::path& dir, const TinyNetwork& net,
                              const std::string& name = "tiny");

// A caffemodel for models/bvlc_reference_caffenet_deploy.prototxt (the real CaffeNet, ~61 M
// parameters, 233 MB) with uniform random weights in [-0.01, 0.01] from a fixed seed: what the
// benchmarks time, since BVLC's weights cannot be downloaded here.
std::string RandomCaffeNetWeights();

}  // namespace woc::testing
