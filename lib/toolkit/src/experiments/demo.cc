#include "woc/toolkit/experiments/demo.h"

#include <algorithm>
#include <iomanip>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/output_folder.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// Copies crops/<class>/* of a synthetic warehouse into dataset/<split>/<class>/ of the demo's
// folder, each file claimed there first.
size_t CopyCrops(const fs::path& synth_dir, OutputFolder& out, const std::string& split) {
  size_t copied = 0;
  const fs::path crops = synth_dir / "crops";
  if (!fs::is_directory(crops)) return 0;
  for (const fs::directory_entry& class_dir : fs::directory_iterator(crops)) {
    if (!class_dir.is_directory()) continue;
    const std::string target = "dataset/" + split + "/" + class_dir.path().filename().string();
    for (const fs::directory_entry& file : fs::directory_iterator(class_dir.path())) {
      if (!file.is_regular_file()) continue;
      fs::copy_file(file.path(),
                    out.Claim(target + "/" + file.path().filename().string()),
                    fs::copy_options::overwrite_existing);
      ++copied;
    }
  }
  return copied;
}

// Refuses a training split too small to train on, naming the option that gives more crops,
// before the dataset is touched. Returns the cross-validation folds the crops allow.
int FoldsForTrainingCrops(const SynthSummary& train, int train_frames) {
  int folds = TrainingOptions().folds;
  for (const char* class_name : {"forklift", "pallet", "human"}) {
    const auto found = train.crops.find(class_name);
    const int crops = found == train.crops.end() ? 0 : static_cast<int>(found->second);
    if (crops < 2) {
      throw UsageError(
          ExpectedFound("at least 2 training crops of class " + std::string(class_name),
                        std::to_string(crops) + " in " + std::to_string(train_frames) +
                            " frames; render more training frames"),
          {"", 0, "train_frames"});
    }
    folds = std::min(folds, crops);
  }
  return folds;
}

}  // namespace

void DemoOptions::Check() const {
  if (out_dir.empty()) throw UsageError(ExpectedFound("an output folder", "none"));
  // The field as the record: the front end names the flag that sets it.
  const auto check_frames = [](const char* name, int frames) {
    if (frames < 4) {
      throw UsageError(ExpectedFound("at least 4 frames", std::to_string(frames)), {"", 0, name});
    }
  };
  check_frames("train_frames", train_frames);
  check_frames("test_frames", test_frames);
  check_frames("validation_frames", validation_frames);
  if (threads < 0) throw UsageError(ExpectedFound("threads >= 0", std::to_string(threads)));
}

std::string ChooseDemoFeatureModel(const std::string& requested,
                                   const std::vector<fs::path>& model_search_path,
                                   std::optional<InferenceEngine> engine,
                                   std::string* why) {
  if (!requested.empty()) {
    *why = "asked for";
    return requested;
  }
  std::string missing;
  for (const char* name : {"caffenet", "tiny-darknet"}) {
    FeatureExtractorOptions options;
    options.model = name;
    options.model_search_path = model_search_path;
    options.threads = 1;
    options.engine = engine;
    try {
      CreateFeatureExtractor(options);
      *why = std::string("its model files were found");
      return name;
    } catch (const Error& error) {
      missing += std::string(missing.empty() ? "" : "; ") + name + ": " + error.what();
    }
  }
  LogInfo("demo: no CNN: " + missing);
  *why = "no CNN weights found for caffenet or tiny-darknet: see 'woc model check NAME'";
  return "hog";
}

DemoSummary RunDemo(const DemoOptions& options,
                    ProgressReporter* progress,
                    const CancellationToken* cancel) {
  options.Check();
  OutputFolderOptions where;
  where.command = "demo";
  where.force = options.force;
  where.expected_files = {"demo.json"};
  OutputFolder out(options.out_dir, std::move(where));
  // Each of these has a record of its own, kept by the command that writes it.
  for (const char* nested : {"synth", "reports", "work"}) out.ClaimFolder(nested);
  const internal::Stopwatch elapsed;
  DemoSummary summary;
  summary.out_dir = options.out_dir;
  summary.feature_model = ChooseDemoFeatureModel(
      options.feature_model, options.model_search_path, options.engine, &summary.model_choice);
  LogInfo("demo: features " + summary.feature_model + " (" + summary.model_choice + ")");

  const fs::path synth = out.path() / "synth";
  const auto render = [&](const char* part, int frames, uint64_t seed, bool crops) {
    SynthOptions synth_options;
    synth_options.frames = frames;
    synth_options.seed = seed;
    synth_options.crops = crops;
    synth_options.force = options.force;
    LogInfo(std::string("demo: rendering the ") + part + " warehouse (" + std::to_string(frames) +
            " frames, seed " + std::to_string(seed) + ")");
    return WriteSyntheticWarehouse(synth / part, synth_options, progress, cancel);
  };
  summary.train = render("train", options.train_frames, options.seed, true);
  summary.test = render("test", options.test_frames, options.seed + 1, true);
  summary.validation = render("validation", options.validation_frames, options.seed + 2, false);

  // Few frames may give a class only a handful of crops: fewer folds then, and a clear error
  // when there are too few to train at all.
  const int folds = FoldsForTrainingCrops(summary.train, options.train_frames);
  // The dataset anew each time: crops of an earlier run with other settings must not linger,
  // but only the crops an earlier demo copied go, never a file the user put there.
  const fs::path dataset = out.path() / "dataset";
  CopyCrops(synth / "train", out, "train");
  CopyCrops(synth / "test", out, "test");
  out.RemoveUnclaimed("dataset/");

  ReproductionOptions reproduction;
  reproduction.dataset = dataset;
  reproduction.validation_recording = synth / "validation" / "recording";
  reproduction.out_dir = out.path() / "reports";
  reproduction.work_dir = out.path() / "work";
  reproduction.force = options.force;
  reproduction.feature_model = summary.feature_model;
  reproduction.model_search_path = options.model_search_path;
  reproduction.engine = options.engine;
  reproduction.threads = options.threads;
  reproduction.training.threads = options.threads;
  reproduction.training.folds = folds;
  reproduction.data_note = "Synthetic data made by woc demo (a procedural warehouse, seeds " +
                           std::to_string(options.seed) + " to " +
                           std::to_string(options.seed + 2) + ", features " +
                           summary.feature_model +
                           "): the paper's figures stand beside woc's for the layout only; "
                           "they were measured on real photos and are not comparable.";
  summary.reproduction = RunReproduction(reproduction, progress, cancel);
  summary.seconds = elapsed.Seconds();
  WriteFileAtomically(out.Claim("demo.json"), summary.ToJson().dump(2) + "\n");
  out.Finish();
  return summary;
}

std::string DemoSummary::BriefReport() const {
  std::ostringstream out;
  out << "demo: features " << feature_model << " (" << model_choice << ")\n";
  const auto count = [](const SynthSummary& s) {
    size_t total = 0;
    for (const auto& [name, n] : s.crops) total += n;
    return total;
  };
  out << "synthetic data: " << count(train) << " training crops, " << count(test)
      << " test crops, a validation recording of " << validation.frames << " frames\n";
  out << reproduction.BriefReport();
  out << "open " << (reproduction.options.out_dir / "README.md").string() << " (" << std::fixed
      << std::setprecision(1) << seconds << " s in all)\n";
  return out.str();
}

nlohmann::json DemoSummary::ToJson() const {
  return {{"out_dir", Utf8ForJson(out_dir.string())},
          {"feature_model", Utf8ForJson(feature_model)},
          {"model_choice", model_choice},
          {"train", train.ToJson()},
          {"test", test.ToJson()},
          {"validation", validation.ToJson()},
          {"reproduction", reproduction.ToJson()},
          {"seconds", seconds}};
}

}  // namespace woc
