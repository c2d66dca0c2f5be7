#include "woc/runtime/features/onednn_network.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <new>
#include <oneapi/dnnl/dnnl.hpp>
#include <opencv2/dnn.hpp>
#include <opencv2/dnn/all_layers.hpp>
#include <optional>
#include <set>
#include <unordered_map>

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/threading.h"

// GNU OpenMP, which Debian's oneDNN runs on. Declared here rather than through omp.h, which
// clang (the fuzz build) only has with its own OpenMP runtime.
extern "C" {
int omp_get_max_threads(void);
void omp_set_num_threads(int count);
}

namespace woc {
namespace {

using dnnl::memory;
using Dims = memory::dims;
using Tag = memory::format_tag;
using DataType = memory::data_type;

// Thrown while planning when a layer cannot run here; Create() turns it into the reason.
struct Unsupported {
  std::string reason;
};

// A layer of OpenCV's graph, with its place in it.
struct GraphLayer {
  cv::Ptr<cv::dnn::Layer> layer;
  std::vector<int> inputs;     // Layer ids.
  std::vector<int> consumers;  // Layer ids of the needed layers that read this one.
  std::vector<int> shape;      // Output shape at batch 1.
};

// One primitive to run (or none, for layers that pass their input on), independent of the batch
// size. Weights are plain (oihw / goihw / oi...) with any BatchNorm already folded in.
struct Step {
  enum class Kind { kInput, kConvolution, kInnerProduct, kPooling, kLrn, kEltwise, kSoftmax, kConcat };
  Kind kind = Kind::kInput;
  std::string name;            // The OpenCV layers it covers, joined by '+'.
  std::vector<int> inputs;     // Step indices.
  std::vector<int> shape;      // Output shape at batch 1 (OpenCV's).
  // Convolution and inner product.
  std::vector<float> weights;
  Dims weight_dims;
  Tag weight_tag = Tag::undef;
  std::vector<float> bias;
  bool has_activation = false;
  float activation_slope = 0;  // 0 = ReLU, else leaky ReLU.
  // Convolution and pooling (kernel: pooling only; a convolution's is in its weights).
  Dims kernel, strides, dilates, pad_l, pad_r;
  // Pooling, eltwise, LRN, softmax.
  dnnl::algorithm algorithm = dnnl::algorithm::undef;
  int lrn_size = 0;
  float lrn_alpha = 0, lrn_beta = 0, lrn_k = 0;
  bool log_softmax = false;
  // Set once the steps are built (MarkSignsAndQuantizable).
  bool non_negative = false;  // No output value can be negative (after a ReLU, a softmax...).
  bool quantizable = false;   // A convolution or inner product that does not read the input.
  // int8 (QuantizeStep): int8 input = round(input * input_scale); weights per output channel
  // likewise with weight_scales, kept in their plain layout for the plans of later batch sizes.
  bool quantized = false;
  float input_scale = 0;
  // Writes its output as int8 in the scale of the quantized steps that read it (directly, or
  // through a max pooling, which works on int8 too), so no FP32 round trip lies between them.
  bool int8_output = false;
  float output_scale = 1;
  std::vector<float> weight_scales;
  std::vector<int8_t> quantized_weights;
};

std::string ShapeText(const std::vector<int>& shape) {
  std::string text;
  for (const int dim : shape) text += (text.empty() ? "" : "x") + std::to_string(dim);
  return text;
}

Dims ToDims(const std::vector<int>& shape, int batch) {
  Dims dims(shape.begin(), shape.end());
  dims[0] = batch;
  return dims;
}

Tag PlainTag(size_t rank) {
  switch (rank) {
    case 2: return Tag::nc;
    case 3: return Tag::ncw;
    case 4: return Tag::nchw;
    default: return Tag::undef;
  }
}

std::vector<float> BlobValues(const cv::Mat& blob) {
  WOC_CHECK(blob.type() == CV_32F && blob.isContinuous(), "OpenCV keeps weights as CV_32F");
  const float* data = blob.ptr<float>();
  return std::vector<float>(data, data + blob.total());
}

// The graph between the network input and the requested layers, read from OpenCV.
class GraphReader {
 public:
  GraphReader(const cv::dnn::Net& net, const std::vector<int>& input_shape) : net_(net) {
    std::vector<int> ids;
    std::vector<std::vector<cv::dnn::MatShape>> in_shapes, out_shapes;
    try {
      net.getLayersShapes(cv::dnn::MatShape(input_shape), ids, in_shapes, out_shapes);
    } catch (const cv::Exception& error) {
      throw Unsupported{"OpenCV cannot infer the layer shapes: " + error.msg};
    }
    for (size_t i = 0; i < ids.size(); ++i) {
      if (out_shapes[i].size() != 1) continue;  // Checked when such a layer is needed.
      shapes_[ids[i]] = out_shapes[i][0];
    }
  }

  // Every layer the outputs depend on, by id (ascending ids are a topological order for the
  // importers OpenCV has: a layer is added after its inputs).
  std::map<int, GraphLayer> NeededLayers(const std::vector<int>& output_ids) {
    std::map<int, GraphLayer> layers;
    std::vector<int> pending = output_ids;
    while (!pending.empty()) {
      const int id = pending.back();
      pending.pop_back();
      if (layers.count(id) != 0) continue;
      GraphLayer& layer = layers[id];
      layer.layer = net_.getLayer(id);
      if (shapes_.count(id) == 0) {
        throw Unsupported{"layer " + layer.layer->name + " (" + layer.layer->type +
                          ") has more than one output"};
      }
      layer.shape = shapes_.at(id);
      if (id == 0) continue;  // The network input.
      for (const cv::Ptr<cv::dnn::Layer>& input : net_.getLayerInputs(id)) {
        const int input_id = net_.getLayerId(input->name);
        if (input_id >= id) {
          throw Unsupported{"layer " + layer.layer->name + " reads a later layer"};
        }
        layer.inputs.push_back(input_id);
        pending.push_back(input_id);
      }
    }
    for (auto& [id, layer] : layers) {
      for (const int input : layer.inputs) layers[input].consumers.push_back(id);
    }
    return layers;
  }

 private:
  const cv::dnn::Net& net_;
  std::map<int, std::vector<int>> shapes_;
};

// Turns the needed OpenCV layers into steps, fusing BatchNorm and activations where the
// intermediate blobs are read by nothing else.
class StepBuilder {
 public:
  StepBuilder(std::map<int, GraphLayer> layers, std::set<int> requested)
      : layers_(std::move(layers)), requested_(std::move(requested)) {}

  std::vector<Step> Build() {
    for (auto& [id, layer] : layers_) {
      if (absorbed_.count(id) != 0) continue;  // Fused into an earlier step.
      AddLayer(id, layer);
    }
    return std::move(steps_);
  }

  // The step whose output is layer `id`'s output.
  int StepOf(int id) const { return step_of_.at(id); }

 private:
  [[noreturn]] static void Refuse(const GraphLayer& layer, const std::string& why) {
    throw Unsupported{"layer " + layer.layer->name + " (" + layer.layer->type + "): " + why};
  }

  int InputStep(const GraphLayer& layer, size_t index = 0) const {
    return step_of_.at(layer.inputs.at(index));
  }

  // A step of `kind` for `layer`: its name, its first input and its output shape (which a fused
  // step replaces with that of its last layer, FinishFused).
  Step StepFor(Step::Kind kind, const GraphLayer& layer) const {
    Step step;
    step.kind = kind;
    step.name = layer.layer->name;
    step.inputs = {InputStep(layer)};
    step.shape = layer.shape;
    return step;
  }

  const std::vector<int>& InputShape(const GraphLayer& layer, size_t index = 0) const {
    return layers_.at(layer.inputs.at(index)).shape;
  }

  void AddLayer(int id, GraphLayer& layer) {
    const std::string& type = layer.layer->type;
    if (id == 0) return AddInput(id, layer);
    if (layer.inputs.empty()) Refuse(layer, "it has no input");
    if (type == "Dropout" || type == "Identity" || type == "Split") {
      step_of_[id] = InputStep(layer);  // Passes its input on: no step of its own.
      return;
    }
    if (type == "Convolution") return AddConvolution(id, layer);
    if (type == "InnerProduct") return AddInnerProduct(id, layer);
    if (type == "Pooling") return AddPooling(id, layer);
    if (type == "LRN") return AddLrn(id, layer);
    if (type == "ReLU") return AddRelu(id, layer);
    if (type == "Softmax") return AddSoftmax(id, layer);
    if (type == "Concat") return AddConcat(id, layer);
    Refuse(layer, "this engine has no such layer");
  }

  void AddInput(int id, const GraphLayer& layer) {
    Step step;
    step.kind = Step::Kind::kInput;
    step.name = layer.layer->name;
    step.shape = layer.shape;
    if (step.shape.size() != 4) Refuse(layer, "the input is not N x C x H x W");
    Push(id, std::move(step));
  }

  void Push(int id, Step step) {
    step_of_[id] = static_cast<int>(steps_.size());
    steps_.push_back(std::move(step));
  }

  // The single consumer of layer `id` when it is of `type` and `id`'s own output is read by
  // nothing else (not requested either); -1 otherwise.
  int FusableConsumer(int id, const std::string& type) const {
    const GraphLayer& layer = layers_.at(id);
    if (layer.consumers.size() != 1 || requested_.count(id) != 0) return -1;
    const int next = layer.consumers.front();
    return layers_.at(next).layer->type == type ? next : -1;
  }

  // Folds a BatchNorm that alone reads `id` into the step's weights and bias, as OpenCV 4.6
  // computes it: scale = w / sqrt(var * s + eps), shift = b - scale * mean * s, where s is
  // 1 / blobs[2] for Caffe's three-blob form without weights and bias, and 1 otherwise.
  int FoldBatchNorm(int id, Step& step) {
    const int bn_id = FusableConsumer(id, "BatchNorm");
    if (bn_id < 0) return id;
    const GraphLayer& bn_layer = layers_.at(bn_id);
    const auto bn = bn_layer.layer.dynamicCast<cv::dnn::BatchNormLayer>();
    if (!bn) Refuse(bn_layer, "not OpenCV's batch norm");
    const std::vector<cv::Mat>& blobs = bn->blobs;
    const size_t channels = step.bias.size();
    if (blobs.size() < 2 || blobs[0].total() != channels || blobs[1].total() != channels) {
      Refuse(bn_layer, "expected a mean and a variance per channel");
    }
    float mean_scale = 1;
    if (!bn->hasWeights && !bn->hasBias && blobs.size() > 2) {
      mean_scale = blobs[2].at<float>(0) != 0 ? 1 / blobs[2].at<float>(0) : 0;
    }
    const size_t bias_index = blobs.size() - 1;
    const size_t weights_index = bias_index - (bn->hasBias ? 1 : 0);
    for (const size_t index : {bias_index, weights_index}) {
      if (index >= blobs.size() || blobs[index].total() != channels) {
        Refuse(bn_layer, "expected weights and biases per channel");
      }
    }
    const size_t per_channel = step.weights.size() / channels;
    for (size_t c = 0; c < channels; ++c) {
      const float weight = bn->hasWeights ? blobs[weights_index].ptr<float>()[c] : 1.0f;
      const float shift = bn->hasBias ? blobs[bias_index].ptr<float>()[c] : 0.0f;
      const float variance = blobs[1].ptr<float>()[c];
      const float mean = blobs[0].ptr<float>()[c];
      const float scale = weight / std::sqrt(variance * mean_scale + bn->epsilon);
      for (size_t i = 0; i < per_channel; ++i) step.weights[c * per_channel + i] *= scale;
      step.bias[c] = (step.bias[c] - mean * mean_scale) * scale + shift;
    }
    step.name += "+" + bn_layer.layer->name;
    absorbed_.insert(bn_id);
    return bn_id;
  }

  // Fuses a ReLU that alone reads `id`. Returns the id whose output the step now produces.
  int FuseRelu(int id, Step& step) {
    const int relu_id = FusableConsumer(id, "ReLU");
    if (relu_id < 0) return id;
    const auto relu = layers_.at(relu_id).layer.dynamicCast<cv::dnn::ReLULayer>();
    if (!relu) return id;
    step.has_activation = true;
    step.activation_slope = relu->negativeSlope;
    step.name += "+" + layers_.at(relu_id).layer->name;
    absorbed_.insert(relu_id);
    return relu_id;
  }

  // Adds a step that covers layers up to `last_id`. The layers fused before it need no step of
  // their own: FusableConsumer made sure nothing else reads them.
  void FinishFused(int last_id, Step step) {
    step.shape = layers_.at(last_id).shape;
    Push(last_id, std::move(step));
  }

  // The pad after the data that gives OpenCV's output size: out = (in + l + r - extent) / s + 1.
  static int64_t PadAfter(int64_t in, int64_t out, int64_t extent, int64_t stride, int64_t pad_l) {
    return (out - 1) * stride + extent - in - pad_l;
  }

  void AddConvolution(int id, GraphLayer& layer) {
    const auto conv = layer.layer.dynamicCast<cv::dnn::BaseConvolutionLayer>();
    if (!conv || layer.layer->blobs.empty()) Refuse(layer, "no weights");
    const cv::Mat& weights = layer.layer->blobs[0];
    const std::vector<int>& in = InputShape(layer);
    if (weights.dims != 4 || in.size() != 4 || layer.shape.size() != 4 ||
        conv->kernel_size.size() != 2) {
      Refuse(layer, "only 2-D convolutions run here");
    }
    const int out_channels = weights.size[0];
    const int group_inputs = weights.size[1];
    if (group_inputs <= 0 || in[1] % group_inputs != 0 || out_channels % (in[1] / group_inputs)) {
      Refuse(layer, "weights of " + ShapeText({weights.size[0], weights.size[1], weights.size[2],
                                                weights.size[3]}) +
                        " do not fit an input of " + std::to_string(in[1]) + " channels");
    }
    const int groups = in[1] / group_inputs;
    Step step = StepFor(Step::Kind::kConvolution, layer);
    step.weights = BlobValues(weights);
    if (groups > 1) {
      step.weight_dims = {groups, out_channels / groups, group_inputs, weights.size[2], weights.size[3]};
      step.weight_tag = Tag::goihw;
    } else {
      step.weight_dims = {out_channels, group_inputs, weights.size[2], weights.size[3]};
      step.weight_tag = Tag::oihw;
    }
    step.bias = layer.layer->blobs.size() > 1 ? BlobValues(layer.layer->blobs[1])
                                              : std::vector<float>(out_channels, 0.0f);
    if (static_cast<int>(step.bias.size()) != out_channels) Refuse(layer, "one bias per output");
    for (int axis = 0; axis < 2; ++axis) {
      const int64_t kernel = weights.size[2 + axis];
      const int64_t stride = static_cast<int64_t>(conv->strides.at(axis));
      const int64_t dilation = static_cast<int64_t>(conv->dilations.at(axis));
      const int64_t pad_l = static_cast<int64_t>(conv->pads_begin.at(axis));
      const int64_t extent = (kernel - 1) * dilation + 1;
      const int64_t pad_r = PadAfter(in[2 + axis], layer.shape[2 + axis], extent, stride, pad_l);
      if (pad_r < 0 || stride < 1 || dilation < 1) Refuse(layer, "padding OpenCV's way");
      step.strides.push_back(stride);
      step.dilates.push_back(dilation - 1);  // oneDNN counts the gaps, not the step.
      step.pad_l.push_back(pad_l);
      step.pad_r.push_back(pad_r);
    }
    const int last = FuseRelu(FoldBatchNorm(id, step), step);
    FinishFused(last, std::move(step));
  }

  void AddInnerProduct(int id, GraphLayer& layer) {
    const auto inner = layer.layer.dynamicCast<cv::dnn::InnerProductLayer>();
    if (!inner || layer.layer->blobs.empty()) Refuse(layer, "no weights");
    if (inner->axis != 1) Refuse(layer, "only over all of a sample's values (axis 1)");
    const cv::Mat& weights = layer.layer->blobs[0];
    const std::vector<int>& in = InputShape(layer);
    int64_t per_sample = 1;
    for (size_t i = 1; i < in.size(); ++i) per_sample *= in[i];
    if (weights.dims != 2 || weights.size[1] != per_sample || in.size() < 2 || in.size() > 4) {
      Refuse(layer, "weights do not fit an input of " + ShapeText(in));
    }
    Step step = StepFor(Step::Kind::kInnerProduct, layer);
    step.weights = BlobValues(weights);
    step.weight_dims = Dims(in.begin(), in.end());
    step.weight_dims[0] = weights.size[0];
    step.weight_tag = PlainTag(in.size());  // oi, oiw, oihw share the layouts nc, ncw, nchw.
    step.bias = layer.layer->blobs.size() > 1 ? BlobValues(layer.layer->blobs[1])
                                              : std::vector<float>(weights.size[0], 0.0f);
    if (static_cast<int>(step.bias.size()) != weights.size[0]) Refuse(layer, "one bias per output");
    const int last = FuseRelu(id, step);
    FinishFused(last, std::move(step));
  }

  void AddPooling(int id, GraphLayer& layer) {
    const auto pool = layer.layer.dynamicCast<cv::dnn::PoolingLayer>();
    const std::vector<int>& in = InputShape(layer);
    if (!pool || in.size() != 4 || layer.shape.size() != 4) Refuse(layer, "only 2-D pooling");
    const bool max = pool->type == 0;  // cv::dnn's MAX; 1 is AVE.
    if (!max && pool->type != 1) Refuse(layer, "only max and average pooling");
    Step step = StepFor(Step::Kind::kPooling, layer);
    const bool global = pool->globalPooling;
    if (global && !std::all_of(pool->isGlobalPooling.begin(), pool->isGlobalPooling.end(),
                               [](bool axis) { return axis; })) {
      Refuse(layer, "global pooling over some axes only");
    }
    bool padded = false;
    for (int axis = 0; axis < 2; ++axis) {
      const int64_t kernel = global ? in[2 + axis] : static_cast<int64_t>(pool->kernel_size.at(axis));
      const int64_t stride = global ? 1 : static_cast<int64_t>(pool->strides.at(axis));
      const int64_t pad_l = global ? 0 : static_cast<int64_t>(pool->pads_begin.at(axis));
      const int64_t pad_r = PadAfter(in[2 + axis], layer.shape[2 + axis], kernel, stride, pad_l);
      if (pad_r < 0 || stride < 1) Refuse(layer, "padding OpenCV's way");
      padded = padded || pad_l > 0 || pad_r > 0;
      step.kernel.push_back(kernel);
      step.strides.push_back(stride);
      step.pad_l.push_back(pad_l);
      step.pad_r.push_back(pad_r);
    }
    if (!max && padded) {
      Refuse(layer, "average pooling with padding (Caffe and oneDNN divide border windows "
                    "differently)");
    }
    step.algorithm = max ? dnnl::algorithm::pooling_max : dnnl::algorithm::pooling_avg_exclude_padding;
    Push(id, std::move(step));
  }

  void AddLrn(int id, GraphLayer& layer) {
    const auto lrn = layer.layer.dynamicCast<cv::dnn::LRNLayer>();
    if (!lrn || lrn->type != 0) Refuse(layer, "only LRN across channels");
    if (InputShape(layer).size() != 4) Refuse(layer, "only on N x C x H x W blobs");
    Step step = StepFor(Step::Kind::kLrn, layer);
    step.algorithm = dnnl::algorithm::lrn_across_channels;
    step.lrn_size = lrn->size;
    // oneDNN divides alpha by the window size, as Caffe does; OpenCV says whether it should.
    step.lrn_alpha = lrn->normBySize ? lrn->alpha : lrn->alpha * static_cast<float>(lrn->size);
    step.lrn_beta = lrn->beta;
    step.lrn_k = lrn->bias;
    Push(id, std::move(step));
  }

  void AddRelu(int id, GraphLayer& layer) {
    const auto relu = layer.layer.dynamicCast<cv::dnn::ReLULayer>();
    if (!relu) Refuse(layer, "not OpenCV's ReLU");
    Step step = StepFor(Step::Kind::kEltwise, layer);
    step.algorithm = dnnl::algorithm::eltwise_relu;
    step.activation_slope = relu->negativeSlope;
    Push(id, std::move(step));
  }

  void AddSoftmax(int id, GraphLayer& layer) {
    const auto softmax = layer.layer.dynamicCast<cv::dnn::SoftmaxLayer>();
    const std::vector<int>& in = InputShape(layer);
    // OpenCV does not say which axis; where only channels are left, any axis but 1 would
    // give all ones, so axis 1 is the only reading that makes sense.
    if (!softmax || in.size() < 2 || in.size() > 4 ||
        !std::all_of(in.begin() + 2, in.end(), [](int dim) { return dim == 1; })) {
      Refuse(layer, "only over channels, with nothing else left (N x C or N x C x 1 x 1)");
    }
    Step step = StepFor(Step::Kind::kSoftmax, layer);
    step.log_softmax = softmax->logSoftMax;
    Push(id, std::move(step));
  }

  void AddConcat(int id, GraphLayer& layer) {
    const auto concat = layer.layer.dynamicCast<cv::dnn::ConcatLayer>();
    if (!concat || concat->axis != 1 || concat->padding) Refuse(layer, "only over channels");
    Step step;
    step.kind = Step::Kind::kConcat;
    step.name = layer.layer->name;
    for (size_t i = 0; i < layer.inputs.size(); ++i) step.inputs.push_back(InputStep(layer, i));
    step.shape = layer.shape;
    Push(id, std::move(step));
  }

  std::map<int, GraphLayer> layers_;
  std::set<int> requested_;
  std::map<int, int> step_of_;  // Layer id -> index of the step that gives its output.
  std::set<int> absorbed_;      // Layers fused into the step of an earlier layer.
  std::vector<Step> steps_;
};

// Which outputs cannot be negative (so an int8 input of the next step can use all 256 levels
// unsigned) and which steps int8 may quantize.
void MarkSignsAndQuantizable(std::vector<Step>& steps) {
  for (Step& step : steps) {
    const bool inputs_non_negative =
        !step.inputs.empty() && std::all_of(step.inputs.begin(), step.inputs.end(), [&](int input) {
          return steps[static_cast<size_t>(input)].non_negative;
        });
    switch (step.kind) {
      case Step::Kind::kInput: step.non_negative = false; break;
      case Step::Kind::kConvolution:
      case Step::Kind::kInnerProduct:
        step.non_negative = step.has_activation && step.activation_slope == 0;
        step.quantizable = steps[static_cast<size_t>(step.inputs.at(0))].kind != Step::Kind::kInput;
        break;
      case Step::Kind::kEltwise:
        step.non_negative = step.activation_slope == 0 || inputs_non_negative;
        break;
      case Step::Kind::kSoftmax: step.non_negative = !step.log_softmax; break;
      case Step::Kind::kPooling:
      case Step::Kind::kLrn:  // x / (k + a * sum x^2)^b keeps the sign of x.
      case Step::Kind::kConcat: step.non_negative = inputs_non_negative; break;
    }
  }
}

// Quantizes a step's weights per output channel and its input with one scale for `range`
// (the largest |input| calibration saw). oneDNN 2.x adds the bias to the integer sum before
// the output scale, so the bias is moved into that sum's units.
void QuantizeStep(Step& step, bool input_non_negative, float range) {
  const size_t channels = step.bias.size();
  WOC_CHECK(channels > 0 && step.weights.size() % channels == 0, "weights per output channel");
  const size_t per_channel = step.weights.size() / channels;
  step.input_scale = (input_non_negative ? 255.0f : 127.0f) / range;
  step.weight_scales.assign(channels, 1.0f);
  step.quantized_weights.resize(step.weights.size());
  for (size_t c = 0; c < channels; ++c) {
    const float* weights = step.weights.data() + c * per_channel;
    float largest = 0;
    for (size_t i = 0; i < per_channel; ++i) largest = std::max(largest, std::fabs(weights[i]));
    if (largest > 0) step.weight_scales[c] = 127.0f / largest;
    for (size_t i = 0; i < per_channel; ++i) {
      const float value = std::round(weights[i] * step.weight_scales[c]);
      step.quantized_weights[c * per_channel + i] =
          static_cast<int8_t>(std::clamp(value, -127.0f, 127.0f));
    }
    step.bias[c] *= step.input_scale * step.weight_scales[c];
  }
  step.quantized = true;
}

// The primitives for one batch size.
struct Plan {
  int batch = 0;
  std::vector<dnnl::primitive> primitives;
  std::vector<std::unordered_map<int, memory>> arguments;  // Scratchpad included, if any.
  std::vector<std::string> labels;    // Per primitive, for errors: "fc6+relu6", "reorder for ...".
  memory input;                       // Plain N x C x H x W; its handle is set on each call.
  std::vector<memory> step_outputs;   // Per step.
  std::vector<dnnl::reorder> output_reorders;
  // Per output: its source and scratchpad; Forward() adds the destination.
  std::vector<std::unordered_map<int, memory>> output_arguments;
  std::vector<memory::desc> output_descs;  // Plain layouts of the outputs.
  // Step outputs and scratchpads, shared with other plans.
  std::vector<std::shared_ptr<void>> buffers;
};

// Every primitive here takes its scratchpad from the network that runs it. oneDNN 2.x's own
// (library) scratchpad is, for some kernels such as the int8 GEMM inner product, a buffer of
// the thread that created the primitive: run on another thread (a worker, a camera's thread),
// such a kernel finds none and fails with "could not execute a primitive".
dnnl::primitive_attr UserScratchpad() {
  dnnl::primitive_attr attributes;
  attributes.set_scratchpad_mode(dnnl::scratchpad_mode::user);
  return attributes;
}

// 64-byte aligned storage, as oneDNN's kernels like it.
std::shared_ptr<void> AlignedBuffer(size_t bytes) {
  constexpr size_t kAlignment = 64;
  void* data = std::aligned_alloc(kAlignment, (bytes + kAlignment - 1) / kAlignment * kAlignment);
  if (data == nullptr) throw std::bad_alloc();
  return std::shared_ptr<void>(data, std::free);
}

}  // namespace

struct OneDnnNetwork::Impl {
  dnnl::engine engine{dnnl::engine::kind::cpu, 0};
  dnnl::stream stream{engine};
  std::vector<int> input_shape;
  std::vector<Step> steps;
  std::vector<int> output_steps;
  std::vector<std::vector<int>> output_shapes;
  int64_t multiply_adds = 0;
  std::map<int, std::unique_ptr<Plan>> plans;
  const Plan* last_plan = nullptr;  // The plan Forward() ran last (its buffers hold the values).
  bool int8 = false;
  // Reordered weights of each step, one per layout a plan asked for.
  std::map<int, std::vector<memory>> reordered_weights;
  // The largest output buffer of each step so far. Plans run one at a time, so a plan for a
  // smaller batch writes into the buffer of a larger one instead of holding its own.
  std::map<int, std::pair<size_t, std::shared_ptr<void>>> step_buffers;
  // The largest scratchpad so far, shared the same way: a plan runs one primitive at a time.
  std::pair<size_t, std::shared_ptr<void>> scratchpad;

  memory StepOutput(Plan& plan, int step_index, const memory::desc& desc);
  // Memory for a primitive's scratchpad of `desc` (none when it needs none), kept by `plan`.
  std::optional<memory> Scratchpad(Plan& plan, const memory::desc& desc);
  // Appends a primitive to run with `arguments` and, if it needs one, its scratchpad.
  void AddPrimitive(Plan& plan,
                    dnnl::primitive primitive,
                    const memory::desc& scratchpad,
                    std::unordered_map<int, memory> arguments,
                    std::string label);
  // Reorders `source` into `target` now (planning and calibration), with its own scratchpad.
  void ReorderNow(const memory& source, memory& target);
  // Adds a convolution or inner product with its fused activation: the source reordered to the
  // layout the primitive chose, the weights reordered once, the bias as it is. Returns its output.
  template <typename Primitive>
  memory AddWeighted(Plan& plan, int step_index, const memory& src,
                     const typename Primitive::desc& desc);
  // Adds a primitive that reads `src` alone and writes the step's output (pooling, LRN,
  // eltwise, softmax). Returns that output.
  template <typename Primitive>
  memory AddUnary(Plan& plan,
                  int step_index,
                  const memory& src,
                  const typename Primitive::desc& desc);
  const Plan& PlanFor(int batch);
  // Runs a plan whose input handle is set; returns the outputs in plain layouts. A oneDNN
  // failure becomes an InternalError naming the step and the batch.
  std::vector<cv::Mat> Run(const Plan& plan);
  // The data type a weighted step reads: FP32, or u8 / s8 when quantized.
  DataType SourceType(int step_index) const;
  memory WeightsFor(int step_index, const memory::desc& desc);
  // `scale` multiplies the values on the way (quantizing an int8 input).
  // `label` names the step it feeds, for errors.
  memory Reorder(Plan& plan,
                 const memory& source,
                 const memory::desc& desc,
                 const std::string& label,
                 float scale = 1);
  // The largest |value| of a step's output in the plan last run.
  float LargestMagnitude(const Plan& plan, int step_index, const cv::Mat& input_blob);
  void PlanStep(Plan& plan, int index);
  // Quantizes every quantizable step with the calibration's range for it.
  void Quantize(const Int8Calibration& calibration);
  // Marks the quantized steps whose output only quantized steps read (see Step::int8_output).
  void ChainInt8Outputs();
};

namespace {

memory::desc BiasDesc(const Step& step) {
  return memory::desc({static_cast<int64_t>(step.bias.size())}, DataType::f32, Tag::x);
}

DataType WeightType(const Step& step) { return step.quantized ? DataType::s8 : DataType::f32; }

DataType OutputType(const Step& step) {
  if (!step.int8_output) return DataType::f32;
  return step.non_negative ? DataType::u8 : DataType::s8;
}

dnnl::post_ops ActivationPostOps(const Step& step) {
  dnnl::post_ops post_ops;
  if (step.has_activation) {
    post_ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_relu, step.activation_slope, 0.0f);
  }
  return post_ops;
}

}  // namespace

memory OneDnnNetwork::Impl::WeightsFor(int step_index, const memory::desc& desc) {
  std::vector<memory>& reordered = reordered_weights[step_index];
  for (const memory& weights : reordered) {
    if (weights.get_desc() == desc) return weights;
  }
  // After the first plan the plain FP32 copy is gone: a layout asked for later is reordered
  // from the first one. int8 weights always come from their plain copy, since the reorder into
  // a convolution's layout adds the sums oneDNN needs for a signed input.
  Step& step = steps[static_cast<size_t>(step_index)];
  memory source;
  if (step.quantized) {
    source = memory(memory::desc(step.weight_dims, DataType::s8, step.weight_tag), engine,
                    step.quantized_weights.data());
  } else if (!reordered.empty()) {
    source = reordered.front();
  } else {
    source = memory(memory::desc(step.weight_dims, DataType::f32, step.weight_tag), engine,
                    step.weights.data());
  }
  memory target(desc, engine);
  ReorderNow(source, target);
  reordered.push_back(target);
  return target;
}

template <typename Primitive>
memory OneDnnNetwork::Impl::AddWeighted(Plan& plan, int step_index, const memory& src,
                                        const typename Primitive::desc& desc) {
  const Step& step = steps[static_cast<size_t>(step_index)];
  dnnl::primitive_attr attributes = UserScratchpad();
  attributes.set_post_ops(ActivationPostOps(step));
  if (step.quantized) {
    // Back to FP32 per output channel (dimension 1 of the destination), or on to the next
    // step's int8 scale.
    std::vector<float> output_scales;
    for (const float weight_scale : step.weight_scales) {
      output_scales.push_back(step.output_scale / (step.input_scale * weight_scale));
    }
    attributes.set_output_scales(1 << 1, output_scales);
  }
  const typename Primitive::primitive_desc pd(desc, attributes, engine);
  // An input that is int8 already comes in this step's scale.
  const bool quantize = step.quantized && src.get_desc().data_type() == DataType::f32;
  const memory reordered = Reorder(
      plan, src, pd.src_desc(), "reorder for " + step.name, quantize ? step.input_scale : 1.0f);
  const memory weights = WeightsFor(step_index, pd.weights_desc());
  const memory bias(BiasDesc(step), engine, const_cast<float*>(step.bias.data()));
  const memory dst = StepOutput(plan, step_index, pd.dst_desc());
  AddPrimitive(plan,
               Primitive(pd),
               pd.scratchpad_desc(),
               {{DNNL_ARG_SRC, reordered},
                {DNNL_ARG_WEIGHTS, weights},
                {DNNL_ARG_BIAS, bias},
                {DNNL_ARG_DST, dst}},
               step.name);
  return dst;
}

template <typename Primitive>
memory OneDnnNetwork::Impl::AddUnary(Plan& plan,
                                     int step_index,
                                     const memory& src,
                                     const typename Primitive::desc& desc) {
  const typename Primitive::primitive_desc pd(desc, UserScratchpad(), engine);
  const memory dst = StepOutput(plan, step_index, pd.dst_desc());
  AddPrimitive(plan,
               Primitive(pd),
               pd.scratchpad_desc(),
               {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, dst}},
               steps[static_cast<size_t>(step_index)].name);
  return dst;
}

DataType OneDnnNetwork::Impl::SourceType(int step_index) const {
  const Step& step = steps[static_cast<size_t>(step_index)];
  if (!step.quantized) return DataType::f32;
  return steps[static_cast<size_t>(step.inputs.at(0))].non_negative ? DataType::u8 : DataType::s8;
}

float OneDnnNetwork::Impl::LargestMagnitude(const Plan& plan, int step_index,
                                            const cv::Mat& input_blob) {
  if (steps[static_cast<size_t>(step_index)].kind == Step::Kind::kInput) {
    return static_cast<float>(cv::norm(input_blob.reshape(1, 1), cv::NORM_INF));
  }
  // Through a plain copy: blocked layouts may pad channels.
  const memory& source = plan.step_outputs.at(static_cast<size_t>(step_index));
  const Dims dims = source.get_desc().dims();
  const memory::desc plain(dims, DataType::f32, PlainTag(dims.size()));
  cv::Mat values(1, static_cast<int>(plain.get_size() / sizeof(float)), CV_32F);
  memory target(plain, engine, values.ptr<float>());
  ReorderNow(source, target);
  return static_cast<float>(cv::norm(values, cv::NORM_INF));
}

memory OneDnnNetwork::Impl::StepOutput(Plan& plan, int step_index, const memory::desc& desc) {
  auto& [capacity, buffer] = step_buffers[step_index];
  if (buffer == nullptr || capacity < desc.get_size()) {
    capacity = desc.get_size();
    buffer = AlignedBuffer(capacity);  // Plans made before keep theirs alive.
  }
  plan.buffers.push_back(buffer);
  return memory(desc, engine, buffer.get());
}

std::optional<memory> OneDnnNetwork::Impl::Scratchpad(Plan& plan, const memory::desc& desc) {
  if (desc.get_size() == 0) return std::nullopt;
  auto& [capacity, buffer] = scratchpad;
  if (buffer == nullptr || capacity < desc.get_size()) {
    capacity = desc.get_size();
    buffer = AlignedBuffer(capacity);
  }
  plan.buffers.push_back(buffer);
  return memory(desc, engine, buffer.get());
}

void OneDnnNetwork::Impl::AddPrimitive(Plan& plan,
                                       dnnl::primitive primitive,
                                       const memory::desc& scratchpad,
                                       std::unordered_map<int, memory> arguments,
                                       std::string label) {
  if (const std::optional<memory> pad = Scratchpad(plan, scratchpad)) {
    arguments.insert({DNNL_ARG_SCRATCHPAD, *pad});
  }
  plan.primitives.push_back(std::move(primitive));
  plan.arguments.push_back(std::move(arguments));
  plan.labels.push_back(std::move(label));
}

void OneDnnNetwork::Impl::ReorderNow(const memory& source, memory& target) {
  const dnnl::reorder::primitive_desc pd(
      engine, source.get_desc(), engine, target.get_desc(), UserScratchpad());
  std::unordered_map<int, memory> arguments = {{DNNL_ARG_FROM, source}, {DNNL_ARG_TO, target}};
  std::shared_ptr<void> buffer;
  if (pd.scratchpad_desc().get_size() > 0) {
    buffer = AlignedBuffer(pd.scratchpad_desc().get_size());
    arguments.insert({DNNL_ARG_SCRATCHPAD, memory(pd.scratchpad_desc(), engine, buffer.get())});
  }
  dnnl::reorder(pd).execute(stream, arguments);
  stream.wait();
}

memory OneDnnNetwork::Impl::Reorder(Plan& plan,
                                    const memory& source,
                                    const memory::desc& desc,
                                    const std::string& label,
                                    float scale) {
  if (source.get_desc() == desc && scale == 1) return source;
  dnnl::primitive_attr attributes = UserScratchpad();
  if (scale != 1) attributes.set_output_scales(0, {scale});
  memory target(desc, engine);
  const dnnl::reorder::primitive_desc pd(engine, source.get_desc(), engine, desc, attributes);
  AddPrimitive(plan,
               dnnl::reorder(pd),
               pd.scratchpad_desc(),
               {{DNNL_ARG_FROM, source}, {DNNL_ARG_TO, target}},
               label);
  return target;
}

void OneDnnNetwork::Impl::PlanStep(Plan& plan, int index) {
  using dnnl::prop_kind;
  const Step& step = steps[static_cast<size_t>(index)];
  const int n = plan.batch;
  const auto input = [&](size_t i) { return plan.step_outputs.at(static_cast<size_t>(step.inputs.at(i))); };
  const Dims dst_dims = ToDims(step.shape, n);
  const memory::desc any_dst(dst_dims, DataType::f32, Tag::any);
  memory dst;
  switch (step.kind) {
    case Step::Kind::kInput: {
      plan.input = memory(memory::desc(dst_dims, DataType::f32, Tag::nchw), engine, DNNL_MEMORY_NONE);
      dst = plan.input;
      break;
    }
    case Step::Kind::kConvolution: {
      const memory src = input(0);
      const dnnl::convolution_forward::desc desc(
          prop_kind::forward_inference, dnnl::algorithm::convolution_direct,
          memory::desc(src.get_desc().dims(), SourceType(index), Tag::any),
          memory::desc(step.weight_dims, WeightType(step), Tag::any), BiasDesc(step),
          memory::desc(dst_dims, OutputType(step), Tag::any), step.strides, step.dilates,
          step.pad_l, step.pad_r);
      dst = AddWeighted<dnnl::convolution_forward>(plan, index, src, desc);
      break;
    }
    case Step::Kind::kInnerProduct: {
      const memory src = input(0);
      const dnnl::inner_product_forward::desc desc(
          prop_kind::forward_inference,
          memory::desc(src.get_desc().dims(), SourceType(index), Tag::any),
          memory::desc(step.weight_dims, WeightType(step), Tag::any), BiasDesc(step),
          memory::desc(dst_dims, OutputType(step), PlainTag(dst_dims.size())));
      dst = AddWeighted<dnnl::inner_product_forward>(plan, index, src, desc);
      break;
    }
    case Step::Kind::kPooling: {
      const memory src = input(0);
      // Max pooling keeps an int8 input int8.
      const memory::desc pooled(dst_dims, src.get_desc().data_type(), Tag::any);
      const dnnl::pooling_forward::desc desc(prop_kind::forward_inference, step.algorithm,
                                             src.get_desc(), pooled, step.strides, step.kernel,
                                             step.pad_l, step.pad_r);
      dst = AddUnary<dnnl::pooling_forward>(plan, index, src, desc);
      break;
    }
    case Step::Kind::kLrn: {
      const memory src = input(0);
      const dnnl::lrn_forward::desc desc(prop_kind::forward_inference, step.algorithm,
                                         src.get_desc(), step.lrn_size, step.lrn_alpha,
                                         step.lrn_beta, step.lrn_k);
      dst = AddUnary<dnnl::lrn_forward>(plan, index, src, desc);
      break;
    }
    case Step::Kind::kEltwise: {
      const memory src = input(0);
      const dnnl::eltwise_forward::desc desc(prop_kind::forward_inference, step.algorithm,
                                             src.get_desc(), step.activation_slope, 0.0f);
      dst = AddUnary<dnnl::eltwise_forward>(plan, index, src, desc);
      break;
    }
    case Step::Kind::kSoftmax: {
      // Plain layout first: a softmax over a blocked channel axis has no fast kernel.
      const memory src = Reorder(plan,
                                 input(0),
                                 memory::desc(dst_dims, DataType::f32, PlainTag(dst_dims.size())),
                                 "reorder for " + step.name);
      if (step.log_softmax) {
        const dnnl::logsoftmax_forward::desc desc(prop_kind::forward_inference, src.get_desc(), 1);
        dst = AddUnary<dnnl::logsoftmax_forward>(plan, index, src, desc);
      } else {
        const dnnl::softmax_forward::desc desc(prop_kind::forward_inference, src.get_desc(), 1);
        dst = AddUnary<dnnl::softmax_forward>(plan, index, src, desc);
      }
      break;
    }
    case Step::Kind::kConcat: {
      std::vector<memory::desc> sources;
      std::unordered_map<int, memory> arguments;
      for (size_t i = 0; i < step.inputs.size(); ++i) {
        sources.push_back(input(i).get_desc());
        arguments.insert({DNNL_ARG_MULTIPLE_SRC + static_cast<int>(i), input(i)});
      }
      const dnnl::concat::primitive_desc pd(any_dst, 1, sources, engine, UserScratchpad());
      dst = StepOutput(plan, index, pd.dst_desc());
      arguments.insert({DNNL_ARG_DST, dst});
      AddPrimitive(plan, dnnl::concat(pd), pd.scratchpad_desc(), std::move(arguments), step.name);
      break;
    }
  }
  plan.step_outputs.push_back(dst);
}

const Plan& OneDnnNetwork::Impl::PlanFor(int batch) {
  const auto found = plans.find(batch);
  if (found != plans.end()) return *found->second;
  auto plan = std::make_unique<Plan>();
  plan->batch = batch;
  for (size_t i = 0; i < steps.size(); ++i) PlanStep(*plan, static_cast<int>(i));
  for (const int index : output_steps) {
    const memory& source = plan->step_outputs.at(static_cast<size_t>(index));
    const Dims dims = ToDims(steps[static_cast<size_t>(index)].shape, batch);
    const memory::desc plain(dims, DataType::f32, PlainTag(dims.size()));
    plan->output_descs.push_back(plain);
    const dnnl::reorder::primitive_desc pd(
        engine, source.get_desc(), engine, plain, UserScratchpad());
    plan->output_reorders.emplace_back(pd);
    std::unordered_map<int, memory> arguments = {{DNNL_ARG_FROM, source}};
    if (const std::optional<memory> pad = Scratchpad(*plan, pd.scratchpad_desc())) {
      arguments.insert({DNNL_ARG_SCRATCHPAD, *pad});
    }
    plan->output_arguments.push_back(std::move(arguments));
  }
  return *plans.emplace(batch, std::move(plan)).first->second;
}

void OneDnnNetwork::Impl::Quantize(const Int8Calibration& calibration) {
  std::set<std::string> quantizable;
  for (const Step& step : steps) {
    if (step.quantizable) quantizable.insert(step.name);
  }
  for (const std::string& name : calibration.fp32_steps) {
    if (quantizable.count(name) == 0) {
      throw InputError("the int8 calibration keeps step \"" + name + "\" in FP32, which this "
                       "network does not have as an int8 step");
    }
  }
  for (Step& step : steps) {
    if (!step.quantizable || calibration.fp32_steps.count(step.name) != 0) continue;
    const auto found = calibration.input_ranges.find(step.name);
    if (found == calibration.input_ranges.end()) {
      throw InputError("the int8 calibration has no input range for step \"" + step.name +
                       "\" (it was measured on another network or other layers)");
    }
    if (!std::isfinite(found->second) || found->second <= 0) {
      throw InputError(ExpectedFound("a positive input range for int8 step \"" + step.name + "\"",
                                     std::to_string(found->second)));
    }
    QuantizeStep(step, steps[static_cast<size_t>(step.inputs.at(0))].non_negative, found->second);
  }
  ChainInt8Outputs();
  int8 = true;
}

void OneDnnNetwork::Impl::ChainInt8Outputs() {
  std::vector<std::vector<int>> readers(steps.size());
  for (size_t i = 0; i < steps.size(); ++i) {
    for (const int input : steps[i].inputs) readers[static_cast<size_t>(input)].push_back(static_cast<int>(i));
  }
  const std::set<int> requested(output_steps.begin(), output_steps.end());
  // The input scale every reader of step `i` shares, when all of them are quantized; else 0.
  const auto shared_scale = [&](int i) -> float {
    const std::vector<int>& those = readers[static_cast<size_t>(i)];
    if (those.empty() || requested.count(i) != 0) return 0;
    const float scale = steps[static_cast<size_t>(those.front())].input_scale;
    for (const int reader : those) {
      const Step& step = steps[static_cast<size_t>(reader)];
      if (!step.quantized || step.input_scale != scale) return 0;
    }
    return scale;
  };
  for (size_t i = 0; i < steps.size(); ++i) {
    Step& step = steps[i];
    if (!step.quantized) continue;
    float scale = shared_scale(static_cast<int>(i));
    const std::vector<int>& those = readers[i];
    if (scale == 0 && those.size() == 1) {
      const Step& next = steps[static_cast<size_t>(those.front())];
      if (next.kind == Step::Kind::kPooling && next.algorithm == dnnl::algorithm::pooling_max) {
        scale = shared_scale(those.front());
      }
    }
    if (scale == 0) continue;
    step.int8_output = true;
    step.output_scale = scale;
  }
}

OneDnnNetwork::OneDnnNetwork(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OneDnnNetwork::~OneDnnNetwork() = default;

std::unique_ptr<OneDnnNetwork> OneDnnNetwork::Create(const cv::dnn::Net& net,
                                                     const std::vector<int>& input_shape,
                                                     const std::vector<std::string>& outputs,
                                                     std::string* unsupported,
                                                     const Int8Calibration* int8) {
  WOC_CHECK(unsupported != nullptr, "Create reports why it refuses");
  WOC_CHECK(input_shape.size() == 4 && input_shape[0] == 1, "input shape is 1 x C x H x W");
  std::vector<int> output_ids;
  for (const std::string& name : outputs) {
    const int id = net.getLayerId(name);
    if (id < 0) throw InputError(ExpectedFound("a layer of the network", "\"" + name + "\""));
    output_ids.push_back(id);
  }
  auto impl = std::make_unique<Impl>();
  impl->input_shape = input_shape;
  try {
    GraphReader reader(net, input_shape);
    StepBuilder builder(reader.NeededLayers(output_ids),
                        std::set<int>(output_ids.begin(), output_ids.end()));
    impl->steps = builder.Build();
    for (const int id : output_ids) {
      impl->output_steps.push_back(builder.StepOf(id));
      impl->output_shapes.push_back(impl->steps[static_cast<size_t>(builder.StepOf(id))].shape);
    }
    for (size_t i = 0; i < impl->steps.size(); ++i) {
      const Step& step = impl->steps[i];
      if (step.kind != Step::Kind::kConvolution && step.kind != Step::Kind::kInnerProduct) continue;
      int64_t outputs_per_sample = 1;
      for (size_t d = 1; d < step.shape.size(); ++d) outputs_per_sample *= step.shape[d];
      const int64_t channels = step.bias.size() > 0 ? static_cast<int64_t>(step.bias.size()) : 1;
      impl->multiply_adds += outputs_per_sample * static_cast<int64_t>(step.weights.size()) / channels;
    }
    MarkSignsAndQuantizable(impl->steps);
    if (int8 != nullptr) impl->Quantize(*int8);
    impl->PlanFor(1);  // Reorders the weights and proves every primitive exists.
    for (Step& step : impl->steps) std::vector<float>().swap(step.weights);
  } catch (const Unsupported& refusal) {
    *unsupported = refusal.reason;
    return nullptr;
  } catch (const dnnl::error& error) {
    *unsupported = std::string("oneDNN has no primitive for a layer: ") + error.what();
    return nullptr;
  }
  return std::unique_ptr<OneDnnNetwork>(new OneDnnNetwork(std::move(impl)));
}

std::vector<cv::Mat> OneDnnNetwork::Forward(const cv::Mat& blob, int threads) {
  const std::vector<int>& shape = impl_->input_shape;
  WOC_CHECK(blob.type() == CV_32F && blob.isContinuous() && blob.dims == 4 && blob.size[0] >= 1 &&
                blob.size[1] == shape[1] && blob.size[2] == shape[2] && blob.size[3] == shape[3],
            "the blob has the planned input shape");
  // omp_set_num_threads changes the calling thread's setting only (an OpenMP per-task value).
  const int wanted = ResolveThreadCount(threads);
  if (omp_get_max_threads() != wanted) omp_set_num_threads(wanted);
  const Plan* planned = nullptr;
  try {
    planned = &impl_->PlanFor(blob.size[0]);
  } catch (const dnnl::error& error) {
    throw InputError("oneDNN cannot plan a batch of " + std::to_string(blob.size[0]) +
                     " crops: " + error.what());
  }
  const Plan& plan = *planned;
  plan.input.set_data_handle(const_cast<float*>(blob.ptr<float>()));
  std::vector<cv::Mat> results;
  try {
    results = impl_->Run(plan);
  } catch (...) {
    plan.input.set_data_handle(DNNL_MEMORY_NONE);
    throw;
  }
  plan.input.set_data_handle(DNNL_MEMORY_NONE);
  impl_->last_plan = &plan;
  return results;
}

std::vector<cv::Mat> OneDnnNetwork::Impl::Run(const Plan& plan) {
  size_t current = 0;  // The primitive running, for the message.
  try {
    for (; current < plan.primitives.size(); ++current) {
      plan.primitives[current].execute(stream, plan.arguments[current]);
    }
    std::vector<cv::Mat> results;
    for (size_t i = 0; i < output_steps.size(); ++i) {
      const Dims dims = plan.output_descs[i].dims();
      const std::vector<int> sizes(dims.begin(), dims.end());
      cv::Mat result(static_cast<int>(sizes.size()), sizes.data(), CV_32F);
      std::unordered_map<int, memory> arguments = plan.output_arguments[i];
      arguments.insert({DNNL_ARG_TO, memory(plan.output_descs[i], engine, result.ptr<float>())});
      plan.output_reorders[i].execute(stream, arguments);
      results.push_back(result);
    }
    stream.wait();
    return results;
  } catch (const dnnl::error& error) {
    const std::string where = current < plan.labels.size()
                                  ? "step \"" + plan.labels[current] + "\""
                                  : std::string("the reorder of the outputs");
    throw InternalError("oneDNN failed to run " + where + " on a batch of " +
                        std::to_string(plan.batch) + ": " + error.what() + " (status " +
                        std::to_string(static_cast<int>(error.status)) + ")");
  }
}

namespace {

// Rounds up to 4 significant digits: the same crops measured again (sums in another order, other
// thread counts) then give the same ranges, and so the same identity.
float RoundUpRange(float range) {
  if (!(range > 0) || !std::isfinite(range)) return range;
  const double unit = std::pow(10.0, std::floor(std::log10(range)) - 3);
  return static_cast<float>(std::ceil(range / unit - 1e-6) * unit);
}

}  // namespace

void OneDnnNetwork::Calibrate(const cv::Mat& blob, int threads, Int8Calibration* calibration) {
  WOC_CHECK(calibration != nullptr && !impl_->int8, "calibration runs the FP32 network");
  Forward(blob, threads);
  const Plan& plan = *impl_->last_plan;
  for (const Step& step : impl_->steps) {
    if (!step.quantizable) continue;
    float largest = 0;
    try {
      largest = impl_->LargestMagnitude(plan, step.inputs.at(0), blob);
    } catch (const dnnl::error& error) {
      throw InternalError("oneDNN failed to read the input of step \"" + step.name +
                          "\" for int8 calibration: " + error.what());
    }
    float& range = calibration->input_ranges[step.name];
    range = RoundUpRange(std::max(range, largest));
  }
  calibration->samples += blob.size[0];
}

std::vector<std::string> OneDnnNetwork::QuantizableSteps() const {
  std::vector<std::string> names;
  for (const Step& step : impl_->steps) {
    if (step.quantizable) names.push_back(step.name);
  }
  return names;
}

bool OneDnnNetwork::int8() const { return impl_->int8; }

const std::vector<std::vector<int>>& OneDnnNetwork::output_shapes() const {
  return impl_->output_shapes;
}

int64_t OneDnnNetwork::multiply_adds_per_sample() const { return impl_->multiply_adds; }

std::vector<std::string> OneDnnNetwork::Describe() const {
  std::vector<std::string> lines;
  for (const Step& step : impl_->steps) {
    std::string kind;
    switch (step.kind) {
      case Step::Kind::kInput: kind = "input"; break;
      case Step::Kind::kConvolution: kind = "convolution"; break;
      case Step::Kind::kInnerProduct: kind = "inner product"; break;
      case Step::Kind::kPooling: kind = "pooling"; break;
      case Step::Kind::kLrn: kind = "lrn"; break;
      case Step::Kind::kEltwise: kind = "relu"; break;
      case Step::Kind::kSoftmax: kind = step.log_softmax ? "log softmax" : "softmax"; break;
      case Step::Kind::kConcat: kind = "concat"; break;
    }
    if (step.quantized) kind += step.int8_output ? " int8 (int8 out)" : " int8";
    lines.push_back(step.name + ": " + kind + " -> " + ShapeText(step.shape));
  }
  return lines;
}

std::string OneDnnVersion() {
  const dnnl_version_t* version = dnnl_version();
  return std::to_string(version->major) + "." + std::to_string(version->minor) + "." +
         std::to_string(version->patch);
}

}  // namespace woc
