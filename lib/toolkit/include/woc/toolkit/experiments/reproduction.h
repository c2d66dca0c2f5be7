// `woc reproduce`: the paper's experiments in one run, each table beside the paper's figures.
//
//   dataset --ExtractFeatures--> cache --TrainModelFromCache--> model --EvaluateModelOnCache-->
//     Table 2 (test split)
//   validation recording --RunDetection with the model--> labelled crops --features, eval-->
//     Table 3 (warehouse validation split), and the detection's stage timings --> Table 4
//   with track: the recording again --RunDetection with the model and tracking--> Table 4b
//     (time and CNN crops per frame without and with tracking, MOTA, IDF1, class shares, ranges)
//   options: the same chain for other layers (fc6, pool5, ...) in one comparison table, and a
//   second training with a background/clutter class to show its effect.
//
// Files under out_dir:
//   README.md                 every table, the provenance and how to rerun
//   table2_test.md, table3_validation.md, table4_timing.md, table4b_tracking.md, layers.md,
//   clutter.md
//   reproduction.json         ReproductionSummary::ToJson: every figure the tables show
//   <run>/test/, validation/  the full evaluation reports (report.h) of each run
//   report.html, report-thumbs/  Tables 2 and 3 as a page with their crops (html_report.h)
// and under work_dir the feature caches, trained models and detections, which a rerun reuses
// (feature caches are incremental; models are retrained, deterministically).
//
// Every figure is computed in the run from files on disk; the paper's figures are constants
// below, printed beside them and never used in a computation.
#pragma once

#include <cstddef>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/features/model_description.h"
#include "woc/runtime/perception/tracker.h"
#include "woc/toolkit/detection/detection_run.h"
#include "woc/toolkit/support/progress.h"
#include "woc/toolkit/training/evaluation.h"
#include "woc/toolkit/training/svm_training.h"

namespace woc {

// The published figures (per-class accuracy in percent, times in milliseconds per frame).
struct PaperFigures {
  static const std::vector<std::string>& Classes();                         // In the paper's order.
  static const std::map<std::string, double>& TestAccuracyPercent();        // Table 2.
  static const std::map<std::string, double>& ValidationAccuracyPercent();  // Table 3.
  // Table 4: "segmentation", "features", "classification", "total".
  static const std::vector<std::pair<std::string, double>>& StageMilliseconds();
};

struct ReproductionOptions {
  std::filesystem::path dataset;               // Train and test images: index.jsonl or folders.
  std::filesystem::path validation_recording;  // Recording with labels.json; "" = no Tables 3, 4.
  // CSV of the dataset's images and their source photos (ImageDatasetOptions::groups_file):
  // cross-validation then keeps every crop of a photo in one fold. "" = the index's "group"
  // fields, or none.
  std::filesystem::path groups_file;
  std::filesystem::path out_dir = "reports";   // Tables and reports.
  std::filesystem::path work_dir;              // Caches, models, detections; "" = out_dir/work.
  bool force = false;  // Write beside files woc did not write in out_dir or work_dir (kept).
  std::string feature_model = "caffenet";      // Model description name, or "hog".
  std::string layer;                           // Layer of the main run; "" = the description's.
  // More layers or feature recipes (model_description.h) to train and test beside the main run
  // (e.g. fc6 pool5, or leaky18-meanmax): one table of cross-validated and test accuracy, with
  // McNemar's test of each against the main run.
  std::vector<std::string> compare_layers;
  std::string clutter_class;  // A dataset class left out of the main run and added in a second
                              // one, whose table shows its effect; "" = none.
  std::vector<std::filesystem::path> model_search_path;  // Where model descriptions are.
  int teach_in_frames = 0;   // > 0: fit the ground plane on the recording's first N frames first
                             // (rewrites its calibration.json, as `woc calibrate` does).
  int workers = 0;           // Feature extraction workers (one network each); 0 = all cores.
  int batch_size = 8;        // Crops per forward pass.
  int threads = 0;           // Threads in all; 0 = all cores.
  // Inference engine of every extractor (features and the detection's classifier); unset = the
  // model description's "engine". Ignored for HOG.
  std::optional<InferenceEngine> engine;
  // Features on int8 (oneDNN), each layer calibrated on the dataset's training split first; the
  // trained models, and so the detection of Table 3 and 4, run int8 too.
  bool int8 = false;
  // Its split is the training split ("train"). Its augment also makes the dataset's features
  // with that augmentation (the mirror images for kFlip), so the training can use them.
  TrainingOptions training;
  EvaluationOptions evaluation;  // Its split is ignored: "test", then "validation".
  // Segmentation and matching on the validation recording. Its pipeline.tracking must be unset:
  // Table 4 is timed without tracking, and `track` adds the tracked run.
  DetectionOptions detection;
  // Run the validation recording a second time, with the same model and options and tracking
  // with `tracker`, after Table 4's untracked run: Table 4b compares the two runs.
  bool track = false;
  TrackerOptions tracker;
  std::string data_note;         // Shown above the tables, e.g. that the data are synthetic.

  // Throws UsageError naming the option: no dataset, a missing dataset or recording, negative
  // workers, threads or teach-in frames, a batch below 1, track without a validation recording,
  // detection.pipeline.tracking set, and the nested options' Check() (tracker's with track).
  void Check() const;
};

// One trained and tested configuration.
struct ReproductionRun {
  std::string name;  // Folder name under work_dir/models and out_dir, e.g. "caffenet-relu7".
  std::string layer;
  std::filesystem::path cache;
  std::string cache_sha256;
  std::filesystem::path model;
  double chosen_c = 0;
  int dimension = 0;         // Feature dimension.
  size_t failed_images = 0;  // Images whose features could not be computed (left out).
  // The engine of the extractors this run made for the cache ("opencv" or "onednn"; "" for
  // HOG), and why "auto" left the network to OpenCV, or "". Rows an earlier run left in the
  // cache were computed by that run's extractors.
  std::string engine;
  std::string engine_note;
  ModelEvaluation test;
  // Cross-validation on the training split at the chosen C (fold_accuracy empty with folds 0):
  // how the comparison table ranks features without looking at the test split.
  CrossValidationPoint cross_validation;
  // McNemar on the test split against the main run; unset for the main run itself.
  std::optional<PairedComparison> versus_main;
};

struct ReproductionSummary {
  ReproductionOptions options;
  std::string woc_version;
  std::string woc_commit;
  std::string cpu;                             // The machine the timings come from.
  ReproductionRun main;                        // Table 2.
  std::vector<ReproductionRun> layer_runs;     // The compared layers (the main run included).
  std::optional<ReproductionRun> clutter_run;  // With the clutter class.
  bool validated = false;                      // Table 3 and Table 4 were computed.
  std::string validation_note;                 // Why not, when a recording was given.
  std::optional<ModelEvaluation> validation;   // Table 3.
  std::filesystem::path validation_cache;
  std::string validation_cache_sha256;
  std::string validation_engine;               // As ReproductionRun::engine, for Table 3.
  DetectionSummary detection;                  // Table 4's timings (and engine), recall.
  // With track: the same detection with tracking (its `tracking` set), Table 4b.
  std::optional<DetectionSummary> tracked_detection;
  std::vector<std::filesystem::path> written;  // Files written under out_dir.
  double seconds = 0;

  // Some images of the main run have no features, or a validation recording was given and no
  // Table 3 came of it (exit status 3; validation_note says why).
  bool partial() const {
    return main.failed_images > 0 || (!options.validation_recording.empty() && !validation);
  }
  std::string BriefReport() const;
  nlohmann::json ToJson() const;
};

// The paper's layout: rows = truth, columns = predicted classes (and "unknown" when any row was
// unknown), then woc's Acc and the paper's Acc for the class (blank where the paper has none).
// The paper's classes come first in its order (forklift, pallet, human), then any others.
std::string FormatAccuracyTable(const std::string& title,
                                const EvaluationResult& result,
                                const std::map<std::string, double>& paper_percent);
// Stage, woc's mean ms per frame, the paper's ms; and per-ROI feature time.
std::string FormatTimingTable(const DetectionSummary& detection);
// Table 4b from the untracked and the tracked detection of one recording (`tracked.tracking`
// must be set: InternalError otherwise). Every figure comes from the two summaries:
//   * per frame without and with tracking, and the ratio with / without: the mean and the 95th
//     percentile of the total time, the CNN crops (without tracking: the classifiable obstacles
//     of the tracked run's frames, which the untracked pipeline classifies all), and the
//     tracker's own time;
//   * against labels with object ids: MOTA with its labels, misses, false positives, id switches
//     and fragmentations, and IDF1 with IDP and IDR;
//   * per label class: the share of the frames a confirmed track matched in which it had the
//     right class, beside the untracked per-frame accuracy of the matched detections;
//   * per object (per class with its mean, min and max when there are more than
//     kMaxTrackingObjectRows objects): the distances at which it was first labelled, first
//     detected by a confirmed track and first had the right class.
// A note below the tables says what is missing and why: no labels, no object ids, no poses
// (tracks in the vehicle frame), no CNN crops, or runs of different frame counts.
inline constexpr size_t kMaxTrackingObjectRows = 12;
std::string FormatTrackingTable(const DetectionSummary& untracked,
                                const DetectionSummary& tracked);
// Per run (the main run first): layer or recipe, dimension, C, cross-validated accuracy on the
// training split (mean ± sd over folds) and balanced accuracy, test-split accuracy per class with
// its bootstrap interval, overall and balanced, and McNemar's b / c and p against the main run.
std::string FormatLayerTable(const std::vector<ReproductionRun>& runs);
// "93.1 ± 1.4" (percent, sample standard deviation over the folds); "-" without folds.
std::string FormatFoldAccuracy(const std::vector<double>& fold_accuracy);
// Per-class accuracy without and with the clutter class.
std::string FormatClutterTable(const ReproductionRun& without, const ReproductionRun& with);

// Runs the chain described at the top and writes out_dir. Both folders follow output_folder.h
// (commands "reproduce" and "reproduce work"; a rerun replaces its own files, the user's stay),
// checked before any work. Throws UsageError for bad options or a folder it may not write,
// the errors of the stages (InputError/IoError naming the file) and CancelledError; finished
// caches and models stay in work_dir for the next run.
ReproductionSummary RunReproduction(const ReproductionOptions& options,
                                    ProgressReporter* progress = nullptr,
                                    const CancellationToken* cancel = nullptr);

}  // namespace woc
