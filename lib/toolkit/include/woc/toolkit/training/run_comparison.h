// Two runs side by side (`woc report A B`): the evaluations each run folder holds, per split the
// two accuracies per class and overall with their difference, and McNemar's exact test where
// both runs classified the same images.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace woc {

// One image of an evaluation, from the predictions.csv beside its evaluation.json.
struct ImageOutcome {
  std::string id;
  std::string truth;  // Class name.
  bool correct = false;
};

// One evaluation of a run: an evaluation.json and, when present, the predictions.csv beside it.
struct RunEvaluation {
  std::string split;                // "test", "validation", ... (provenance.split).
  std::filesystem::path json_file;  // Where the evaluation came from, for messages and pages.
  nlohmann::json report;            // The evaluation.json (ReadEvaluationReportJson).
  // Each image and whether it was classified right; unset when no predictions.csv lies beside
  // the JSON (McNemar's test needs them).
  std::optional<std::vector<ImageOutcome>> outcomes;
};

// The evaluations found in a run folder.
struct RunFolder {
  std::filesystem::path folder;
  std::string kind;  // "reproduce" (reproduction.json) or "eval" (evaluation.json).
  std::vector<RunEvaluation> evaluations;
};

// Finds the evaluations of `folder`: a `woc reproduce` reports folder (reproduction.json; its
// main run's test and validation evaluations) or a `woc eval` folder (evaluation.json). Throws
// InputError naming the folder when it holds neither or no evaluation file; InputError naming
// the file when an evaluation.json or predictions.csv is malformed.
RunFolder FindRunEvaluations(const std::filesystem::path& folder);

// comparison.json: for each split both runs evaluated, per class and overall (and balanced) the
// accuracy of A and B and B - A; McNemar (rows, only_a, only_b, p_value) where both have
// predictions of the same image ids of the same data (same data SHA-256), else null with a note.
// Splits only one run evaluated are listed. Throws InputError naming both files when a shared
// split's class lists differ, or both folders when no split is shared.
nlohmann::json CompareRuns(const RunFolder& a, const RunFolder& b);

// report.html for a CompareRuns result: a table per split, every figure a cell that names its
// JSON pointer in comparison.json (data-key), the provenance of each evaluation, and what the
// McNemar test needs where it could not be computed, and each evaluation's confusion heat-map
// linked relative to `page_folder` (where the page is written). Self-contained: no links but
// local files.
std::string RunComparisonHtml(const nlohmann::json& comparison,
                              const std::filesystem::path& page_folder);

}  // namespace woc
