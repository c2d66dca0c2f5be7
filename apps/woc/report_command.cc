// woc report A B: two runs' evaluations side by side (per class and overall, their differences,
// McNemar where both classified the same images) as comparison.json and report.html.
#include <sstream>

#include "command.h"
#include "shared_options.h"

#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/output_folder.h"
#include "woc/toolkit/training/html_report.h"
#include "woc/toolkit/training/run_comparison.h"

namespace woc::cli {
namespace {

constexpr const char* kComparisonJson = "comparison.json";

class ReportCommand : public Command {
 public:
  void Configure(CLI::App& app) override {
    app.add_option("a", a_, "Run A: a woc reproduce folder (reproduction.json) or woc eval folder")
        ->required()
        ->check(CLI::ExistingDirectory);
    app.add_option("b", b_, "Run B, set beside A (differences are B - A)")
        ->required()
        ->check(CLI::ExistingDirectory);
    AddOutFolderOption(app, out_, "Folder for report.html and comparison.json");
    AddForceOption(app, force_);
  }

  int Run(Console& console) override {
    // Both runs are read and compared before the folder is opened, so a refusal writes nothing.
    // A first, then B: a refusal names the first bad run.
    const RunFolder a = FindRunEvaluations(a_);
    const RunFolder b = FindRunEvaluations(b_);
    const nlohmann::json comparison = CompareRuns(a, b);
    OutputFolderOptions where;
    where.command = "report";
    where.force = force_;
    where.inputs = {{a_}, {b_}};
    where.expected_files = {kComparisonJson, HtmlReportFiles::kPage};
    OutputFolder out(out_, where);
    WriteFileAtomically(out.Claim(kComparisonJson), comparison.dump(2) + "\n");
    WriteFileAtomically(out.Claim(HtmlReportFiles::kPage),
                        RunComparisonHtml(comparison, out.path()));
    out.Finish();
    for (const nlohmann::json& split : comparison["splits"]) {
      const nlohmann::json& overall = split["overall"];
      console.out() << "split '" << split["split"].get<std::string>() << "': overall A "
                    << Percent(overall["a"]) << " %, B " << Percent(overall["b"]) << " %";
      if (!overall["mcnemar"].is_null()) {
        console.out() << ", McNemar b / c " << overall["mcnemar"]["only_a"] << " / "
                      << overall["mcnemar"]["only_b"] << ", p "
                      << overall["mcnemar"]["p_value"].get<double>();
      }
      console.out() << "\n";
    }
    console.out() << "report written to " << out_ << " (" << kComparisonJson << ", "
                  << HtmlReportFiles::kPage << ")\n";
    return kExitSuccess;
  }

 private:
  static std::string Percent(const nlohmann::json& share) {
    std::ostringstream text;
    text.setf(std::ios::fixed);
    text.precision(1);
    text << share.get<double>() * 100;
    return text.str();
  }

  std::string a_;
  std::string b_;
  std::string out_;
  bool force_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeReportCommand() { return std::make_unique<ReportCommand>(); }

}  // namespace woc::cli
