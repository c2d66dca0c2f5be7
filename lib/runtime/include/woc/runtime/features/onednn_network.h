// A second inference engine for the feature networks: the layers of a network that OpenCV's
// importers have read (Caffe, Darknet, ONNX, TensorFlow), run by oneDNN with blocked memory
// layouts and fused activations, up to the blobs a feature needs.
//
// What it runs, and how each layer maps (everything else makes Create() refuse, with a reason,
// so the caller can fall back to OpenCV dnn for the whole network):
//  * Convolution (2-D, grouped, dilated), with a following BatchNorm folded into its weights and
//    a following ReLU / leaky ReLU fused as a post-op, when nothing else reads the blobs between.
//  * InnerProduct over all of a sample's values (axis 1), with a fused ReLU.
//  * Pooling: max with any padding; average only without padding (global average included),
//    since Caffe and oneDNN divide border windows differently.
//  * LRN across channels; ReLU and leaky ReLU on their own; Softmax / LogSoftmax over channels
//    when nothing but channels is left; Concat over channels; Dropout, Identity and Split pass
//    their input on.
// Output sizes come from OpenCV's own shape inference, so padding conventions (Caffe's ceil
// rounding, Darknet's asymmetric pooling pads) are matched by construction.
//
// Weights are copied out of OpenCV's blobs once, folded, and reordered at Create() into the
// layout oneDNN chooses for batch 1; then the plain copy is dropped, so the engine holds one copy
// of the weights. Plans for later batch sizes reuse each reordered tensor when they ask for the
// same layout (and reorder from it once when not). The OpenCV network is not needed after
// Create().
//
// int8 (opt-in): a network created with an Int8Calibration runs each convolution and inner
// product whose input is not the network input on 8-bit integers (VNNI where the CPU has it).
// Weights are quantized per output channel (symmetric, 127 / max |w|); each such step's input
// is quantized with one scale from the calibration (255 / range when the input cannot be
// negative, as after a ReLU, else 127 / range), and its output comes back as FP32 for the layers
// after it. The first convolution stays FP32: it sees raw pixels through 3 channels, where int8
// gains little speed and loses the most precision.
#pragma once

#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/dnn/version.hpp>
#include <string>
#include <vector>

#include "woc/runtime/features/int8_calibration.h"

// Declared the way OpenCV's own headers do, so this header does not pull in opencv2/dnn.hpp.
namespace cv::dnn {
CV__DNN_INLINE_NS_BEGIN
class Net;
CV__DNN_INLINE_NS_END
}  // namespace cv::dnn

namespace woc {

class OneDnnNetwork {
 public:
  // Plans the layers that the OpenCV layers named in `outputs` need, for inputs of
  // `input_shape` (1 x C x H x W). Returns nullptr and sets *unsupported to the first reason
  // ("layer pool_3 (Pooling): average pooling with padding") when a needed layer cannot run on
  // this engine. Throws InputError for an output name the network does not have. With `int8`,
  // the quantizable steps run on int8 with its ranges; InputError when it lacks a step's range
  // or has one that is not a positive finite number.
  static std::unique_ptr<OneDnnNetwork> Create(const cv::dnn::Net& net,
                                               const std::vector<int>& input_shape,
                                               const std::vector<std::string>& outputs,
                                               std::string* unsupported,
                                               const Int8Calibration* int8 = nullptr);
  ~OneDnnNetwork();
  OneDnnNetwork(const OneDnnNetwork&) = delete;
  OneDnnNetwork& operator=(const OneDnnNetwork&) = delete;

  // Runs a N x C x H x W CV_32F blob (N >= 1, C, H, W as planned) and returns one continuous
  // CV_32F blob per output, in OpenCV's shape with N as the first dimension. `threads` is the
  // OpenMP thread count of this call (0 = all cores); it is set for the calling thread only,
  // never for the process. The first call with a new N plans that batch size. Not thread-safe:
  // one network per thread, but any thread (not only the one that created it), and networks
  // run at once on different threads, since each owns its stream, buffers and scratchpad (no
  // primitive uses oneDNN's per-thread one). A oneDNN failure throws InternalError naming the
  // step and the batch size.
  std::vector<cv::Mat> Forward(const cv::Mat& blob, int threads);

  // Runs `blob` as Forward() does and widens calibration->input_ranges by the largest |value|
  // at the input of each quantizable step. Only on an FP32 network (not created with int8).
  void Calibrate(const cv::Mat& blob, int threads, Int8Calibration* calibration);
  // Names of the steps that int8 would quantize (those Calibrate() measures).
  std::vector<std::string> QuantizableSteps() const;
  bool int8() const;

  // Shape of each output at batch 1, as OpenCV gives it (e.g. {1, 512, 14, 14} or {1, 4096}).
  const std::vector<std::vector<int>>& output_shapes() const;
  // Multiply-adds per sample of the convolutions and inner products run (for GFLOP/s figures).
  int64_t multiply_adds_per_sample() const;
  // One line per step as run, e.g. "conv_0+bn_0+leaky_1: convolution 16x3x3x3" (for `woc info`
  // and tests of the fusion).
  std::vector<std::string> Describe() const;

 private:
  struct Impl;
  explicit OneDnnNetwork(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The oneDNN version this build links, e.g. "2.6.3".
std::string OneDnnVersion();

}  // namespace woc
