// A child process for the kill-and-resume tests: runs ExtractFeatures with a slow fake extractor
// and prints "committed N" on stdout each time a batch is safe in the journal, so the parent
// can SIGKILL it at a known point. Prints the summary as JSON on its last line.
//
//   feature_cache_helper DATASET OUT [--delay-ms N] [--batch N] [--workers N] [--shard K/N]
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>

#include "fake_feature_extractor.h"

#include "woc/toolkit/features/feature_extraction.h"

namespace {

class CommitPrinter : public woc::ProgressReporter {
 public:
  void Start(std::string_view task, size_t) override { features_ = task == "features"; }
  void Advance(size_t items) override {
    if (!features_) return;
    done_ += items;
    std::printf("committed %zu\n", done_);
    std::fflush(stdout);
  }
  void Finish() override {}

 private:
  bool features_ = false;
  size_t done_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::cerr << "usage: feature_cache_helper DATASET OUT [--delay-ms N] [--batch N] "
                 "[--workers N] [--shard K/N]\n";
    return 2;
  }
  woc::FeatureExtractionOptions options;
  options.dataset = argv[1];
  options.output = argv[2];
  options.workers = 1;
  int delay_ms = 0;
  for (int i = 3; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const std::string value = argv[i + 1];
    if (flag == "--delay-ms") {
      delay_ms = std::atoi(value.c_str());
    } else if (flag == "--batch") {
      options.batch_size = std::atoi(value.c_str());
    } else if (flag == "--workers") {
      options.workers = std::atoi(value.c_str());
    } else if (flag == "--shard") {
      options.shard = value;
    } else {
      std::cerr << "unknown flag " << flag << '\n';
      return 2;
    }
  }
  try {
    CommitPrinter progress;
    const woc::FeatureExtractionSummary summary = woc::ExtractFeatures(
        options,
        [delay_ms] {
          return std::make_unique<woc::testing::FakeFeatureExtractor>("stats", delay_ms);
        },
        &progress,
        nullptr);
    std::cout << summary.ToJson().dump() << std::endl;
  } catch (const std::exception& error) {
    std::cerr << "feature_cache_helper: " << error.what() << '\n';
    return 1;
  }
  return 0;
}
