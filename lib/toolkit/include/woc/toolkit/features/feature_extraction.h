// Computing a dataset's features into a feature cache: incremental, crash-safe, parallel and
// shardable. This is what `woc features` runs.
//
// * Incremental: an existing cache at the output with the same FeatureIdentity is reused; only
//   images that are new or whose SHA-256 changed are computed, and rows of images that are gone
//   are dropped. A cache of other features (model, layer, preprocessing) is never mixed in: the
//   run refuses, or replaces it when asked. The inference engine is not part of the features'
//   identity, so a cache made by one engine is brought up to date by another; its "engine"
//   attribute then names both (feature_cache.h says how, and when it says unknown). Rows'
//   groups (image_dataset.h) are metadata, not identity: they come from this run's dataset and
//   groups file, and a change of groups alone rewrites the cache without computing anything.
// * Augmented: with dataset_options.augmentation (`--augment flip`) each image's twin (its mirror
//   image, id "<id>#flip", image_dataset.h) is one more row, computed from the mirrored pixels.
//   Twins are rows like any other: a cache made without them gains them on the next run with
//   the augmentation (only the twins are computed) and loses them (dropped) on a run without.
// * Crash-safe: finished batches go to a journal beside the cache ("<cache>.journal"), each one
//   fsync'd; the cache itself is only ever replaced by an atomic rename. A run killed at any
//   moment leaves the previous cache as it was and loses at most the batches in flight; the
//   next run replays the journal and computes only what is missing.
// * Parallel: `workers` threads, each with its own extractor from the factory (OpenCV dnn nets
//   are not thread-safe), read, decode and extract whole batches. The cache's rows are sorted
//   by image id, so the result does not depend on the number of workers.
// * Shards: with shard "K/N" only the images whose id hashes to slice K are computed, so N
//   processes on N machines split a dataset; MergeFeatureCaches joins their files. A twin is
//   in its original's shard.
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "woc/runtime/features/feature_extractor.h"
#include "woc/toolkit/dataset/image_dataset.h"
#include "woc/toolkit/features/feature_cache.h"
#include "woc/toolkit/support/image_check.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

// Makes one extractor; called once per worker, from the calling thread. Every extractor it
// makes must have the same identity.
using FeatureExtractorFactory = std::function<std::unique_ptr<FeatureExtractor>()>;

// A deterministic slice of a dataset: the images whose id hashes to `index` modulo `count`.
struct Shard {
  int index = 0;  // K, 0-based.
  int count = 1;  // N; 1 = the whole dataset.

  bool operator==(const Shard& other) const = default;
};

// Parses "K/N" (0 <= K < N); "" is the whole dataset. Throws UsageError otherwise.
Shard ParseShard(std::string_view text);
// "K/N", or "" for the whole dataset.
std::string ToString(const Shard& shard);
// True when the image with this id belongs to `shard` (first 64 bits of SHA-256(id) mod N).
bool InShard(const std::string& image_id, const Shard& shard);

struct FeatureExtractionOptions {
  std::filesystem::path dataset;           // Dataset root: index.jsonl or class folders.
  ImageDatasetOptions dataset_options;     // How to read it.
  std::filesystem::path output;            // Cache file to create or bring up to date.
  std::string shard;                       // "K/N": only slice K of N; "" = all images.
  int workers = 0;                         // Worker threads, one extractor each; 0 = all cores.
  int batch_size = 8;                      // Images per Extract() call and per journal record.
  int64_t max_pixels = kDefaultMaxPixels;  // Larger images (from the header) are not decoded.
  bool replace_mismatched = false;         // Replace an output of other features (else refuse).
  FeatureCacheWriteOptions write_options;  // Compression and chunking of the cache file.

  // Throws UsageError for a missing dataset or output, a bad shard, workers < 0,
  // batch_size < 1 or max_pixels < 1.
  void Check() const;
};

// An image whose features could not be computed.
struct FailedImage {
  std::string id;
  std::string path;  // Relative to the dataset root.
  // "unreadable", "undecodable", "too_large_pixels" (the header announces more than max_pixels;
  // not decoded), "sha256_mismatch", "extractor", "non_finite".
  std::string reason;
  std::string message;  // Details, e.g. the decoder's or extractor's error.
};

struct FeatureExtractionSummary {
  std::filesystem::path dataset;
  std::filesystem::path output;
  FeatureIdentity identity;
  // The engine this run's extractors use (FeatureExtractor::engine(): "opencv", "onednn", or
  // "" for none, e.g. HOG), and why "auto" chose OpenCV when it did (else "").
  std::string engine;
  std::string engine_note;
  // What the cache's "engine" attribute says now (feature_cache.h): this run's engine combined
  // with the engines of the rows it kept; nullopt = unknown.
  std::optional<std::string> cache_engine;
  std::string shard;                 // "K/N" or "".
  int workers = 0;                   // Effective worker count.
  size_t dataset_images = 0;         // Images in the dataset, twins included.
  size_t shard_images = 0;           // Of those, the images of this shard.
  size_t rows_computed = 0;          // Rows computed by this run (new or changed images).
  size_t rows_changed = 0;           // Of those, images whose SHA-256 changed.
  size_t rows_resumed = 0;           // Rows taken from the journal of an interrupted run.
  size_t rows_reused = 0;            // Rows kept from the existing cache.
  size_t rows_dropped = 0;           // Rows of the existing cache that are gone.
  size_t rows_written = 0;           // Rows in the cache now.
  size_t rows_with_group = 0;        // Of those, rows with a group (image_dataset.h).
  size_t groups = 0;                 // Distinct groups among them.
  size_t rows_regrouped = 0;         // Rows kept from the existing cache whose group changed.
  size_t augmented_images = 0;       // Twins (mirror images) among the shard's images.
  size_t rows_augmented = 0;         // Derived rows in the cache now.
  size_t derived_dropped = 0;        // Of rows_dropped, derived rows (a run without --augment).
  DatasetGroupsFile groups_file;     // What the groups file matched, when one was given.
  bool cache_written = false;        // False when the cache was already up to date.
  bool replaced_mismatched = false;  // An output of other features was replaced.
  bool journal_discarded = false;    // A journal of other features was thrown away.
  std::vector<FailedImage> failures;
  std::map<std::string, size_t> failures_by_reason;
  double read_seconds = 0;     // Reading the dataset and the existing cache.
  double hash_seconds = 0;     // Hashing the image files.
  double extract_seconds = 0;  // Reading, decoding and extracting the images computed.
  double write_seconds = 0;    // Writing the cache.
  double total_seconds = 0;

  // Some images have no features (exit status 3); they are listed in `failures`.
  bool partial() const { return !failures.empty(); }
  // A few lines: the engine, rows computed / reused / dropped / failed, the groups (when there
  // are any, or a groups file was given, or groups changed), where the cache is.
  std::string BriefReport() const;
  // Everything, including each failure.
  nlohmann::json ToJson() const;
};

// Brings the cache at options.output up to date with the dataset (see the top of this file).
// `progress` gets a "hashing" task, then a "features" task whose Advance() is called only after
// a batch is safe in the journal. Throws UsageError for bad options; InputError/IoError for an
// unreadable dataset, an output that holds other features or is not a cache (unless
// replace_mismatched), or a journal locked by another run; CancelledError when `cancel` fires
// (finished batches stay in the journal and the next run resumes from them). Images that cannot
// be read, decoded or extracted, and images whose header announces more than max_pixels (refused
// before any pixel is decoded), are listed in the summary's failures, not thrown.
FeatureExtractionSummary ExtractFeatures(const FeatureExtractionOptions& options,
                                         const FeatureExtractorFactory& factory,
                                         ProgressReporter* progress = nullptr,
                                         const CancellationToken* cancel = nullptr);

}  // namespace woc
