// woc train: linear SVMs on a feature cache's training split, C by cross-validation, written
// as a trained model folder (manifest.json, weights.bin, training_summary.json); with
// --select-recipe, first the features themselves chosen among several caches by cross-validation.
#include <functional>

#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/runtime/base/error.h"
#include "woc/toolkit/training/train_model.h"

namespace woc::cli {
namespace {

// Binds an enum field to a string option: the default comes from the field, the valid values
// are listed in --help and checked, and the parsed value is written straight into the field.
template <typename Enum>
CLI::Option* AddEnumOption(CLI::App& app, const std::string& name, Enum& field,
                           const std::vector<Enum>& values,
                           std::function<Enum(std::string_view)> parse,
                           const std::string& description) {
  std::vector<std::string> names;
  for (const Enum value : values) names.emplace_back(ToString(value));
  return app
      .add_option_function<std::string>(
          name, [&field, parse](const std::string& text) { field = parse(text); }, description)
      ->check(OneOf(names))
      ->default_str(std::string(ToString(field)));
}

class TrainCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("cache", caches_,
                   "Feature cache (HDF5) with a training split; with --select-recipe, several "
                   "caches of the same images with different features (one per recipe)")
        ->required()
        ->check(CLI::ExistingFile);
    app.add_flag("--select-recipe", select_,
                 "Cross-validate every cache given, and every recipe of a cache that holds "
                 "several, on the training split and train on the one with the best balanced "
                 "accuracy (the test split is never read)");
    app.add_option("--recipe", recipe_,
                   "The recipe to train on, of a cache that holds several (woc features with "
                   "several --layer)")
        ->excludes("--select-recipe");
    AddOutFolderOption(app, out_, "Trained model folder to write, e.g. models/trained/NAME");
    AddForceOption(app, force_);
    AddEnumOption<SvmTrainer>(app, "--trainer", options_.trainer,
                              {SvmTrainer::kLibsvm, SvmTrainer::kOpencv}, ParseSvmTrainer,
                              "SVM solver");
    AddEnumOption<ClassifierScheme>(app, "--scheme", options_.scheme,
                                    {ClassifierScheme::kOneVsOne, ClassifierScheme::kOneVsRest},
                                    ParseClassifierScheme, "Binary decomposition of the classes");
    AddEnumOption<FeatureNormalization>(
        app, "--normalization", options_.normalization,
        {FeatureNormalization::kNone, FeatureNormalization::kL2, FeatureNormalization::kStandardize},
        ParseFeatureNormalization,
        "Feature normalisation, fitted on the training rows and stored with the model");
    app.add_option("--c-grid", options_.c_grid, "C values tried by cross-validation")
        ->check(Above(0, "a C value"))
        ->delimiter(',')
        ->capture_default_str();
    app.add_option("--folds", options_.folds,
                   "Stratified cross-validation folds, by group when the cache's rows have "
                   "groups (woc features --groups), else by row (0 = none; needs a single C)")
        ->check(FoldCount())
        ->capture_default_str();
    AddEnumOption<ClassWeighting>(app, "--class-weights", options_.class_weights,
                                  {ClassWeighting::kNone, ClassWeighting::kBalanced},
                                  ParseClassWeighting,
                                  "Per-class C weights (balanced: n / (classes * n_class))");
    AddEnumOption<CvMetric>(app, "--cv-metric", options_.cv_metric,
                            {CvMetric::kAccuracy, CvMetric::kBalancedAccuracy}, ParseCvMetric,
                            "What the chosen C maximises");
    app.add_option("--seed", options_.seed, "Seed of the fold assignment")->capture_default_str();
    app.add_flag("--probability", options_.probability,
                 "Fit Platt sigmoids for probability estimates");
    app.add_option("--tolerance", options_.tolerance, "Solver stopping tolerance")
        ->check(Above(0, "a tolerance"))
        ->capture_default_str();
    app.add_option("--cache-mb", options_.cache_mb, "libsvm kernel cache per training (MB)")
        ->check(AtLeast(1, "a cache size in MB"))
        ->capture_default_str();
    AddAugmentOption(app, options_.augment,
                     "Train on the cache's derived rows too (flip: the mirror images of woc "
                     "features --augment flip): in each training fold beside their originals, "
                     "never held out; without it they are ignored");
    app.add_option("--split", options_.split, "Split to train on")
        ->check(NotEmpty("a split name (e.g. train)"))
        ->capture_default_str();
  }

  int Run(Console& console) override {
    options_.threads = console.common().threads;
    options_.Check();
    auto progress = console.MakeProgress();
    if (caches_.size() > 1 && !select_) {
      throw UsageError(ExpectedFound("one feature cache (or --select-recipe to choose among " +
                                         std::to_string(caches_.size()) + ")",
                                     std::to_string(caches_.size()) + " caches"));
    }
    const TrainModelSummary summary =
        select_ ? TrainModelSelectingFeatures({caches_.begin(), caches_.end()},
                                              {out_, force_},
                                              options_,
                                              progress.get(),
                                              &InterruptToken())
                : TrainModelFromCache(caches_.front(),
                                      {out_, force_},
                                      options_,
                                      progress.get(),
                                      &InterruptToken(),
                                      recipe_);
    console.out() << summary.SelectionReport() << summary.training.BriefReport()
                  << "model written to " << out_
                  << " (full summary in " << (std::filesystem::path(out_) / kTrainingSummaryFileName).string()
                  << ")\n";
    return kExitSuccess;
  }

 private:
  std::vector<std::string> caches_;
  bool select_ = false;
  std::string recipe_;
  std::string out_;
  bool force_ = false;
  TrainingOptions options_;
};

}  // namespace

std::unique_ptr<Command> MakeTrainCommand() { return std::make_unique<TrainCommand>(); }

}  // namespace woc::cli
