#include "woc/toolkit/features/feature_extraction.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <exception>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <signal.h>
#include <sstream>
#include <thread>
#include <unordered_map>
#include <unordered_set>

#include "features/feature_journal.h"

#include "woc/internal/parallel.h"
#include "woc/internal/stopwatch.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/log.h"
#include "woc/runtime/base/sha256.h"
#include "woc/runtime/base/threading.h"
#include "woc/toolkit/support/atomic_file.h"
#include "woc/toolkit/support/image_check.h"

namespace woc {
namespace {

namespace fs = std::filesystem;
using internal::Stopwatch;

// Key of a computed row: the same id with other content is another row.
std::string RowKey(const std::string& id, const std::string& sha256) { return id + '\n' + sha256; }

FailedImage ImageFailure(const DatasetImage& image, std::string reason, std::string message) {
  return {image.id, image.relative_path, std::move(reason), std::move(message)};
}

struct BatchResult {
  std::vector<internal::JournalRow> rows;
  std::vector<FailedImage> failures;
  size_t images = 0;
};

bool AllFinite(const cv::Mat& row) {
  const float* values = row.ptr<float>();
  for (int j = 0; j < row.cols; ++j) {
    if (!std::isfinite(values[j])) return false;
  }
  return true;
}

cv::Mat CheckedExtract(FeatureExtractor& extractor,
                       const std::vector<cv::Mat>& crops,
                       int dimension) {
  cv::Mat features = extractor.Extract(crops);
  WOC_CHECK(features.type() == CV_32F && features.rows == static_cast<int>(crops.size()) &&
                features.cols == dimension,
            "extractor " + ToString(extractor.identity()) + " returned a " +
                std::to_string(features.rows) + " x " + std::to_string(features.cols) +
                " matrix for " + std::to_string(crops.size()) + " crops");
  return features;
}

// Reads, decodes and extracts one batch. Bad images become failures; the rest become rows.
BatchResult RunBatch(FeatureExtractor& extractor,
                     const std::vector<const DatasetImage*>& images,
                     int dimension,
                     int64_t max_pixels) {
  BatchResult result;
  result.images = images.size();
  std::vector<cv::Mat> crops;
  std::vector<internal::JournalRow> pending;
  std::vector<const DatasetImage*> decoded;
  for (const DatasetImage* image : images) {
    std::string bytes;
    try {
      bytes = ReadFile(image->path, kMaxImageFileBytes);
    } catch (const Error& error) {
      result.failures.push_back(ImageFailure(*image, "unreadable", error.reason()));
      continue;
    }
    internal::JournalRow row;
    row.id = image->id;
    row.sha256 = Sha256Hex(bytes);
    if (!image->sha256.empty() && image->sha256 != row.sha256) {
      result.failures.push_back(
          ImageFailure(*image,
                       "sha256_mismatch",
                       ExpectedFound("sha256 " + image->sha256 + " (the index)", row.sha256)));
      continue;
    }
    // The header is checked before decoding: a small file can announce gigabytes of pixels.
    DecodedImage decoded_image = DecodeImageWithin(bytes, max_pixels, cv::IMREAD_COLOR);
    if (!decoded_image.ok()) {
      const bool too_large = decoded_image.failure->reason == FailureReason::kTooLargePixels;
      result.failures.push_back(ImageFailure(
          *image, too_large ? "too_large_pixels" : "undecodable", decoded_image.failure->detail));
      continue;
    }
    if (image->augmentation == ToString(Augmentation::kFlip)) {
      cv::flip(decoded_image.image, decoded_image.image, 1);
    }
    crops.push_back(std::move(decoded_image.image));
    pending.push_back(std::move(row));
    decoded.push_back(image);
  }
  if (crops.empty()) return result;

  auto take_row = [&](size_t i, const cv::Mat& values) {
    if (!AllFinite(values)) {
      result.failures.push_back(
          ImageFailure(*decoded[i], "non_finite", "a feature is NaN or infinite"));
      return;
    }
    pending[i].values.assign(values.ptr<float>(), values.ptr<float>() + dimension);
    result.rows.push_back(std::move(pending[i]));
  };
  cv::Mat features;
  bool batch_ok = true;
  try {
    features = CheckedExtract(extractor, crops, dimension);
  } catch (const InternalError&) {
    throw;
  } catch (const std::exception&) {
    batch_ok = false;
  }
  if (batch_ok) {
    for (size_t i = 0; i < crops.size(); ++i) take_row(i, features.row(static_cast<int>(i)));
    return result;
  }
  // One bad crop fails the whole batch; run the crops one by one to find which.
  for (size_t i = 0; i < crops.size(); ++i) {
    try {
      const cv::Mat one = CheckedExtract(extractor, {crops[i]}, dimension);
      take_row(i, one.row(0));
    } catch (const InternalError&) {
      throw;
    } catch (const std::exception& error) {
      std::string message = error.what();
      for (char& c : message) {
        if (c == '\n') c = ' ';
      }
      result.failures.push_back(ImageFailure(*decoded[i], "extractor", message));
    }
  }
  return result;
}

// Worker threads computing batches; results are handed to the caller's thread, which owns the
// journal, through a bounded queue.
class BatchPipeline {
 public:
  BatchPipeline(std::vector<std::unique_ptr<FeatureExtractor>>& extractors,
                const std::vector<std::vector<const DatasetImage*>>& batches,
                int dimension,
                int64_t max_pixels,
                const CancellationToken* cancel)
      : batches_(batches),
        dimension_(dimension),
        max_pixels_(max_pixels),
        cancel_(cancel),
        capacity_(2 * extractors.size()),
        running_(extractors.size()) {
    for (auto& extractor : extractors) {
      threads_.emplace_back([this, &extractor] { Work(*extractor); });
    }
  }

  ~BatchPipeline() { Stop(); }

  // The next finished batch, or nullopt when all workers have ended. Rethrows a worker's error.
  std::optional<BatchResult> Next() {
    std::unique_lock<std::mutex> lock(mutex_);
    results_ready_.wait(lock, [&] { return !results_.empty() || running_ == 0; });
    if (error_) std::rethrow_exception(error_);
    if (results_.empty()) return std::nullopt;
    BatchResult result = std::move(results_.front());
    results_.pop_front();
    space_ready_.notify_one();
    return result;
  }

  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    space_ready_.notify_all();
    for (std::thread& thread : threads_) {
      if (thread.joinable()) thread.join();
    }
  }

 private:
  void Work(FeatureExtractor& extractor) {
    try {
      while (true) {
        if (cancel_ != nullptr && cancel_->IsCancelled()) break;
        const size_t index = next_++;
        if (index >= batches_.size()) break;
        BatchResult result = RunBatch(extractor, batches_[index], dimension_, max_pixels_);
        std::unique_lock<std::mutex> lock(mutex_);
        space_ready_.wait(lock, [&] { return stop_ || results_.size() < capacity_; });
        if (stop_) break;
        results_.push_back(std::move(result));
        results_ready_.notify_one();
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!error_) error_ = std::current_exception();
      stop_ = true;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    --running_;
    results_ready_.notify_all();
    space_ready_.notify_all();
  }

  const std::vector<std::vector<const DatasetImage*>>& batches_;
  const int dimension_;
  const int64_t max_pixels_;
  const CancellationToken* cancel_;
  const size_t capacity_;
  std::atomic<size_t> next_{0};
  size_t running_;  // Workers not yet ended.
  std::mutex mutex_;
  std::condition_variable results_ready_, space_ready_;
  std::deque<BatchResult> results_;
  std::exception_ptr error_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

std::string JoinReasons(const std::map<std::string, size_t>& by_reason) {
  std::string text;
  for (const auto& [reason, count] : by_reason) {
    text += (text.empty() ? "" : ", ") + std::to_string(count) + " " + reason;
  }
  return text;
}

// The engine record of the cache about to be written: the engines of the rows it holds.
std::optional<std::string> CacheEngine(
    const FeatureExtractionSummary& summary,
    const std::vector<std::unique_ptr<FeatureExtractor>>& extractors,
    const std::optional<std::string>& existing_engine,
    const std::optional<std::string>& resumed_engine) {
  std::optional<std::string> engine = std::string();
  if (summary.rows_computed > 0 || summary.rows_written == 0) {
    for (const auto& extractor : extractors) {
      engine = CombineFeatureEngines(engine, extractor->engine());
    }
  }
  if (summary.rows_reused > 0) engine = CombineFeatureEngines(engine, existing_engine);
  if (summary.rows_resumed > 0) engine = CombineFeatureEngines(engine, resumed_engine);
  return engine;
}

}  // namespace

Shard ParseShard(std::string_view text) {
  if (text.empty()) return {};
  const size_t slash = text.find('/');
  auto parse = [](std::string_view part, int& value) {
    if (part.empty() || part.size() > 6 ||
        part.find_first_not_of("0123456789") != std::string_view::npos) {
      return false;
    }
    value = std::stoi(std::string(part));
    return true;
  };
  Shard shard;
  if (slash == std::string_view::npos || !parse(text.substr(0, slash), shard.index) ||
      !parse(text.substr(slash + 1), shard.count) || shard.count < 1 ||
      shard.index >= shard.count) {
    throw UsageError(
        ExpectedFound("a shard K/N with 0 <= K < N, e.g. 0/4", "'" + std::string(text) + "'"));
  }
  return shard;
}

std::string ToString(const Shard& shard) {
  if (shard.count == 1) return "";
  return std::to_string(shard.index) + "/" + std::to_string(shard.count);
}

bool InShard(const std::string& image_id, const Shard& shard) {
  if (shard.count <= 1) return true;
  const std::string digest = Sha256Hex(image_id);
  const uint64_t value = std::stoull(digest.substr(0, 16), nullptr, 16);
  return value % static_cast<uint64_t>(shard.count) == static_cast<uint64_t>(shard.index);
}

void FeatureExtractionOptions::Check() const {
  if (dataset.empty()) throw UsageError(ExpectedFound("a dataset folder", "none"));
  if (output.empty()) throw UsageError(ExpectedFound("an output cache file", "none"));
  if (output.filename().empty()) {
    throw UsageError(ExpectedFound("an output file name", "'" + output.string() + "'"));
  }
  ParseShard(shard);
  if (workers < 0) throw UsageError(ExpectedFound("0 or more workers", std::to_string(workers)));
  if (batch_size < 1) {
    throw UsageError(ExpectedFound("a batch size of at least 1", std::to_string(batch_size)));
  }
  if (max_pixels < 1) {
    throw UsageError(
        ExpectedFound("a pixel limit (--max-pixels) of at least 1", std::to_string(max_pixels)));
  }
  dataset_options.Check();
  write_options.Check();
}

namespace {

// The groups lines of BriefReport: nothing for a dataset without groups, unless a groups file was
// given (its counts show why it matched nothing) or the cache's groups were removed.
void AppendGroupLines(const FeatureExtractionSummary& summary, std::ostream& out) {
  const DatasetGroupsFile& file = summary.groups_file;
  const bool has_file = !file.path.empty();
  if (summary.rows_with_group == 0 && !has_file && summary.rows_regrouped == 0) return;
  out << "  groups   ";
  if (summary.rows_with_group == 0) {
    out << "none";
  } else {
    out << summary.rows_with_group << " of " << summary.rows_written << " rows in "
        << summary.groups << " groups";
  }
  if (summary.rows_regrouped > 0) {
    out << "; " << summary.rows_regrouped << " kept rows changed group";
  }
  out << '\n';
  if (!has_file) return;
  out << "           file " << file.path.string() << ", column \"" << file.column << "\", "
      << file.rows << " rows\n"
      << "           " << file.images_listed << " images listed, " << file.images_unlisted
      << " not listed (no group); " << file.paths_not_in_dataset << " paths not in the dataset\n";
}

}  // namespace

std::string FeatureExtractionSummary::BriefReport() const {
  std::ostringstream out;
  out << "features " << ToString(identity) << (shard.empty() ? "" : " shard " + shard) << '\n'
      << "  engine   " << DescribeFeatureEngine(engine);
  if (!engine_note.empty()) out << ", since oneDNN cannot run the network: " << engine_note;
  out << '\n' << "  images   " << shard_images;
  if (shard_images != dataset_images) out << " of " << dataset_images << " in the dataset";
  out << '\n' << "  rows     " << rows_computed << " computed";
  if (rows_changed > 0) out << " (" << rows_changed << " changed)";
  out << ", " << rows_resumed << " resumed, " << rows_reused << " reused, " << rows_dropped
      << " dropped";
  if (derived_dropped > 0) {
    out << " (" << derived_dropped << " derived rows: this run has no such --augment)";
  }
  out << '\n';
  if (augmented_images > 0) {
    out << "  augment  flip: " << augmented_images << " of the images are mirror images, "
        << rows_augmented << " rows of them in the cache (training rows only)\n";
  }
  if (!failures.empty()) {
    out << "  failed   " << failures.size() << " images (" << JoinReasons(failures_by_reason)
        << ")\n";
    const size_t shown = std::min<size_t>(failures.size(), 5);
    for (size_t i = 0; i < shown; ++i) {
      out << "    " << failures[i].path << ": " << failures[i].reason << ": " << failures[i].message
          << '\n';
    }
    if (shown < failures.size()) out << "    ... (" << failures.size() - shown << " more)\n";
  }
  AppendGroupLines(*this, out);
  out << "  cache    " << output.string() << ": " << rows_written << " rows, "
      << (cache_written ? "written" : "unchanged");
  if (cache_engine != engine) out << ", engine " << DescribeFeatureEngine(cache_engine);
  out << '\n';
  char seconds[128];
  std::snprintf(seconds,
                sizeof(seconds),
                "  time     %.2f s (read %.2f, hash %.2f, extract %.2f, write %.2f), %d worker%s\n",
                total_seconds,
                read_seconds,
                hash_seconds,
                extract_seconds,
                write_seconds,
                workers,
                workers == 1 ? "" : "s");
  out << seconds;
  return out.str();
}

nlohmann::json FeatureExtractionSummary::ToJson() const {
  nlohmann::json failed = nlohmann::json::array();
  for (const FailedImage& failure : failures) {
    failed.push_back({{"id", Utf8ForJson(failure.id)},
                      {"path", Utf8ForJson(failure.path)},
                      {"reason", failure.reason},
                      {"message", Utf8ForJson(failure.message)}});
  }
  return {
      {"dataset", Utf8ForJson(dataset.string())},
      {"output", Utf8ForJson(output.string())},
      {"features",
       {{"model_name", Utf8ForJson(identity.model_name)},
        {"model_sha256", Utf8ForJson(identity.model_sha256)},
        {"layer", Utf8ForJson(identity.layer)},
        {"preprocessing", Utf8ForJson(identity.preprocessing)},
        {"dimension", identity.dimension}}},
      {"engine", engine},
      {"engine_note", Utf8ForJson(engine_note)},
      {"cache_engine",
       cache_engine ? nlohmann::json(Utf8ForJson(*cache_engine)) : nlohmann::json()},
      {"shard", shard},
      {"workers", workers},
      {"dataset_images", dataset_images},
      {"shard_images", shard_images},
      {"rows_computed", rows_computed},
      {"rows_changed", rows_changed},
      {"rows_resumed", rows_resumed},
      {"rows_reused", rows_reused},
      {"rows_dropped", rows_dropped},
      {"rows_written", rows_written},
      {"rows_with_group", rows_with_group},
      {"groups", groups},
      {"rows_regrouped", rows_regrouped},
      {"augmented_images", augmented_images},
      {"rows_augmented", rows_augmented},
      {"derived_dropped", derived_dropped},
      {"groups_file",
       groups_file.path.empty()
           ? nlohmann::json()
           : nlohmann::json{{"path", Utf8ForJson(groups_file.path.string())},
                            {"column", groups_file.column},
                            {"rows", groups_file.rows},
                            {"paths_not_in_dataset", groups_file.paths_not_in_dataset},
                            {"images_listed", groups_file.images_listed},
                            {"images_unlisted", groups_file.images_unlisted}}},
      {"cache_written", cache_written},
      {"replaced_mismatched", replaced_mismatched},
      {"journal_discarded", journal_discarded},
      {"failures_by_reason", failures_by_reason},
      {"failures", failed},
      {"seconds",
       {{"read", read_seconds},
        {"hash", hash_seconds},
        {"extract", extract_seconds},
        {"write", write_seconds},
        {"total", total_seconds}}},
  };
}

namespace {

// One ExtractFeatures call: the state its phases hand on to each other.
class FeatureExtractionRun {
 public:
  FeatureExtractionRun(const FeatureExtractionOptions& options,
                       const FeatureExtractorFactory& factory,
                       ProgressReporter* progress,
                       const CancellationToken* cancel)
      : options_(options), factory_(factory), progress_(progress), cancel_(cancel) {}

  FeatureExtractionSummary Run() {
    const Stopwatch total;
    options_.Check();
    WOC_CHECK(static_cast<bool>(factory_), "ExtractFeatures needs an extractor factory");
    shard_ = ParseShard(options_.shard);
    summary_.dataset = options_.dataset;
    summary_.output = options_.output;
    summary_.shard = ToString(shard_);
    workers_ = options_.workers == 0 ? HardwareThreadCount() : options_.workers;

    // Read the dataset, make the first extractor (it says which features this run computes) and
    // check the existing cache against it.
    Stopwatch step;
    ReadDatasetAndShard();
    MakeFirstExtractor();
    LoadExistingCache();
    ReplayJournal();
    summary_.read_seconds = step.Seconds();

    step.Restart();
    HashImages();
    summary_.hash_seconds = step.Seconds();

    const std::vector<const DatasetImage*> to_compute = PlanRows();
    step.Restart();
    ComputeRows(to_compute);
    summary_.extract_seconds = step.Seconds();
    if (cancel_ != nullptr && cancel_->IsCancelled()) {
      cancel_->ThrowIfCancelled(std::to_string(computed_.size() - resumable_.size()) +
                                " finished rows are kept in " + journal_->path().string() +
                                "; run again to resume");
    }

    const FeatureSet result = AssembleCache();
    step.Restart();
    WriteCacheAndRemoveJournal(result);
    summary_.write_seconds = step.Seconds();
    summary_.total_seconds = total.Seconds();
    return std::move(summary_);
  }

 private:
  void ReadDatasetAndShard() {
    dataset_ = ReadImageDataset(options_.dataset, options_.dataset_options);
    // A twin goes to its original's shard, so that each shard's cache can be trained on.
    for (const DatasetImage& image : dataset_.images) {
      if (!InShard(OriginalImageId(image.id, image.augmentation), shard_)) continue;
      images_.push_back(&image);
      if (!image.augmentation.empty()) ++summary_.augmented_images;
    }
    summary_.dataset_images = dataset_.images.size();
    summary_.shard_images = images_.size();
    summary_.groups_file = dataset_.groups_file;
  }

  void MakeFirstExtractor() {
    extractors_.push_back(factory_());
    WOC_CHECK(extractors_.front() != nullptr, "the extractor factory returned null");
    identity_ = extractors_.front()->identity();
    WOC_CHECK(identity_.dimension > 0, "extractor " + ToString(identity_) + " has no dimension");
    summary_.identity = identity_;
    summary_.engine = extractors_.front()->engine();
    summary_.engine_note = extractors_.front()->engine_note();
  }

  // Loads the cache already at the output, if any, and refuses (or, when asked, drops) one that
  // is unreadable or holds other features.
  void LoadExistingCache() {
    const std::string output_name = options_.output.string();
    std::error_code fs_error;
    if (!fs::exists(options_.output, fs_error)) return;
    try {
      FeatureCacheInfo info;
      existing_ = LoadFeatureCache(options_.output, &info);
      existing_shard_ = info.shard;
      existing_checksummed_ = info.checksummed && info.rows_checksummed;
      existing_engine_ = info.engine;
    } catch (const InputError& error) {
      if (!options_.replace_mismatched) {
        throw InputError("refusing to replace a file that is not a readable feature cache (" +
                             std::string(error.what()) +
                             "); remove it, choose another output, or ask to replace it",
                         {output_name});
      }
      summary_.replaced_mismatched = true;
    }
    if (existing_ && !(existing_->identity == identity_)) {
      if (!options_.replace_mismatched) {
        throw InputError(
            ExpectedFound("a cache of " + ToString(identity_) + " (what this run computes)",
                          ToString(existing_->identity) +
                              "; another model, layer or preprocessing is another cache: choose "
                              "another output, or ask to replace it"),
            {output_name});
      }
      existing_.reset();
      summary_.replaced_mismatched = true;
    }
  }

  // Opens the journal; the rows a killed run finished count as computed and resumable.
  void ReplayJournal() {
    // WriteFeatureCache would too, but only at the end of a run that may take hours.
    for (const fs::path& removed : RemoveStaleTemporaries(options_.output)) {
      LogInfo("removed " + removed.string() + " left by a killed run");
    }
    std::vector<internal::JournalRow> replayed;
    journal_.emplace(options_.output, identity_, summary_.engine, &replayed, &resumed_engine_,
                     &summary_.journal_discarded);
    for (internal::JournalRow& row : replayed) {
      const std::string key = RowKey(row.id, row.sha256);
      resumable_.insert(key);
      computed_[key] = std::move(row.values);
    }
  }

  // Hash every image: the SHA-256 decides what is new or changed.
  void HashImages() {
    digests_.resize(images_.size());
    hash_failures_.resize(images_.size());
    if (progress_ != nullptr) progress_->Start("hashing", images_.size());
    internal::ParallelFor(
        images_.size(),
        workers_,
        [this](size_t i) {
          HashImage(i);
          if (progress_ != nullptr) progress_->Advance();
        },
        [this] { return cancel_ != nullptr && cancel_->IsCancelled(); });
    if (progress_ != nullptr) progress_->Finish();
    if (cancel_ != nullptr) cancel_->ThrowIfCancelled("no features were computed yet");
  }

  void HashImage(size_t i) {
    const DatasetImage& image = *images_[i];
    try {
      digests_[i] = Sha256OfFile(image.path);
    } catch (const Error& error) {
      hash_failures_[i] = ImageFailure(image, "unreadable", error.reason());
    }
    if (!hash_failures_[i] && !image.sha256.empty() && image.sha256 != digests_[i]) {
      hash_failures_[i] =
          ImageFailure(image,
                       "sha256_mismatch",
                       ExpectedFound("sha256 " + image.sha256 + " (the index)", digests_[i]));
    }
  }

  // Plan: reuse rows of the cache, then rows of the journal, and compute the rest.
  std::vector<const DatasetImage*> PlanRows() {
    if (existing_) {
      for (size_t r = 0; r < existing_->rows.size(); ++r) {
        existing_rows_[existing_->rows[r].id] = static_cast<int>(r);
      }
    }
    std::vector<const DatasetImage*> to_compute;
    for (size_t i = 0; i < images_.size(); ++i) {
      if (hash_failures_[i]) continue;
      if (ExistingValues(i) != nullptr) continue;
      if (computed_.count(RowKey(images_[i]->id, digests_[i])) > 0) continue;
      to_compute.push_back(images_[i]);
      if (existing_rows_.count(images_[i]->id) > 0) ++summary_.rows_changed;
    }
    return to_compute;
  }

  // The row of image i in the existing cache when it has the same content, else nullptr.
  const float* ExistingValues(size_t i) const {
    const auto it = existing_rows_.find(images_[i]->id);
    if (it == existing_rows_.end() ||
        existing_->rows[static_cast<size_t>(it->second)].sha256 != digests_[i]) {
      return nullptr;
    }
    return existing_->features.ptr<float>(it->second);
  }

  // Compute: whole batches per worker; the journal is written on this thread only.
  void ComputeRows(const std::vector<const DatasetImage*>& to_compute) {
    const std::vector<std::vector<const DatasetImage*>> batches = PlanBatches(to_compute);
    const size_t worker_count =
        std::max<size_t>(1, std::min(static_cast<size_t>(workers_), batches.size()));
    summary_.workers = static_cast<int>(worker_count);
    if (batches.empty()) return;
    while (extractors_.size() < worker_count) {
      extractors_.push_back(factory_());
      WOC_CHECK(extractors_.back() != nullptr && extractors_.back()->identity() == identity_,
                "the extractor factory made extractors of different features");
    }
    RunWorkers(batches, to_compute.size());
  }

  std::vector<std::vector<const DatasetImage*>> PlanBatches(
      const std::vector<const DatasetImage*>& to_compute) const {
    const size_t batch_size = static_cast<size_t>(options_.batch_size);
    std::vector<std::vector<const DatasetImage*>> batches;
    for (size_t i = 0; i < to_compute.size(); i += batch_size) {
      const size_t end = std::min(to_compute.size(), i + batch_size);
      batches.emplace_back(to_compute.begin() + static_cast<std::ptrdiff_t>(i),
                           to_compute.begin() + static_cast<std::ptrdiff_t>(end));
    }
    return batches;
  }

  void RunWorkers(const std::vector<std::vector<const DatasetImage*>>& batches, size_t images) {
    if (progress_ != nullptr) progress_->Start("features", images);
    {
      BatchPipeline pipeline(
          extractors_, batches, identity_.dimension, options_.max_pixels, cancel_);
      while (std::optional<BatchResult> result = pipeline.Next()) {
        if (!result->rows.empty()) journal_->Append(result->rows);
        for (internal::JournalRow& row : result->rows) {
          computed_[RowKey(row.id, row.sha256)] = std::move(row.values);
        }
        for (FailedImage& failure : result->failures)
          extract_failures_.push_back(std::move(failure));
        if (progress_ != nullptr) progress_->Advance(result->images);
      }
    }
    if (progress_ != nullptr) progress_->Finish();
  }

  // Assemble the new cache in id order, the order of the dataset.
  FeatureSet AssembleCache() {
    std::unordered_map<std::string, const FailedImage*> failed_by_id;
    for (const FailedImage& failure : extract_failures_) failed_by_id[failure.id] = &failure;
    FeatureSet result;
    result.identity = identity_;
    if (const Int8Calibration* int8 = extractors_.front()->int8_calibration()) result.int8 = *int8;
    result.class_names = dataset_.class_names;
    std::vector<const float*> sources;
    for (size_t i = 0; i < images_.size(); ++i) {
      const DatasetImage& image = *images_[i];
      if (hash_failures_[i]) {
        summary_.failures.push_back(*hash_failures_[i]);
        continue;
      }
      if (const auto failed = failed_by_id.find(image.id); failed != failed_by_id.end()) {
        summary_.failures.push_back(*failed->second);
        continue;
      }
      const float* values = TakeRowValues(i);
      if (values == nullptr) continue;
      FeatureRow row;
      row.id = image.id;
      row.path = image.relative_path;
      row.label = image.label;
      row.split = image.split;
      row.sha256 = digests_[i];
      row.group = image.group;
      row.augmentation = image.augmentation;
      result.rows.push_back(std::move(row));
      sources.push_back(values);
    }
    result.features.create(static_cast<int>(sources.size()), identity_.dimension, CV_32F);
    for (size_t r = 0; r < sources.size(); ++r) {
      std::memcpy(result.features.ptr<float>(static_cast<int>(r)),
                  sources[r],
                  sizeof(float) * static_cast<size_t>(identity_.dimension));
    }
    CompareWithExistingRows(result);
    for (const FailedImage& failure : summary_.failures) {
      summary_.failures_by_reason[failure.reason]++;
    }
    summary_.rows_written = result.rows.size();
    const GroupCount group_count = CountGroups(result.rows);
    summary_.rows_with_group = group_count.rows_with_group;
    summary_.groups = group_count.groups;
    summary_.rows_augmented = CountAugmented(result.rows);
    return result;
  }

  // The values of image i, from the existing cache or from this run's rows, counted as reused,
  // resumed or computed; nullptr, recorded as a failure, when neither has them.
  const float* TakeRowValues(size_t i) {
    const DatasetImage& image = *images_[i];
    if (const float* values = ExistingValues(i)) {
      ++summary_.rows_reused;
      return values;
    }
    const std::string key = RowKey(image.id, digests_[i]);
    if (const auto found = computed_.find(key); found != computed_.end()) {
      ++(resumable_.count(key) > 0 ? summary_.rows_resumed : summary_.rows_computed);
      return found->second.data();
    }
    // The file changed between hashing and extraction; its new row is under another key.
    summary_.failures.push_back(ImageFailure(
        image, "changed_during_run", "the file changed while features were computed"));
    return nullptr;
  }

  // Counts the existing cache's rows that are gone, and those kept whose group changed: groups
  // are not part of the features, so a new groups file regroups rows without computing them.
  void CompareWithExistingRows(const FeatureSet& result) {
    if (!existing_) return;
    std::unordered_map<std::string, const FeatureRow*> kept;
    for (const FeatureRow& row : result.rows) kept[row.id] = &row;
    for (const FeatureRow& row : existing_->rows) {
      const auto it = kept.find(row.id);
      if (it == kept.end()) {
        ++summary_.rows_dropped;
        if (!row.augmentation.empty()) ++summary_.derived_dropped;
      } else if (it->second->sha256 == row.sha256 && it->second->group != row.group) {
        ++summary_.rows_regrouped;
      }
    }
  }

  // Write only when something changed, so an up-to-date cache keeps its bytes; a cache of an
  // older woc gains the checksum over its values.
  void WriteCacheAndRemoveJournal(const FeatureSet& result) {
    summary_.cache_engine = CacheEngine(summary_, extractors_, existing_engine_, resumed_engine_);
    if (!existing_ || !SameFeatureSet(result, *existing_) || existing_shard_ != summary_.shard ||
        !existing_checksummed_ || summary_.cache_engine != existing_engine_) {
      FeatureCacheWriteOptions write_options = options_.write_options;
      write_options.shard = summary_.shard;
      write_options.engine = summary_.cache_engine;
      WriteFeatureCache(options_.output, result, write_options);
      summary_.cache_written = true;
    }
    journal_->Remove();
  }

  const FeatureExtractionOptions& options_;
  const FeatureExtractorFactory& factory_;
  ProgressReporter* progress_;
  const CancellationToken* cancel_;
  Shard shard_;
  int workers_ = 1;
  FeatureExtractionSummary summary_;

  ImageDataset dataset_;
  std::vector<const DatasetImage*> images_;  // The shard's images, in dataset order.
  std::vector<std::unique_ptr<FeatureExtractor>> extractors_;
  FeatureIdentity identity_;

  std::optional<FeatureSet> existing_;  // The cache at the output, when it is kept.
  std::string existing_shard_;
  bool existing_checksummed_ = false;
  std::optional<std::string> existing_engine_;
  std::optional<std::string> resumed_engine_;  // Of the rows the journal had (FeatureJournal).
  std::unordered_map<std::string, int> existing_rows_;  // Row of each id in existing_.

  std::optional<internal::FeatureJournal> journal_;
  std::unordered_map<std::string, std::vector<float>> computed_;  // By RowKey.
  std::unordered_set<std::string> resumable_;                     // Keys replayed from the journal.

  // Per image of images_.
  std::vector<std::string> digests_;
  std::vector<std::optional<FailedImage>> hash_failures_;

  std::vector<FailedImage> extract_failures_;  // Of the images the workers were given.
};

}  // namespace

FeatureExtractionSummary ExtractFeatures(const FeatureExtractionOptions& options,
                                         const FeatureExtractorFactory& factory,
                                         ProgressReporter* progress,
                                         const CancellationToken* cancel) {
  return FeatureExtractionRun(options, factory, progress, cancel).Run();
}

}  // namespace woc
