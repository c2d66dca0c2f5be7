// woc export: a verified copy of a trained model as the bundle a truck loads; `--check BUNDLE`
// verifies one (every SHA-256 and dimension) without writing anything.
#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/runtime/base/error.h"
#include "woc/toolkit/training/bundle_export.h"

namespace woc::cli {
namespace {

class ExportCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("model", model_, "Trained model folder (woc train --out)");
    AddOutFolderOption(app, out_, "Bundle folder to write", /*required=*/false);
    AddForceOption(app, options_.force);
    app.add_option("--size-table",
                   options_.size_table,
                   "Size table JSON to put in the bundle (default: the model's, Table 1)")
        ->type_name("FILE.json")
        ->check(RegularInputFile());
    app.add_option("--check", check_, "Only verify this bundle and describe it")
        ->type_name("BUNDLE");
    app.add_flag("--json", json_, "Print the description as JSON");
  }

  int Run(Console& console) override {
    BundleDescription description;
    if (!check_.empty()) {
      if (!model_.empty() || !out_.empty() || !options_.size_table.empty() || options_.force) {
        throw UsageError(
            "--check verifies a bundle; it takes no MODEL, --out, --size-table or --force");
      }
      description = CheckModelBundle(check_);
    } else {
      if (model_.empty()) throw UsageError(ExpectedFound("a MODEL folder (or --check BUNDLE)", "none"));
      if (out_.empty()) throw UsageError(ExpectedFound("--out BUNDLE", "none"));
      options_.Check();
      description = ExportModelBundle(model_, out_, options_);
    }
    if (json_) {
      console.out() << description.ToJson().dump(2) << '\n';
    } else {
      console.out() << description.BriefReport();
    }
    return kExitSuccess;
  }

 private:
  std::string model_;
  std::string out_;
  std::string check_;
  bool json_ = false;
  ExportOptions options_;
};

}  // namespace

std::unique_ptr<Command> MakeExportCommand() { return std::make_unique<ExportCommand>(); }

}  // namespace woc::cli
