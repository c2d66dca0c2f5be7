// woc calibrate: the teach-in of the floor and the vehicle frame from a few ordinary frames.
#include "command.h"
#include "option_checks.h"

#include "woc/toolkit/detection/teach_in.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc::cli {
namespace {

class CalibrateCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("recording", recording_, "Recording folder (TUM layout with calibration.json)")
        ->required()
        ->check(CLI::ExistingDirectory);
    app.add_option(
           "--frames", options_.frames, "Frames to use (the floor in view; no empty floor needed)")
        ->check(AtLeast(1, "a frame count"))
        ->capture_default_str();
    app.add_option("--first-frame", options_.first_frame, "Index of the first of those frames")
        ->check(AtLeast(0, "a frame index"))
        ->capture_default_str();
    app.add_option("--pixel-stride", options_.pixel_stride, "Use every n-th depth pixel")
        ->check(AtLeast(1, "a stride"))
        ->capture_default_str();
    app.add_option("--max-depth", options_.max_depth_m, "Leave out readings beyond this (m)")
        ->check(Above(0, "a depth in metres"))
        ->capture_default_str();
    app.add_option("--min-inliers",
                   options_.min_inliers,
                   "Refuse the plane (calibration.json unchanged) with fewer inliers")
        ->check(AtLeast(3, "an inlier count % (a plane needs 3 points)"))
        ->capture_default_str();
    app.add_option("--inlier-threshold",
                   options_.ransac.inlier_threshold_m,
                   "RANSAC: largest point-to-plane distance of an inlier (m)")
        ->check(Above(0, "a distance in metres"))
        ->capture_default_str();
    app.add_option("--iterations",
                   options_.ransac.iterations,
                   "RANSAC: plane hypotheses (1 to " +
                       std::to_string(PlaneFitOptions::kMaxIterations) + ")")
        ->check(Between(1, PlaneFitOptions::kMaxIterations, "an iteration count"))
        ->capture_default_str();
    app.add_option("--min-inlier-share",
                   options_.ransac.min_inlier_share,
                   "Smallest share of the points a plane must explain to be the floor")
        ->check(Between(0, 1, "a share"))
        ->capture_default_str();
    app.add_option("--max-planes", options_.max_planes, "Planes to find and judge, at most")
        ->check(Between(1, 100, "a plane count"))
        ->capture_default_str();
    app.add_option(
           "--min-height", options_.min_height_m, "Lowest camera height above the floor (m)")
        ->check(Above(0, "a height in metres"))
        ->capture_default_str();
    app.add_option(
           "--max-height", options_.max_height_m, "Highest camera height above the floor (m)")
        ->check(Above(0, "a height in metres"))
        ->capture_default_str();
    app.add_option("--min-pitch",
                   options_.min_pitch_deg,
                   "Lowest pitch of the optical axis, degrees (negative: looking down)")
        ->check(Between(-90, 90, "an angle in degrees"))
        ->capture_default_str();
    app.add_option("--max-pitch", options_.max_pitch_deg, "Highest pitch of the optical axis (deg)")
        ->check(Between(-90, 90, "an angle in degrees"))
        ->capture_default_str();
    app.add_option("--max-roll", options_.max_roll_deg, "Largest sideways lean of the floor (deg)")
        ->check(Between(0, 180, "an angle in degrees"))
        ->capture_default_str();
    app.add_option("--max-step",
                   options_.max_step_m,
                   "A plane this far above a parallel lower one is a desk top, not the floor (m)")
        ->check(Above(0, "a height in metres"))
        ->capture_default_str();
    app.add_option("--seed", options_.ransac.seed, "RANSAC: random seed")->capture_default_str();
  }

  int Run(Console& console) override {
    auto progress = console.MakeProgress();
    const TeachInSummary summary = TeachIn(recording_, options_, progress.get(), &InterruptToken());
    console.out() << summary.BriefReport();
    WriteFileAtomically(std::filesystem::path(recording_) / "teach_in.json",
                        summary.ToJson().dump(2) + "\n");
    return kExitSuccess;
  }

 private:
  std::string recording_;
  TeachInOptions options_;
};

}  // namespace

std::unique_ptr<Command> MakeCalibrateCommand() { return std::make_unique<CalibrateCommand>(); }

}  // namespace woc::cli
