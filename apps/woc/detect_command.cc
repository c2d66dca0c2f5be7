// woc detect: the runtime pipeline over a recording, with pictures, crops and (with labels)
// detection recall and precision; with --track, tracks and the tracking metrics.
#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/classification/bundle_obstacle_classifier.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/detection/detection_run.h"

namespace woc::cli {
namespace {

class DetectCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("recording", recording_, "Recording folder (TUM layout with calibration.json)")
        ->required()
        ->check(CLI::ExistingDirectory);
    AddOutFolderOption(app, out_, "Output folder (frames/, annotated/, crops/, summary.json)");
    AddForceOption(app, options_.force);
    app.add_option(
           "--max-frames", options_.max_frames, "Process at most this many frames (0 = all)")
        ->check(AtLeast(0, "a frame count % (0 = all)"))
        ->capture_default_str();
    app.add_option("--match-iou",
                   options_.match_iou,
                   "Smallest ROI IoU at which a detection matches a label")
        ->check(Interval(0, 1, "(]", "an IoU"))
        ->capture_default_str();
    app.add_flag("!--no-annotated", options_.write_annotated, "Do not write annotated images");
    app.add_flag("!--no-video",
                 options_.write_video,
                 "Do not write annotated.avi (the annotated frames as a Motion-JPEG video)");
    app.add_flag("!--no-crops", options_.write_crops, "Do not write ROI crops");
    app.add_option("--max-time-difference",
                   recording_options_.max_time_difference_s,
                   "Largest RGB-depth time difference when pairing frames (s)")
        ->check(AtLeast(0, "a time in seconds"))
        ->capture_default_str();
    app.add_option("--max-pixels",
                   recording_options_.max_frame_pixels,
                   "Refuse frames whose header announces more pixels (width x height) than this, "
                   "before decoding them")
        ->check(AtLeast(1, "a pixel count"))
        ->capture_default_str();
    SegmentationOptions& s = options_.pipeline.segmentation;
    app.add_option("--segmentation",
                   segmentation_,
                   "paper: clusters by distance on the floor (--cluster-radius) and the window of "
                   "the 3-D box, as in the paper; scene: an obstacle is one surface in the depth "
                   "image and its window its own pixels, for rooms where people walk next to "
                   "desks, walls and each other (more fragments of furniture)")
        ->check(OneOf({"paper", "scene"}))
        ->capture_default_str();
    // Which of these go together (a height above --ground-threshold, a voxel size for the
    // range) SegmentationOptions::Check() decides, and the front end names the flag.
    app.add_option("--max-range", s.max_range_m, "r_m: drop points farther on the floor plane (m)")
        ->check(Above(0, "a distance in metres"))
        ->capture_default_str();
    cluster_radius_ =
        app.add_option("--cluster-radius",
                       s.cluster_radius_m,
                       "r_c: clustering radius on the floor (m; with --segmentation scene "
                       "default 0: cells joined only through the depth image)")
            ->check(AtLeast(0, "a radius in metres"))
            ->capture_default_str();
    app.add_option("--max-depth-step",
                   s.max_depth_step_m,
                   "With --segmentation scene: largest depth step between neighbouring pixels of "
                   "one surface at 1 m (m; grows with the square of the depth)")
        ->check(Above(0, "a depth step in metres"))
        ->capture_default_str();
    app.add_option("--min-image-links",
                   s.min_image_links,
                   "With --segmentation scene: neighbouring pixel pairs that join two floor cells")
        ->check(AtLeast(1, "a pixel pair count"))
        ->capture_default_str();
    app.add_option("--min-image-link-share",
                   s.min_image_link_share,
                   "With --segmentation scene: share of the pixels along a floor cell's edge that "
                   "must be neighbouring pixel pairs to join two cells")
        ->check(Interval(0, 1, "[]", "a share"))
        ->capture_default_str();
    app.add_option("--voxel-size", s.voxel_size_m, "Voxel grid edge (m)")
        ->check(Above(0, "a size in metres"))
        ->capture_default_str();
    app.add_option("--ground-threshold",
                   s.ground_threshold_m,
                   "Points up to this height above the floor are floor (m)")
        ->check(AtLeast(0, "a height in metres"))
        ->capture_default_str();
    app.add_option("--max-height",
                   s.max_height_m,
                   "Drop points above this height (m; above --ground-threshold)")
        ->check(Above(0, "a height in metres"))
        ->capture_default_str();
    app.add_option(
           "--min-cluster-points", s.min_cluster_points, "Drop clusters with fewer occupied voxels")
        ->check(AtLeast(1, "a voxel count"))
        ->capture_default_str();
    app.add_option("--pixel-stride", s.pixel_stride, "Use every n-th depth pixel")
        ->check(AtLeast(1, "a stride"))
        ->capture_default_str();
    app.add_option("--size-table",
                   size_table_,
                   "Size table JSON (default: the bundle's with --model, else the paper's Table 1)")
        ->check(RegularInputFile());
    app.add_option("--model",
                   model_,
                   "Model bundle (woc export) that classifies each obstacle; without it only "
                   "segmentation, ROIs and candidate classes")
        ->check(CLI::ExistingDirectory);
    app.add_option("--model-dir",
                   model_dirs_,
                   "Folder with model descriptions and files, searched first (repeatable; then "
                   "$WOC_MODEL_PATH, ./models, the descriptions woc ships)");
    AddEngineOption(app, engine_);
    AddTrackingOptions(app);
  }

  // Image links and windows from the obstacles' own pixels in place of the paper's clustering;
  // a --cluster-radius given on the command line stays.
  void UseSceneSegmentation() {
    SegmentationOptions& s = options_.pipeline.segmentation;
    const SegmentationOptions scene = SceneSegmentation();
    s.link_image_neighbours = true;
    s.fragment_voxels = scene.fragment_voxels;
    s.fragment_radius_m = scene.fragment_radius_m;
    if (cluster_radius_->count() == 0) s.cluster_radius_m = scene.cluster_radius_m;
    options_.pipeline.roi.from_depth_pixels = true;
  }

  // --track and the tracker's options; the defaults are TrackerOptions'.
  void AddTrackingOptions(CLI::App& app) {
    app.add_flag("--track",
                 track_,
                 "Follow obstacles from frame to frame (ids, velocities, fused classes, "
                 "tracks.json); classify a track when new, every --reclassify-every frames or "
                 "when unsure");
    app.add_flag("!--no-poses",
                 options_.use_poses,
                 "Ignore groundtruth.txt: refit the floor per frame instead of carrying it by "
                 "the poses, and track in the vehicle frame");
    FloorTrackingOptions& f = options_.pipeline.floor;
    app.add_flag("!--no-floor-refit",
                 f.refit,
                 "Without poses: keep the taught floor instead of refitting it per frame");
    app.add_option("--floor-band",
                   f.band_m,
                   "Without poses: refit on readings this close to the previous floor (m)")
        ->check(Above(0, "a distance in metres"))
        ->capture_default_str();
    app.add_option("--max-floor-height-step",
                   f.max_height_step_m,
                   "Without poses: largest change of the camera's height per frame (m)")
        ->check(AtLeast(0, "a height in metres"))
        ->capture_default_str();
    app.add_option("--max-floor-tilt-step",
                   f.max_tilt_step_deg,
                   "Without poses: largest turn of the floor per frame (degrees)")
        ->check(Interval(0, 90, "[]", "an angle in degrees"))
        ->capture_default_str();
    tracking_flags_ = {
        app.add_option("--reclassify-every",
                       tracker_.reclassify_every,
                       "With --track: frames between a track's classifications (0 = only when "
                       "unsure or its shape changed)")
            ->check(AtLeast(0, "a frame count"))
            ->capture_default_str(),
        app.add_option("--max-crops-per-frame",
                       tracker_.max_crops_per_frame,
                       "With --track: CNN crops per frame at most, new tracks first (0 = no limit)")
            ->check(AtLeast(0, "a crop count"))
            ->capture_default_str(),
        app.add_option("--confirm-hits",
                       tracker_.confirm_hits,
                       "With --track: frames in a row with a detection until a track is confirmed")
            ->check(AtLeast(1, "a frame count"))
            ->capture_default_str(),
        app.add_option("--max-misses",
                       tracker_.max_misses,
                       "With --track: frames in a row a confirmed track may miss before it ends")
            ->check(AtLeast(0, "a frame count"))
            ->capture_default_str(),
    };
  }

  int Run(Console& console) override {
    try {
      return Detect(console);
    } catch (const InputError& error) {
      // The runtime says what the calibration lacks; which command makes it is the CLI's to say.
      if (error.context().record != "vehicle_from_camera") throw;
      throw InputError(
          error.reason() + "; run `woc calibrate` on the recording to find the floor and write it",
          error.context());
    }
  }

 private:
  int Detect(Console& console) {
    // Without a bundle nothing is classified, so an engine would silently do nothing.
    if (engine_ && model_.empty()) {
      throw UsageError("--engine needs --model: the engine runs the bundle's feature network");
    }
    for (const CLI::Option* option : tracking_flags_) {
      if (!track_ && option->count() > 0) {
        throw UsageError(option->get_name() + " needs --track");
      }
    }
    if (track_) options_.pipeline.tracking = tracker_;
    if (segmentation_ == "scene") UseSceneSegmentation();
    options_.Check();
    // The folder first: a refusal comes before the bundle's network is loaded.
    OutputFolder out(out_, DetectionFolderOptions(recording_, options_, {{model_}, {size_table_}}));
    std::optional<SizeTable> size_table;
    if (!size_table_.empty()) size_table = LoadSizeTable(size_table_);
    options_.model_folder = model_;
    std::shared_ptr<BundleObstacleClassifier> classifier;
    if (!model_.empty()) {
      // The bundle's classifier, wired into the pipeline by RunDetection as a truck wires it;
      // --size-table replaces the bundle's table in the classifier and the size filter alike.
      BundleClassifierOptions bundle;
      bundle.model_search_path = DefaultModelSearchPath(model_dirs_);
      bundle.threads = console.common().threads;
      bundle.engine = engine_;
      bundle.size_table = size_table;
      classifier = BundleObstacleClassifier::Load(model_, bundle);
    } else if (size_table) {
      options_.pipeline.size_table = *size_table;
    }
    const Recording recording = Recording::Open(recording_, recording_options_);
    auto progress = console.MakeProgress();
    const DetectionSummary summary =
        RunDetection(recording, out, options_, classifier, progress.get(), &InterruptToken());
    console.out() << summary.BriefReport();
    return ExitStatusOf(summary);
  }

  std::string recording_;
  std::string out_;
  std::string segmentation_ = "paper";
  CLI::Option* cluster_radius_ = nullptr;
  std::string size_table_;
  std::string model_;
  std::vector<std::filesystem::path> model_dirs_;
  std::optional<InferenceEngine> engine_;
  RecordingOptions recording_options_;
  DetectionOptions options_;
  bool track_ = false;
  TrackerOptions tracker_;
  std::vector<const CLI::Option*> tracking_flags_;  // Options that mean nothing without --track.
};

}  // namespace

std::unique_ptr<Command> MakeDetectCommand() { return std::make_unique<DetectCommand>(); }

}  // namespace woc::cli
