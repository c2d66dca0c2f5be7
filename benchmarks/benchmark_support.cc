#include "benchmark_support.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <immintrin.h>
#include <filesystem>
#include <opencv2/core/version.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <unistd.h>
#include <vector>

#include "woc/runtime/base/threading.h"
#include "woc/runtime/features/onednn_network.h"

namespace woc::bench {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Enough independent chains to cover FMA latency x FMA ports (4 cycles x 2 on current x86):
// AVX-512 has 32 registers, AVX2 16, of which 2 hold the constants.
constexpr int kAvx512Accumulators = 16;
constexpr int kAvx2Accumulators = 12;

// acc = acc * a + b converges to b / (1 - a) = 1: no overflow, no denormals.
constexpr float kFactor = 0.999999f;
constexpr float kAddend = 1e-6f;

__attribute__((target("avx512f"))) float FmaLoopAvx512(int64_t iterations) {
  __m512 acc[kAvx512Accumulators];
  for (int i = 0; i < kAvx512Accumulators; ++i) acc[i] = _mm512_set1_ps(1.0f + 0.01f * i);
  const __m512 a = _mm512_set1_ps(kFactor);
  const __m512 b = _mm512_set1_ps(kAddend);
  for (int64_t n = 0; n < iterations; ++n) {
#pragma GCC unroll 16
    for (int i = 0; i < kAvx512Accumulators; ++i) acc[i] = _mm512_fmadd_ps(acc[i], a, b);
  }
  for (int i = 1; i < kAvx512Accumulators; ++i) acc[0] = _mm512_add_ps(acc[0], acc[i]);
  // Not _mm512_reduce_add_ps, whose GCC 12 expansion warns of an uninitialised variable.
  alignas(64) float lanes[16];
  _mm512_store_ps(lanes, acc[0]);
  float sum = 0;
  for (const float lane : lanes) sum += lane;
  return sum;
}

__attribute__((target("avx2,fma"))) float FmaLoopAvx2(int64_t iterations) {
  __m256 acc[kAvx2Accumulators];
  for (int i = 0; i < kAvx2Accumulators; ++i) acc[i] = _mm256_set1_ps(1.0f + 0.01f * i);
  const __m256 a = _mm256_set1_ps(kFactor);
  const __m256 b = _mm256_set1_ps(kAddend);
  for (int64_t n = 0; n < iterations; ++n) {
#pragma GCC unroll 12
    for (int i = 0; i < kAvx2Accumulators; ++i) acc[i] = _mm256_fmadd_ps(acc[i], a, b);
  }
  for (int i = 1; i < kAvx2Accumulators; ++i) acc[0] = _mm256_add_ps(acc[0], acc[i]);
  alignas(32) float lanes[8];
  _mm256_store_ps(lanes, acc[0]);
  float sum = 0;
  for (const float lane : lanes) sum += lane;
  return sum;
}

struct Kernel {
  float (*loop)(int64_t iterations);
  double flops_per_iteration;  // 2 x lanes x accumulators.
};

// GFLOP/s of `threads` threads running `kernel` at once for `seconds`: all flops over the time
// from the common start to the last thread's end.
double RunTrial(const Kernel& kernel, int threads, double seconds) {
  constexpr int64_t kChunk = 1 << 16;  // Iterations between clock reads, ~0.2 ms.
  std::atomic<int> ready{0};
  std::atomic<bool> go{false};
  Clock::time_point start;
  std::vector<double> flops(static_cast<size_t>(threads), 0.0);
  std::vector<Clock::time_point> ends(static_cast<size_t>(threads));
  std::vector<float> sinks(static_cast<size_t>(threads), 0.0f);
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&, t] {
      const size_t i = static_cast<size_t>(t);
      ready.fetch_add(1);
      while (!go.load(std::memory_order_acquire)) std::this_thread::yield();
      const auto duration = std::chrono::duration<double>(seconds);
      int64_t chunks = 0;
      float sink = 0;
      Clock::time_point now;
      do {
        sink += kernel.loop(kChunk);
        ++chunks;
        now = Clock::now();
      } while (now - start < duration);
      flops[i] = static_cast<double>(chunks) * kChunk * kernel.flops_per_iteration;
      ends[i] = now;
      sinks[i] = sink;
    });
  }
  while (ready.load() < threads) std::this_thread::yield();
  start = Clock::now();
  go.store(true, std::memory_order_release);
  for (std::thread& thread : pool) thread.join();
  double total_flops = 0;
  for (const double f : flops) total_flops += f;
  const Clock::time_point end = *std::max_element(ends.begin(), ends.end());
  // Uses the results, so the loops cannot be dropped.
  float sink_sum = 0;
  for (const float sink : sinks) sink_sum += sink;
  if (sink_sum == 0) std::fprintf(stderr, "FMA loop returned 0\n");
  return total_flops / std::chrono::duration<double>(end - start).count() / 1e9;
}

// "BM_NearPairsIndex/10000/real_time" -> "BM_NearPairsIndex/10000": the name and arguments the
// benchmark registered, without the options Google Benchmark appends, so that a summary can
// look a case up whatever flags it ran with. Threads() cases stay apart.
std::string CaseName(const RunRecorder::Run& run) {
  std::string name = run.run_name.function_name;
  for (const std::string* part : {&run.run_name.args, &run.run_name.threads}) {
    if (!part->empty()) name += "/" + *part;
  }
  return name;
}

}  // namespace

RunRecorder::RunRecorder()
    : ConsoleReporter(isatty(STDOUT_FILENO) != 0 ? OO_Defaults : OO_Tabular) {}

void RunRecorder::ReportRuns(const std::vector<Run>& runs) {
  for (const Run& run : runs) {
    // An errored or empty run has no time per iteration to compare.
    if (run.run_type != Run::RT_Iteration || run.error_occurred || run.iterations == 0) continue;
    runs_[CaseName(run)].push_back(run);
  }
  ConsoleReporter::ReportRuns(runs);
}

std::vector<std::string> RunRecorder::Names() const {
  std::vector<std::string> names;
  for (const auto& [name, runs] : runs_) names.push_back(name);
  return names;
}

const std::vector<RunRecorder::Run>& RunRecorder::Runs(const std::string& name) const {
  static const std::vector<Run> none;
  const auto it = runs_.find(name);
  return it == runs_.end() ? none : it->second;
}

const RunRecorder::Run* RunRecorder::MedianRun(const std::string& name,
                                               const std::function<double(const Run&)>& key) const {
  std::vector<const Run*> sorted;
  for (const Run& run : Runs(name)) sorted.push_back(&run);
  if (sorted.empty()) return nullptr;
  std::sort(sorted.begin(), sorted.end(), [&key](const Run* a, const Run* b) {
    return key(*a) < key(*b);
  });
  return sorted[sorted.size() / 2];
}

std::optional<double> RunRecorder::Seconds(const std::string& name) const {
  const Run* run = MedianRun(name, RealSeconds);
  return run != nullptr ? std::optional<double>(RealSeconds(*run)) : std::nullopt;
}

std::optional<double> RunRecorder::CpuSeconds(const std::string& name) const {
  const auto cpu_seconds = [](const Run& run) {
    return run.cpu_accumulated_time / static_cast<double>(run.iterations);
  };
  const Run* run = MedianRun(name, cpu_seconds);
  return run != nullptr ? std::optional<double>(cpu_seconds(*run)) : std::nullopt;
}

std::optional<double> RunRecorder::Counter(const std::string& name,
                                           const std::string& counter) const {
  // A case sets the same counters in every repetition: one without it sorts as 0.
  const Run* run =
      MedianRun(name, [&counter](const Run& r) { return CounterValue(r, counter).value_or(0.0); });
  return run != nullptr ? CounterValue(*run, counter) : std::nullopt;
}

std::optional<double> RunRecorder::Ratio(const std::string& name,
                                         const std::string& baseline) const {
  const std::optional<double> seconds = Seconds(name);
  const std::optional<double> baseline_seconds = Seconds(baseline);
  if (!seconds || !baseline_seconds || *baseline_seconds <= 0) return std::nullopt;
  return *seconds / *baseline_seconds;
}

double RealSeconds(const RunRecorder::Run& run) {
  return run.real_accumulated_time / static_cast<double>(run.iterations);
}

std::optional<double> CounterValue(const RunRecorder::Run& run, const std::string& counter) {
  const auto it = run.counters.find(counter);
  if (it == run.counters.end()) return std::nullopt;
  return it->second.value;
}

void RegisterWallTimeCase(const std::string& name,
                          const std::function<void(benchmark::State&)>& run) {
  benchmark::RegisterBenchmark(name.c_str(), run)->Unit(benchmark::kMillisecond)->UseRealTime();
}

int RunBenchmarks(int argc,
                  char** argv,
                  const std::function<void(const RunRecorder&)>& print_summary,
                  const std::function<void()>& before_runs) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  if (before_runs) before_runs();
  RunRecorder recorder;
  benchmark::RunSpecifiedBenchmarks(&recorder);
  if (!recorder.Names().empty()) print_summary(recorder);
  benchmark::Shutdown();
  return 0;
}

fs::path SourceDir() {
  const char* dir = std::getenv("WOC_SOURCE_DIR");
  return dir != nullptr ? fs::path(dir) : fs::path(WOC_DEFAULT_SOURCE_DIR);
}

fs::path SharedDir() {
  const char* dir = std::getenv("WOC_SHARED_DIR");
  return dir != nullptr ? fs::path(dir) : SourceDir() / ".." / "shared";
}

fs::path TinyDarknetFiles() { return SharedDir() / "realdata" / "models" / "tiny-darknet"; }

Fp32Peak MeasureFp32Peak(int trials, double seconds_per_trial) {
  __builtin_cpu_init();
  Fp32Peak peak;
  peak.threads = HardwareThreadCount();
  peak.trials = trials;
  Kernel kernel{};
  if (__builtin_cpu_supports("avx512f")) {
    kernel = {FmaLoopAvx512, 2.0 * 16 * kAvx512Accumulators};
    peak.isa = "avx512f";
  } else if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
    kernel = {FmaLoopAvx2, 2.0 * 8 * kAvx2Accumulators};
    peak.isa = "avx2+fma";
  } else {
    peak.isa = "none";
    return peak;
  }
  for (int trial = 0; trial < trials; ++trial) {
    peak.gflops = std::max(peak.gflops, RunTrial(kernel, peak.threads, seconds_per_trial));
  }
  return peak;
}

std::string Describe(const Fp32Peak& peak) {
  if (peak.gflops <= 0) return "FP32 peak: not measured (no AVX2+FMA or AVX-512 on this CPU)";
  char text[160];
  std::snprintf(text,
                sizeof(text),
                "FP32 peak: %.1f GFLOP/s measured (%s FMA loop on %d threads, best of %d)",
                peak.gflops,
                peak.isa.c_str(),
                peak.threads,
                peak.trials);
  return text;
}

std::vector<cv::Mat> Int8CalibrationCrops(const std::string& model) {
  std::vector<cv::Mat> crops;
  const std::filesystem::path train = SharedDir() / "realdata" / "crops" / "train";
  if (model == "tiny-darknet" && std::filesystem::is_directory(train)) {
    for (const char* name : {"forklift", "pallet", "human"}) {
      std::vector<std::filesystem::path> files;
      for (const auto& entry : std::filesystem::directory_iterator(train / name)) {
        if (entry.path().extension() == ".png") files.push_back(entry.path());
      }
      std::sort(files.begin(), files.end());
      // 22 per class, spread over the sorted names.
      const size_t count = std::min<size_t>(files.size(), 22);
      for (size_t i = 0; i < count; ++i) {
        const cv::Mat crop = cv::imread(files[i * files.size() / count].string());
        if (!crop.empty()) crops.push_back(crop);
      }
    }
    if (!crops.empty()) return crops;
  }
  cv::RNG rng(99);
  for (int i = 0; i < 32; ++i) {
    cv::Mat crop(240, 320, CV_8UC3);
    rng.fill(crop, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(crop, crop, cv::Size(7, 7), 2.0);
    crops.push_back(crop);
  }
  return crops;
}

std::string EngineVersions() {
  const char* wait_policy = std::getenv("OMP_WAIT_POLICY");
  const char* spin_count = std::getenv("GOMP_SPINCOUNT");
  return std::string("OpenCV ") + CV_VERSION + ", oneDNN " + OneDnnVersion() +
         ", OMP_WAIT_POLICY " + (wait_policy != nullptr ? wait_policy : "unset") +
         ", GOMP_SPINCOUNT " + (spin_count != nullptr ? spin_count : "unset");
}

}  // namespace woc::bench
