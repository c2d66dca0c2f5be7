// The table of woc's commands. Each command lives in its own <name>_command.cc.
#include "command.h"

namespace woc::cli {

std::unique_ptr<Command> MakeInfoCommand();
std::unique_ptr<Command> MakeCalibrateCommand();
std::unique_ptr<Command> MakeDetectCommand();
std::unique_ptr<Command> MakeSynthCommand();
std::unique_ptr<Command> MakeDatasetCheckCommand();
std::unique_ptr<Command> MakeDatasetImportCommand();
std::unique_ptr<Command> MakeDatasetFetchCommand();
std::unique_ptr<Command> MakeDatasetReviewCommand();
std::unique_ptr<Command> MakeModelCheckCommand();
std::unique_ptr<Command> MakeModelFetchCommand();
std::unique_ptr<Command> MakeFeaturesCommand();
std::unique_ptr<Command> MakeFeaturesInfoCommand();
std::unique_ptr<Command> MakeFeaturesMergeCommand();
std::unique_ptr<Command> MakeTrainCommand();
std::unique_ptr<Command> MakeEvalCommand();
std::unique_ptr<Command> MakeExportCommand();
std::unique_ptr<Command> MakeReproduceCommand();
std::unique_ptr<Command> MakeDemoCommand();
std::unique_ptr<Command> MakeReportCommand();

const std::vector<CommandSpec>& CommandTable() {
  static const std::vector<CommandSpec> table = {
      {"demo",
       "Run everything offline on a synthetic warehouse and write the tables (minutes)",
       MakeDemoCommand,
       {}},
      {"reproduce",
       "The paper's Tables 2-4 from a dataset and a recording, beside its figures",
       MakeReproduceCommand,
       {}},
      {"info",
       "Print versions of woc and its libraries, OpenCV's build and the CPU",
       MakeInfoCommand,
       {}},
      {"calibrate",
       "Find the floor from intrinsics and a few frames (writes calibration.json)",
       MakeCalibrateCommand,
       {}},
      {"detect",
       "Find obstacles in a recording: JSON, annotated images, crops, recall vs labels",
       MakeDetectCommand,
       {}},
      {"synth",
       "Render a synthetic warehouse recording with exact labels and training crops",
       MakeSynthCommand,
       {}},
      {"dataset",
       "Build datasets from manifests of public images",
       nullptr,
       {{"check",
         "Validate manifests and count records per class and source",
         MakeDatasetCheckCommand,
         {}},
        {"import",
         "Turn ImageNet, INRIA, Bing or folder listings into a manifest",
         MakeDatasetImportCommand,
         {}},
        {"fetch",
         "Download, check, crop, de-duplicate and split manifests into a dataset",
         MakeDatasetFetchCommand,
         {}},
        {"review",
         "Write HTML contact sheets of a dataset for review (and rejects lines)",
         MakeDatasetReviewCommand,
         {}}}},
      {"model",
       "Check or download the feature networks that models/*.json describe",
       nullptr,
       {{"check",
         "Verify a model's files (SHA-256), load it, run one forward pass",
         MakeModelCheckCommand,
         {}},
        {"fetch",
         "Download a model's files (resumable, SHA-256 checked)",
         MakeModelFetchCommand,
         {}}}},
      {"features",
       "Compute a dataset's features into an HDF5 cache (incremental, resumable)",
       MakeFeaturesCommand,
       {{"info",
         "Describe a feature cache: model, layer, counts per class and split",
         MakeFeaturesInfoCommand,
         {}},
        {"merge", "Join feature caches (e.g. shards) into one", MakeFeaturesMergeCommand, {}}}},
      {"train",
       "Train linear SVMs on a feature cache (C by cross-validation) into a model folder",
       MakeTrainCommand,
       {}},
      {"eval",
       "Evaluate a model on a feature cache: confusion matrix, Acc, F1, intervals, report",
       MakeEvalCommand,
       {}},
      {"export",
       "Write a verified vehicle bundle of a trained model, or --check one",
       MakeExportCommand,
       {}},
      {"report",
       "Set two runs' evaluations side by side: differences, McNemar, report.html",
       MakeReportCommand,
       {}},
  };
  return table;
}

}  // namespace woc::cli
