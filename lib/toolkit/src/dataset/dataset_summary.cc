// The summary of a build: drops, the brief report and the JSON of summary.json.
#include <iomanip>
#include <sstream>

#include "dataset/dataset_build_internal.h"

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"

namespace woc {
namespace {

namespace fs = std::filesystem;

nlohmann::json PairJson(const DuplicatePair& pair) {
  nlohmann::json json;
  json["kept"] = pair.kept;
  json["other"] = pair.other;
  json["distance"] = pair.distance;
  json["cross_class"] = pair.cross_class;
  json["kept_split"] = pair.kept_split;
  json["other_split"] = pair.other_split;
  return json;
}

std::string Percent(double fraction) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << 100 * fraction << '%';
  return out.str();
}

}  // namespace

namespace internal::dataset {

void AddDrop(DatasetBuildSummary& summary,
             const std::string& id,
             const std::string& class_name,
             DropReason reason,
             std::string detail) {
  summary.dropped.push_back(DroppedImage{id, class_name, reason, std::move(detail)});
  ++summary.dropped_by_reason[std::string(ToString(reason))];
}

}  // namespace internal::dataset

std::string_view ToString(DropReason reason) {
  switch (reason) {
    case DropReason::kRejected:
      return "rejected";
    case DropReason::kDuplicate:
      return "duplicate";
    case DropReason::kLeak:
      return "leak";
    case DropReason::kSurplus:
      return "surplus";
  }
  return "unknown";
}

DropReason DropReasonFromString(std::string_view text) {
  for (const DropReason reason :
       {DropReason::kRejected, DropReason::kDuplicate, DropReason::kLeak, DropReason::kSurplus}) {
    if (ToString(reason) == text) return reason;
  }
  throw InputError(ExpectedFound("a drop reason (rejected, duplicate, leak, surplus)",
                                 "'" + std::string(text) + "'"));
}

double SourceStats::SuccessRate() const {
  const size_t attempted = records - rejected;
  return attempted == 0 ? 1.0 : static_cast<double>(usable) / static_cast<double>(attempted);
}

std::string DatasetBuildSummary::BriefReport() const {
  std::ostringstream out;
  out << "dataset " << out_dir.string() << ": " << images << " images";
  if (!split_counts.empty()) {
    out << " (";
    bool first_class = true;
    for (const auto& [class_name, counts] : split_counts) {
      out << (first_class ? "" : "; ") << class_name << ":";
      first_class = false;
      for (const auto& [split, count] : counts) out << ' ' << count << ' ' << split;
    }
    out << ")";
  }
  out << "\nrecords: " << records << ", rejected " << rejected << ", failed " << failed_records;
  if (!failures_by_reason.empty()) {
    out << " (";
    bool first = true;
    for (const auto& [reason, count] : failures_by_reason) {
      out << (first ? "" : ", ") << reason << ' ' << count;
      first = false;
    }
    out << ")";
  }
  out << "\nsuccess per source:";
  for (const auto& [source, stats] : per_source) {
    out << ' ' << source << ' ' << Percent(stats.SuccessRate()) << " (" << stats.usable << '/'
        << stats.records - stats.rejected << ')';
  }
  out << "\ndownloads: " << urls << " URLs, " << urls_from_cache << " from the cache, "
      << urls_downloaded << " downloaded (" << bytes_downloaded << " bytes), " << retries
      << " retries\n";
  if (!dropped_by_reason.empty()) {
    out << "dropped:";
    for (const auto& [reason, count] : dropped_by_reason) out << ' ' << reason << ' ' << count;
    out << '\n';
  }
  if (!leaks.empty())
    out << "leaks resolved (near duplicates across splits): " << leaks.size() << '\n';
  if (!unknown_rejects.empty()) {
    out << "rejects naming no record: " << unknown_rejects.size() << '\n';
  }
  constexpr size_t kShown = 50;
  for (size_t i = 0; i < failures.size() && i < kShown; ++i) {
    const BuildFailure& failure = failures[i];
    out << "  failed " << failure.id << ": " << ToString(failure.failure.reason) << " ("
        << failure.failure.detail << ")\n";
  }
  if (failures.size() > kShown) {
    out << "  ... and " << failures.size() - kShown << " more in " << kDatasetSummaryName << '\n';
  }
  return out.str();
}

nlohmann::json DatasetBuildSummary::ToJson() const {
  nlohmann::json json;
  const BuildInfo& build = GetBuildInfo();
  json["woc_version"] = build.version;
  json["woc_commit"] = build.git_commit;
  json["dataset"] = Utf8ForJson(out_dir.string());
  json["cache"] = Utf8ForJson(cache_dir.string());
  json["rejects_file"] = Utf8ForJson(rejects_file.string());
  json["manifests"] = nlohmann::json::array();
  for (const fs::path& manifest : manifests)
    json["manifests"].push_back(Utf8ForJson(manifest.string()));
  json["records"] = records;
  json["rejected"] = rejected;
  json["failed_records"] = failed_records;
  json["images"] = images;
  json["per_source"] = nlohmann::json::object();
  for (const auto& [source, stats] : per_source) {
    json["per_source"][source] = {{"records", stats.records},
                                  {"rejected", stats.rejected},
                                  {"failed", stats.failed},
                                  {"usable", stats.usable},
                                  {"success_rate", stats.SuccessRate()}};
  }
  json["failures_by_reason"] = failures_by_reason;
  json["dropped_by_reason"] = dropped_by_reason;
  json["splits"] = split_counts;
  json["failures"] = nlohmann::json::array();
  for (const BuildFailure& failure : failures) {
    json["failures"].push_back({{"id", failure.id},
                                {"class", failure.class_name},
                                {"source", failure.source},
                                {"manifest", failure.manifest},
                                {"line", failure.line},
                                {"origin", failure.origin},
                                {"reason", ToString(failure.failure.reason)},
                                {"detail", Utf8ForJson(failure.failure.detail)},
                                {"http_status", failure.http_status}});
  }
  json["dropped"] = nlohmann::json::array();
  for (const DroppedImage& dropped_image : dropped) {
    json["dropped"].push_back({{"id", dropped_image.id},
                               {"class", dropped_image.class_name},
                               {"reason", ToString(dropped_image.reason)},
                               {"detail", Utf8ForJson(dropped_image.detail)}});
  }
  for (const auto& [key, pairs] : {std::pair{"duplicates", &duplicates},
                                   std::pair{"near_duplicates", &near_duplicates},
                                   std::pair{"leaks", &leaks}}) {
    json[key] = nlohmann::json::array();
    for (const DuplicatePair& pair : *pairs) json[key].push_back(PairJson(pair));
  }
  json["unknown_rejects"] = unknown_rejects;
  json["downloads"] = {{"urls", urls},
                       {"from_cache", urls_from_cache},
                       {"downloaded", urls_downloaded},
                       {"transfers", transfers},
                       {"retries", retries},
                       {"bytes", bytes_downloaded}};
  json["seconds"] = {{"fetch", fetch_seconds}, {"images", image_seconds}, {"total", total_seconds}};
  return json;
}

}  // namespace woc
