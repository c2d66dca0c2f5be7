// RunReproduction and its tables: the layout beside the paper's figures, figures that match an
// independent evaluation of the files on disk, the layer and clutter experiments, the
// validation split from a labelled recording, and refused input.
#include "woc/toolkit/experiments/reproduction.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "synthetic_images.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/sha256.h"
#include "woc/toolkit/detection/synthetic_warehouse.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

// ROOT/{train,test}/<class>/*.png: pattern images tinted per class, so even a tiny random
// network sees a difference.
void WriteTintedDataset(const fs::path& root,
                        const std::vector<std::string>& classes,
                        int train_per_class,
                        int test_per_class) {
  uint32_t seed = 1;
  for (size_t c = 0; c < classes.size(); ++c) {
    const cv::Scalar tint(c == 0 ? 200 : 20, c == 1 ? 200 : 20, c == 2 ? 200 : 20);
    for (const auto& [split, count] : {std::pair<std::string, int>{"train", train_per_class},
                                       std::pair<std::string, int>{"test", test_per_class}}) {
      for (int i = 0; i < count; ++i) {
        cv::Mat image = testing::PatternImage(seed++, 48, 48);
        cv::addWeighted(image, 0.4, cv::Mat(image.size(), image.type(), tint), 0.6, 0, image);
        const fs::path path = root / split / classes[c] / (std::to_string(i) + ".png");
        fs::create_directories(path.parent_path());
        ASSERT_TRUE(cv::imwrite(path.string(), image));
      }
    }
  }
}

EvaluationResult HandMadeResult() {
  // forklift: 2 right, 1 taken for a pallet; pallet: 1 right; human: 1 right, 1 unknown.
  return EvaluatePredictions({"forklift", "pallet", "human"},
                             {0, 0, 0, 1, 2, 2},
                             {0, 0, 1, 1, 2, -1},
                             EvaluationOptions{"test", 0, 0.95, 1});
}

TEST(ReproductionTablesTest, AccuracyTableHasThePapersLayoutAndFigures) {
  const std::string table = FormatAccuracyTable(
      "Table 2: test split", HandMadeResult(), PaperFigures::TestAccuracyPercent());
  EXPECT_NE(table.find("| truth \\ prediction | forklift | pallet | human | unknown | Acc (woc) | "
                       "Acc (paper) |"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("| forklift | 2 | 1 | 0 | 0 | 66.7 | 90.0 |"), std::string::npos) << table;
  EXPECT_NE(table.find("| pallet | 0 | 1 | 0 | 0 | 100.0 | 97.5 |"), std::string::npos) << table;
  EXPECT_NE(table.find("| human | 0 | 0 | 1 | 1 | 50.0 | 98.3 |"), std::string::npos) << table;
  EXPECT_NE(table.find("Overall 66.7 %"), std::string::npos) << table;

  // Whatever the model's class order, the table follows the paper's.
  const EvaluationResult sorted = EvaluatePredictions({"forklift", "human", "pallet"},
                                                      {0, 1, 2, 2},
                                                      {0, 2, 2, 2},
                                                      EvaluationOptions{"test", 0, 0.95, 1});
  const std::string reordered =
      FormatAccuracyTable("t", sorted, PaperFigures::TestAccuracyPercent());
  EXPECT_NE(reordered.find("| truth \\ prediction | forklift | pallet | human | Acc"),
            std::string::npos)
      << reordered;
  EXPECT_NE(reordered.find("| pallet | 0 | 2 | 0 | 100.0 | 97.5 |"), std::string::npos)
      << reordered;
  EXPECT_NE(reordered.find("| human | 0 | 1 | 0 | 0.0 | 98.3 |"), std::string::npos) << reordered;

  // A class the paper has no figure for gets an empty paper cell.
  const EvaluationResult other = EvaluatePredictions(
      {"forklift", "clutter"}, {0, 1}, {0, 1}, EvaluationOptions{"test", 0, 0.95, 1});
  const std::string clutter = FormatAccuracyTable("t", other, PaperFigures::TestAccuracyPercent());
  EXPECT_NE(clutter.find("| clutter | 0 | 1 | 100.0 |  |"), std::string::npos) << clutter;
}

// Mean and sample sd of the folds, in percent: (0.9, 1.0) -> 95.0 and sqrt(2 * 0.05^2 / 1).
TEST(ReproductionTablesTest, FoldAccuracyIsMeanAndSampleSd) {
  EXPECT_EQ(FormatFoldAccuracy({0.9, 1.0}), "95.0 ± 7.1");
  EXPECT_EQ(FormatFoldAccuracy({0.8}), "80.0 ± 0.0");
  EXPECT_EQ(FormatFoldAccuracy({}), "-");
}

TEST(ReproductionTablesTest, TimingTableSumsSegmentationAndRoisAndShowsThePaper) {
  DetectionSummary detection;
  detection.frames = 4;
  detection.obstacles_with_candidates = 8;
  detection.mean_timings.segmentation_ms = 3.0;
  detection.mean_timings.roi_ms = 0.5;
  detection.mean_timings.feature_ms = 20.0;
  detection.mean_timings.decision_ms = 0.25;
  detection.mean_timings.total_ms = 24.0;
  const std::string table = FormatTimingTable(detection);
  EXPECT_NE(table.find("| segmentation (depth to ROIs) | 3.50 | 47.26 |"), std::string::npos)
      << table;
  EXPECT_NE(table.find("| feature extraction (all ROIs) | 20.00 | 124.82 |"), std::string::npos);
  EXPECT_NE(table.find("| classification (SVMs, size prior) | 0.25 | 15.61 |"), std::string::npos);
  EXPECT_NE(table.find("| total | 24.00 | 187.69 |"), std::string::npos);
  EXPECT_NE(table.find("2.00 ROI(s) fitting a class per frame (10.00 ms of features per ROI)"),
            std::string::npos)
      << table;
}

// A tracked run over 10 frames of a recording with ids and poses: two objects, a human seen well
// and a pallet whose class the tracks never got right.
std::pair<DetectionSummary, DetectionSummary> HandMadeTrackingPair() {
  DetectionSummary untracked;
  untracked.frames = 10;
  untracked.mean_timings.total_ms = 30;
  untracked.p95_total_ms = 40;
  untracked.evaluated = true;
  ClassDetection& human = untracked.evaluation.per_class["human"];
  human.labels = 10;
  human.classified = 8;
  human.correctly_classified = 6;
  human.classification_accuracy = 0.75;
  untracked.evaluation.per_class["pallet"].labels = 5;        // Never classified.
  untracked.evaluation.per_class["forklift"].candidates = 3;  // Only a candidate: no row.

  DetectionSummary tracked;
  tracked.frames = 10;
  tracked.mean_timings.total_ms = 9;
  tracked.mean_timings.tracking_ms = 0.05;
  tracked.p95_total_ms = 12;
  tracked.evaluated = true;
  TrackingRunSummary& t = tracked.tracking.emplace();
  t.world_frame = true;
  t.tracks = 3;
  t.confirmed_tracks = 2;
  t.crops = 5;
  t.crops_without_tracking = 20;
  t.crops_per_frame = 0.5;
  t.crops_per_frame_without_tracking = 2.0;
  t.evaluated = true;
  t.evaluation.has_object_ids = true;
  t.evaluation.clear_mot = ClearMot{15, 12, 11, 4, 1, 1, 0, 1 - 6.0 / 15};
  t.evaluation.identity = IdentityScores{9, 1, 6, 0.72, 0.9, 0.6};
  t.evaluation.per_class["human"] = ClassShare{9, 9, 1.0};
  t.evaluation.per_class["pallet"] = ClassShare{4, 2, 0.5};
  ObjectRange person;
  person.object = 1;
  person.class_name = "human";
  person.labelled_frames = 10;
  person.matched_frames = 9;
  person.first_labelled_frame = 0;
  person.first_labelled_distance_m = 4.9;
  person.first_detected_frame = 2;
  person.first_detected_distance_m = 4.2;
  person.first_correct_frame = 3;
  person.first_correct_distance_m = 3.9;
  ObjectRange pallet;
  pallet.object = 2;
  pallet.class_name = "pallet";
  pallet.labelled_frames = 5;
  pallet.matched_frames = 4;
  pallet.first_labelled_frame = 5;
  pallet.first_labelled_distance_m = 4.5;
  pallet.first_detected_frame = 6;
  pallet.first_detected_distance_m = 4.25;
  t.evaluation.objects = {person, pallet};
  return {untracked, tracked};
}

TEST(ReproductionTablesTest, TrackingTableShowsBothRunsFigures) {
  const auto [untracked, tracked] = HandMadeTrackingPair();
  const std::string table = FormatTrackingTable(untracked, tracked);
  for (const char* line : {
           "| per frame | without tracking | with tracking | with / without |",
           "| time, mean (ms) | 30.00 | 9.00 | 0.30 |",
           "| time, 95th percentile (ms) | 40.00 | 12.00 | 0.30 |",
           "| CNN crops | 2.00 | 0.50 | 0.25 |",
           "| tracker (ms) | - | 0.050 | - |",
           "10 frame(s) without and 10 with tracking, tracked in the world frame: 3 track(s), 2 "
           "confirmed; 20 CNN crop(s) without tracking (every classifiable obstacle), 5 with.",
           "MOTA 0.600 (15 label(s): 4 missed, 1 false positive(s), 1 id switch(es), 0 "
           "fragmentation(s)); IDF1 0.720 (IDP 0.900, IDR 0.600).",
           // The paper's class order; the untracked run never classified a pallet.
           "| pallet | 4 | 50.0 | 0 | - |\n| human | 9 | 100.0 | 8 | 75.0 |\n",
           "| 1 | human | 10 | 9 | 4.90 m (frame 0) | 4.20 m (frame 2) | 3.90 m (frame 3) |",
           "| 2 | pallet | 5 | 4 | 4.50 m (frame 5) | 4.25 m (frame 6) | never |",
       }) {
    EXPECT_NE(table.find(line), std::string::npos) << line << "\n" << table;
  }
  EXPECT_EQ(table.find("| forklift |"), std::string::npos) << table;
  EXPECT_EQ(table.find("Notes:"), std::string::npos) << table;
}

TEST(ReproductionTablesTest, TrackingTableSummarisesManyObjectsPerClass) {
  auto [untracked, tracked] = HandMadeTrackingPair();
  std::vector<ObjectRange>& objects = tracked.tracking->evaluation.objects;
  objects.clear();
  for (size_t i = 0; i <= kMaxTrackingObjectRows; ++i) {
    ObjectRange object;
    object.object = static_cast<int64_t>(i + 1);
    object.class_name = "human";
    object.first_detected_frame = 1;
    object.first_detected_distance_m = 3.0 + static_cast<double>(i % 3);  // 3, 4, 5, 3, ...
    if (i == 0) {
      object.first_correct_frame = 2;
      object.first_correct_distance_m = 2.5;
    }
    objects.push_back(object);
  }
  const std::string table = FormatTrackingTable(untracked, tracked);
  // 13 objects: 3 + 4 + 5 four times, then 3: mean 51 / 13 = 3.92.
  EXPECT_NE(table.find("| human | 13 | 13 | 3.92 / 3.00 / 5.00 | 1 | 2.50 / 2.50 / 2.50 |"),
            std::string::npos)
      << table;
  EXPECT_EQ(table.find("| 1 | human |"), std::string::npos) << table;
}

TEST(ReproductionTablesTest, TrackingTableSaysWhatIsMissing) {
  auto [untracked, tracked] = HandMadeTrackingPair();
  TrackingRunSummary& t = *tracked.tracking;
  t.world_frame = false;
  t.pose_note = "no groundtruth.txt";
  t.evaluation = TrackingEvaluation();
  t.evaluation.note = "labels.json: 4 label(s) without an \"object\" id";
  t.evaluation.per_class["human"] = ClassShare{9, 9, 1.0};
  std::string table = FormatTrackingTable(untracked, tracked);
  EXPECT_NE(table.find("tracked in the vehicle frame"), std::string::npos) << table;
  EXPECT_NE(table.find("- tracks in the vehicle frame, without the truck's poses (no "
                       "groundtruth.txt)\n"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("- no MOTA, IDF1 or ranges, which need an object id on every label "
                       "(labels.json: 4 label(s) without an \"object\" id)\n"),
            std::string::npos)
      << table;
  EXPECT_EQ(table.find("MOTA 0"), std::string::npos) << table;
  // The class shares need no ids.
  EXPECT_NE(table.find("| human | 9 | 100.0 | 8 | 75.0 |"), std::string::npos) << table;

  // No labels and nothing to classify: the timings still, and a note for each.
  untracked.evaluated = false;
  untracked.evaluation = DetectionEvaluation();
  untracked.frames = 9;
  t.evaluated = false;
  t.crops = t.crops_without_tracking = 0;
  t.crops_per_frame = t.crops_per_frame_without_tracking = 0;
  table = FormatTrackingTable(untracked, tracked);
  EXPECT_NE(table.find("| time, mean (ms) | 30.00 | 9.00 | 0.30 |"), std::string::npos) << table;
  EXPECT_NE(table.find("| CNN crops | 0.00 | 0.00 | - |"), std::string::npos) << table;
  for (const char* note :
       {"- the recording has no labels.json: no MOTA, IDF1, class shares or ranges\n",
        "- no CNN crops: no obstacle of the recording could be classified\n",
        "- the untracked run processed 9 frame(s), the tracked one 10: the per-frame figures "
        "are over different frames\n"}) {
    EXPECT_NE(table.find(note), std::string::npos) << note << "\n" << table;
  }
  EXPECT_EQ(table.find("| class |"), std::string::npos) << table;

  // A run without tracking cannot make the table: a caller's bug.
  tracked.tracking.reset();
  EXPECT_THROW(FormatTrackingTable(untracked, tracked), InternalError);
}

class ReproductionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    testing::WriteTinyModel(dir_ / "models", testing::TinyNetwork::Random(5));
    WriteTintedDataset(dir_ / "dataset", {"forklift", "pallet", "human", "clutter"}, 8, 4);
    SynthOptions synth;
    synth.frames = 6;
    synth.seed = 4;
    synth.crops = false;
    WriteSyntheticWarehouse(dir_ / "synth", synth);
  }

  ReproductionOptions Options() const {
    ReproductionOptions options;
    options.dataset = dir_ / "dataset";
    options.validation_recording = dir_ / "synth" / "recording";
    options.out_dir = dir_ / "reports";
    options.feature_model = "tiny";
    options.model_search_path = {dir_ / "models"};
    options.compare_layers = {"conv1_mean"};
    options.clutter_class = "clutter";
    options.training.c_grid = {0.1, 10};
    options.training.folds = 2;
    options.evaluation.bootstrap_resamples = 50;
    options.threads = 1;
    options.training.threads = 1;
    return options;
  }

  testing::TemporaryDirectory dir_;
};

TEST_F(ReproductionTest, WritesEveryTableFromFilesOnDisk) {
  const ReproductionSummary summary = RunReproduction(Options());
  const fs::path reports = dir_ / "reports";
  for (const char* name : {"README.md",
                           "table2_test.md",
                           "table3_validation.md",
                           "table4_timing.md",
                           "layers.md",
                           "clutter.md",
                           "reproduction.json"}) {
    EXPECT_TRUE(fs::exists(reports / name)) << name;
  }

  // The main run leaves the clutter class out; the clutter run has it.
  EXPECT_EQ(summary.main.test.result.class_names,
            (std::vector<std::string>{"forklift", "human", "pallet"}));
  ASSERT_TRUE(summary.clutter_run.has_value());
  EXPECT_EQ(summary.clutter_run->test.result.class_names.size(), 4u);
  EXPECT_EQ(summary.main.test.result.rows, 12);  // 4 test images of each of the three classes.
  EXPECT_EQ(summary.clutter_run->test.result.rows, 16);

  // Table 2's figures are what evaluating the written model on the written cache gives.
  EvaluationOptions evaluation = Options().evaluation;
  evaluation.split = "test";
  const ModelEvaluation again =
      EvaluateModelOnCache(summary.main.model, summary.main.cache, evaluation);
  EXPECT_EQ(again.result.confusion, summary.main.test.result.confusion);
  EXPECT_EQ(Sha256OfFile(summary.main.cache), summary.main.cache_sha256);
  const std::string table2 = ReadFile(reports / "table2_test.md");
  EXPECT_NE(table2.find("| truth \\ prediction | forklift | pallet | human |"), std::string::npos);
  EXPECT_NE(table2.find(FormatAccuracyTable(
                "Table 2: test split", again.result, PaperFigures::TestAccuracyPercent())),
            std::string::npos)
      << table2;
  EXPECT_NE(table2.find(summary.main.cache_sha256), std::string::npos) << table2;

  // Two layers of different dimension, the main one first.
  ASSERT_EQ(summary.layer_runs.size(), 2u);
  EXPECT_EQ(summary.layer_runs[0].layer, summary.main.layer);
  EXPECT_EQ(summary.layer_runs[0].dimension, 5);  // The tiny net's fc7.
  EXPECT_EQ(summary.layer_runs[1].dimension, 4);  // Its conv1, averaged over space.
  const std::string layers = ReadFile(reports / "layers.md");
  EXPECT_NE(layers.find("| features | dimension | C | CV accuracy | CV balanced | forklift Acc "
                        "(95 % CI) | pallet Acc (95 % CI) | human Acc (95 % CI) |"),
            std::string::npos)
      << layers;
  EXPECT_NE(layers.find("| " + summary.layer_runs[1].layer + " | 4 | "), std::string::npos)
      << layers;
  // Each run's CV figures are those of its chosen C, over the 2 folds of the training split.
  for (const ReproductionRun& run : summary.layer_runs) {
    EXPECT_EQ(run.cross_validation.c, run.chosen_c);
    ASSERT_EQ(run.cross_validation.fold_accuracy.size(), 2u) << run.layer;
    EXPECT_NE(layers.find(FormatFoldAccuracy(run.cross_validation.fold_accuracy)),
              std::string::npos)
        << layers;
  }
  // McNemar against the main run, from the two runs' test predictions.
  EXPECT_FALSE(summary.layer_runs[0].versus_main.has_value());
  ASSERT_TRUE(summary.layer_runs[1].versus_main.has_value());
  const PairedComparison paired =
      CompareEvaluations(summary.layer_runs[0].test, summary.layer_runs[1].test);
  EXPECT_EQ(summary.layer_runs[1].versus_main->rows, 12);
  EXPECT_EQ(summary.layer_runs[1].versus_main->only_first, paired.only_first);
  EXPECT_EQ(summary.layer_runs[1].versus_main->only_second, paired.only_second);
  EXPECT_NE(layers.find(std::to_string(paired.only_first) + " / " +
                        std::to_string(paired.only_second) + ", p = "),
            std::string::npos)
      << layers;

  // Table 3: every detection matched to a label is a validation row.
  ASSERT_TRUE(summary.validated);
  ASSERT_TRUE(summary.validation.has_value());
  EXPECT_GT(summary.detection.evaluation.matched, 0u);
  EXPECT_EQ(static_cast<size_t>(summary.validation->result.rows),
            summary.detection.evaluation.matched);
  EXPECT_EQ(summary.detection.frames, 6u);
  EXPECT_GT(summary.detection.mean_timings.feature_ms, 0.0);

  // No engine asked for: the description's "auto", and oneDNN runs the whole tiny Caffe net.
  EXPECT_EQ(summary.main.engine, "onednn");
  EXPECT_EQ(summary.detection.engine, "onednn");
  EXPECT_NE(table2.find("- features computed by the onednn engine\n"), std::string::npos)
      << table2;
  const std::string table4 = ReadFile(reports / "table4_timing.md");
  EXPECT_NE(table4.find("its features computed by the onednn engine."), std::string::npos)
      << table4;

  const auto json = nlohmann::json::parse(ReadFile(reports / "reproduction.json"));
  EXPECT_EQ(json["main"]["test"]["result"]["confusion"].get<std::vector<std::vector<int64_t>>>(),
            summary.main.test.result.confusion);
  EXPECT_DOUBLE_EQ(json["paper"]["table4_ms"]["total"].get<double>(), 187.69);

  // A rerun reuses the caches (unchanged bytes) and gives the same tables.
  const ReproductionSummary rerun = RunReproduction(Options());
  EXPECT_EQ(rerun.main.cache_sha256, summary.main.cache_sha256);
  EXPECT_EQ(rerun.main.test.result.confusion, summary.main.test.result.confusion);
  EXPECT_EQ(rerun.validation->result.confusion, summary.validation->result.confusion);
}

TEST_F(ReproductionTest, ReportNamesTheEngineThatComputedTheFeatures) {
  ReproductionOptions options = Options();
  options.compare_layers.clear();
  options.clutter_class.clear();
  options.engine = InferenceEngine::kOpenCv;
  const ReproductionSummary opencv = RunReproduction(options);
  EXPECT_EQ(opencv.main.engine, "opencv");
  EXPECT_EQ(opencv.main.engine_note, "");
  EXPECT_EQ(opencv.detection.engine, "opencv");  // The classifier of Table 3 and 4, too.
  ASSERT_TRUE(opencv.validation.has_value());
  EXPECT_EQ(opencv.validation_engine, "opencv");
  EXPECT_NE(opencv.BriefReport().find("features: tiny relu7, computed by the opencv engine\n"),
            std::string::npos)
      << opencv.BriefReport();
  const fs::path reports = options.out_dir;
  EXPECT_NE(ReadFile(reports / "table2_test.md").find("- features computed by the opencv engine"),
            std::string::npos);
  EXPECT_NE(
      ReadFile(reports / "table3_validation.md").find("- features computed by the opencv engine"),
      std::string::npos);
  EXPECT_NE(ReadFile(reports / "table4_timing.md").find("computed by the opencv engine"),
            std::string::npos);
  const auto json = nlohmann::json::parse(ReadFile(reports / "reproduction.json"));
  EXPECT_EQ(json["engine"], "opencv");
  EXPECT_EQ(json["main"]["engine"], "opencv");
  EXPECT_EQ(json["validation"]["engine"], "opencv");
  EXPECT_EQ(json["detection"]["engine"], "opencv");

  // oneDNN, in fresh folders (a reused cache would hold the OpenCV rows): the same Table 2.
  options.engine = InferenceEngine::kOneDnn;
  options.validation_recording.clear();
  options.out_dir = dir_ / "reports-onednn";
  const ReproductionSummary onednn = RunReproduction(options);
  EXPECT_EQ(onednn.main.engine, "onednn");
  EXPECT_EQ(onednn.main.test.result.confusion, opencv.main.test.result.confusion);
  EXPECT_NE(ReadFile(options.out_dir / "table2_test.md")
                .find("- features computed by the onednn engine"),
            std::string::npos);
}

// The obstacles of a detection's frame files that the untracked pipeline classifies: a visible
// ROI and a candidate class (IsClassifiable).
size_t ClassifiableObstacles(const fs::path& frames) {
  size_t count = 0;
  for (const auto& entry : fs::directory_iterator(frames)) {
    const auto frame = nlohmann::json::parse(ReadFile(entry.path()));
    for (const auto& obstacle : frame["obstacles"]) {
      if (obstacle["roi"]["visible"].get<bool>() && !obstacle["candidate_classes"].empty()) {
        ++count;
      }
    }
  }
  return count;
}

TEST_F(ReproductionTest, TrackWritesTable4bFromBothDetections) {
  SynthOptions synth;
  synth.frames = 14;
  synth.seed = 3;
  synth.crops = false;
  synth.motion = true;
  synth.max_objects = 3;
  WriteSyntheticWarehouse(dir_ / "motion", synth);
  ReproductionOptions options = Options();
  options.compare_layers.clear();
  options.clutter_class.clear();
  options.validation_recording = dir_ / "motion" / "recording";
  options.track = true;
  const ReproductionSummary summary = RunReproduction(options);

  ASSERT_TRUE(summary.tracked_detection.has_value());
  const DetectionSummary& untracked = summary.detection;
  const DetectionSummary& tracked = *summary.tracked_detection;
  EXPECT_FALSE(untracked.tracking.has_value());  // Table 4 stays untracked.
  ASSERT_TRUE(tracked.tracking.has_value());
  const TrackingRunSummary& t = *tracked.tracking;
  EXPECT_EQ(tracked.frames, 14u);
  EXPECT_EQ(untracked.frames, 14u);
  EXPECT_TRUE(t.world_frame) << t.pose_note;
  ASSERT_TRUE(t.evaluated);
  ASSERT_TRUE(t.evaluation.has_object_ids) << t.evaluation.note;
  ASSERT_TRUE(t.evaluation.clear_mot.has_value());
  EXPECT_GT(t.evaluation.clear_mot->matches, 0u);
  EXPECT_FALSE(t.evaluation.objects.empty());
  // "Without tracking" is what the untracked run classified: the same obstacles.
  EXPECT_EQ(tracked.obstacles, untracked.obstacles);
  EXPECT_EQ(t.crops_without_tracking, ClassifiableObstacles(dir_ / "reports/work/detect/frames"));
  EXPECT_GT(t.crops_without_tracking, 0u);
  EXPECT_LE(t.crops, t.crops_without_tracking);

  const fs::path reports = options.out_dir;
  const std::string table = FormatTrackingTable(untracked, tracked);
  EXPECT_NE(ReadFile(reports / "table4b_tracking.md").find("# " + table), std::string::npos);
  EXPECT_NE(ReadFile(reports / "README.md").find("## " + table), std::string::npos);
  EXPECT_NE(table.find("MOTA "), std::string::npos) << table;
  EXPECT_NE(table.find("| " + std::to_string(t.evaluation.objects.front().object) + " | "),
            std::string::npos)
      << table;
  EXPECT_NE(summary.BriefReport().find("Table 4b: "), std::string::npos) << summary.BriefReport();

  const auto json = nlohmann::json::parse(ReadFile(reports / "reproduction.json"));
  const nlohmann::json& figures = json["table4b_tracking"];
  EXPECT_DOUBLE_EQ(figures["mean_ms"]["without_tracking"].get<double>(),
                   untracked.mean_timings.total_ms);
  EXPECT_DOUBLE_EQ(figures["mean_ms"]["with_tracking"].get<double>(),
                   tracked.mean_timings.total_ms);
  EXPECT_DOUBLE_EQ(figures["p95_ms"]["without_tracking"].get<double>(), untracked.p95_total_ms);
  EXPECT_DOUBLE_EQ(figures["p95_ms"]["with_tracking"].get<double>(), tracked.p95_total_ms);
  EXPECT_DOUBLE_EQ(figures["cnn_crops_per_frame"]["without_tracking"].get<double>(),
                   t.crops_per_frame_without_tracking);
  EXPECT_DOUBLE_EQ(figures["cnn_crops_per_frame"]["with_tracking"].get<double>(),
                   t.crops_per_frame);
  EXPECT_DOUBLE_EQ(figures["clear_mot"]["mota"].get<double>(), t.evaluation.clear_mot->mota);
  EXPECT_DOUBLE_EQ(figures["identity"]["idf1"].get<double>(), t.evaluation.identity->idf1);
  EXPECT_EQ(figures["objects"].size(), t.evaluation.objects.size());
  for (const auto& [name, share] : t.evaluation.per_class) {
    EXPECT_EQ(figures["per_class"][name]["tracked_matched_frames"].get<size_t>(),
              share.matched_frames)
        << name;
    EXPECT_EQ(figures["per_class"][name]["untracked_classified"].get<size_t>(),
              untracked.evaluation.per_class.at(name).classified)
        << name;
  }
  EXPECT_TRUE(figures["notes"].empty()) << figures["notes"];
  EXPECT_EQ(json["tracked_detection"]["frames"].get<size_t>(), 14u);

  // The static recording has neither poses nor object ids: the table says so and still gives
  // the timings, crops and class shares (the caches of the first run are reused).
  options.validation_recording = dir_ / "synth" / "recording";
  options.out_dir = dir_ / "reports-static";
  options.work_dir = dir_ / "reports" / "work";
  const ReproductionSummary plain = RunReproduction(options);
  ASSERT_TRUE(plain.tracked_detection.has_value());
  const std::string static_table = ReadFile(options.out_dir / "table4b_tracking.md");
  EXPECT_NE(static_table.find("| time, mean (ms) |"), std::string::npos) << static_table;
  EXPECT_NE(static_table.find("- tracks in the vehicle frame"), std::string::npos) << static_table;
  EXPECT_NE(static_table.find("- no MOTA, IDF1 or ranges, which need an object id"),
            std::string::npos)
      << static_table;
  EXPECT_NE(static_table.find("| class | frames a confirmed track matched |"), std::string::npos)
      << static_table;
}

TEST_F(ReproductionTest, RefusesBadInput) {
  ReproductionOptions options = Options();
  options.dataset = dir_ / "no-such-dataset";
  try {
    RunReproduction(options);
    FAIL() << "expected UsageError";
  } catch (const UsageError& error) {
    EXPECT_NE(std::string(error.what()).find("no-such-dataset"), std::string::npos) << error.what();
  }
  options = Options();
  options.clutter_class = "boxes";
  options.validation_recording.clear();
  try {
    RunReproduction(options);
    FAIL() << "expected InputError";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("'boxes'"), std::string::npos) << error.what();
  }
  options = Options();
  options.batch_size = 0;
  EXPECT_THROW(RunReproduction(options), UsageError);
  options = Options();
  options.validation_recording.clear();
  options.track = true;
  try {
    RunReproduction(options);
    FAIL() << "expected UsageError";
  } catch (const UsageError& error) {
    EXPECT_NE(std::string(error.what()).find("validation recording with track"), std::string::npos)
        << error.what();
  }
  options = Options();
  options.detection.pipeline.tracking = TrackerOptions();
  EXPECT_THROW(RunReproduction(options), UsageError);
}

}  // namespace
}  // namespace woc
