// woc reproduce: the paper's Tables 2, 3 and 4 (and the layer and clutter experiments, and with
// --track Table 4b on tracking) from one command or one --config file, each beside the paper's
// figures.
#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/experiments/reproduction.h"

namespace woc::cli {
namespace {

class ReproduceCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.footer(
        "Example config (--config reproduce.json; keys are the long option names):\n"
        "  {\"dataset\": \"datasets/paper\", \"validation-recording\": \"recordings/aisle3\",\n"
        "   \"model\": \"caffenet\", \"compare-layers\": [\"fc6\", \"pool5\"], \"out\": "
        "\"reports\"}");
    app.add_option("--dataset",
                   options_.dataset,
                   "Train/test images: index.jsonl (woc dataset fetch) or ROOT/SPLIT/CLASS/*")
        ->required()
        ->check(CLI::ExistingPath);
    app.add_option("--validation-recording",
                   options_.validation_recording,
                   "Recording with labels.json: Table 3 (validation) and Table 4 (timing)")
        ->check(CLI::ExistingDirectory);
    app.add_option("--out", options_.out_dir, "Folder for the tables and reports")
        ->check(OutputFolderPath())
        ->capture_default_str();
    app.add_option("--work-dir",
                   options_.work_dir,
                   "Feature caches, models, detections (default: OUT/work; reused by reruns)")
        ->check(OutputFolderPath());
    AddForceOption(app, options_.force);
    app.add_option("--model",
                   options_.feature_model,
                   "Feature model description name (models/NAME.json), or hog")
        ->capture_default_str();
    app.add_option("--layer", options_.layer,
                   "Layer or feature recipe of the main run (default: the description's)");
    app.add_option("--groups",
                   options_.groups_file,
                   "CSV of the dataset's images and source photos (columns path and group or "
                   "photo): cross-validation keeps a photo's crops in one fold")
        ->check(RegularInputFile());
    AddEngineOption(app, options_.engine);
    AddAugmentOption(app, options_.training.augment,
                     "Features of the dataset's mirror images too (flip), trained on as extra "
                     "training rows in their originals' folds; never tested");
    app.add_flag("--int8",
                 options_.int8,
                 "Features on int8 (oneDNN), each layer calibrated on the training split first; "
                 "the models then run int8 in detection too");
    app.add_option("--compare-recipes,--compare-layers",
                   options_.compare_layers,
                   "More feature recipes or layers to train and test beside the main run (e.g. "
                   "leaky18-meanmax, or fc6 pool5): cross-validated accuracy on the training "
                   "split, test accuracy per class with bootstrap intervals, and McNemar's test "
                   "against the main run (--layer), in layers.md");
    app.add_option("--clutter-class",
                   options_.clutter_class,
                   "A dataset class left out of the main run and added in a second one");
    app.add_option("--model-dir",
                   model_dirs_,
                   "Folder with model descriptions and files, searched first (repeatable; then "
                   "$WOC_MODEL_PATH, ./models, the descriptions woc ships)");
    app.add_option("--teach-in-frames",
                   options_.teach_in_frames,
                   "Fit the ground plane on the recording's first N frames first (0 = use its "
                   "calibration.json as it is)")
        ->check(AtLeast(0, "a frame count"))
        ->capture_default_str();
    app.add_option(
           "--workers", options_.workers, "Feature workers, one network each (0 = --threads)")
        ->check(AtLeast(0, "a worker count % (0 = --threads)"))
        ->capture_default_str();
    app.add_option("--batch", options_.batch_size, "Crops per forward pass")
        ->check(Between(1, 4096, "a batch size"))
        ->capture_default_str();
    app.add_option("--c-grid", options_.training.c_grid, "C values tried by cross-validation")
        ->check(Above(0, "a C value"))
        ->capture_default_str();
    app.add_option("--folds", options_.training.folds, "Cross-validation folds")
        ->check(FoldCount())
        ->capture_default_str();
    app.add_option("--seed", options_.training.seed, "Seed of the folds and the bootstrap")
        ->capture_default_str();
    app.add_option("--bootstrap",
                   options_.evaluation.bootstrap_resamples,
                   "Bootstrap resamples for the confidence intervals")
        ->check(Between(0, 1000000, "a resample count"))
        ->capture_default_str();
    app.add_option("--max-frames",
                   options_.detection.max_frames,
                   "Use at most this many frames of the recording (0 = all)")
        ->check(AtLeast(0, "a frame count % (0 = all)"))
        ->capture_default_str();
    app.add_flag("--track",
                 options_.track,
                 "Run the validation recording again with tracking (the tracker's defaults, as "
                 "woc detect --track): Table 4b, time and CNN crops per frame without and with "
                 "tracking, MOTA, IDF1, class shares and first-detection ranges");
    app.add_option("--note", options_.data_note, "A line shown above the tables");
  }

  int Run(Console& console) override {
    options_.threads = console.common().threads;
    options_.training.threads = console.common().threads;
    options_.evaluation.seed = options_.training.seed;
    options_.model_search_path = DefaultModelSearchPath(model_dirs_);
    auto progress = console.MakeProgress();
    const ReproductionSummary summary =
        RunReproduction(options_, progress.get(), &InterruptToken());
    console.out() << summary.BriefReport();
    return ExitStatusOf(summary);
  }

 private:
  ReproductionOptions options_;
  std::vector<std::filesystem::path> model_dirs_;
};

}  // namespace

std::unique_ptr<Command> MakeReproduceCommand() { return std::make_unique<ReproduceCommand>(); }

}  // namespace woc::cli
