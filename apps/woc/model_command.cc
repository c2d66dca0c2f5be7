// woc model check / woc model fetch: verify and try out a described feature network, or download
// its files.
#include "command.h"
#include "option_checks.h"
#include "shared_options.h"
#include "woc/runtime/features/feature_extractor_factory.h"
#include "woc/toolkit/features/model_check.h"
#include "woc/toolkit/features/model_fetch.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc::cli {
namespace {

void AddModelDirOption(CLI::App& app, std::vector<std::string>& model_dirs) {
  app.add_option("--model-dir", model_dirs,
                 "Folder with model descriptions and model files, searched before ./models "
                 "(repeat for several)")
      ->type_name("DIR")
      ->allow_extra_args(false);
}

void AddSummaryOptions(CLI::App& app, bool& json, std::string& summary_path) {
  app.add_flag("--json", json, "Print the full summary as JSON instead of the brief report");
  app.add_option("--summary", summary_path, "Also write the full summary as JSON here")
      ->type_name("FILE.json")
      ->check(OutputFile());
}

template <typename Summary>
void Report(Console& console, const Summary& summary, bool json, const std::string& summary_path) {
  console.out() << (json ? summary.ToJson() + "\n" : summary.BriefReport());
  if (!summary_path.empty()) WriteFileAtomically(summary_path, summary.ToJson() + "\n");
}

std::vector<std::filesystem::path> SearchPath(const std::vector<std::string>& model_dirs) {
  return DefaultModelSearchPath({model_dirs.begin(), model_dirs.end()});
}

class ModelCheckCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("name", name_, "Model description name, e.g. tiny-darknet or caffenet")
        ->required();
    AddModelDirOption(app, model_dirs_);
    AddEngineOption(app, engine_);
    AddSummaryOptions(app, json_, summary_path_);
  }

  int Run(Console& console) override {
    const ModelCheckSummary summary =
        CheckModel(name_, SearchPath(model_dirs_), console.common().threads, engine_);
    Report(console, summary, json_, summary_path_);
    return kExitSuccess;
  }

 private:
  std::string name_;
  std::vector<std::string> model_dirs_;
  std::optional<InferenceEngine> engine_;
  bool json_ = false;
  std::string summary_path_;
};

class ModelFetchCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("name", name_, "Model description name, e.g. caffenet")->required();
    app.add_option("--out", out_, "Folder to download the files into")
        ->check(OutputFolderPath())
        ->capture_default_str();
    AddModelDirOption(app, model_dirs_);
    app.add_option("--alternative", options_.alternative,
                   "Fetch the files of this alternative of the description (e.g. onnx) instead of "
                   "the primary ones");
    AddDownloadOptions(app, options_);
    AddSummaryOptions(app, json_, summary_path_);
  }

  int Run(Console& console) override {
    options_.out_dir = out_;
    auto progress = console.MakeProgress();
    const ModelFetchSummary summary =
        FetchModel(name_, SearchPath(model_dirs_), options_, progress.get(), &InterruptToken());
    Report(console, summary, json_, summary_path_);
    return ExitStatusOf(summary);
  }

 private:
  std::string name_;
  ModelFetchOptions options_;
  std::string out_ = ModelFetchOptions{}.out_dir.string();
  std::vector<std::string> model_dirs_;
  bool json_ = false;
  std::string summary_path_;
};

}  // namespace

std::unique_ptr<Command> MakeModelCheckCommand() { return std::make_unique<ModelCheckCommand>(); }
std::unique_ptr<Command> MakeModelFetchCommand() { return std::make_unique<ModelFetchCommand>(); }

}  // namespace woc::cli
