// woc synth: recordings of a procedural warehouse with exact labels and training crops.
#include "command.h"

#include "woc/toolkit/synthetic_warehouse.h"

namespace woc::cli {
namespace {

class SynthCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("--out", out_, "Output folder (recording/, crops/, summary.json)")->required();
    app.add_option("--frames", options_.frames, "Frames to render")->capture_default_str();
    app.add_option("--seed", options_.seed, "Random seed: same seed, same files")
        ->capture_default_str();
    app.add_option("--empty-frames",
                   options_.empty_frames,
                   "Leading frames of empty aisle, for woc calibrate")
        ->capture_default_str();
    app.add_option("--max-objects", options_.max_objects, "Objects per frame: 1 .. this")
        ->capture_default_str();
    app.add_option("--camera-height", options_.camera_height_m, "Camera above the floor (m)")
        ->capture_default_str();
    app.add_option("--pitch", options_.pitch_down_deg, "Camera pitched down by (degrees)")
        ->capture_default_str();
    app.add_option("--noise",
                   options_.sigma_per_m2,
                   "Depth noise sigma per squared metre of depth (m / m^2)")
        ->capture_default_str();
    app.add_flag("!--no-crops", options_.crops, "Do not write per-class crops");
  }

  std::map<std::string, std::string> FlagsOfFields() const override {
    return {{"pitch_down_deg", "--pitch"}, {"sigma_per_m2", "--noise"}};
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
