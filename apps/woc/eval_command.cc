// woc eval: a trained model (or bundle) on a feature cache's split: confusion matrix, the
// paper's Acc column, precision / recall / F1, bootstrap intervals, as Markdown, CSV, JSON, PNG.
#include "command.h"
#include "option_checks.h"
#include "shared_options.h"

#include "woc/toolkit/support/output_folder.h"
#include "woc/toolkit/training/evaluation.h"
#include "woc/toolkit/training/html_report.h"
#include "woc/toolkit/training/report.h"

namespace woc::cli {
namespace {

class EvalCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("model", model_, "Trained model or bundle folder")
        ->required()
        ->check(CLI::ExistingDirectory);
    app.add_option("cache", cache_, "Feature cache (HDF5) of the same features")
        ->required()
        ->check(CLI::ExistingFile);
    AddOutFolderOption(app, out_, "Report folder to write");
    AddForceOption(app, force_);
    app.add_option("--split", options_.split, "Split to evaluate")
        ->check(NotEmpty("a split name (e.g. test)"))
        ->capture_default_str();
    app.add_option("--bootstrap", options_.bootstrap_resamples,
                   "Bootstrap resamples for the confidence intervals (0 = none)")
        ->check(Between(0, 1000000, "a resample count"))
        ->capture_default_str();
    app.add_option("--confidence", options_.confidence, "Level of the confidence intervals")
        ->check(Interval(0, 1, "()", "a confidence level"))
        ->capture_default_str();
    app.add_option("--seed", options_.seed, "Seed of the bootstrap")->capture_default_str();
    app.add_option("--images",
                   images_,
                   "Dataset the cache was computed from: report.html then shows the crops it "
                   "got wrong and a few it got right")
        ->check(CLI::ExistingDirectory);
    app.add_option("--compare-with",
                   baseline_,
                   "Another run's evaluation.json: report.html sets its accuracies beside these")
        ->check(CLI::ExistingFile);
  }

  int Run(Console& console) override {
    options_.Check();
    // Read before any work, so a bad file costs nothing.
    const nlohmann::json baseline =
        baseline_.empty() ? nlohmann::json() : ReadEvaluationReportJson(baseline_);
    OutputFolderOptions where;
    where.command = "eval";
    where.force = force_;
    where.inputs = {{model_}, {cache_}, {baseline_}, {images_}};
    where.expected_files = {EvaluationReportFiles::kMarkdown,
                            EvaluationReportFiles::kJson,
                            EvaluationReportFiles::kConfusionCsv,
                            EvaluationReportFiles::kMetricsCsv,
                            EvaluationReportFiles::kPredictionsCsv,
                            EvaluationReportFiles::kHeatmapPng,
                            HtmlReportFiles::kPage};
    OutputFolder out(out_, where);
    const ModelEvaluation evaluation = EvaluateModelOnCache(model_, cache_, options_);
    for (const std::string& name : where.expected_files) out.Claim(name);
    const auto files = WriteEvaluationReport(evaluation, out.path());
    const HtmlReportSummary page = WriteEvaluationHtml(evaluation, baseline, out);
    out.Finish();
    console.out() << evaluation.result.BriefReport() << "report written to " << out_ << " (";
    for (size_t i = 0; i < files.size(); ++i) {
      console.out() << (i ? ", " : "") << files[i].filename().string();
    }
    console.out() << ", " << HtmlReportFiles::kPage << ": " << page.thumbnails << " thumbnails, "
                  << page.bytes / 1024 << " KiB in " << page.seconds << " s)\n";
    return kExitSuccess;
  }

 private:
  HtmlReportSummary WriteEvaluationHtml(const ModelEvaluation& evaluation,
                                        const nlohmann::json& baseline,
                                        OutputFolder& out) {
    HtmlReport report;
    report.title = "woc eval: split '" + options_.split + "'";
    report.provenance = ProvenanceLines(evaluation.provenance);
    report.links = {EvaluationReportFiles::kMarkdown, EvaluationReportFiles::kPredictionsCsv};
    HtmlReportSection section;
    section.title = "Split '" + options_.split + "'";
    section.evaluation = &evaluation;
    section.json_relative = EvaluationReportFiles::kJson;
    section.heatmap_relative = EvaluationReportFiles::kHeatmapPng;
    section.images_root = images_;
    section.baseline = baseline;
    if (!baseline_.empty()) {
      section.baseline_json = std::filesystem::weakly_canonical(baseline_)
                                  .lexically_relative(out.path())
                                  .generic_string();
    }
    report.sections.push_back(std::move(section));
    return WriteHtmlReport(
        report, out.path(), [&](const std::string& relative) { return out.Claim(relative); });
  }

  std::string model_;
  std::string images_;
  std::string baseline_;
  std::string cache_;
  std::string out_;
  bool force_ = false;
  EvaluationOptions options_;
};

}  // namespace

std::unique_ptr<Command> MakeEvalCommand() { return std::make_unique<EvalCommand>(); }

}  // namespace woc::cli
