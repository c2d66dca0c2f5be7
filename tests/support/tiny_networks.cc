#include "tiny_networks.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <opencv2/core.hpp>
#include <random>
#include <sstream>
#include <stdexcept>

#include "woc/runtime/base/sha256.h"

namespace woc::testing {
namespace {

constexpr int kWireVarint = 0;
constexpr int kWireLengthDelimited = 2;
constexpr int kWireFixed32 = 5;

// caffe.proto field numbers.
constexpr int kNetName = 1;
constexpr int kNetLayer = 100;
constexpr int kLayerName = 1;
constexpr int kLayerType = 2;
constexpr int kLayerBottom = 3;
constexpr int kLayerTop = 4;
constexpr int kLayerBlobs = 7;
constexpr int kBlobData = 5;
constexpr int kBlobShape = 7;
constexpr int kBlobShapeDim = 1;

// onnx.proto field numbers.
constexpr int kModelIrVersion = 1;
constexpr int kModelProducerName = 2;
constexpr int kModelGraph = 7;
constexpr int kModelOpsetImport = 8;
constexpr int kOpsetVersion = 2;
constexpr int kGraphNode = 1;
constexpr int kGraphName = 2;
constexpr int kGraphInitializer = 5;
constexpr int kGraphInput = 11;
constexpr int kGraphOutput = 12;
constexpr int kNodeInput = 1;
constexpr int kNodeOutput = 2;
constexpr int kNodeOpType = 4;
constexpr int kNodeAttribute = 5;
constexpr int kAttributeName = 1;
constexpr int kAttributeInt = 3;
constexpr int kAttributeInts = 8;
constexpr int kAttributeType = 20;
constexpr int kAttributeTypeInt = 2;
constexpr int kAttributeTypeInts = 7;
constexpr int kTensorDims = 1;
constexpr int kTensorDataType = 2;
constexpr int kTensorName = 8;
constexpr int kTensorRawData = 9;
constexpr int kTensorTypeFloat = 1;
constexpr int kValueInfoName = 1;
constexpr int kValueInfoType = 2;
constexpr int kTypeTensorType = 1;
constexpr int kTypeTensorElemType = 1;
constexpr int kTypeTensorShape = 2;
constexpr int kShapeDim = 1;
constexpr int kDimValue = 1;
constexpr int kDimParam = 2;

std::vector<float> RandomValues(std::mt19937& random, size_t count) {
  std::uniform_real_distribution<float> uniform(-0.5f, 0.5f);
  std::vector<float> values(count);
  for (float& value : values) value = uniform(random);
  return values;
}

ProtoWriter CaffeBlob(const std::vector<int64_t>& shape, const std::vector<float>& data) {
  ProtoWriter blob_shape;
  blob_shape.PackedVarints(kBlobShapeDim, shape);
  ProtoWriter blob;
  blob.Message(kBlobShape, blob_shape);
  blob.PackedFloats(kBlobData, data);
  return blob;
}

ProtoWriter CaffeLayer(const std::string& name,
                       const std::string& type,
                       const std::string& bottom,
                       const std::string& top,
                       const std::vector<ProtoWriter>& blobs) {
  ProtoWriter layer;
  layer.Bytes(kLayerName, name);
  layer.Bytes(kLayerType, type);
  layer.Bytes(kLayerBottom, bottom);
  layer.Bytes(kLayerTop, top);
  for (const ProtoWriter& blob : blobs) layer.Message(kLayerBlobs, blob);
  return layer;
}

ProtoWriter OnnxTensor(const std::string& name,
                       const std::vector<int64_t>& dims,
                       const std::vector<float>& data) {
  ProtoWriter tensor;
  for (const int64_t dim : dims) tensor.Varint(kTensorDims, static_cast<uint64_t>(dim));
  tensor.Varint(kTensorDataType, kTensorTypeFloat);
  tensor.Bytes(kTensorName, name);
  std::string raw(data.size() * sizeof(float), '\0');
  std::memcpy(raw.data(), data.data(), raw.size());  // Little-endian on every target woc has.
  tensor.Bytes(kTensorRawData, raw);
  return tensor;
}

ProtoWriter OnnxIntAttribute(const std::string& name, int64_t value) {
  ProtoWriter attribute;
  attribute.Bytes(kAttributeName, name);
  attribute.Varint(kAttributeType, kAttributeTypeInt);
  attribute.Varint(kAttributeInt, static_cast<uint64_t>(value));
  return attribute;
}

ProtoWriter OnnxIntsAttribute(const std::string& name, const std::vector<int64_t>& values) {
  ProtoWriter attribute;
  attribute.Bytes(kAttributeName, name);
  attribute.Varint(kAttributeType, kAttributeTypeInts);
  for (const int64_t value : values) attribute.Varint(kAttributeInts, static_cast<uint64_t>(value));
  return attribute;
}

ProtoWriter OnnxNode(const std::string& op_type,
                     const std::vector<std::string>& inputs,
                     const std::string& output,
                     const std::vector<ProtoWriter>& attributes = {}) {
  ProtoWriter node;
  for (const std::string& input : inputs) node.Bytes(kNodeInput, input);
  node.Bytes(kNodeOutput, output);
  node.Bytes(kNodeOpType, op_type);
  for (const ProtoWriter& attribute : attributes) node.Message(kNodeAttribute, attribute);
  return node;
}

// A float tensor value; an empty string in `dims` is the symbolic batch dimension.
ProtoWriter OnnxValueInfo(const std::string& name, const std::vector<std::string>& dims) {
  ProtoWriter shape;
  for (const std::string& dim : dims) {
    ProtoWriter dimension;
    if (dim.empty()) {
      dimension.Bytes(kDimParam, "N");
    } else {
      dimension.Varint(kDimValue, std::stoull(dim));
    }
    shape.Message(kShapeDim, dimension);
  }
  ProtoWriter tensor_type;
  tensor_type.Varint(kTypeTensorElemType, kTensorTypeFloat);
  tensor_type.Message(kTypeTensorShape, shape);
  ProtoWriter type;
  type.Message(kTypeTensorType, tensor_type);
  ProtoWriter value_info;
  value_info.Bytes(kValueInfoName, name);
  value_info.Message(kValueInfoType, type);
  return value_info;
}

}  // namespace

void ProtoWriter::Tag(int field, int wire_type) {
  RawVarint((static_cast<uint64_t>(field) << 3) | static_cast<uint64_t>(wire_type));
}

void ProtoWriter::RawVarint(uint64_t value) {
  while (value >= 0x80) {
    bytes_.push_back(static_cast<char>((value & 0x7F) | 0x80));
    value >>= 7;
  }
  bytes_.push_back(static_cast<char>(value));
}

void ProtoWriter::Varint(int field, uint64_t value) {
  Tag(field, kWireVarint);
  RawVarint(value);
}

void ProtoWriter::Float(int field, float value) {
  Tag(field, kWireFixed32);
  char raw[4];
  std::memcpy(raw, &value, 4);
  bytes_.append(raw, 4);
}

void ProtoWriter::Bytes(int field, std::string_view bytes) {
  Tag(field, kWireLengthDelimited);
  RawVarint(bytes.size());
  bytes_.append(bytes);
}

void ProtoWriter::PackedFloats(int field, const std::vector<float>& values) {
  std::string raw(values.size() * sizeof(float), '\0');
  std::memcpy(raw.data(), values.data(), raw.size());
  Bytes(field, raw);
}

void ProtoWriter::PackedVarints(int field, const std::vector<int64_t>& values) {
  ProtoWriter packed;
  for (const int64_t value : values) packed.RawVarint(static_cast<uint64_t>(value));
  Bytes(field, packed.str());
}

TinyNetwork TinyNetwork::Random(uint32_t seed) {
  std::mt19937 random(seed);
  TinyNetwork net;
  net.conv_weights = RandomValues(random, static_cast<size_t>(net.conv_filters * net.channels * 9));
  net.conv_bias = RandomValues(random, static_cast<size_t>(net.conv_filters));
  net.fc7_weights = RandomValues(random, static_cast<size_t>(net.fc7_outputs * net.fc7_inputs()));
  net.fc7_bias = RandomValues(random, static_cast<size_t>(net.fc7_outputs));
  net.fc8_weights = RandomValues(random, static_cast<size_t>(net.fc8_outputs * net.fc7_outputs));
  net.fc8_bias = RandomValues(random, static_cast<size_t>(net.fc8_outputs));
  return net;
}

std::string TinyNetwork::CaffePrototxt(bool with_fc7) const {
  std::ostringstream text;
  text
      << "name: \"tiny\"\n"
      << "input: \"data\"\n"
      << "input_shape { dim: 1 dim: " << channels << " dim: " << height << " dim: " << width
      << " }\n"
      << "layer {\n  name: \"conv1\"\n  type: \"Convolution\"\n  bottom: \"data\"\n"
      << "  top: \"conv1\"\n  convolution_param { num_output: " << conv_filters
      << " kernel_size: 3 pad: 1 stride: 1 }\n}\n"
      << "layer {\n  name: \"relu1\"\n  type: \"ReLU\"\n  bottom: \"conv1\"\n  top: \"conv1\"\n}\n";
  if (!with_fc7) return text.str();
  text
      << "layer {\n  name: \"fc7\"\n  type: \"InnerProduct\"\n  bottom: \"conv1\"\n  top: \"fc7\"\n"
      << "  inner_product_param { num_output: " << fc7_outputs << " }\n}\n"
      << "layer {\n  name: \"relu7\"\n  type: \"ReLU\"\n  bottom: \"fc7\"\n  top: \"fc7\"\n}\n"
      << "layer {\n  name: \"fc8\"\n  type: \"InnerProduct\"\n  bottom: \"fc7\"\n  top: \"fc8\"\n"
      << "  inner_product_param { num_output: " << fc8_outputs << " }\n}\n"
      << "layer {\n  name: \"prob\"\n  type: \"Softmax\"\n  bottom: \"fc8\"\n  top: \"prob\"\n}\n";
  return text.str();
}

std::string TinyNetwork::CaffeModel() const {
  ProtoWriter net;
  net.Bytes(kNetName, "tiny");
  net.Message(kNetLayer,
              CaffeLayer("conv1",
                         "Convolution",
                         "data",
                         "conv1",
                         {CaffeBlob({conv_filters, channels, 3, 3}, conv_weights),
                          CaffeBlob({conv_filters}, conv_bias)}));
  net.Message(kNetLayer, CaffeLayer("relu1", "ReLU", "conv1", "conv1", {}));
  net.Message(kNetLayer,
              CaffeLayer("fc7",
                         "InnerProduct",
                         "conv1",
                         "fc7",
                         {CaffeBlob({fc7_outputs, fc7_inputs()}, fc7_weights),
                          CaffeBlob({fc7_outputs}, fc7_bias)}));
  net.Message(kNetLayer, CaffeLayer("relu7", "ReLU", "fc7", "fc7", {}));
  net.Message(kNetLayer,
              CaffeLayer("fc8",
                         "InnerProduct",
                         "fc7",
                         "fc8",
                         {CaffeBlob({fc8_outputs, fc7_outputs}, fc8_weights),
                          CaffeBlob({fc8_outputs}, fc8_bias)}));
  net.Message(kNetLayer, CaffeLayer("prob", "Softmax", "fc8", "prob", {}));
  return net.str();
}

std::string TinyNetwork::Onnx() const {
  ProtoWriter graph;
  graph.Message(kGraphNode,
                OnnxNode("Conv",
                         {"data", "conv1_w", "conv1_b"},
                         "conv1_1",
                         {OnnxIntsAttribute("kernel_shape", {3, 3}),
                          OnnxIntsAttribute("pads", {1, 1, 1, 1}),
                          OnnxIntsAttribute("strides", {1, 1})}));
  graph.Message(kGraphNode, OnnxNode("Relu", {"conv1_1"}, "conv1_2"));
  graph.Message(kGraphNode,
                OnnxNode("Flatten", {"conv1_2"}, "flat_1", {OnnxIntAttribute("axis", 1)}));
  graph.Message(
      kGraphNode,
      OnnxNode("Gemm", {"flat_1", "fc7_w", "fc7_b"}, "fc7_1", {OnnxIntAttribute("transB", 1)}));
  graph.Message(kGraphNode, OnnxNode("Relu", {"fc7_1"}, "fc7_2"));
  graph.Message(
      kGraphNode,
      OnnxNode("Gemm", {"fc7_2", "fc8_w", "fc8_b"}, "fc8_1", {OnnxIntAttribute("transB", 1)}));
  graph.Message(kGraphNode,
                OnnxNode("Softmax", {"fc8_1"}, "prob_1", {OnnxIntAttribute("axis", 1)}));
  graph.Bytes(kGraphName, "tiny");
  graph.Message(kGraphInitializer,
                OnnxTensor("conv1_w", {conv_filters, channels, 3, 3}, conv_weights));
  graph.Message(kGraphInitializer, OnnxTensor("conv1_b", {conv_filters}, conv_bias));
  graph.Message(kGraphInitializer, OnnxTensor("fc7_w", {fc7_outputs, fc7_inputs()}, fc7_weights));
  graph.Message(kGraphInitializer, OnnxTensor("fc7_b", {fc7_outputs}, fc7_bias));
  graph.Message(kGraphInitializer, OnnxTensor("fc8_w", {fc8_outputs, fc7_outputs}, fc8_weights));
  graph.Message(kGraphInitializer, OnnxTensor("fc8_b", {fc8_outputs}, fc8_bias));
  graph.Message(
      kGraphInput,
      OnnxValueInfo("data",
                    {"", std::to_string(channels), std::to_string(height), std::to_string(width)}));
  graph.Message(kGraphOutput, OnnxValueInfo("prob_1", {"", std::to_string(fc8_outputs)}));

  ProtoWriter opset;
  opset.Varint(kOpsetVersion, 11);
  ProtoWriter model;
  model.Varint(kModelIrVersion, 6);
  model.Bytes(kModelProducerName, "woc-tests");
  model.Message(kModelGraph, graph);
  model.Message(kModelOpsetImport, opset);
  return model.str();
}

TinyNetworkOutputs TinyNetwork::Forward(const std::vector<float>& input_chw) const {
  if (input_chw.size() != static_cast<size_t>(channels * height * width)) {
    throw std::invalid_argument("TinyNetwork::Forward: input has the wrong size");
  }
  TinyNetworkOutputs out;
  out.conv1.assign(static_cast<size_t>(conv_filters * height * width), 0.0f);
  for (int f = 0; f < conv_filters; ++f) {
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        double sum = conv_bias[f];
        for (int c = 0; c < channels; ++c) {
          for (int ky = 0; ky < 3; ++ky) {
            for (int kx = 0; kx < 3; ++kx) {
              const int iy = y + ky - 1;
              const int ix = x + kx - 1;
              if (iy < 0 || iy >= height || ix < 0 || ix >= width) continue;
              sum += double{conv_weights[((f * channels + c) * 3 + ky) * 3 + kx]} *
                     input_chw[(c * height + iy) * width + ix];
            }
          }
        }
        out.conv1[(f * height + y) * width + x] = static_cast<float>(sum);
      }
    }
  }
  out.relu1 = out.conv1;
  for (float& value : out.relu1) value = std::max(value, 0.0f);

  out.fc7.assign(static_cast<size_t>(fc7_outputs), 0.0f);
  for (int o = 0; o < fc7_outputs; ++o) {
    double sum = fc7_bias[o];
    for (int i = 0; i < fc7_inputs(); ++i)
      sum += double{fc7_weights[o * fc7_inputs() + i]} * out.relu1[i];
    out.fc7[o] = static_cast<float>(sum);
  }
  out.relu7 = out.fc7;
  for (float& value : out.relu7) value = std::max(value, 0.0f);

  out.fc8.assign(static_cast<size_t>(fc8_outputs), 0.0f);
  for (int o = 0; o < fc8_outputs; ++o) {
    double sum = fc8_bias[o];
    for (int i = 0; i < fc7_outputs; ++i)
      sum += double{fc8_weights[o * fc7_outputs + i]} * out.relu7[i];
    out.fc8[o] = static_cast<float>(sum);
  }
  const float max_logit = *std::max_element(out.fc8.begin(), out.fc8.end());
  double total = 0;
  for (const float logit : out.fc8) total += std::exp(double{logit} - max_logit);
  for (const float logit : out.fc8) {
    out.prob.push_back(static_cast<float>(std::exp(double{logit} - max_logit) / total));
  }
  return out;
}

void WriteBinaryFile(const std::filesystem::path& path, std::string_view content) {
  if (path.has_parent_path()) std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

nlohmann::json TinyModelDescription(const TinyModelFiles& files,
                                    const TinyNetwork& net,
                                    const std::string& name) {
  const auto file_entry = [](const char* role, const std::filesystem::path& path) {
    return nlohmann::json{{"role", role},
                          {"file", path.filename().string()},
                          {"sha256", Sha256OfFile(path)},
                          {"size", std::filesystem::file_size(path)}};
  };
  const auto layer =
      [](const char* layer_name, const char* blob, const char* pooling, int dimension) {
        return nlohmann::json{
            {"name", layer_name}, {"blob", blob}, {"pooling", pooling}, {"dimension", dimension}};
      };
  nlohmann::json description = {
      {"name", name},
      {"summary", "a tiny test network"},
      {"framework", "caffe"},
      {"files", {file_entry("config", files.prototxt), file_entry("weights", files.caffemodel)}},
      {"input", {{"width", net.width}, {"height", net.height}}},
      {"preprocessing",
       {{"resize", "stretch"},
        {"mean", {kTinyMean[0], kTinyMean[1], kTinyMean[2]}},
        {"scale", kTinyScale},
        {"channel_order", "bgr"}}},
      {"layers",
       {layer("fc7", "relu7", "none", net.fc7_outputs),
        layer("fc7_pre_relu", "fc7", "none", net.fc7_outputs),
        layer("conv1", "relu1", "none", net.fc7_inputs()),
        layer("conv1_mean", "relu1", "spatial_mean", net.conv_filters),
        layer("conv1_max", "relu1", "spatial_max", net.conv_filters),
        layer("prob", "prob", "none", net.fc8_outputs)}},
      {"default_layer", "fc7"},
      {"alternatives",
       {{{"name", "onnx"},
         {"framework", "onnx"},
         {"files", {file_entry("weights", files.onnx)}},
         {"blobs",
          {{"fc7", "fc7_2"},
           {"fc7_pre_relu", "fc7_1"},
           {"conv1", "conv1_2"},
           {"conv1_mean", "conv1_2"},
           {"conv1_max", "conv1_2"},
           {"prob", "prob_1"}}}}}}};
  return description;
}

TinyModelFiles WriteTinyModel(const std::filesystem::path& dir,
                              const TinyNetwork& net,
                              const std::string& name) {
  TinyModelFiles files;
  files.dir = dir;
  files.prototxt = dir / (name + ".prototxt");
  files.caffemodel = dir / (name + ".caffemodel");
  files.onnx = dir / (name + ".onnx");
  files.description = dir / (name + ".json");
  WriteBinaryFile(files.prototxt, net.CaffePrototxt());
  WriteBinaryFile(files.caffemodel, net.CaffeModel());
  WriteBinaryFile(files.onnx, net.Onnx());
  WriteBinaryFile(files.description, TinyModelDescription(files, net, name).dump(2));
  return files;
}

std::string RandomCaffeNetWeights() {
  struct Layer {
    const char* name;
    const char* type;
    std::vector<int64_t> weights;
    int64_t outputs;
  };
  const std::vector<Layer> layers = {
      {"conv1", "Convolution", {96, 3, 11, 11}, 96},
      {"conv2", "Convolution", {256, 48, 5, 5}, 256},
      {"conv3", "Convolution", {384, 256, 3, 3}, 384},
      {"conv4", "Convolution", {384, 192, 3, 3}, 384},
      {"conv5", "Convolution", {256, 192, 3, 3}, 256},
      {"fc6", "InnerProduct", {4096, 9216}, 4096},
      {"fc7", "InnerProduct", {4096, 4096}, 4096},
      {"fc8", "InnerProduct", {1000, 4096}, 1000},
  };
  cv::RNG rng(7);
  const auto blob = [&rng](const std::vector<int64_t>& shape) {
    int64_t count = 1;
    for (const int64_t dim : shape) count *= dim;
    std::vector<float> values(static_cast<size_t>(count));
    cv::Mat view(1, static_cast<int>(count), CV_32F, values.data());
    rng.fill(view, cv::RNG::UNIFORM, -0.01, 0.01);
    ProtoWriter blob_shape;
    blob_shape.PackedVarints(1, shape);
    ProtoWriter message;
    message.Message(7, blob_shape);   // BlobProto.shape
    message.PackedFloats(5, values);  // BlobProto.data
    return message;
  };
  ProtoWriter net;
  net.Bytes(1, "CaffeNet");  // NetParameter.name
  for (const Layer& layer : layers) {
    ProtoWriter message;
    message.Bytes(1, layer.name);             // LayerParameter.name
    message.Bytes(2, layer.type);             // LayerParameter.type
    message.Message(7, blob(layer.weights));  // LayerParameter.blobs
    message.Message(7, blob({layer.outputs}));
    net.Message(100, message);  // NetParameter.layer
  }
  return net.str();
}

nlohmann::json WithTinyRecipes(nlohmann::json json) {
  json["recipes"] = {
      {"conv1+fc7",
       {{"parts",
         {{{"layer", "conv1_max"}, {"pooling", "pyramid:1,2"}, {"l2", true}},
          {{"layer", "fc7"}, {"pooling", "none"}}}},
        {"dimension", 25},
        {"note", "a test"}}},
      {"conv1-meanmax",
       {{"parts", {{{"layer", "conv1"}, {"pooling", "mean+max"}}}}, {"dimension", 8}}},
      {"fc7-flip",
       {{"parts", {{{"layer", "fc7"}, {"pooling", "none"}, {"l2", false}}}},
        {"flip_average", true},
        {"dimension", 5}}},
      {"fc7-flip-l2",
       {{"parts", {{{"layer", "fc7"}, {"pooling", "none"}, {"l2", true}}}},
        {"flip_average", true},
        {"dimension", 5}}}};
  return json;
}

}  // namespace woc::testing
