// woc calibrate: the teach-in of the ground plane on frames of empty floor.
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
    app.add_option("--frames", options_.frames, "Frames of empty floor to use")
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
                   "RANSAC: fail when the plane explains a smaller share of the points")
        ->check(Between(0, 1, "a share"))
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
