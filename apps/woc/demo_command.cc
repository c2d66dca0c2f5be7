// woc demo: synthetic warehouse -> dataset -> features -> SVMs -> detection -> tables, offline.
#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/detection/synthetic_warehouse.h"
#include "woc/toolkit/experiments/demo.h"

namespace woc::cli {
namespace {

class DemoCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("--out", options_.out_dir, "Folder for everything the demo makes")
        ->check(OutputFolderPath())
        ->capture_default_str();
    AddForceOption(app, options_.force);
    app.add_option("--model",
                   options_.feature_model,
                   "Feature model (default: caffenet or tiny-darknet when their files are "
                   "found, else hog)");
    app.add_option("--model-dir",
                   model_dirs_,
                   "Folder with model descriptions and files (repeatable; then ./models)");
    AddEngineOption(app, options_.engine);
    // The demo renders them with woc synth, which makes at most kMaxSynthFrames.
    const CLI::Validator frames = Between(4, kMaxSynthFrames, "a frame count");
    app.add_option("--train-frames", options_.train_frames, "Synthetic frames for training crops")
        ->check(frames)
        ->capture_default_str();
    app.add_option("--test-frames", options_.test_frames, "Synthetic frames for test crops")
        ->check(frames)
        ->capture_default_str();
    app.add_option("--validation-frames",
                   options_.validation_frames,
                   "Frames of the labelled validation recording")
        ->check(frames)
        ->capture_default_str();
    app.add_option("--seed", options_.seed, "Seed of the synthetic warehouse")
        ->capture_default_str();
  }

  int Run(Console& console) override {
    options_.threads = console.common().threads;
    options_.model_search_path = DefaultModelSearchPath(model_dirs_);
    auto progress = console.MakeProgress();
    const DemoSummary summary = RunDemo(options_, progress.get(), &InterruptToken());
    console.out() << summary.BriefReport();
    return kExitSuccess;
  }

 private:
  DemoOptions options_;
  std::vector<std::filesystem::path> model_dirs_;
};

}  // namespace

std::unique_ptr<Command> MakeDemoCommand() { return std::make_unique<DemoCommand>(); }

}  // namespace woc::cli
