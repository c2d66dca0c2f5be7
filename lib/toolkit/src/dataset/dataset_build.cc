// BuildDataset: the steps in order; the work of each is in the file dataset_build_internal.h
// names for it.
#include "woc/toolkit/dataset/dataset_build.h"

#include <algorithm>
#include <set>

#include "dataset/dataset_build_internal.h"

#include "woc/internal/parallel.h"
#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/toolkit/dataset/perceptual_hash.h"
#include "woc/toolkit/support/atomic_file.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;
using namespace internal::dataset;

Json OriginJson(const Record& record) {
  const ManifestRecord& m = record.manifest_record;
  Json origin = Json::object();
  if (!m.url.empty()) {
    origin["url"] = m.url;
  } else if (!m.path.empty()) {
    origin["path"] = Utf8ForJson(record.local_path.string());
  } else {
    origin["archive"] = Utf8ForJson(record.local_path.string());
    origin["member"] = m.member;
  }
  return origin;
}

class Builder {
 public:
  Builder(const std::vector<fs::path>& manifests,
          const DatasetBuildOptions& options,
          ProgressReporter* progress,
          const CancellationToken* cancel)
      : manifests_(manifests), options_(options), progress_(progress), cancel_(cancel) {}

  DatasetBuildSummary Run() {
    const internal::Stopwatch total;
    summary_.out_dir = options_.out_dir;
    if (options_.cache_dir.empty()) {
      fs::path out = fs::absolute(options_.out_dir).lexically_normal();
      if (out.has_parent_path() && out.filename().empty()) out = out.parent_path();  // "a/b/".
      summary_.cache_dir = out.parent_path() / ".cache";
    } else {
      summary_.cache_dir = options_.cache_dir;
    }
    summary_.rejects_file = options_.rejects_file;
    summary_.manifests = manifests_;
    records_ = ReadRecords(manifests_, options_.allow_outside_paths);
    summary_.records = records_.size();
    ApplyRejects(options_.rejects_file, records_, summary_);
    earlier_ = InspectDatasetFolder(options_.out_dir, options_.force);
    internal::Stopwatch step;
    sources_.Fetch(summary_, progress_, cancel_);
    summary_.fetch_seconds = step.Seconds();
    step.Restart();
    sources_.OpenArchives();
    ProcessRecords();
    summary_.image_seconds = step.Seconds();
    CollectFailures();
    std::vector<ImageOut> images = CollectImages();
    RemoveExactDuplicates(records_, images, summary_);
    const std::vector<std::string> splits = GroupAndSplit(records_, images, options_, summary_);
    WriteDataset(images, splits);
    summary_.total_seconds = total.Seconds();
    WriteFileAtomically(
        options_.out_dir / kDatasetSummaryName,
        summary_.ToJson().dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
    return summary_;
  }

 private:
  void ProcessRecords() {
    results_.assign(records_.size(), RecordResult{});
    ImageMaker maker(records_, options_, sources_, earlier_);
    std::vector<size_t> todo;
    for (size_t i = 0; i < records_.size(); ++i) {
      if (!records_[i].rejected) todo.push_back(i);
    }
    if (progress_ != nullptr) progress_->Start("images", todo.size());
    try {
      internal::ParallelFor(
          todo.size(),
          options_.workers,
          [&](size_t k) {
            results_[todo[k]] = maker.Make(todo[k]);
            if (progress_ != nullptr) progress_->Advance();
          },
          [this] { return cancel_ != nullptr && cancel_->IsCancelled(); });
    } catch (...) {
      // The progress line ends before the error is reported, as it does on success.
      if (progress_ != nullptr) progress_->Finish();
      throw;
    }
    if (progress_ != nullptr) progress_->Finish();
    written_ = maker.Written();
    if (cancel_ != nullptr) {
      cancel_->ThrowIfCancelled("downloads are kept in the cache " + summary_.cache_dir.string() +
                                "; the index was not changed");
    }
  }

  void CollectFailures() {
    for (size_t i = 0; i < records_.size(); ++i) {
      const RecordResult& result = results_[i];
      if (!result.attempted) continue;
      const Record& record = records_[i];
      const ManifestRecord& m = record.manifest_record;
      SourceStats& stats = summary_.per_source[std::string(ToString(m.source))];
      const auto add = [&](const std::string& id, const Failure& failure) {
        BuildFailure entry;
        entry.id = id;
        entry.class_name = m.class_name;
        entry.source = std::string(ToString(m.source));
        entry.manifest = record.manifest.string();
        entry.line = m.line;
        entry.origin = record.origin;
        entry.failure = failure;
        entry.http_status = result.http_status;
        summary_.failures.push_back(std::move(entry));
        ++summary_.failures_by_reason[std::string(ToString(failure.reason))];
      };
      if (result.failure) {
        ++stats.failed;
        ++summary_.failed_records;
        add(m.id, *result.failure);
      } else {
        ++stats.usable;
      }
      for (const auto& [id, failure] : result.crop_failures) add(id, failure);
    }
  }

  std::vector<ImageOut> CollectImages() {
    std::vector<ImageOut> images;
    for (RecordResult& result : results_) {
      for (ImageOut& image : result.images) images.push_back(std::move(image));
    }
    std::sort(images.begin(), images.end(), [](const ImageOut& a, const ImageOut& b) {
      return a.id < b.id;
    });
    return images;
  }

  void WriteDataset(const std::vector<ImageOut>& images, const std::vector<std::string>& splits) {
    std::string index;
    std::set<std::string> kept_paths;
    for (size_t i = 0; i < images.size(); ++i) {
      if (splits[i].empty()) continue;
      const ImageOut& image = images[i];
      const Record& record = records_[image.record];
      const ManifestRecord& m = record.manifest_record;
      Json line;
      line["id"] = image.id;
      line["class"] = m.class_name;
      line["split"] = splits[i];
      line["path"] = image.relative_path;
      line["sha256"] = image.sha256;
      line["source"] = ToString(m.source);
      if (image.box >= 0) {
        const cv::Rect& c = image.crop;
        const PixelBox& b = m.boxes[image.box];
        line["crop"] = {c.x, c.y, c.x + c.width, c.y + c.height};
        line["box"] = {b.x_min, b.y_min, b.x_max, b.y_max};
      } else {
        line["crop"] = nullptr;
        line["box"] = nullptr;
      }
      line["record"] = m.id;
      line["origin"] = OriginJson(record);
      line["source_sha256"] = results_[image.record].source_sha256;
      line["width"] = image.width;
      line["height"] = image.height;
      line["phash"] = FormatHash(image.phash);
      line["license"] = m.license;
      line["attribution"] = m.attribution;
      index += line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
      kept_paths.insert(image.relative_path);
      ++summary_.split_counts[m.class_name][splits[i]];
      ++summary_.images;
    }
    // The index first: a kill in between leaves stray files, never an index naming a deleted one.
    WriteFileAtomically(options_.out_dir / kIndexName, index);
    RemoveStaleImages(options_.out_dir, earlier_, written_, kept_paths);
  }

  const std::vector<fs::path>& manifests_;
  const DatasetBuildOptions& options_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  DatasetBuildSummary summary_;
  EarlierDataset earlier_;
  std::vector<Record> records_;
  SourceReader sources_{records_, options_};
  std::set<std::string> written_;  // Image files this build wrote (relative to DATASET).
  std::vector<RecordResult> results_;
};

}  // namespace

void DatasetBuildOptions::Check() const {
  if (out_dir.empty()) throw UsageError(ExpectedFound("a dataset folder to write", "none"));
  fetch.Check();
  limits.Check();
  split.Check();
  if (!(crop_margin >= 0 && crop_margin <= 1)) {
    throw UsageError(
        ExpectedFound("a crop margin in [0, 1] (a fraction of the box)", NumberText(crop_margin)));
  }
  if (resize_max_side_px < 0) {
    throw UsageError(ExpectedFound("a resize limit of 0 (off) or more pixels",
                                   std::to_string(resize_max_side_px)));
  }
  if (near_duplicate_distance < -1 || near_duplicate_distance > 64) {
    throw UsageError(ExpectedFound("a near-duplicate distance in -1 (off) .. 64",
                                   std::to_string(near_duplicate_distance)));
  }
  if (workers < 0)
    throw UsageError(ExpectedFound("workers of 0 (all cores) or more", std::to_string(workers)));
}

DatasetBuildSummary BuildDataset(const std::vector<fs::path>& manifests,
                                 const DatasetBuildOptions& options,
                                 ProgressReporter* progress,
                                 const CancellationToken* cancel) {
  options.Check();
  if (manifests.empty()) throw UsageError(ExpectedFound("at least one manifest", "none"));
  Builder builder(manifests, options, progress, cancel);
  return builder.Run();
}

}  // namespace woc
