// What the feature-extraction and pipeline benchmarks share: where the source tree and
// ../shared are, and this machine's FP32 peak, measured with an FMA loop, to put GFLOP/s
// figures in proportion.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace woc::bench {

// The source tree: WOC_SOURCE_DIR when set, else the one this benchmark was configured from.
std::filesystem::path SourceDir();
// ../shared next to the source tree, or WOC_SHARED_DIR when set.
std::filesystem::path SharedDir();
// The real Tiny Darknet files (../shared/realdata/models/tiny-darknet); may be absent.
std::filesystem::path TinyDarknetFiles();

struct Fp32Peak {
  double gflops = 0;  // 2 x FMAs per second over all threads; 0 when no FMA ISA is available.
  std::string isa;    // "avx512f", "avx2+fma" or "none".
  int threads = 0;    // Hardware threads that ran the loop at once.
  int trials = 0;     // Best of this many.
};

// Runs an FMA loop on every hardware thread at once (16 independent accumulators with AVX-512,
// 12 with AVX2, so it is bound by FMA throughput, not latency) for `seconds_per_trial`, `trials`
// times, and returns the best trial. Uses AVX-512 when the CPU has avx512f, else AVX2 + FMA; builds
// without -march flags (the kernels carry their own target attributes). On a busy machine the
// figure is a lower bound.
Fp32Peak MeasureFp32Peak(int trials = 5, double seconds_per_trial = 0.2);

// "FP32 peak: 431.2 GFLOP/s measured (avx512f FMA loop on 2 threads, best of 5)".
std::string Describe(const Fp32Peak& peak);

// The crops an int8 case calibrates on (DnnFeatureExtractor::CalibrateInt8), which choose the
// steps that run on int8 and so the speed: for "tiny-darknet", 22 real training crops per class (66) in
// ../shared/realdata/crops/train (spread over the classes); otherwise, and when those are
// absent, 32 blurred noise crops (CaffeNet's weights are random, so no real crop is more real).
std::vector<cv::Mat> Int8CalibrationCrops(const std::string& model);

// "OpenCV 4.6.0, oneDNN 2.6.3, OMP_WAIT_POLICY unset, GOMP_SPINCOUNT 10000": the engines'
// versions and how oneDNN's OpenMP threads wait between layers (GNU OpenMP spins long by
// default, which costs a lot when other processes share the cores; the woc command sets
// GOMP_SPINCOUNT=10000 unless told otherwise, see apps/woc/main.cc).
std::string EngineVersions();

}  // namespace woc::bench
