// What the benchmarks share: one reporter that keeps every run for the figures printed after
// Google Benchmark's table, and one main(); for the feature-extraction and pipeline benchmarks
// also where the source tree and ../shared are, and this machine's FP32 peak, measured with an
// FMA loop, to put GFLOP/s figures in proportion.
#pragma once

#include <benchmark/benchmark.h>
#include <filesystem>
#include <functional>
#include <map>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace woc::bench {

// Google Benchmark's console table, plus each finished run kept by its case's name, so that a
// benchmark can print ratios and tables against a baseline measured in the same run. A case's
// name is the benchmark's name and arguments as registered ("BM_NearPairsIndex/10000",
// "caffenet/onednn"), without the options Google Benchmark appends ("/real_time",
// "/min_time:1.000", "/iterations:1", "/repeats:3"). Runs that stopped with an error, or ran no
// iteration, are shown but not kept. With --benchmark_repetitions each figure is the median
// over the repetitions.
class RunRecorder : public benchmark::ConsoleReporter {
 public:
  using Run = benchmark::BenchmarkReporter::Run;

  // Colours only on a terminal: a reporter of our own does not follow --benchmark_color.
  RunRecorder();

  void ReportRuns(const std::vector<Run>& runs) override;

  // The names of the cases that ran, sorted.
  std::vector<std::string> Names() const;
  // Each repetition of `name` in the order they ran; empty when `name` did not run.
  const std::vector<Run>& Runs(const std::string& name) const;
  // The repetition of `name` with the median `key` (of an even count, the upper middle one);
  // nullptr when `name` did not run.
  const Run* MedianRun(const std::string& name, const std::function<double(const Run&)>& key) const;

  // Median real (wall) and CPU time per iteration, in seconds; nullopt when `name` did not run.
  std::optional<double> Seconds(const std::string& name) const;
  std::optional<double> CpuSeconds(const std::string& name) const;
  // Median of a user counter ("pairs", "items_per_second"), as the table shows it (rates
  // per second, averages per iteration); nullopt when `name` did not run or has no such counter.
  std::optional<double> Counter(const std::string& name, const std::string& counter) const;
  // Seconds(name) / Seconds(baseline), the "x1.23" of a case against its baseline; nullopt when
  // either did not run or the baseline took no time.
  std::optional<double> Ratio(const std::string& name, const std::string& baseline) const;

 private:
  std::map<std::string, std::vector<Run>> runs_;
};

// One run's real time per iteration, in seconds (iterations > 0).
double RealSeconds(const RunRecorder::Run& run);
// One run's user counter; nullopt when the run has none of that name.
std::optional<double> CounterValue(const RunRecorder::Run& run, const std::string& counter);

// Registers `run` as the case `name` with its time in milliseconds of wall time: a case that runs
// on several threads would count their CPU time added up.
void RegisterWallTimeCase(const std::string& name,
                          const std::function<void(benchmark::State&)>& run);

// A benchmark's main(): reads Google Benchmark's flags (exit status 1 on an unknown one), calls
// `before_runs` when set, runs the selected cases through a RunRecorder, then `print_summary`
// unless no case ran (--benchmark_list_tests, a filter that matched nothing). Returns the exit
// status.
int RunBenchmarks(int argc,
                  char** argv,
                  const std::function<void(const RunRecorder&)>& print_summary,
                  const std::function<void()>& before_runs = nullptr);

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
