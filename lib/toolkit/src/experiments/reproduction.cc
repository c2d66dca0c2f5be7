#include "woc/toolkit/experiments/reproduction.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <memory>
#include <set>
#include <sstream>

#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/base/threading.h"
#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/runtime/system_info.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/detection/teach_in.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/features/feature_extraction.h"
#include "woc/toolkit/features/int8_dataset_calibration.h"
#include "woc/toolkit/features/recipe_set.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/output_folder.h"
#include "woc/toolkit/training/html_report.h"
#include "woc/toolkit/training/report.h"
#include "woc/toolkit/training/train_model.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

std::string Fixed(double value, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << value;
  return out.str();
}

std::string Percent(double share) { return Fixed(100 * share, 1); }

// File and folder names are made from model and layer names; keep them tame.
std::string SafeName(std::string text) {
  for (char& c : text) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '_' || c == '.';
    if (!ok) c = '_';
  }
  return text;
}

std::string ProvenanceMarkdown(const EvaluationProvenance& p) {
  std::string text;
  for (const std::string& line : ProvenanceLines(p)) text += "- " + line + "\n";
  return text;
}

// The rows of `set` whose class is not `dropped`, relabelled to the remaining classes.
FeatureSet WithoutClass(const FeatureSet& set, const std::string& dropped) {
  FeatureSet out;
  out.identity = set.identity;
  std::vector<int> new_label(set.class_names.size(), -1);
  for (size_t i = 0; i < set.class_names.size(); ++i) {
    if (set.class_names[i] == dropped) continue;
    new_label[i] = static_cast<int>(out.class_names.size());
    out.class_names.push_back(set.class_names[i]);
  }
  std::vector<int> kept;
  for (size_t r = 0; r < set.rows.size(); ++r) {
    if (new_label[static_cast<size_t>(set.rows[r].label)] >= 0) kept.push_back(static_cast<int>(r));
  }
  out.features.create(static_cast<int>(kept.size()), set.features.cols, CV_32F);
  for (size_t k = 0; k < kept.size(); ++k) {
    set.features.row(kept[k]).copyTo(out.features.row(static_cast<int>(k)));
    FeatureRow row = set.rows[static_cast<size_t>(kept[k])];
    row.label = new_label[static_cast<size_t>(row.label)];
    out.rows.push_back(std::move(row));
  }
  return out;
}

// "the onednn engine", "the opencv engine (oneDNN cannot run it: ...)" or, for HOG, "no
// inference engine (HOG)": which engine computed a set of features.
std::string EngineText(const std::string& engine, const std::string& note) {
  if (engine.empty()) return "no inference engine (HOG)";
  std::string text = "the " + engine + " engine";
  if (!note.empty()) text += " (oneDNN cannot run it: " + note + ")";
  return text;
}

bool HasClass(const FeatureSet& set, const std::string& name) {
  return std::find(set.class_names.begin(), set.class_names.end(), name) != set.class_names.end();
}

class Reproduction {
 public:
  Reproduction(const ReproductionOptions& options,
               ProgressReporter* progress,
               const CancellationToken* cancel)
      : options_(options), progress_(progress), cancel_(cancel) {
    work_dir_ = options_.work_dir.empty() ? options_.out_dir / "work" : options_.work_dir;
    threads_ = ResolveThreadCount(options_.threads);
    workers_ = options_.workers > 0 ? options_.workers : threads_;
  }

  ReproductionSummary Run() {
    OpenFolders();
    const internal::Stopwatch elapsed;
    summary_.options = options_;
    summary_.woc_version = GetBuildInfo().version;
    summary_.woc_commit = GetBuildInfo().git_commit;
    const nlohmann::json runtime = DescribeRuntime();
    if (runtime.contains("cpu") && runtime["cpu"].contains("model")) {
      summary_.cpu = runtime["cpu"]["model"].get<std::string>() + ", " +
                     std::to_string(HardwareThreadCount()) + " hardware threads";
    }

    // The main layer first: its cache and model serve Tables 2-4.
    std::vector<std::string> layers = {options_.layer};
    for (const std::string& layer : options_.compare_layers) {
      if (std::find(layers.begin(), layers.end(), layer) == layers.end()) layers.push_back(layer);
    }
    CacheInfo main_cache;
    const std::vector<CacheInfo> caches = ComputeLayerCaches(layers);
    for (size_t i = 0; i < layers.size(); ++i) {
      const CacheInfo& cache = caches[i];
      ReproductionRun run = TrainAndTest(cache, options_.clutter_class);
      if (i == 0) {
        summary_.main = run;
        main_cache = cache;
      }
      if (i > 0) run.versus_main = CompareEvaluations(summary_.main.test, run.test);
      summary_.layer_runs.push_back(std::move(run));
    }
    if (!options_.clutter_class.empty()) {
      summary_.clutter_run = TrainAndTest(main_cache, "");
      summary_.clutter_run->name += "-with-" + SafeName(options_.clutter_class);
    }
    if (!options_.validation_recording.empty()) Validate();
    WriteTables();
    WriteHtml();
    summary_.seconds = elapsed.Seconds();
    Write("reproduction.json", summary_.ToJson().dump(2) + "\n");
    work_->Finish();
    out_->Finish();
    return summary_;
  }

 private:
  FeatureExtractorOptions ExtractorOptions(const std::string& layer) const {
    FeatureExtractorOptions extractor;
    extractor.model = options_.feature_model;
    extractor.layer = layer;
    extractor.model_search_path = options_.model_search_path;
    extractor.batch_size = options_.batch_size;
    extractor.threads = std::max(1, threads_ / workers_);
    extractor.engine = options_.engine;
    return extractor;
  }

  struct CacheInfo {
    fs::path path;
    std::string layer;         // The layer read, as the extractor names it.
    size_t failed_images = 0;  // Images left out.
    std::string engine;        // The engine of this run's extractors ("" for HOG).
    std::string engine_note;   // Why "auto" left the network to OpenCV, or "".
  };

  // One cache per layer, in order. Several CNN layers or recipes are computed in one forward
  // pass into one cache of them all (recipe_set.h), then split into a cache per recipe, which
  // the runs train and test on. int8 calibrates each layer alone, so it computes them one by one.
  std::vector<CacheInfo> ComputeLayerCaches(const std::vector<std::string>& layers) {
    std::vector<CacheInfo> caches;
    if (layers.size() == 1 || options_.int8 || options_.feature_model == "hog") {
      for (const std::string& layer : layers) {
        caches.push_back(ComputeFeatures(options_.dataset, {layer}, ""));
      }
      return caches;
    }
    const CacheInfo all = ComputeFeatures(options_.dataset, layers, "");
    const FeatureSet set = LoadFeatureCache(all.path);
    FeatureCacheWriteOptions write_options;
    write_options.engine = all.engine.empty() ? std::nullopt : std::optional<std::string>(all.engine);
    for (const std::string& name : RecipeNames(set, all.path.string())) {
      CacheInfo part = all;
      part.layer = name;
      part.path = all.path.parent_path() /
                  (all.path.stem().string() + "-" + SafeName(name) + all.path.extension().string());
      WriteFeatureCache(part.path, SelectRecipe(set, name, all.path.string()), write_options);
      caches.push_back(std::move(part));
    }
    return caches;
  }

  // Brings work_dir/features/<model>-<layer><suffix>.h5 (or <model>-recipes<suffix>.h5 for
  // several layers, side by side) up to date with `dataset`.
  CacheInfo ComputeFeatures(const fs::path& dataset,
                            const std::vector<std::string>& layers,
                            const std::string& suffix) {
    const std::string& layer = layers.front();
    FeatureExtractorOptions extractor = ExtractorOptions(layer);
    if (options_.int8) {
      Int8DatasetCalibrationOptions calibration;
      calibration.dataset = dataset;
      LogInfo("reproduce: int8 calibration on the training split of " + dataset.string());
      extractor.int8 = CalibrateInt8OnDataset(calibration, extractor).calibration;
    }
    const std::string layer_name = layers.size() > 1 ? "recipes" : layer.empty() ? "default" : layer;
    FeatureExtractionOptions options;
    options.dataset = dataset;
    // The photo groups and the mirror images belong to the training dataset, not to the
    // validation crops.
    if (dataset == options_.dataset) {
      options.dataset_options.groups_file = options_.groups_file;
      options.dataset_options.augmentation = options_.training.augment;
    }
    options.output = work_dir_ / "features" /
                     (SafeName(options_.feature_model + "-" + layer_name) + suffix + ".h5");
    options.workers = workers_;
    options.batch_size = options_.batch_size;
    // A changed model description makes other features: start that cache afresh.
    options.replace_mismatched = true;
    fs::create_directories(options.output.parent_path());
    LogInfo("reproduce: features of " + dataset.string() + " -> " + options.output.string());
    // The factory runs on this thread (once per worker), and every worker gets the same engine.
    CacheInfo info;
    const auto factory = [&extractor, &layers, &info] {
      std::unique_ptr<FeatureExtractor> made = CreateRecipeSetExtractor(extractor, layers);
      info.engine = made->engine();
      info.engine_note = made->engine_note();
      return made;
    };
    const FeatureExtractionSummary result = ExtractFeatures(options, factory, progress_, cancel_);
    if (!result.failures.empty()) {
      LogWarning("reproduce: " + std::to_string(result.failures.size()) + " image(s) of " +
                 dataset.string() + " have no features and are left out (see " +
                 options.output.string() + ".summary.json)");
      WriteFileAtomically(options.output.string() + ".summary.json",
                          result.ToJson().dump(2) + "\n");
    }
    info.path = options.output;
    info.layer = result.identity.layer;
    info.failed_images = result.failures.size();
    return info;
  }

  ReproductionRun TrainAndTest(const CacheInfo& info, const std::string& dropped_class) {
    const fs::path& cache = info.path;
    ReproductionRun run;
    run.layer = info.layer;
    run.failed_images = info.failed_images;
    run.engine = info.engine;
    run.engine_note = info.engine_note;
    run.name = SafeName(options_.feature_model + "-" + run.layer);
    run.cache = cache;
    if (!dropped_class.empty()) {
      const FeatureSet set = LoadFeatureCache(cache);
      if (!HasClass(set, dropped_class)) {
        throw InputError(
            ExpectedFound(
                "a class '" + dropped_class + "' (the clutter class) in " + cache.string(),
                "only " + std::to_string(set.class_names.size()) + " other classes"),
            {options_.dataset.string()});
      }
      run.cache = cache.parent_path() /
                  (cache.stem().string() + "-without-" + SafeName(dropped_class) + ".h5");
      WriteFeatureCache(run.cache, WithoutClass(set, dropped_class));
    }
    run.cache_sha256 = Sha256OfFile(run.cache);
    run.model = work_dir_ / "models" /
                (run.name + (dropped_class.empty() && !options_.clutter_class.empty()
                                 ? "-with-" + SafeName(options_.clutter_class)
                                 : ""));
    if (cancel_) cancel_->ThrowIfCancelled("feature caches and models so far are kept");
    LogInfo("reproduce: training " + run.model.string());
    const TrainModelSummary trained =
        TrainModelFromCache(run.cache, run.model, options_.training, progress_, cancel_);
    run.chosen_c = trained.training.chosen_c;
    for (const CrossValidationPoint& point : trained.training.cross_validation) {
      if (point.c == run.chosen_c) run.cross_validation = point;
    }
    run.dimension = trained.training.dimension;
    EvaluationOptions evaluation = options_.evaluation;
    evaluation.split = "test";
    run.test = EvaluateModelOnCache(run.model, run.cache, evaluation);
    return run;
  }

  void Validate() {
    if (options_.teach_in_frames > 0) {
      TeachInOptions teach_in;
      teach_in.frames = options_.teach_in_frames;
      const TeachInSummary taught =
          TeachIn(options_.validation_recording, teach_in, progress_, cancel_);
      LogInfo("reproduce: ground plane taught in on " + std::to_string(taught.frames) +
              " frame(s) of " + options_.validation_recording.string());
    }
    const Recording recording = Recording::Open(options_.validation_recording);
    if (!recording.has_labels()) {
      summary_.validation_note = "the recording has no labels.json: no Table 3";
    }
    const auto classifier = BundleObstacleClassifier::Load(summary_.main.model, BundleOptions());
    DetectionOptions detection = options_.detection;
    detection.write_crops = true;
    detection.model_folder = summary_.main.model.string();
    const fs::path detect_dir = work_dir_ / "detect";
    summary_.detection =
        RunDetection(recording, detect_dir, detection, classifier, progress_, cancel_);
    summary_.validated = summary_.detection.frames > 0;
    if (options_.track) RunTrackedDetection(recording, detection);
    if (!summary_.detection.evaluated) return;
    if (summary_.detection.evaluation.matched == 0) {
      summary_.validation_note =
          "no detection matched a label on the validation recording: no Table 3";
      return;
    }
    // The matched crops are the warehouse-validation split.
    const CacheInfo validation_cache =
        ComputeFeatures(detect_dir / "crops", {options_.layer}, "-validation");
    summary_.validation_cache = validation_cache.path;
    summary_.validation_engine = validation_cache.engine;
    summary_.validation_cache_sha256 = Sha256OfFile(summary_.validation_cache);
    EvaluationOptions evaluation = options_.evaluation;
    evaluation.split = kValidationSplit;
    summary_.validation =
        EvaluateModelOnCache(summary_.main.model, summary_.validation_cache, evaluation);
  }

  // Table 4b's run. A classifier of its own, so that both runs start with a cold network and
  // the timings compare like with like. The crops are Table 3's, written by the untracked run;
  // writing them again would only cost disk time, which the pipeline's timings do not include.
  void RunTrackedDetection(const Recording& recording, DetectionOptions detection) {
    const auto classifier = BundleObstacleClassifier::Load(summary_.main.model, BundleOptions());
    detection.pipeline.tracking = options_.tracker;
    detection.write_crops = false;
    LogInfo("reproduce: the validation recording again, with tracking");
    summary_.tracked_detection = RunDetection(
        recording, work_dir_ / "detect-tracked", detection, classifier, progress_, cancel_);
  }

  // The truck's classifier of the trained model: its size table, features and int8 ranges are
  // the bundle's; the run chooses where the network's files are, the threads and the engine.
  BundleClassifierOptions BundleOptions() const {
    BundleClassifierOptions bundle;
    bundle.model_search_path = options_.model_search_path;
    bundle.threads = threads_;
    bundle.engine = options_.engine;
    return bundle;
  }

  void Write(const std::string& name, const std::string& text) {
    WriteFileAtomically(out_->Claim(name), text);
    summary_.written.push_back(options_.out_dir / name);
  }

  // The full report of an evaluation in out_dir/<relative>.
  void WriteReport(const ModelEvaluation& evaluation, const std::string& relative) {
    for (const char* name : kReportFiles) out_->Claim(relative + "/" + name);
    WriteEvaluationReport(evaluation, out_->path() / relative);
    for (const char* name : kReportFiles) {
      summary_.written.push_back(options_.out_dir / relative / name);
    }
  }

  // Each table's file and report; each returns its section of README.md.
  void WriteTables() {
    std::string readme = ReadmeIntroduction();
    readme += WriteTestTable();
    readme += WriteValidationTable();
    readme += WriteTimingTables();
    readme += WriteLayerTable();
    readme += WriteClutterTable();
    readme += "## Rerun\n\nThe same command again reuses the feature caches in `" +
              Utf8ForJson(work_dir_.string()) +
              "` (only new or changed images are computed) and retrains the models "
              "deterministically. Full summary: `reproduction.json`.\n";
    Write("README.md", readme);
  }

  // report.html: Tables 2 and 3 beside the paper's figures, with their confusion matrices and
  // crops, from the evaluations the reports above were written from.
  void WriteHtml() {
    HtmlReport report;
    report.title = "woc reproduce";
    report.provenance = {"computed by woc " + summary_.woc_version + " (" + summary_.woc_commit +
                         ") from " + options_.dataset.string() +
                         (options_.validation_recording.empty()
                              ? std::string()
                              : " and the recording " + options_.validation_recording.string())};
    report.links = {"README.md", "reproduction.json"};
    const auto section = [&](std::string title,
                             const ModelEvaluation& evaluation,
                             const std::map<std::string, double>& paper,
                             const std::string& relative,
                             const fs::path& images) {
      report.sections.push_back({std::move(title),
                                 &evaluation,
                                 paper,
                                 relative + "/" + EvaluationReportFiles::kJson,
                                 relative + "/" + EvaluationReportFiles::kHeatmapPng,
                                 images,
                                 nullptr,
                                 ""});
    };
    section("Table 2: test split",
            summary_.main.test,
            PaperFigures::TestAccuracyPercent(),
            summary_.main.name + "/test",
            options_.dataset);
    if (summary_.validation) {
      section("Table 3: warehouse validation split",
              *summary_.validation,
              PaperFigures::ValidationAccuracyPercent(),
              summary_.main.name + "/validation",
              work_dir_ / "detect" / "crops");
    }
    const HtmlReportSummary html = WriteHtmlReport(
        report, out_->path(), [&](const std::string& relative) { return out_->Claim(relative); });
    summary_.written.push_back(options_.out_dir / HtmlReportFiles::kPage);
    LogInfo("reproduce: " + html.page.string() + ": " + std::to_string(html.thumbnails) +
            " thumbnails, " + std::to_string(html.bytes) + " bytes in " +
            std::to_string(html.seconds) + " s");
  }

  std::string ReadmeIntroduction() const {
    std::string readme = "# woc reproduce\n\n";
    if (!options_.data_note.empty()) readme += "**" + options_.data_note + "**\n\n";
    return readme + "Computed by woc " + summary_.woc_version + " (`" + summary_.woc_commit +
           "`) from `" + Utf8ForJson(options_.dataset.string()) + "`" +
           (options_.validation_recording.empty()
                ? std::string()
                : " and the recording `" + Utf8ForJson(options_.validation_recording.string()) +
                      "`") +
           ". Every woc figure below was computed in this run; the paper's are its published "
           "figures, for comparison.\n\n";
  }

  // Table 2: the main run on the test split.
  std::string WriteTestTable() {
    const std::string table2 =
        FormatAccuracyTable(
            "Table 2: test split", summary_.main.test.result, PaperFigures::TestAccuracyPercent()) +
        "\n" + ProvenanceMarkdown(summary_.main.test.provenance) + "- features computed by " +
        EngineText(summary_.main.engine, summary_.main.engine_note) + "\n";
    Write("table2_test.md", "# " + table2);
    WriteReport(summary_.main.test, summary_.main.name + "/test");
    return "## " + table2 + "\n";
  }

  // Table 3: the main model on the crops of the validation recording.
  std::string WriteValidationTable() {
    if (!summary_.validation) {
      return "## Table 3: warehouse validation split\n\nNot computed: " +
             (summary_.validation_note.empty() ? std::string("no validation recording given")
                                               : summary_.validation_note) +
             ".\n\n";
    }
    const std::string table3 =
        FormatAccuracyTable("Table 3: warehouse validation split",
                            summary_.validation->result,
                            PaperFigures::ValidationAccuracyPercent()) +
        "\n" + ProvenanceMarkdown(summary_.validation->provenance) + "- features computed by " +
        EngineText(summary_.validation_engine, summary_.main.engine_note) + "\n";
    Write("table3_validation.md", "# " + table3);
    WriteReport(*summary_.validation, summary_.main.name + "/validation");
    return "## " + table3 + "\n";
  }

  // Table 4 (stage times) and, with tracking, Table 4b.
  std::string WriteTimingTables() {
    if (!summary_.validated) return "";
    const std::string table4 =
        FormatTimingTable(summary_.detection) + "\nMeasured on " + summary_.cpu + " over " +
        std::to_string(summary_.detection.frames) + " frame(s) of `" +
        Utf8ForJson(options_.validation_recording.string()) + "` with the model `" +
        Utf8ForJson(summary_.main.model.string()) + "`, its features computed by " +
        EngineText(summary_.detection.engine, summary_.detection.engine_note) + ".\n";
    Write("table4_timing.md", "# " + table4);
    std::string readme = "## " + table4 + "\n";
    const DetectionEvaluation& e = summary_.detection.evaluation;
    if (summary_.detection.evaluated) {
      readme += "Detection against the labels: recall " + Fixed(e.recall, 3) + " (" +
                std::to_string(e.matched) + "/" + std::to_string(e.labels) + "), precision " +
                Fixed(e.precision, 3) + " (" + std::to_string(e.matched) + "/" +
                std::to_string(e.detections) + "), " + std::to_string(e.unmatched_labels) +
                " missed.\n\n";
    }
    if (!summary_.tracked_detection) return readme;
    const std::string table4b =
        FormatTrackingTable(summary_.detection, *summary_.tracked_detection) + "\nMeasured on " +
        summary_.cpu +
        ", the tracked run right after the untracked one "
        "with the same model and options; its detections are in `" +
        Utf8ForJson(summary_.tracked_detection->out_dir) + "`.\n";
    Write("table4b_tracking.md", "# " + table4b);
    return readme + "## " + table4b + "\n";
  }

  // The layers or recipes compared with the main run.
  std::string WriteLayerTable() {
    if (summary_.layer_runs.size() <= 1) return "";
    const std::string layers = FormatLayerTable(summary_.layer_runs);
    Write("layers.md", "# " + layers);
    for (const ReproductionRun& run : summary_.layer_runs) {
      if (run.name != summary_.main.name) WriteReport(run.test, run.name + "/test");
    }
    return "## " + layers + "\n";
  }

  // The main run without and with the clutter class.
  std::string WriteClutterTable() {
    if (!summary_.clutter_run) return "";
    const std::string clutter = FormatClutterTable(summary_.main, *summary_.clutter_run);
    Write("clutter.md", "# " + clutter);
    WriteReport(summary_.clutter_run->test, summary_.clutter_run->name + "/test");
    return "## " + clutter + "\n";
  }

  // The folders of the run (output_folder.h), opened before any work: out_dir ("reproduce")
  // and work_dir ("reproduce work"), whose caches, models and detections their own writers keep.
  void OpenFolders() {
    OutputFolderOptions where;
    where.command = "reproduce";
    where.force = options_.force;
    where.expected_files = {"README.md", "reproduction.json", "table2_test.md"};
    where.inputs = {{options_.dataset}, {options_.validation_recording}, {options_.groups_file}};
    OutputFolderOptions work = where;
    work.command = "reproduce work";
    work.flag = "--work-dir";
    work.expected_files.clear();
    out_ = std::make_unique<OutputFolder>(options_.out_dir, std::move(where));
    work_ = std::make_unique<OutputFolder>(work_dir_, std::move(work));
    const fs::path relative = work_->path().lexically_relative(out_->path());
    if (!relative.empty() && *relative.begin() != ".." && relative != ".") {
      out_->ClaimFolder(relative.generic_string());
    }
    for (const char* part : {"features", "models", "detect", "detect-tracked"}) {
      work_->ClaimFolder(part);
    }
  }

  static constexpr const char* kReportFiles[] = {EvaluationReportFiles::kMarkdown,
                                                 EvaluationReportFiles::kJson,
                                                 EvaluationReportFiles::kConfusionCsv,
                                                 EvaluationReportFiles::kMetricsCsv,
                                                 EvaluationReportFiles::kPredictionsCsv,
                                                 EvaluationReportFiles::kHeatmapPng};

  const ReproductionOptions& options_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  fs::path work_dir_;
  std::unique_ptr<OutputFolder> out_;   // out_dir.
  std::unique_ptr<OutputFolder> work_;  // work_dir.
  int threads_ = 1;
  int workers_ = 1;
  ReproductionSummary summary_;
};

nlohmann::json RunToJson(const ReproductionRun& run) {
  return {{"name", Utf8ForJson(run.name)},
          {"layer", Utf8ForJson(run.layer)},
          {"cache", Utf8ForJson(run.cache.string())},
          {"cache_sha256", run.cache_sha256},
          {"model", Utf8ForJson(run.model.string())},
          {"chosen_c", run.chosen_c},
          {"dimension", run.dimension},
          {"failed_images", run.failed_images},
          {"engine", run.engine},
          {"engine_note", Utf8ForJson(run.engine_note)},
          {"test", EvaluationReportJson(run.test)},
          {"cross_validation",
           {{"c", run.cross_validation.c},
            {"accuracy", run.cross_validation.accuracy},
            {"balanced_accuracy", run.cross_validation.balanced_accuracy},
            {"fold_accuracy", run.cross_validation.fold_accuracy},
            {"fold_balanced_accuracy", run.cross_validation.fold_balanced_accuracy}}},
          {"versus_main",
           run.versus_main ? run.versus_main->ToJson() : nlohmann::json(nullptr)}};
}

}  // namespace

const std::vector<std::string>& PaperFigures::Classes() {
  static const std::vector<std::string> classes = {"forklift", "pallet", "human"};
  return classes;
}

const std::map<std::string, double>& PaperFigures::TestAccuracyPercent() {
  static const std::map<std::string, double> figures = {
      {"forklift", 90.0}, {"pallet", 97.5}, {"human", 98.3}};
  return figures;
}

const std::map<std::string, double>& PaperFigures::ValidationAccuracyPercent() {
  static const std::map<std::string, double> figures = {
      {"forklift", 93.0}, {"pallet", 98.0}, {"human", 97.0}};
  return figures;
}

const std::vector<std::pair<std::string, double>>& PaperFigures::StageMilliseconds() {
  static const std::vector<std::pair<std::string, double>> figures = {
      {"segmentation", 47.26}, {"features", 124.82}, {"classification", 15.61}, {"total", 187.69}};
  return figures;
}

void ReproductionOptions::Check() const {
  if (dataset.empty()) throw UsageError(ExpectedFound("a dataset", "none"));
  if (!fs::exists(dataset)) {
    throw UsageError(ExpectedFound("an existing dataset folder", "no such path"),
                     {dataset.string()});
  }
  if (!validation_recording.empty() && !fs::is_directory(validation_recording)) {
    throw UsageError(ExpectedFound("a recording folder", "no such folder"),
                     {validation_recording.string()});
  }
  if (!groups_file.empty() && !fs::is_regular_file(groups_file)) {
    throw UsageError(ExpectedFound("a groups CSV file", "no such file"), {groups_file.string()});
  }
  if (out_dir.empty()) throw UsageError(ExpectedFound("an output folder", "none"));
  if (feature_model.empty()) throw UsageError(ExpectedFound("a feature model name", "none"));
  if (workers < 0) throw UsageError(ExpectedFound("workers >= 0", std::to_string(workers)));
  if (threads < 0) throw UsageError(ExpectedFound("threads >= 0", std::to_string(threads)));
  if (batch_size < 1)
    throw UsageError(ExpectedFound("batch size >= 1", std::to_string(batch_size)));
  if (teach_in_frames < 0) {
    throw UsageError(ExpectedFound("teach-in frames >= 0", std::to_string(teach_in_frames)));
  }
  if (track && validation_recording.empty()) {
    throw UsageError(ExpectedFound("a validation recording with track (Table 4b)", "none"));
  }
  if (detection.pipeline.tracking) {
    throw UsageError(ExpectedFound(
        "no tracking in the detection options (Table 4 is timed without; track adds the tracked "
        "run)",
        "detection.pipeline.tracking set"));
  }
  training.Check();
  evaluation.Check();
  detection.Check();
  if (track) tracker.Check();
}

std::string FormatAccuracyTable(const std::string& title,
                                const EvaluationResult& result,
                                const std::map<std::string, double>& paper_percent) {
  const bool any_unknown = result.unknown > 0;
  // The paper's classes in its order, then any others as the model has them.
  std::vector<size_t> order;
  for (const std::string& name : PaperFigures::Classes()) {
    const auto it = std::find(result.class_names.begin(), result.class_names.end(), name);
    if (it != result.class_names.end())
      order.push_back(static_cast<size_t>(it - result.class_names.begin()));
  }
  for (size_t i = 0; i < result.class_names.size(); ++i) {
    if (std::find(order.begin(), order.end(), i) == order.end()) order.push_back(i);
  }
  std::ostringstream out;
  out << title << "\n\nRows are the truth, columns the prediction; Acc = correct / row total, in "
      << "percent, with its " << Fixed(result.options.confidence * 100, 0)
      << " % bootstrap interval.\n\n| truth \\ prediction |";
  for (const size_t j : order) out << " " << result.class_names[j] << " |";
  if (any_unknown) out << " unknown |";
  out << " Acc (woc) | Acc (paper) |\n|---|";
  for (size_t i = 0; i < result.class_names.size() + (any_unknown ? 1 : 0); ++i) out << "---:|";
  out << "---:|---:|\n";
  for (const size_t i : order) {
    const ClassMetrics& metrics = result.classes[i];
    out << "| " << result.class_names[i] << " |";
    for (const size_t j : order) out << " " << result.confusion[i][j] << " |";
    if (any_unknown) out << " " << result.confusion[i].back() << " |";
    if (metrics.support == 0) {
      out << " - |";
    } else {
      out << " " << Percent(metrics.accuracy);
      if (std::isfinite(metrics.accuracy_interval.low)) {
        out << " [" << Percent(metrics.accuracy_interval.low) << ", "
            << Percent(metrics.accuracy_interval.high) << "]";
      }
      out << " |";
    }
    const auto paper = paper_percent.find(result.class_names[i]);
    out << " " << (paper == paper_percent.end() ? std::string() : Fixed(paper->second, 1))
        << " |\n";
  }
  out << "\nOverall " << Percent(result.accuracy) << " %, balanced "
      << Percent(result.balanced_accuracy) << " % over " << result.rows << " rows.\n";
  return out.str();
}

std::string FormatTimingTable(const DetectionSummary& detection) {
  const FrameTimings& t = detection.mean_timings;
  std::ostringstream out;
  out << "Table 4: run time per frame\n\n| stage | woc (ms) | paper (ms) |\n|---|---:|---:|\n";
  const std::map<std::string, double> ours = {{"segmentation", t.segmentation_ms + t.roi_ms},
                                              {"features", t.feature_ms},
                                              {"classification", t.decision_ms},
                                              {"total", t.total_ms}};
  const std::map<std::string, std::string> labels = {
      {"segmentation", "segmentation (depth to ROIs)"},
      {"features", "feature extraction (all ROIs)"},
      {"classification", "classification (SVMs, size prior)"},
      {"total", "total"}};
  for (const auto& [stage, paper_ms] : PaperFigures::StageMilliseconds()) {
    out << "| " << labels.at(stage) << " | " << Fixed(ours.at(stage), 2) << " | "
        << Fixed(paper_ms, 2) << " |\n";
  }
  const double frames = static_cast<double>(std::max<size_t>(detection.frames, 1));
  const double rois_per_frame = static_cast<double>(detection.obstacles_with_candidates) / frames;
  out << "\nMeans over " << detection.frames << " frame(s), " << Fixed(rois_per_frame, 2)
      << " ROI(s) fitting a class per frame";
  if (detection.obstacles_with_candidates > 0) {
    out << " (" << Fixed(t.feature_ms / rois_per_frame, 2) << " ms of features per ROI)";
  }
  out << "; segmentation includes the ROI projection and size filter (" << Fixed(t.roi_ms, 3)
      << " ms).\n";
  return out.str();
}

std::string FormatFoldAccuracy(const std::vector<double>& fold_accuracy) {
  if (fold_accuracy.empty()) return "-";
  double mean = 0;
  for (const double a : fold_accuracy) mean += a;
  mean /= static_cast<double>(fold_accuracy.size());
  double squares = 0;
  for (const double a : fold_accuracy) squares += (a - mean) * (a - mean);
  const double sd = fold_accuracy.size() > 1
                        ? std::sqrt(squares / static_cast<double>(fold_accuracy.size() - 1))
                        : 0.0;
  return Percent(mean) + " ± " + Percent(sd);
}

namespace {

// The paper's classes first, in its order, then the others of the first run.
std::vector<std::string> TableClasses(const std::vector<std::string>& names) {
  std::vector<std::string> classes;
  for (const std::string& name : PaperFigures::Classes()) {
    if (std::find(names.begin(), names.end(), name) != names.end()) classes.push_back(name);
  }
  for (const std::string& name : names) {
    if (std::find(classes.begin(), classes.end(), name) == classes.end()) classes.push_back(name);
  }
  return classes;
}

// "92.5 (88.1-96.2)": a class's test accuracy and its bootstrap interval; "-" when absent.
std::string ClassAccuracyCell(const EvaluationResult& r, const std::string& name) {
  const auto it = std::find(r.class_names.begin(), r.class_names.end(), name);
  if (it == r.class_names.end()) return "-";
  const ClassMetrics& metrics = r.classes[static_cast<size_t>(it - r.class_names.begin())];
  std::string cell = Percent(metrics.accuracy);
  const ConfidenceInterval& interval = metrics.accuracy_interval;
  if (std::isfinite(interval.low) && std::isfinite(interval.high)) {
    cell += " (" + Percent(interval.low) + "-" + Percent(interval.high) + ")";
  }
  return cell;
}

std::string PairedCell(const std::optional<PairedComparison>& paired) {
  if (!paired) return "baseline";
  return std::to_string(paired->only_first) + " / " + std::to_string(paired->only_second) +
         ", p = " + Fixed(paired->p_value, 3);
}

}  // namespace

std::string FormatLayerTable(const std::vector<ReproductionRun>& runs) {
  std::ostringstream out;
  const ReproductionRun& main = runs.front();
  const std::vector<std::string> classes = TableClasses(main.test.result.class_names);
  const int folds = static_cast<int>(main.cross_validation.fold_accuracy.size());
  out << "Feature comparison: cross-validated on the training split"
      << (folds > 0 ? " (" + std::to_string(folds) + " folds at the chosen C)" : "")
      << ", then tested on the test split\n\n"
      << "| features | dimension | C | CV accuracy | CV balanced |";
  for (const std::string& name : classes) out << " " << name << " Acc (95 % CI) |";
  out << " test overall | test balanced | vs " << main.layer << ": b / c, McNemar p |\n"
      << "|---|---:|---:|---:|---:|";
  for (size_t i = 0; i < classes.size() + 3; ++i) out << "---:|";
  out << "\n";
  for (const ReproductionRun& run : runs) {
    const EvaluationResult& r = run.test.result;
    out << "| " << run.layer << " | " << run.dimension << " | " << run.chosen_c << " | "
        << FormatFoldAccuracy(run.cross_validation.fold_accuracy) << " | "
        << FormatFoldAccuracy(run.cross_validation.fold_balanced_accuracy) << " |";
    for (const std::string& name : classes) out << " " << ClassAccuracyCell(r, name) << " |";
    out << " " << Percent(r.accuracy) << " | " << Percent(r.balanced_accuracy) << " | "
        << PairedCell(run.versus_main) << " |\n";
  }
  out << "\nCV accuracy and CV balanced (mean per-class recall): mean ± sample sd over the "
         "folds. b / c: test crops only the baseline / only this row gets right; p: exact "
         "two-sided McNemar test.\n";
  return out.str();
}

std::string FormatClutterTable(const ReproductionRun& without, const ReproductionRun& with) {
  const EvaluationResult& a = without.test.result;
  const EvaluationResult& b = with.test.result;
  std::ostringstream out;
  out << "Effect of a clutter class (test split, per-class Acc in percent)\n\n"
      << "| class | without | with |\n|---|---:|---:|\n";
  std::set<std::string> seen;
  const auto accuracy = [](const EvaluationResult& r, const std::string& name) -> std::string {
    const auto it = std::find(r.class_names.begin(), r.class_names.end(), name);
    if (it == r.class_names.end()) return "-";
    return Percent(r.classes[static_cast<size_t>(it - r.class_names.begin())].accuracy);
  };
  for (const std::vector<std::string>* names : {&b.class_names, &a.class_names}) {
    for (const std::string& name : *names) {
      if (!seen.insert(name).second) continue;
      out << "| " << name << " | " << accuracy(a, name) << " | " << accuracy(b, name) << " |\n";
    }
  }
  out << "| overall | " << Percent(a.accuracy) << " | " << Percent(b.accuracy) << " |\n";
  return out.str();
}

namespace {

// with / without; unset when there is nothing to divide by.
std::optional<double> RatioOf(double with, double without) {
  if (!(without > 0)) return std::nullopt;
  return with / without;
}

nlohmann::json ComparisonJson(double without, double with) {
  const std::optional<double> ratio = RatioOf(with, without);
  return {{"without_tracking", without},
          {"with_tracking", with},
          {"ratio", ratio ? nlohmann::json(*ratio) : nlohmann::json(nullptr)}};
}

const TrackingRunSummary& TrackingOf(const DetectionSummary& tracked) {
  WOC_CHECK(tracked.tracking.has_value(), "Table 4b needs a detection run with tracking");
  return *tracked.tracking;
}

// The classes that were labelled in either run, the paper's first.
std::vector<std::string> LabelledClasses(const DetectionSummary& untracked,
                                         const TrackingEvaluation& evaluation) {
  std::vector<std::string> names;
  // DetectionEvaluation::per_class also holds classes that were only candidates.
  for (const auto& [name, counts] : untracked.evaluation.per_class) {
    if (counts.labels > 0) names.push_back(name);
  }
  for (const auto& [name, share] : evaluation.per_class) {
    if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
  }
  return TableClasses(names);
}

// What Table 4b cannot show for this recording, and why.
std::vector<std::string> TrackingNotes(const DetectionSummary& untracked,
                                       const DetectionSummary& tracked) {
  const TrackingRunSummary& t = TrackingOf(tracked);
  std::vector<std::string> notes;
  if (untracked.frames != tracked.frames) {
    notes.push_back("the untracked run processed " + std::to_string(untracked.frames) +
                    " frame(s), the tracked one " + std::to_string(tracked.frames) +
                    ": the per-frame figures are over different frames");
  }
  if (!t.world_frame) {
    notes.push_back("tracks in the vehicle frame, without the truck's poses (" +
                    (t.pose_note.empty() ? std::string("no poses") : t.pose_note) + ")");
  }
  if (t.crops_without_tracking == 0) {
    notes.push_back("no CNN crops: no obstacle of the recording could be classified");
  }
  if (!t.evaluated) {
    notes.push_back("the recording has no labels.json: no MOTA, IDF1, class shares or ranges");
  } else if (!t.evaluation.has_object_ids) {
    notes.push_back("no MOTA, IDF1 or ranges, which need an object id on every label (" +
                    t.evaluation.note + ")");
  }
  return notes;
}

// An object's range to the truck: "4.50 m (frame 7)", or "never".
std::string RangeCell(const std::optional<double>& distance_m,
                      const std::optional<int64_t>& frame) {
  if (!frame) return "never";
  const std::string at = "frame " + std::to_string(*frame);
  if (!distance_m || !std::isfinite(*distance_m)) return "distance unknown (" + at + ")";
  return Fixed(*distance_m, 2) + " m (" + at + ")";
}

// The first-detection and first-right-class distances of a class's objects.
struct ClassRanges {
  size_t objects = 0;
  size_t detected = 0;
  size_t correct = 0;
  std::vector<double> detected_m;  // Finite distances only.
  std::vector<double> correct_m;
};

std::map<std::string, ClassRanges> RangesByClass(const std::vector<ObjectRange>& objects) {
  std::map<std::string, ClassRanges> by_class;
  for (const ObjectRange& object : objects) {
    ClassRanges& ranges = by_class[object.class_name];
    ++ranges.objects;
    if (object.first_detected_frame) ++ranges.detected;
    if (object.first_correct_frame) ++ranges.correct;
    const auto add = [](const std::optional<double>& d, std::vector<double>& to) {
      if (d && std::isfinite(*d)) to.push_back(*d);
    };
    add(object.first_detected_distance_m, ranges.detected_m);
    add(object.first_correct_distance_m, ranges.correct_m);
  }
  return by_class;
}

nlohmann::json MeanMinMaxJson(const std::vector<double>& values) {
  if (values.empty()) return nullptr;
  double sum = 0;
  for (const double v : values) sum += v;
  return {{"mean", sum / static_cast<double>(values.size())},
          {"min", *std::min_element(values.begin(), values.end())},
          {"max", *std::max_element(values.begin(), values.end())}};
}

// "4.10 / 3.20 / 4.90", or "-" without values.
std::string MeanMinMaxCell(const std::vector<double>& values) {
  const nlohmann::json stats = MeanMinMaxJson(values);
  if (stats.is_null()) return "-";
  return Fixed(stats["mean"].get<double>(), 2) + " / " + Fixed(stats["min"].get<double>(), 2) +
         " / " + Fixed(stats["max"].get<double>(), 2);
}

// Per label class: the tracked right-class share beside the untracked per-frame accuracy.
nlohmann::json ClassComparisonJson(const ClassShare* share, const ClassDetection* untracked) {
  nlohmann::json json = {{"tracked_matched_frames", share ? share->matched_frames : 0},
                         {"tracked_correct_frames", share ? share->correct_frames : 0},
                         {"tracked_share", nullptr},
                         {"untracked_classified", untracked ? untracked->classified : 0},
                         {"untracked_correct", untracked ? untracked->correctly_classified : 0},
                         {"untracked_accuracy", nullptr}};
  if (share && share->matched_frames > 0) json["tracked_share"] = share->share;
  if (untracked && untracked->classified > 0) {
    json["untracked_accuracy"] = untracked->classification_accuracy;
  }
  return json;
}

template <typename Map>
const typename Map::mapped_type* Find(const Map& map, const std::string& key) {
  const auto it = map.find(key);
  return it == map.end() ? nullptr : &it->second;
}

void FormatTrackingClasses(const DetectionSummary& untracked,
                           const TrackingEvaluation& evaluation,
                           std::ostringstream& out) {
  out << "\n| class | frames a confirmed track matched | right class with tracking (%) | "
         "matched detections classified without tracking | right class without tracking (%) "
         "|\n|---|---:|---:|---:|---:|\n";
  for (const std::string& name : LabelledClasses(untracked, evaluation)) {
    const nlohmann::json row = ClassComparisonJson(Find(evaluation.per_class, name),
                                                   Find(untracked.evaluation.per_class, name));
    const auto percent = [](const nlohmann::json& share) {
      return share.is_null() ? std::string("-") : Percent(share.get<double>());
    };
    out << "| " << name << " | " << row["tracked_matched_frames"].get<size_t>() << " | "
        << percent(row["tracked_share"]) << " | " << row["untracked_classified"].get<size_t>()
        << " | " << percent(row["untracked_accuracy"]) << " |\n";
  }
  out << "\nWith tracking: of the frames in which a confirmed track matched a label of the "
         "class, those in which the track's fused class was the label's; without: of the "
         "matched detections that got a class, those classified as the label.\n";
}

void FormatTrackingRanges(const std::vector<ObjectRange>& objects, std::ostringstream& out) {
  if (objects.empty()) return;
  out << "\nRange to the truck on the floor plane when each object was first labelled, first "
         "detected by a confirmed track and first had the right class:\n\n";
  if (objects.size() <= kMaxTrackingObjectRows) {
    out << "| object | class | labelled frames | matched frames | first labelled | first "
           "detected | first right class |\n|---:|---|---:|---:|---:|---:|---:|\n";
    for (const ObjectRange& o : objects) {
      out << "| " << o.object << " | " << o.class_name << " | " << o.labelled_frames << " | "
          << o.matched_frames << " | "
          << RangeCell(o.first_labelled_distance_m, o.first_labelled_frame) << " | "
          << RangeCell(o.first_detected_distance_m, o.first_detected_frame) << " | "
          << RangeCell(o.first_correct_distance_m, o.first_correct_frame) << " |\n";
    }
    return;
  }
  out << "| class | objects | detected | first detected, mean / min / max (m) | right class | "
         "first right class, mean / min / max (m) |\n|---|---:|---:|---:|---:|---:|\n";
  for (const auto& [name, r] : RangesByClass(objects)) {
    out << "| " << name << " | " << r.objects << " | " << r.detected << " | "
        << MeanMinMaxCell(r.detected_m) << " | " << r.correct << " | "
        << MeanMinMaxCell(r.correct_m) << " |\n";
  }
}

// Table 4b's figures for reproduction.json, as FormatTrackingTable shows them.
nlohmann::json TrackingTableJson(const DetectionSummary& untracked,
                                 const DetectionSummary& tracked) {
  const TrackingRunSummary& t = TrackingOf(tracked);
  nlohmann::json notes = nlohmann::json::array();
  for (const std::string& note : TrackingNotes(untracked, tracked)) {
    notes.push_back(Utf8ForJson(note));
  }
  nlohmann::json json = {
      {"frames", {{"without_tracking", untracked.frames}, {"with_tracking", tracked.frames}}},
      {"mean_ms", ComparisonJson(untracked.mean_timings.total_ms, tracked.mean_timings.total_ms)},
      {"p95_ms", ComparisonJson(untracked.p95_total_ms, tracked.p95_total_ms)},
      {"cnn_crops_per_frame",
       ComparisonJson(t.crops_per_frame_without_tracking, t.crops_per_frame)},
      {"tracker_ms", tracked.mean_timings.tracking_ms},
      {"tracks", t.tracks},
      {"confirmed_tracks", t.confirmed_tracks},
      {"world_frame", t.world_frame},
      {"evaluated", t.evaluated},
      {"has_object_ids", t.evaluated && t.evaluation.has_object_ids},
      {"clear_mot", nullptr},
      {"identity", nullptr},
      {"per_class", nlohmann::json::object()},
      {"objects", nlohmann::json::array()},
      {"objects_per_class", nlohmann::json::object()},
      {"notes", notes}};
  if (!t.evaluated) return json;
  const nlohmann::json evaluation = t.evaluation.ToJson();
  json["clear_mot"] = evaluation["clear_mot"];
  json["identity"] = evaluation["identity"];
  json["objects"] = evaluation["objects"];
  for (const std::string& name : LabelledClasses(untracked, t.evaluation)) {
    json["per_class"][name] = ClassComparisonJson(Find(t.evaluation.per_class, name),
                                                  Find(untracked.evaluation.per_class, name));
  }
  for (const auto& [name, r] : RangesByClass(t.evaluation.objects)) {
    json["objects_per_class"][name] = {{"objects", r.objects},
                                       {"detected", r.detected},
                                       {"first_detected_m", MeanMinMaxJson(r.detected_m)},
                                       {"correct", r.correct},
                                       {"first_correct_m", MeanMinMaxJson(r.correct_m)}};
  }
  return json;
}

}  // namespace

std::string FormatTrackingTable(const DetectionSummary& untracked,
                                const DetectionSummary& tracked) {
  const TrackingRunSummary& t = TrackingOf(tracked);
  std::ostringstream out;
  out << "Table 4b: the same recording without and with tracking\n\n"
      << "| per frame | without tracking | with tracking | with / without |\n"
      << "|---|---:|---:|---:|\n";
  const auto row = [&out](const std::string& what, double without, double with) {
    const std::optional<double> ratio = RatioOf(with, without);
    out << "| " << what << " | " << Fixed(without, 2) << " | " << Fixed(with, 2) << " | "
        << (ratio ? Fixed(*ratio, 2) : std::string("-")) << " |\n";
  };
  row("time, mean (ms)", untracked.mean_timings.total_ms, tracked.mean_timings.total_ms);
  row("time, 95th percentile (ms)", untracked.p95_total_ms, tracked.p95_total_ms);
  row("CNN crops", t.crops_per_frame_without_tracking, t.crops_per_frame);
  out << "| tracker (ms) | - | " << Fixed(tracked.mean_timings.tracking_ms, 3) << " | - |\n"
      << "\n"
      << untracked.frames << " frame(s) without and " << tracked.frames
      << " with tracking, tracked in the " << (t.world_frame ? "world" : "vehicle")
      << " frame: " << t.tracks << " track(s), " << t.confirmed_tracks << " confirmed; "
      << t.crops_without_tracking << " CNN crop(s) without tracking (every classifiable obstacle), "
      << t.crops << " with.\n";
  const TrackingEvaluation& e = t.evaluation;
  if (t.evaluated && e.clear_mot && e.identity) {
    const ClearMot& m = *e.clear_mot;
    out << "\nTracks against the labels: MOTA " << Fixed(m.mota, 3) << " (" << m.labels
        << " label(s): " << m.misses << " missed, " << m.false_positives << " false positive(s), "
        << m.id_switches << " id switch(es), " << m.fragmentations << " fragmentation(s)); IDF1 "
        << Fixed(e.identity->idf1, 3) << " (IDP " << Fixed(e.identity->idp, 3) << ", IDR "
        << Fixed(e.identity->idr, 3) << ").\n";
  }
  if (t.evaluated) {
    FormatTrackingClasses(untracked, e, out);
    FormatTrackingRanges(e.objects, out);
  }
  const std::vector<std::string> notes = TrackingNotes(untracked, tracked);
  if (!notes.empty()) {
    out << "\nNotes:\n";
    for (const std::string& note : notes) out << "- " << Utf8ForJson(note) << "\n";
  }
  return out.str();
}

std::string ReproductionSummary::BriefReport() const {
  std::ostringstream out;
  const auto line = [&](const std::string& what,
                        const EvaluationResult& r,
                        const std::map<std::string, double>& paper) {
    out << what << ": overall " << Percent(r.accuracy) << " %;";
    for (size_t i = 0; i < r.class_names.size(); ++i) {
      out << " " << r.class_names[i] << " " << Percent(r.classes[i].accuracy);
      const auto it = paper.find(r.class_names[i]);
      if (it != paper.end()) out << " (paper " << Fixed(it->second, 1) << ")";
    }
    out << "\n";
  };
  out << "features: " << options.feature_model << " " << main.layer << ", computed by "
      << EngineText(main.engine, main.engine_note) << "\n";
  line("Table 2 (test)", main.test.result, PaperFigures::TestAccuracyPercent());
  if (validation) {
    line("Table 3 (validation)", validation->result, PaperFigures::ValidationAccuracyPercent());
  } else if (!validation_note.empty()) {
    out << "Table 3: " << validation_note << "\n";
  }
  if (validated) {
    out << "Table 4: " << Fixed(detection.mean_timings.total_ms, 1) << " ms per frame (paper "
        << Fixed(PaperFigures::StageMilliseconds().back().second, 2) << ")\n";
  }
  if (validated && tracked_detection && tracked_detection->tracking) {
    const TrackingRunSummary& t = *tracked_detection->tracking;
    out << "Table 4b: " << Fixed(tracked_detection->mean_timings.total_ms, 1)
        << " ms per frame with tracking (" << Fixed(detection.mean_timings.total_ms, 1)
        << " without), CNN crops " << Fixed(t.crops_per_frame, 2) << " per frame ("
        << Fixed(t.crops_per_frame_without_tracking, 2) << " without)";
    if (t.evaluation.clear_mot && t.evaluation.identity) {
      out << ", MOTA " << Fixed(t.evaluation.clear_mot->mota, 3) << ", IDF1 "
          << Fixed(t.evaluation.identity->idf1, 3);
    }
    out << "\n";
  }
  for (const ReproductionRun& run : layer_runs) {
    if (layer_runs.size() > 1) {
      out << "features " << run.layer << ": CV "
          << FormatFoldAccuracy(run.cross_validation.fold_accuracy) << " %, test overall "
          << Percent(run.test.result.accuracy) << " %";
      if (run.versus_main) out << ", McNemar p " << Fixed(run.versus_main->p_value, 3);
      out << "\n";
    }
  }
  if (clutter_run) {
    out << "with clutter class: overall " << Percent(clutter_run->test.result.accuracy) << " %\n";
  }
  out << "tables in " << options.out_dir.string() << " (" << Fixed(seconds, 1) << " s)\n";
  return out.str();
}

nlohmann::json ReproductionSummary::ToJson() const {
  nlohmann::json layers = nlohmann::json::array();
  for (const ReproductionRun& run : layer_runs) layers.push_back(RunToJson(run));
  nlohmann::json paper = {
      {"table2_test_accuracy_percent", PaperFigures::TestAccuracyPercent()},
      {"table3_validation_accuracy_percent", PaperFigures::ValidationAccuracyPercent()}};
  for (const auto& [stage, ms] : PaperFigures::StageMilliseconds()) {
    paper["table4_ms"][stage] = ms;
  }
  nlohmann::json json = {
      {"woc_version", woc_version},
      {"woc_commit", woc_commit},
      {"cpu", cpu},
      {"dataset", Utf8ForJson(options.dataset.string())},
      {"validation_recording", Utf8ForJson(options.validation_recording.string())},
      {"feature_model", Utf8ForJson(options.feature_model)},
      {"engine", main.engine},
      {"training", options.training.ToJson()},
      {"main", RunToJson(main)},
      {"layers", layers},
      {"validated", validated},
      {"validation_note", Utf8ForJson(validation_note)},
      {"paper", paper},
      {"seconds", seconds}};
  if (clutter_run) json["clutter"] = RunToJson(*clutter_run);
  if (validation) {
    json["validation"] = {{"cache", Utf8ForJson(validation_cache.string())},
                          {"cache_sha256", validation_cache_sha256},
                          {"engine", validation_engine},
                          {"evaluation", EvaluationReportJson(*validation)}};
  }
  if (validated) json["detection"] = detection.ToJson();
  if (validated && tracked_detection) {
    json["tracked_detection"] = tracked_detection->ToJson();
    json["table4b_tracking"] = TrackingTableJson(detection, *tracked_detection);
  }
  return json;
}

ReproductionSummary RunReproduction(const ReproductionOptions& options,
                                    ProgressReporter* progress,
                                    const CancellationToken* cancel) {
  options.Check();
  return Reproduction(options, progress, cancel).Run();
}

}  // namespace woc
