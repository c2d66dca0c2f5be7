// `woc calibrate` and `woc detect` run as the real binary on a generated recording.
#include <cmath>
#include <gtest/gtest.h>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "image_bombs.h"
#include "test_support.h"
#include "tiny_networks.h"

#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/runtime/geometry/camera.h"
#include "woc/synthetic/synthetic_scene.h"
#include "woc/toolkit/detection/recording.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/training/bundle_export.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

SceneBox Box(double x, double y, double length, double width, double height) {
  SceneBox box;
  box.center_xy_m = Eigen::Vector2d(x, y);
  box.size_m = Eigen::Vector3d(length, width, height);
  return box;
}

// Two frames of empty floor, then two with a person, a pallet and a forklift. calibration.json
// starts with a guessed pose (level, 1 m up) and no ground plane: the teach-in must fix it.
void WriteSyntheticRecording(const fs::path& folder, const Calibration& truth) {
  SyntheticScene objects;
  objects.AddObject("human", Box(2.8, 1.0, 0.3, 0.5, 1.75));
  objects.AddObject("pallet", Box(3.2, -0.7, 1.0, 1.2, 0.7));
  const int forklift = objects.AddObject("forklift", Box(4.2, 1.3 + 0.9, 1.5, 1.0, 1.3));
  SceneBox mast = Box(3.4, 2.2, 0.15, 0.9, 2.2);
  mast.object = forklift;
  objects.boxes.push_back(mast);

  std::vector<RecordingFrame> frames;
  std::vector<std::vector<LabelledObject>> labels;
  for (int i = 0; i < 4; ++i) {
    const bool empty = i < 2;
    DepthNoiseModel noise;
    noise.seed = static_cast<uint64_t>(i + 1);
    const RenderedFrame frame = RenderScene(empty ? SyntheticScene{} : objects, truth, noise);
    RecordingFrame entry;
    entry.rgb_timestamp_s = 100 + 0.1 * i;
    entry.depth_timestamp_s = entry.rgb_timestamp_s + 0.002;
    entry.rgb_path = "rgb/" + std::to_string(i) + ".png";
    entry.depth_path = "depth/" + std::to_string(i) + ".png";
    fs::create_directories(folder / "rgb");
    fs::create_directories(folder / "depth");
    ASSERT_TRUE(cv::imwrite((folder / entry.rgb_path).string(), frame.rgb));
    ASSERT_TRUE(cv::imwrite((folder / entry.depth_path).string(), frame.depth));
    frames.push_back(entry);
    std::vector<LabelledObject> frame_labels;
    if (!empty) {
      for (int o = 0; o < static_cast<int>(objects.objects.size()); ++o) {
        LabelledObject label;
        label.class_name = objects.objects[static_cast<size_t>(o)].class_name;
        label.box_vehicle = objects.ObjectBounds(o);
        frame_labels.push_back(label);
      }
    }
    labels.push_back(frame_labels);
  }
  WriteRecordingLists(folder, frames);
  WriteFileAtomically(folder / "labels.json", LabelsToJson(frames, labels).dump(2));
  Calibration guess = truth;
  guess.ground_plane.reset();
  guess.vehicle_from_camera.rotation << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  guess.vehicle_from_camera.translation = Eigen::Vector3d(0, 0, 1.0);
  SaveCalibration(guess, folder / "calibration.json");
}

// A bundle over the features of `model` (first layer found in `models`): one-vs-rest SVMs with
// random weights from a fixed seed and the paper's size table. Enough to classify; not trained.
void WriteRandomBundle(const std::string& model, const fs::path& models, const fs::path& folder) {
  FeatureExtractorOptions options;
  options.model = model;
  options.model_search_path = {models};
  options.threads = 1;
  ModelBundle bundle;
  bundle.feature = CreateFeatureExtractor(options)->identity();
  LinearClassifier::WeightMatrix weights(3, bundle.feature.dimension);
  cv::RNG rng(11);
  for (int i = 0; i < weights.rows(); ++i) {
    for (int j = 0; j < weights.cols(); ++j) weights(i, j) = rng.uniform(-1.0f, 1.0f);
  }
  bundle.classifier = LinearClassifier({"forklift", "pallet", "human"},
                                       ClassifierScheme::kOneVsRest,
                                       FeatureNormalizer(),
                                       weights,
                                       Eigen::VectorXd::Zero(3));
  WriteModelBundle(bundle, folder);
}

// Class of each obstacle of each frame in a detect output folder, by frame file name.
std::map<std::string, std::vector<std::string>> DetectedClasses(const fs::path& out) {
  std::map<std::string, std::vector<std::string>> classes;
  for (const auto& entry : fs::directory_iterator(out / "frames")) {
    const auto frame = nlohmann::json::parse(ReadFile(entry.path()));
    for (const auto& obstacle : frame["obstacles"]) {
      classes[entry.path().filename().string()].push_back(obstacle["class"].get<std::string>());
    }
  }
  return classes;
}

TEST(DetectCommandTest, CalibrateThenDetectOnASyntheticRecording) {
  testing::TemporaryDirectory dir;
  const fs::path recording = dir / "recording";
  const Calibration truth = MakeTruckCalibration(1.2, 15);
  WriteSyntheticRecording(recording, truth);

  auto result = testing::RunWoc({"calibrate", recording.string(), "--frames", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("inliers (share"), std::string::npos) << result.out;
  const Calibration taught = LoadCalibration(recording / "calibration.json");
  ASSERT_TRUE(taught.ground_plane.has_value());
  EXPECT_NEAR(taught.ground_plane->offset_m, 1.2, 0.01);
  EXPECT_NEAR(taught.ground_plane->normal.dot(truth.ground_plane->normal), 1.0, 1e-4);
  EXPECT_NEAR(taught.vehicle_from_camera.translation.z(), 1.2, 0.01);
  EXPECT_GT(taught.ground_plane->inlier_share, 0.9);
  EXPECT_EQ(taught.ground_plane->frames, 2);
  const auto teach_in = nlohmann::json::parse(ReadFile(recording / "teach_in.json"));
  EXPECT_NEAR(teach_in["pitch_down_deg"].get<double>(), 15.0, 0.3);

  const fs::path out = dir / "out";
  result = testing::RunWoc({"detect", recording.string(), "--out", out.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  EXPECT_NE(result.out.find("recall"), std::string::npos) << result.out;
  const auto summary = nlohmann::json::parse(ReadFile(out / "summary.json"));
  EXPECT_EQ(summary["frames"], 4);
  EXPECT_EQ(summary["failed_frames"], 0);
  EXPECT_EQ(summary["plane_warnings"], 0);
  EXPECT_EQ(summary["obstacles"], 6);  // Three objects in each of two frames, none on the floor.
  EXPECT_EQ(summary["engine"], "");    // Nothing classified, so no engine ran.
  const auto& evaluation = summary["evaluation"];
  EXPECT_EQ(evaluation["labels"], 6);
  EXPECT_EQ(evaluation["matched"], 6);
  EXPECT_EQ(evaluation["unmatched_labels"], 0);
  EXPECT_EQ(evaluation["unmatched_detections"], 0);
  EXPECT_DOUBLE_EQ(evaluation["per_class"]["human"]["recall"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(evaluation["per_class"]["pallet"]["recall"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(evaluation["per_class"]["forklift"]["recall"].get<double>(), 1.0);
  EXPECT_EQ(evaluation["matches_3d"], 6);
  // The forklift's mast (2.2 m) reaches above the top of the image, so heights come out low
  // there; the person and the pallet are fully seen.
  EXPECT_LT(evaluation["mean_height_error_m"].get<double>(), 0.25);
  EXPECT_LT(evaluation["mean_center_error_m"].get<double>(), 0.5);

  const auto frame = nlohmann::json::parse(ReadFile(out / "frames" / "2.json"));
  ASSERT_EQ(frame["obstacles"].size(), 3u);
  EXPECT_EQ(frame["plane_check"]["status"], "valid");
  EXPECT_TRUE(fs::exists(out / "annotated" / "2.png"));
  EXPECT_EQ(cv::imread((out / "annotated" / "2.png").string()).cols, 640);
  for (const char* name : {"human", "pallet", "forklift"}) {
    EXPECT_TRUE(fs::is_directory(out / "crops" / name)) << name;
  }
  const std::string crop = frame["obstacles"][0]["crop"].get<std::string>();
  const cv::Mat crop_image = cv::imread((out / crop).string());
  EXPECT_EQ(crop_image.cols, frame["obstacles"][0]["roi"]["width"].get<int>());
}

// The same recording with --segmentation scene: every object is found and matched, with
// windows from its own pixels.
TEST(DetectCommandTest, SceneSegmentationFindsEveryObjectOfASyntheticRecording) {
  testing::TemporaryDirectory dir;
  const fs::path recording = dir / "recording";
  const Calibration truth = MakeTruckCalibration(1.2, 15);
  WriteSyntheticRecording(recording, truth);
  auto result = testing::RunWoc({"calibrate", recording.string(), "--frames", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const fs::path out = dir / "out";
  result = testing::RunWoc({"detect",
                            recording.string(),
                            "--out",
                            out.string(),
                            "--segmentation",
                            "scene",
                            "--no-annotated",
                            "--no-crops",
                            "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err << result.out;
  const auto summary = nlohmann::json::parse(ReadFile(out / "summary.json"));
  const auto& evaluation = summary["evaluation"];
  EXPECT_EQ(evaluation["labels"], 6);
  EXPECT_EQ(evaluation["matched"], 6);
  for (const char* name : {"human", "pallet", "forklift"}) {
    EXPECT_DOUBLE_EQ(evaluation["per_class"][name]["recall"].get<double>(), 1.0) << name;
  }
  // A bad combination is refused naming the option: no floor radius and no image links cannot
  // happen from the command line, but a negative radius can.
  result = testing::RunWoc({"detect",
                            recording.string(),
                            "--out",
                            (dir / "bad").string(),
                            "--segmentation",
                            "scene",
                            "--cluster-radius",
                            "-1"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.err.find("--cluster-radius"), std::string::npos) << result.err;
}

TEST(DetectCommandTest, SummaryNamesTheEngineThatClassified) {
  testing::TemporaryDirectory dir;
  const fs::path recording = dir / "recording";
  const Calibration truth = MakeTruckCalibration(1.2, 15);
  WriteSyntheticRecording(recording, truth);
  SaveCalibration(truth, recording / "calibration.json");
  const fs::path models = dir / "models";
  const testing::TinyNetwork net = testing::TinyNetwork::Random(5);
  const auto files = testing::WriteTinyModel(models, net);
  WriteRandomBundle("tiny", models, dir / "bundle");
  const auto detect = [&](const std::string& out, std::vector<std::string> extra) {
    std::vector<std::string> args = {"detect",
                                     recording.string(),
                                     "--model",
                                     (dir / "bundle").string(),
                                     "--model-dir",
                                     models.string(),
                                     "--out",
                                     (dir / out).string(),
                                     "--no-annotated",
                                     "--threads",
                                     "1",
                                     "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    return testing::RunWoc(args);
  };

  for (const std::string engine : {"opencv", "onednn"}) {
    SCOPED_TRACE(engine);
    const auto result = detect(engine, {"--engine", engine});
    ASSERT_EQ(result.exit_code, 0) << result.err;
    EXPECT_NE(result.out.find("classified with features tiny/relu7 (5-d, sha256 "),
              std::string::npos)
        << result.out;
    EXPECT_NE(result.out.find("), engine " + engine + "\n"), std::string::npos) << result.out;
    const auto summary = nlohmann::json::parse(ReadFile(dir / engine / "summary.json"));
    EXPECT_EQ(summary["engine"], engine);
    EXPECT_EQ(summary["engine_note"], "");
    EXPECT_EQ(summary["evaluation"]["matched"], 6);
  }
  // Both engines compute the same features to rounding, so the SVMs decide alike.
  const auto opencv_classes = DetectedClasses(dir / "opencv");
  ASSERT_EQ(opencv_classes.size(), 2u);  // The two frames with objects.
  EXPECT_EQ(opencv_classes.at("2.json").size(), 3u);
  EXPECT_FALSE(opencv_classes.at("2.json")[0].empty());
  EXPECT_EQ(opencv_classes, DetectedClasses(dir / "onednn"));

  // The ONNX copy of the net has a Flatten layer oneDNN does not run: with the engine left to
  // "auto" OpenCV classifies, and the summary says why. (Described on its own, since a bundle
  // finds its layer by the primary variant's blob names.)
  nlohmann::json onnx = testing::TinyModelDescription(files, net, "tiny-onnx");
  const nlohmann::json alternative = onnx["alternatives"][0];
  onnx.erase("alternatives");
  onnx["framework"] = alternative["framework"];
  onnx["files"] = alternative["files"];
  for (auto& layer : onnx["layers"]) layer["blob"] = alternative["blobs"][layer["name"]];
  testing::WriteTextFile(models / "tiny-onnx.json", onnx.dump(2));
  WriteRandomBundle("tiny-onnx", models, dir / "onnx-bundle");
  auto result = testing::RunWoc({"detect",
                     recording.string(),
                     "--model",
                     (dir / "onnx-bundle").string(),
                     "--model-dir",
                     models.string(),
                     "--out",
                     (dir / "fallback").string(),
                     "--no-annotated",
                     "--no-crops",
                     "--threads",
                     "1",
                     "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find(", engine opencv (oneDNN cannot run it: "), std::string::npos)
      << result.out;
  const auto fallback = nlohmann::json::parse(ReadFile(dir / "fallback" / "summary.json"));
  EXPECT_EQ(fallback["engine"], "opencv");
  EXPECT_NE(fallback["engine_note"].get<std::string>().find("Flatten"), std::string::npos)
      << fallback.dump(2);

  result = detect("gpu", {"--engine", "gpu"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--engine: expected auto, opencv or onednn, found gpu"),
            std::string::npos)
      << result.err;
  EXPECT_FALSE(fs::exists(dir / "gpu"));
  // An engine without a bundle would do nothing: refused.
  result = testing::RunWoc(
      {"detect", recording.string(), "--out", (dir / "no-model").string(), "--engine", "opencv"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--engine needs --model"), std::string::npos) << result.err;
}

TEST(DetectCommandTest, MovedSensorIsReportedAndBadInputFails) {
  testing::TemporaryDirectory dir;
  const fs::path recording = dir / "recording";
  // Recorded 8 degrees steeper than the calibration says: every frame warns.
  WriteSyntheticRecording(recording, MakeTruckCalibration(1.2, 23));
  Calibration stale = MakeTruckCalibration(1.2, 15);
  SaveCalibration(stale, recording / "calibration.json");
  auto result = testing::RunWoc({"detect",
                     recording.string(),
                     "--out",
                     (dir / "out").string(),
                     "-q",
                     "--no-crops",
                     "--no-annotated"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto summary = nlohmann::json::parse(ReadFile(dir / "out" / "summary.json"));
  EXPECT_EQ(summary["plane_warnings"], 4);
  EXPECT_FALSE(fs::exists(dir / "out" / "annotated"));
  EXPECT_NE(result.err.find("ground plane check"), std::string::npos) << result.err;

  // A frame of the wrong bit depth: the batch finishes with exit status 3 and says why.
  cv::imwrite((recording / "depth" / "3.png").string(), cv::Mat(480, 640, CV_8UC1, cv::Scalar(1)));
  result = testing::RunWoc({"detect", recording.string(), "--out", (dir / "out2").string(), "-q"});
  EXPECT_EQ(result.exit_code, 3) << result.err;
  const auto partial = nlohmann::json::parse(ReadFile(dir / "out2" / "summary.json"));
  EXPECT_EQ(partial["failed_frames"], 1);
  EXPECT_NE(partial["failures"].dump().find("16-bit"), std::string::npos) << partial.dump();

  // Calibration errors name the file and key; teach-in on frames with objects fails cleanly.
  testing::WriteTextFile(recording / "calibration.json", R"({"depth": {"fx": 1}})");
  result = testing::RunWoc({"calibrate", recording.string()});
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_NE(result.err.find("calibration.json"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("depth.fy"), std::string::npos) << result.err;

  result = testing::RunWoc({"detect", recording.string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;  // --out is required.
  result = testing::RunWoc({"calibrate", recording.string(), "--frames", "0"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_NE(result.err.find("--frames: expected a frame count >= 1, found 0"), std::string::npos)
      << result.err;
}

// Bombs as an RGB and a depth frame: each would take gigabytes decoded. They are refused from
// the header, the frames are counted as failed, and the run stays small (its address space is
// capped, so a regression fails the allocation instead of the machine).
TEST(DetectCommandTest, DecompressionBombFramesAreRefusedBeforeDecoding) {
  testing::TemporaryDirectory dir;
  auto result = testing::RunWoc({"synth", "--out", (dir / "synth").string(), "--frames", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const fs::path recording = dir / "synth" / "recording";
  const Recording frames = Recording::Open(recording);
  ASSERT_EQ(frames.size(), 2u);
  testing::WriteTextFile(recording / frames.frames()[1].rgb_path, testing::PngBomb(30000, 30000));
  testing::WriteTextFile(recording / frames.frames()[0].depth_path, testing::PngBomb(30000, 30000));
  result = testing::RunProcessWithMemoryLimit({testing::WocBinary().string(),
                                               "detect",
                                               recording.string(),
                                               "--out",
                                               (dir / "out").string(),
                                               "--threads",
                                               "1",
                                               "-q"},
                                              int64_t{1} << 30);
  EXPECT_EQ(result.exit_code, 3) << result.err;
  const std::string message =
      "image is 30000x30000 (900 Mpx), above the limit of 64 Mpx (--max-pixels)";
  EXPECT_NE(result.err.find(frames.frames()[1].rgb_path + ": " + message), std::string::npos)
      << result.err;
  EXPECT_NE(result.err.find(frames.frames()[0].depth_path + ": " + message), std::string::npos)
      << result.err;
  EXPECT_LT(result.peak_rss_kb, 200 * 1024) << "peak RSS " << result.peak_rss_kb << " KB";
  const auto summary = nlohmann::json::parse(ReadFile(dir / "out" / "summary.json"));
  EXPECT_EQ(summary["frames"], 0);
  EXPECT_EQ(summary["failed_frames"], 2);
  EXPECT_EQ(summary["failures"][message], 2) << summary["failures"].dump();

  result =
      testing::RunWoc({"detect", recording.string(), "--out", (dir / "out2").string(), "--max-pixels", "0"});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("--max-pixels"), std::string::npos) << result.err;
}

TEST(DetectCommandTest, SynthCalibrateDetectFindsTheLabelledObjects) {
  testing::TemporaryDirectory dir;
  auto result =
      testing::RunWoc({"synth", "--out", (dir / "synth").string(), "--frames", "6", "--seed", "3", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_NE(result.out.find("labelled"), std::string::npos) << result.out;
  const fs::path recording = dir / "synth" / "recording";
  result = testing::RunWoc({"calibrate", recording.string(), "--frames", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  result = testing::RunWoc({"detect", recording.string(), "--out", (dir / "detect").string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const auto summary = nlohmann::json::parse(ReadFile(dir / "detect" / "summary.json"));
  EXPECT_EQ(summary["plane_warnings"], 0);
  const auto& evaluation = summary["evaluation"];
  EXPECT_GE(evaluation["labels"].get<int>(), 6);
  // Partly hidden objects can split or be missed; most are found with tight ROIs.
  EXPECT_GE(evaluation["recall"].get<double>(), 0.8) << evaluation.dump(2);
  EXPECT_GE(evaluation["precision"].get<double>(), 0.7) << evaluation.dump(2);
  EXPECT_GE(evaluation["mean_iou"].get<double>(), 0.7) << evaluation.dump(2);
}

// A plane through a few readings fits them all: calibrate refuses to write it, and refuses
// option values beyond their limits, naming the flag.
TEST(DetectCommandTest, CalibrateRefusesTooFewInliersAndOutOfRangeOptions) {
  testing::TemporaryDirectory dir;
  const fs::path recording = dir / "recording";
  WriteSyntheticRecording(recording, MakeTruckCalibration(1.2, 15));
  const std::string before = ReadFile(recording / "calibration.json");

  auto result = testing::RunWoc({"calibrate", recording.string(), "--pixel-stride", "100000", "-q"});
  EXPECT_EQ(result.exit_code, 1) << result.err;
  EXPECT_NE(result.err.find("woc calibrate: error: " + recording.string() +
                            ": too few points to trust a floor plane, calibration.json is "
                            "unchanged (use a smaller --pixel-stride or more --frames): expected "
                            "at least 1000 inliers, found "),
            std::string::npos)
      << result.err;
  EXPECT_EQ(ReadFile(recording / "calibration.json"), before);
  EXPECT_FALSE(fs::exists(recording / "teach_in.json"));

  result = testing::RunWoc({"calibrate", recording.string(), "--iterations", "2000000000"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_EQ(result.err,
            "woc calibrate: error: --iterations: expected an iteration count from 1 to 100000, "
            "found 2000000000 (see 'woc calibrate --help')\n");
  result = testing::RunWoc({"calibrate", recording.string(), "--min-inliers", "2"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_EQ(result.err,
            "woc calibrate: error: --min-inliers: expected an inlier count >= 3 (a plane needs 3 "
            "points), found 2 (see 'woc calibrate --help')\n");
  result = testing::RunWoc({"calibrate", recording.string(), "--seed", "99999999999999999999"});
  EXPECT_EQ(result.exit_code, 2);
  EXPECT_EQ(result.err,
            "woc calibrate: error: --seed: expected a decimal integer from 0 to "
            "18446744073709551615, found 99999999999999999999 (see 'woc calibrate --help')\n");
  EXPECT_EQ(ReadFile(recording / "calibration.json"), before);

  result = testing::RunWoc({"calibrate", "--help"});
  EXPECT_NE(result.out.find("plane hypotheses (1 to 100000)"), std::string::npos) << result.out;
  EXPECT_NE(result.out.find("--min-inliers INT:>=3=1000"), std::string::npos) << result.out;
}

}  // namespace
}  // namespace woc

namespace woc {
namespace {

size_t FilesIn(const fs::path& folder) {
  size_t count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(folder)) {
    count += entry.is_regular_file();
  }
  return count;
}

// The output-folder rule (README, "What woc refuses") for detect and synth.
TEST(DetectCommandTest, OutputFoldersKeepTheUsersFilesAndOnlyTheirOwnGoStale) {
  testing::TemporaryDirectory dir;
  const fs::path synth = dir / "synth";
  auto result = testing::RunWoc({"synth", "--out", synth.string(), "--frames", "6", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  const fs::path recording = synth / "recording";
  const fs::path out = dir / "detect";
  result = testing::RunWoc({"detect", recording.string(), "--out", out.string(), "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(FilesIn(out / "frames"), 6u);

  // A rerun into its own folder: the user's README stays, the frames it no longer writes go.
  testing::WriteTextFile(out / "README.md", "mine");
  testing::WriteTextFile(out / "frames" / "notes.txt", "mine");
  result = testing::RunWoc(
      {"detect", recording.string(), "--out", out.string(), "--max-frames", "2", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(out / "README.md"), "mine");
  EXPECT_EQ(ReadFile(out / "frames" / "notes.txt"), "mine");
  EXPECT_EQ(FilesIn(out / "frames"), 3u);  // Two frames and the user's notes.

  // A folder woc did not make: refused before any frame, naming its files and --force.
  testing::WriteTextFile(dir / "home" / "thesis.tex", "precious");
  result = testing::RunWoc({"detect", recording.string(), "--out", (dir / "home").string()});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("thesis.tex"), std::string::npos) << result.err;
  EXPECT_NE(result.err.find("--force"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(dir / "home" / "frames"));
  result = testing::RunWoc(
      {"detect", recording.string(), "--out", (dir / "home").string(), "--force", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(ReadFile(dir / "home" / "thesis.tex"), "precious");
  // synth's folder is not detect's, and detect never writes into the recording it reads.
  for (const fs::path& folder : {synth, recording, recording / "detect"}) {
    result = testing::RunWoc({"detect", recording.string(), "--out", folder.string(), "--force"});
    EXPECT_EQ(result.exit_code, 2) << folder << ": " << result.err;
  }

  // synth again into its own folder with fewer frames: its stale frames go, nothing else.
  testing::WriteTextFile(synth / "notes.txt", "mine");
  result = testing::RunWoc({"synth", "--out", synth.string(), "--frames", "3", "-q"});
  ASSERT_EQ(result.exit_code, 0) << result.err;
  EXPECT_EQ(FilesIn(recording / "rgb"), 3u);
  EXPECT_EQ(ReadFile(synth / "notes.txt"), "mine");
  result = testing::RunWoc({"synth", "--out", (dir / "home").string(), "--frames", "2"});
  EXPECT_EQ(result.exit_code, 2) << result.err;

  // An empty --out is a usage error naming the flag, never the current folder.
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"detect", recording.string(), "--out", ""},
        std::vector<std::string>{"synth", "--out", "", "--frames", "2"}}) {
    result = testing::RunWoc(args);
    EXPECT_EQ(result.exit_code, 2) << args[0] << ": " << result.err;
    EXPECT_NE(result.err.find("--out"), std::string::npos) << result.err;
  }
}

}  // namespace
}  // namespace woc
