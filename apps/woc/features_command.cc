// woc features: a dataset's CNN (or HOG) features into an HDF5 cache; `info` describes a cache,
// `merge` joins shard caches.
#include <algorithm>
#include <cstdio>
#include <string>

#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/threading.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/features/feature_extraction.h"
#include "woc/toolkit/features/int8_dataset_calibration.h"
#include "woc/toolkit/features/recipe_set.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc::cli {
namespace {

bool IsShard(const std::string& text) {
  try {
    ParseShard(text);
    return true;
  } catch (const UsageError&) {
    return false;
  }
}

std::vector<std::string> LayoutNames() {
  std::vector<std::string> names;
  for (const DatasetLayout layout : {DatasetLayout::kAuto,
                                     DatasetLayout::kIndex,
                                     DatasetLayout::kClassFolders,
                                     DatasetLayout::kSplitClassFolders}) {
    names.emplace_back(ToString(layout));
  }
  return names;
}

// "4.2" for 0.042.
std::string Percent(double fraction) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.1f", 100.0 * fraction);
  return text;
}

class FeaturesCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option(
        "dataset", dataset_, "Dataset folder: index.jsonl, ROOT/CLASS/* or ROOT/SPLIT/CLASS/*");
    app.add_option("--out", output_, "Feature cache to create or bring up to date (HDF5)")
        ->check(OutputFile());
    app.add_option(
           "--model", extractor_.model, "Model description name in the model search path, or hog")
        ->check(NotEmpty("a model name"))
        ->capture_default_str();
    app.add_option("--layer", layers_,
                   "Layer or recipe to make (default: the description's default_layer); repeat "
                   "it for several recipes side by side in one cache from one forward pass "
                   "(then train on one with woc train --recipe, or choose with --select-recipe)");
    AddEngineOption(app, extractor_.engine);
    app.add_flag("--int8",
                 int8_,
                 "Run the network on int8 (oneDNN; VNNI where the CPU has it), calibrated first on "
                 "the training split's images. Faster; the features differ from FP32's, and a "
                 "model trained on them runs int8 too");
    app.add_option("--calibration-images",
                   calibration_.max_images,
                   "With --int8: training images the calibration reads at most, spread over the "
                   "split")
        ->check(AtLeast(1, "an image count"))
        ->capture_default_str();
    app.add_option("--model-dir",
                   model_dirs_,
                   "Folder with model descriptions and files; searched before ./models")
        ->type_name("DIR");
    app.add_option("--shard", options_.shard, "Compute only slice K of N (K/N, 0-based)")
        ->check(Expect(IsShard, "a shard K/N with 0 <= K < N, e.g. 0/4", ""))
        ->type_name("K/N");
    app.add_option(
           "--workers", options_.workers, "Worker threads, one network each (0 = --threads)")
        ->check(AtLeast(0, "a worker count % (0 = --threads)"))
        ->capture_default_str();
    app.add_option("--net-threads",
                   extractor_.threads,
                   "Threads per network (0 = --threads divided by --workers)")
        ->check(AtLeast(0, "a thread count % (0 = --threads divided by --workers)"))
        ->capture_default_str();
    app.add_option("--batch", options_.batch_size, "Images per forward pass and journal record")
        ->check(Between(1, 4096, "a batch size"))
        ->capture_default_str();
    app.add_option("--classes",
                   options_.dataset_options.class_names,
                   "Class order, comma-separated (default: sorted names)")
        ->check(NotEmpty("a class name"))
        ->delimiter(',');
    app.add_option("--groups",
                   options_.dataset_options.groups_file,
                   "CSV giving each image its source photo, so cross-validation keeps a photo's "
                   "crops in one fold: a \"path\" column (relative to the CSV's folder) and a "
                   "\"group\" or \"photo\" column")
        ->type_name("FILE.csv")
        ->check(RegularInputFile());
    AddAugmentOption(app, options_.dataset_options.augmentation,
                     "Also compute each image's mirror image (flip: rows \"<id>#flip\" in the "
                     "image's group), extra training rows for woc train --augment flip; a cache "
                     "made without gains them, one made with loses them on a run without");
    app.add_option(
           "--layout", layout_, "Dataset form: auto, index, class-folders, split-class-folders")
        ->check(OneOf(LayoutNames()))
        ->capture_default_str();
    app.add_option("--max-pixels",
                   options_.max_pixels,
                   "Refuse images whose header announces more pixels (width x height) than this, "
                   "before decoding them")
        ->check(AtLeast(1, "a pixel count"))
        ->capture_default_str();
    app.add_flag("--replace",
                 options_.replace_mismatched,
                 "Replace an output that holds other features instead of refusing");
    app.add_option("--deflate",
                   options_.write_options.deflate_level,
                   "Compression level of the cache (0 = none)")
        ->check(Between(0, 9, "a deflate level"))
        ->capture_default_str();
    app.add_option("--summary",
                   summary_path_,
                   "Write the full summary as JSON here (default: CACHE.h5.summary.json)")
        ->type_name("FILE.json")
        ->check(OutputFile());
  }

  int Run(Console& console) override {
    if (dataset_.empty()) throw UsageError(ExpectedFound("a DATASET folder", "none"));
    if (output_.empty()) throw UsageError(ExpectedFound("--out CACHE.h5", "none"));
    options_.dataset = dataset_;
    options_.output = output_;
    options_.dataset_options.layout = DatasetLayoutFromString(layout_);
    const int threads = ResolveThreadCount(console.common().threads);
    if (options_.workers == 0) options_.workers = threads;
    if (extractor_.threads == 0) extractor_.threads = std::max(1, threads / options_.workers);
    extractor_.batch_size = options_.batch_size;
    extractor_.model_search_path = DefaultModelSearchPath(model_dirs_);
    if (layers_.size() == 1) extractor_.layer = layers_.front();
    extractor_.Check();
    options_.Check();
    if (int8_ && layers_.size() > 1) {
      throw UsageError(ExpectedFound("one --layer with --int8 (each recipe is calibrated alone)",
                                     std::to_string(layers_.size()) + " layers"));
    }

    if (int8_) Calibrate(console);
    auto progress = console.MakeProgress();
    const FeatureExtractorOptions extractor = extractor_;
    const std::vector<std::string> layers =
        layers_.empty() ? std::vector<std::string>{""} : layers_;
    const FeatureExtractionSummary summary = ExtractFeatures(
        options_,
        [extractor, layers] { return CreateRecipeSetExtractor(extractor, layers); },
        progress.get(),
        &InterruptToken());
    console.out() << summary.BriefReport();
    const std::filesystem::path summary_path =
        summary_path_.empty() ? std::filesystem::path(output_ + ".summary.json")
                              : std::filesystem::path(summary_path_);
    WriteFileAtomically(summary_path, summary.ToJson().dump(2) + "\n");
    return ExitStatusOf(summary);
  }

 private:
  // Measures the int8 ranges on the training split; the extractors then run int8.
  void Calibrate(Console& console) {
    calibration_.dataset = options_.dataset;
    calibration_.dataset_options = options_.dataset_options;
    // The ranges come from the images themselves; mirror images would only count them twice.
    calibration_.dataset_options.augmentation = Augmentation::kNone;
    calibration_.max_pixels = options_.max_pixels;
    const Int8DatasetCalibration measured = CalibrateInt8OnDataset(calibration_, extractor_);
    extractor_.int8 = measured.calibration;
    console.out() << "int8 calibration: " << measured.images_used << " images of split '"
                  << calibration_.split << "'"
                  << (measured.images_skipped > 0
                          ? " (" + std::to_string(measured.images_skipped) + " skipped)"
                          : std::string())
                  << ": " << DescribePrecision(measured.calibration) << ", features within "
                  << Percent(measured.calibration.feature_error)
                  << " % of FP32's (relative L2, on the calibration crops)\n";
  }

  bool int8_ = false;
  Int8DatasetCalibrationOptions calibration_;
  std::string dataset_;
  std::string output_;
  std::string layout_{ToString(DatasetLayout::kAuto)};
  std::string summary_path_;
  std::vector<std::filesystem::path> model_dirs_;
  std::vector<std::string> layers_;
  FeatureExtractionOptions options_;
  FeatureExtractorOptions extractor_;
};

class FeaturesInfoCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("cache", cache_, "Feature cache (HDF5)")->required();
    app.add_flag("--json", json_, "Print the information as JSON");
  }

  int Run(Console& console) override {
    const FeatureCacheInfo info = ReadFeatureCacheInfo(cache_);
    if (json_) {
      console.out() << ToJson(info).dump(2) << '\n';
    } else {
      console.out() << FormatFeatureCacheInfo(info);
    }
    return kExitSuccess;
  }

 private:
  std::string cache_;
  bool json_ = false;
};

class FeaturesMergeCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("--out",
                   output_,
                   "Merged cache to write: a new file, or a cache of the same "
                   "features to replace (never one of the inputs)")
        ->type_name("CACHE.h5")
        ->check(OutputFile());
    app.add_option("inputs", inputs_, "Caches to merge, e.g. the shards of one dataset")
        ->required();
    app.add_flag("--force",
                 options_.replace_other_output,
                 "Replace an --out file that is not a cache of the same features");
    app.add_option("--deflate", options_.write.deflate_level, "Compression level (0 = none)")
        ->check(Between(0, 9, "a deflate level"))
        ->capture_default_str();
  }

  int Run(Console& console) override {
    // The output once came first among the caches, so a forgotten output name made the first
    // shard the output; a merge now names its output with --out and nothing else.
    if (output_.empty()) {
      throw UsageError(ExpectedFound(
          "the output as --out CACHE.h5 (woc features merge --out features.h5 part-*.h5; every "
          "positional argument is an input)",
          "no --out"));
    }
    const FeatureCacheMergeSummary summary = MergeFeatureCaches(inputs_, output_, options_);
    console.out() << "merged " << summary.inputs.size() << " caches (" << summary.rows_read
                  << " rows, " << summary.rows_duplicate << " duplicates) into "
                  << summary.output.string() << ": " << summary.rows_written << " rows, engine "
                  << DescribeFeatureEngine(summary.engine) << '\n';
    return kExitSuccess;
  }

 private:
  std::string output_;
  std::vector<std::filesystem::path> inputs_;
  FeatureCacheMergeOptions options_;
};

}  // namespace

std::unique_ptr<Command> MakeFeaturesCommand() { return std::make_unique<FeaturesCommand>(); }
std::unique_ptr<Command> MakeFeaturesInfoCommand() {
  return std::make_unique<FeaturesInfoCommand>();
}
std::unique_ptr<Command> MakeFeaturesMergeCommand() {
  return std::make_unique<FeaturesMergeCommand>();
}

}  // namespace woc::cli
