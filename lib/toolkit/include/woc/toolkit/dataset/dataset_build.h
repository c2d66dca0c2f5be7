// Building a dataset folder from manifests (`woc dataset fetch`): fetch or read every image,
// validate and crop it, drop duplicates, split, and write the index that `woc features` reads.
//
//   DATASET/index.jsonl          one JSON object per kept image, sorted by id:
//       {"id", "class", "split", "path", "sha256", "source", "crop", "box", "record", "origin",
//        "source_sha256", "width", "height", "phash", "license", "attribution"}
//     "path" is "images/CLASS/ID.png", relative to DATASET; "sha256" is that file's; "crop" is
//     the rectangle [x_min, y_min, x_max, y_max] cut from the source image (the manifest's box
//     widened by the margin and clipped), null for the whole image; "box" the manifest's box;
//     "origin" {"url"} or {"path"} or {"archive", "member"}; "source_sha256" the source file's.
//   DATASET/images/CLASS/ID.png  the images (PNG, 8-bit BGR as OpenCV writes it);
//   DATASET/summary.json         DatasetBuildSummary::ToJson() of the last build.
//
// Image ids: a record without boxes gives one image with the record's id; a record with boxes
// gives one image per box, "ID~0", "ID~1", ... ('~' never occurs in record ids). Every output
// path is made of a validated class name and image id only, so a manifest cannot write outside
// DATASET, whatever its URLs, paths or archive member names say.
//
// The dataset folder must be missing, empty, or a woc dataset (an index.jsonl or summary.json
// that woc wrote); any other folder is refused unless `force`. Either way woc deletes only the
// image files an earlier index of DATASET listed or the build itself wrote, never overwrites an
// image file it did not write (that image fails with io_error), and never overwrites an
// index.jsonl or summary.json it did not write: with `force`, the dataset goes beside the rest.
//
// The steps, in order:
//  1. Records with "rejected": true and ids in the rejects file are dropped (not fetched).
//  2. URLs are fetched into the download cache (fetch.h); "path" records are read from disk and
//     "archive" + "member" records from their tar; relative paths are relative to the manifest's
//     folder. A path or archive outside that folder (once ".." and symbolic links are resolved)
//     is refused, naming the record, unless `allow_outside_paths`. A manifest SHA-256 is checked.
//  3. Each image is checked and decoded (image_check.h), each crop cut with the margin, checked
//     against the minimum size, optionally shrunk, encoded as PNG and hashed (SHA-256 and pHash).
//  4. Exact duplicates (same pixels, by SHA-256 of the PNG) keep the smallest id.
//  5. Near duplicates (pHash Hamming distance <= near_duplicate_distance, within and across
//     classes) and the crops of one record form groups that always go to one split. A group
//     whose records have conflicting manifest splits is a leak: it keeps the first of train,
//     validation, test among them, and the images of the other splits are dropped (reported).
//  6. The split (AssignSplits): records with a manifest split keep it; the rest are split per
//     class, stratified by source, to the counts or fractions of SplitOptions. What is left over
//     is dropped as surplus.
//  7. index.jsonl is written atomically; then the files under images/ that the new index does
//     not list but the earlier index did or this build wrote (and woc's temporary files of
//     those) are removed, and nothing else; then summary.json is written atomically.
// A record that fails (download, read, decode, size, SHA-256) is listed with its reason and the
// others go on. Rerunning downloads nothing that is in the cache and yields the same dataset.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "woc/toolkit/dataset/fetch.h"
#include "woc/toolkit/dataset/manifest.h"
#include "woc/toolkit/support/failure_reason.h"
#include "woc/toolkit/support/image_check.h"
#include "woc/toolkit/support/progress.h"

namespace woc {

struct SplitOptions {
  int train_count = 240;      // Train images per class (the paper's 240), unless fractions are set.
  int test_count = 120;       // Test images per class (the paper's 120), unless fractions are set.
  double train_fraction = 0;  // > 0: this fraction of each class's images is train (not counts).
  double test_fraction = 0;   // > 0: this fraction of each class's images is test (not counts).
  std::string seed = "woc";   // Mixed into the order of images; another seed, another split.

  // Throws UsageError for negative counts, fractions outside [0, 1] or summing above 1, or only
  // one of the two fractions set.
  void Check() const;
};

// One unit of the split: a group of images that must share a split.
struct SplitUnit {
  std::string key;          // Unique; with the seed, it orders the units (e.g. the smallest id).
  std::string class_name;   // The class whose counts it fills.
  std::string source;       // Its stratum within the class, e.g. "imagenet".
  std::string fixed_split;  // A split the manifest set ("train", "test", "validation") or "".
  size_t size = 1;          // Images in the unit.
};

// The split of each unit, in the order given: its fixed split, or "train" / "test", or "" for
// surplus. Per class, the targets are the counts (or fractions of the class's images) less the
// fixed images of that split; when fewer images are free than the targets ask for, both targets
// shrink in proportion. The free targets are shared among the sources in proportion to their
// free images (largest remainder), and within a source the units are taken in the order of
// SHA-256(seed + "\n" + key). The result depends only on the units, not on their order.
std::vector<std::string> AssignSplits(const std::vector<SplitUnit>& units,
                                      const SplitOptions& options);

// A line of a rejects file: "ID [reason...]". ID is a record id (all its images) or an image id
// "ID~k" (that crop only).
struct RejectEntry {
  std::string id;
  std::string reason;  // May be "".
  int line = 0;
};

// Reads a rejects file: one id per line with an optional reason after white space; blank lines
// and lines starting with '#' are skipped, as is a '#' after white space and what follows.
// Throws IoError when it cannot be read, InputError naming the file and line for an id that is
// not a valid record or image id.
std::vector<RejectEntry> ReadRejects(const std::filesystem::path& path);
// ReadRejects on the file's text; `source` names it in errors. Throws only InputError.
std::vector<RejectEntry> ParseRejects(std::string_view text, const std::string& source);

// Why a good image was left out.
enum class DropReason {
  kRejected,   // "rejected": on review (manifest flag or rejects file).
  kDuplicate,  // "duplicate": the same pixels as an image with a smaller id.
  kLeak,       // "leak": a near duplicate of an image in another (manifest-set) split.
  kSurplus,    // "surplus": beyond the split's counts for its class.
};

// "rejected", "duplicate", "leak", "surplus".
std::string_view ToString(DropReason reason);
// The inverse of ToString; throws InputError listing the valid names.
DropReason DropReasonFromString(std::string_view text);

struct DatasetBuildOptions {
  std::filesystem::path out_dir;       // The dataset folder, e.g. datasets/paper.
  std::filesystem::path cache_dir;     // Download cache; "" = <out_dir>/../.cache.
  std::filesystem::path rejects_file;  // A rejects file to apply, or "".
  FetchOptions fetch;                  // Downloading (timeouts, retries, caps, --offline).
  ImageLimits limits;                  // Minimum size and pixel limit of images and crops.
  double crop_margin = 0;              // Added on each side of a box, as a fraction of its size.
  int resize_max_side_px = 0;          // > 0: shrink images whose longer side exceeds this.
  int near_duplicate_distance = 6;     // Max pHash Hamming distance of near duplicates; -1 = off.
  SplitOptions split;                  // Train / test counts or fractions.
  int workers = 0;                     // Threads decoding and writing images; 0 = all cores.
  bool allow_outside_paths = false;    // Also read local files outside the manifest's folder.
  bool force = false;                  // Also build in a non-empty folder that is no woc dataset.

  // Throws UsageError for an empty out_dir and for values out of range (and via the parts').
  void Check() const;
};

// A record (or one crop of it) that could not be used.
struct BuildFailure {
  std::string id;  // The record id, or the image id "ID~k" when one crop failed.
  std::string class_name;
  std::string source;    // "imagenet", "inria", "bing", "local", "web".
  std::string manifest;  // File and line of the record.
  int line = 0;
  std::string origin;  // The URL, path, or "archive:member".
  Failure failure;
  long http_status = 0;  // Of the last answer, for URLs.
};

struct DroppedImage {
  std::string id;  // Image id (or record id for a rejected record).
  std::string class_name;
  DropReason reason = DropReason::kRejected;
  std::string detail;  // e.g. "same pixels as imagenet-1" or the reviewer's reason.
};

struct DuplicatePair {
  std::string kept;   // The image that stays (smaller id, or the one in the winning split).
  std::string other;  // Its duplicate.
  int distance = 0;   // pHash Hamming distance (0 for exact duplicates).
  bool cross_class = false;
  std::string kept_split;  // Splits after the build ("" when dropped or not yet known).
  std::string other_split;
};

struct SourceStats {
  size_t records = 0;   // Records of this source in the manifests.
  size_t rejected = 0;  // Rejected on review (not attempted).
  size_t failed = 0;    // Attempted and failed (no image of the record usable).
  size_t usable = 0;    // Attempted and read, decoded and cropped.

  // usable / (records - rejected), or 1 when nothing was attempted.
  double SuccessRate() const;
};

struct DatasetBuildSummary {
  std::filesystem::path out_dir;
  std::filesystem::path cache_dir;
  std::filesystem::path rejects_file;
  std::vector<std::filesystem::path> manifests;
  size_t records = 0;         // In all manifests.
  size_t rejected = 0;        // Records rejected on review.
  size_t failed_records = 0;  // Records with no usable image.
  size_t images = 0;          // Images in the index.
  std::map<std::string, SourceStats> per_source;
  std::map<std::string, size_t> failures_by_reason;  // Records and crops.
  std::map<std::string, size_t> dropped_by_reason;   // Images (and rejected records).
  std::map<std::string, std::map<std::string, size_t>> split_counts;  // Class -> split -> images.
  std::vector<BuildFailure> failures;          // Every failed record and crop.
  std::vector<DroppedImage> dropped;           // Every dropped image.
  std::vector<DuplicatePair> duplicates;       // Exact duplicates.
  std::vector<DuplicatePair> near_duplicates;  // Near-duplicate pairs kept in one group.
  std::vector<DuplicatePair> leaks;            // Near duplicates across manifest splits.
  std::vector<std::string> unknown_rejects;    // Ids in the rejects file that no record has.
  // Downloading.
  size_t urls = 0;  // Distinct URLs wanted.
  size_t urls_from_cache = 0;
  size_t urls_downloaded = 0;
  size_t transfers = 0;
  size_t retries = 0;
  int64_t bytes_downloaded = 0;
  // Timings, seconds.
  double fetch_seconds = 0;
  double image_seconds = 0;
  double total_seconds = 0;

  // Records, images per split, failures per reason, success rate per source, and the first
  // failures by id and reason.
  // Some records or crops failed (exit status 3); they are listed in `failures`.
  bool partial() const { return !failures.empty(); }
  std::string BriefReport() const;
  // Everything, including every failure, drop and duplicate pair.
  nlohmann::json ToJson() const;
};

// Builds (or brings up to date) the dataset at options.out_dir from the manifests (see the top
// of this file). `progress` gets a "download" task, then an "images" task. Throws UsageError for
// bad options and for a dataset folder that may not be written (see the top of this file);
// InputError for a malformed manifest or rejects file, an id used in two manifests, or a local
// path outside its manifest's folder; IoError when the dataset or cache cannot be written;
// CancelledError when `cancel` fires (downloads and images finished so far are kept; the index is
// left as it was). Records that fail are reported in the summary, not thrown.
DatasetBuildSummary BuildDataset(const std::vector<std::filesystem::path>& manifests,
                                 const DatasetBuildOptions& options,
                                 ProgressReporter* progress = nullptr,
                                 const CancellationToken* cancel = nullptr);

// True when a manifest's local `path` (or `archive`), relative to the manifest's folder unless
// absolute, names a file inside that folder once ".." and symbolic links are resolved: what
// BuildDataset requires unless allow_outside_paths. Never throws; false when it cannot tell.
bool IsInsideManifestFolder(const std::filesystem::path& manifest, const std::string& path);

// The name of the summary BuildDataset writes into the dataset folder.
inline constexpr char kDatasetSummaryName[] = "summary.json";

}  // namespace woc
