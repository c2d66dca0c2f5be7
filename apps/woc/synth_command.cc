// woc synth: recordings of a procedural warehouse with exact labels and training crops.
#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/toolkit/detection/synthetic_warehouse.h"

namespace woc::cli {
namespace {

class SynthCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    AddOutFolderOption(app, out_, "Output folder (recording/, crops/, summary.json)");
    AddForceOption(app, options_.force);
    app.add_option("--frames", options_.frames, "Frames to render")
        ->check(Between(1, kMaxSynthFrames, "a frame count"))
        ->capture_default_str();
    app.add_option("--seed", options_.seed, "Random seed: same seed, same files")
        ->capture_default_str();
    app.add_option("--empty-frames",
                   options_.empty_frames,
                   "Leading frames of empty aisle, for woc calibrate (up to --frames)")
        ->check(AtLeast(0, "a frame count"))
        ->capture_default_str();
    app.add_option("--max-objects", options_.max_objects, "Objects per frame: 1 .. this")
        ->check(Between(1, 20, "an object count"))
        ->capture_default_str();
    app.add_option("--camera-height", options_.camera_height_m, "Camera above the floor (m)")
        ->check(Interval(0.2, 5, "()", "a height % m"))
        ->capture_default_str();
    app.add_option("--pitch", options_.pitch_down_deg, "Camera pitched down by (degrees)")
        ->check(Interval(0, 60, "[)", "an angle % degrees"))
        ->capture_default_str();
    app.add_option("--noise",
                   options_.sigma_per_m2,
                   "Depth noise sigma per squared metre of depth (m / m^2)")
        ->check(Interval(0, 0.1, "[)", "a sigma % m per squared metre of depth"))
        ->capture_default_str();
    app.add_flag("!--no-crops", options_.crops, "Do not write per-class crops");
    app.add_flag("--motion",
                 options_.motion,
                 "One drive: the truck moves, people cross, forklifts drive; poses in "
                 "recording/groundtruth.txt and object ids in labels.json");
    app.add_option("--fps", options_.frame_rate_hz, "Frames per second (timestamps, the drive)")
        ->check(Interval(1, 1000, "[]", "a rate % Hz"))
        ->capture_default_str();
    app.add_option("--min-speed", options_.min_speed_mps, "With --motion: slowest truck (m/s)")
        ->check(Interval(0, 5, "[]", "a speed % m/s"))
        ->capture_default_str();
    app.add_option("--max-speed", options_.max_speed_mps, "With --motion: fastest truck (m/s)")
        ->check(Interval(0, 5, "[]", "a speed % m/s"))
        ->capture_default_str();
  }

  std::map<std::string, std::string> FlagsOfFields() const override {
    return {{"pitch_down_deg", "--pitch"},
            {"sigma_per_m2", "--noise"},
            {"frame_rate_hz", "--fps"},
            {"min_speed_mps", "--min-speed"},
            {"max_speed_mps", "--max-speed"}};
  }

  int Run(Console& console) override {
    auto progress = console.MakeProgress();
    const SynthSummary summary =
        WriteSyntheticWarehouse(out_, options_, progress.get(), &InterruptToken());
    console.out() << summary.BriefReport();
    return kExitSuccess;
  }

 private:
  std::string out_;
  SynthOptions options_;
};

}  // namespace

std::unique_ptr<Command> MakeSynthCommand() { return std::make_unique<SynthCommand>(); }

}  // namespace woc::cli
