// The feature cache: one HDF5 file holding the features of a dataset's images for one
// FeatureIdentity, so training and evaluation never run a network twice.
//
// Layout of a cache file (format "woc-feature-cache", version 1):
//   /features        float32 N x D, chunked, deflate-compressed (shuffle + deflate when the
//                    HDF5 library has deflate), then a Fletcher32 checksum per chunk (over the
//                    stored bytes); row i = features of image i
//   /rows/id         N variable-length UTF-8 strings: the image id (rows are sorted by id)
//   /rows/path       N strings: path relative to the dataset root
//   /rows/label      N int32: index into /class_names
//   /rows/split      N strings: "train", "test", ... or ""
//   /rows/sha256     N strings: SHA-256 of the image file
//   /rows/group      N strings, optional: the source photo of each row, "" for none
//                    (FeatureRow::group). Written only when some row has a group, so caches
//                    without groups keep the bytes they had; a cache without it (written before
//                    groups, or with none) reads as groups "". Older woc ignore it.
//   /rows/augmentation N strings, optional: "" for a dataset image's row, "flip" for its mirror
//                    image's (FeatureRow::augmentation). Written only when some row has one, as
//                    /rows/group; absent reads as "". Older woc ignore it, and would train on
//                    such rows as ordinary ones.
//   /class_names     C strings
//   attributes of /: format, format_version, model_name, model_sha256, layer, preprocessing,
//                    dimension, woc_version, woc_commit, shard ("K/N", or "" for all images),
//                    engine (optional, below), int8_calibration (int8 features only: the
//                    JSON of int8_calibration.h; the preprocessing names its digest)
//   attribute values_sha256 of every dataset but /features (/rows/*, /class_names): the SHA-256
//                    of its values (each string as its length in 8 little-endian bytes and its
//                    bytes; each label as 4 little-endian bytes). Fletcher32 cannot cover
//                    strings, whose bytes HDF5 keeps outside the dataset's chunks.
// The file holds no time stamps, so equal content gives equal bytes. Caches written before
// either checksum was added (same format version: older woc ignore the new attributes and read
// newer caches as before) are still read, unverified, with a warning, and `woc features` rewrites
// them with both; any HDF5 reader can read them all. Every read (LoadFeatureCache,
// ReadFeatureCacheInfo, MergeFeatureCaches) checks every checksum present.
//
// The "engine" attribute is provenance, not identity: which inference engine computed the
// rows (FeatureExtractor::engine()): "opencv", "onednn", or "" when no network did (HOG).
// Both engines give the same features to 1e-4, so rows of two engines may share a cache (an
// update or a merge); the attribute then names every engine that computed rows, sorted and
// joined with '+' ("onednn+opencv"; after rows are dropped it may name an engine none of the
// remaining rows came from). The attribute is absent, and reads as unknown, in caches written
// before woc recorded it and in caches holding rows whose engine nobody recorded (an older
// cache brought up to date, or rows resumed from the journal of a run by an older woc, whose
// journal did not record it; journals now do). Its absence is never an error.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/toolkit/features/feature_set.h"

namespace woc {

constexpr char kFeatureCacheFormat[] = "woc-feature-cache";
constexpr int kFeatureCacheFormatVersion = 1;
// The version of a cache with derived rows (/rows/augmentation, e.g. "<id>#flip"). A woc that
// reads only version 1 would take those rows for images of their own and train and test on the
// mirrors, so such caches carry a version it refuses; every other cache stays version 1 and
// readable by it.
constexpr int kFeatureCacheAugmentedFormatVersion = 2;

struct FeatureCacheWriteOptions {
  // Level 1: in feature_cache_benchmark higher levels took ~1.5x the time for ~2% smaller files.
  int deflate_level = 1;  // 0 = no compression, 1..9 = zlib level (ignored without deflate).
  int chunk_bytes = 1 << 20;  // Target size of one chunk of /features, in bytes.
  std::string shard;          // Shard the rows were computed for ("K/N"), or "" for all images.
  // The "engine" attribute (see the top of this file); nullopt = unknown, written as no
  // attribute.
  std::optional<std::string> engine;

  // Throws UsageError for a level outside 0..9 or a chunk size below 1 KiB.
  void Check() const;
};

// Writes `set` to `path` atomically (temporary file, fsync, rename): a failed or killed write
// leaves an existing file unchanged and no temporary behind. Rows are written in the order
// given. Throws InputError when the set is inconsistent (CheckFeatureSet), IoError naming `path`
// when it is not a regular file or a missing path (RequireWritableFileTarget) or cannot be
// written (a full disk, a file size limit: HDF5 never sees the failure, so it cannot crash).
void WriteFeatureCache(const std::filesystem::path& path,
                       const FeatureSet& set,
                       const FeatureCacheWriteOptions& options = {});

struct FeatureCacheInfo;

// Reads a whole cache and checks it (CheckFeatureSet and the layout above); when `info` is
// given, also fills it (as ReadFeatureCacheInfo does) from the same read. Throws IoError
// when the file cannot be opened, InputError naming the file and the object when it is not an
// HDF5 file, is not a woc feature cache, lacks a dataset or attribute (other than the optional
// engine), or has a wrong shape or type, and InputError "feature values fail their checksum:
// the cache is corrupt; ..." naming the file and /features when a stored chunk was altered, or
// "<dataset> fails its checksum: ..." naming the file and the dataset (e.g. /rows/label) when
// its values changed. Logs a warning for a cache without checksums.
FeatureSet LoadFeatureCache(const std::filesystem::path& path, FeatureCacheInfo* info = nullptr);

struct FeatureCacheInfo {
  std::filesystem::path path;
  int format_version = 0;
  FeatureIdentity identity;
  std::vector<std::string> class_names;
  std::string woc_version;  // Version of woc that wrote the file.
  std::string woc_commit;   // Commit of woc that wrote the file.
  std::string shard;        // "K/N", or "" for all images.
  // Engine(s) that computed the rows (see the top of this file); nullopt when not recorded.
  std::optional<std::string> engine;
  // The "int8_calibration" attribute: the ranges of the int8 network that computed the rows.
  std::optional<Int8Calibration> int8;
  std::string compression;  // Compression on /features, e.g. "shuffle+deflate(4)" or "none".
  bool checksummed = false;  // /features has a Fletcher32 checksum per chunk (false: older woc).
  // Every other dataset carries the SHA-256 of its values (false: written by an older woc).
  bool rows_checksummed = false;
  size_t rows = 0;
  uint64_t file_size_bytes = 0;
  // Row counts by class name, then by split ("" for rows without a split).
  std::map<std::string, std::map<std::string, size_t>> counts;
  size_t rows_with_group = 0;  // Rows whose group is not "".
  size_t groups = 0;           // Distinct groups among them.
  size_t rows_augmented = 0;   // Derived rows (FeatureRow::augmentation not "").
};

// Reads the attributes and row descriptions of a cache (not the feature matrix). Fails like
// LoadFeatureCache.
FeatureCacheInfo ReadFeatureCacheInfo(const std::filesystem::path& path);

// The text `woc features info` prints: attributes, then a table of counts per class and split.
std::string FormatFeatureCacheInfo(const FeatureCacheInfo& info);
nlohmann::json ToJson(const FeatureCacheInfo& info);

// The engine record of rows from two sources joined in one cache: unknown (nullopt) when
// either is unknown, else the union of their '+'-separated engine names, sorted and joined with
// '+' ("" and "" stay "": no network computed either).
std::optional<std::string> CombineFeatureEngines(const std::optional<std::string>& a,
                                                 const std::optional<std::string>& b);

// An engine record as reports show it: the engine name(s), "none (no network)" for "", and
// "unknown (not recorded)" for nullopt.
std::string DescribeFeatureEngine(const std::optional<std::string>& engine);

struct FeatureCacheMergeSummary {
  std::vector<std::filesystem::path> inputs;
  std::filesystem::path output;
  std::optional<std::string> engine;  // What the output records: the inputs' engines combined.
  size_t rows_read = 0;       // Rows in all inputs together.
  size_t rows_duplicate = 0;  // Rows found in more than one input with equal content.
  size_t rows_written = 0;
};

struct FeatureCacheMergeOptions {
  FeatureCacheWriteOptions write;  // Its engine is ignored: the output records the inputs'.
  // Replace an `output` that is neither missing nor a cache of the inputs' features (a text
  // file, a cache of another model) instead of refusing.
  bool replace_other_output = false;

  // Throws UsageError as FeatureCacheWriteOptions::Check does.
  void Check() const;
};

// Joins caches (e.g. the shards of one dataset) into one cache at `output`, rows sorted by id,
// written atomically. Streams: feature values are read and written a block of about 1024 rows
// at a time, so memory holds every input's row descriptions but only a block of values. The
// output records the inputs' engines combined (CombineFeatureEngines). Throws UsageError when
// `inputs` is empty or `output` is one of them (the same file, by any path); IoError when
// `output` is not a regular file or a missing path (RequireWritableFileTarget), or when it cannot
// be written (a full disk: the temporary goes, an old `output` stays); InputError naming the
// files when the inputs' identities or class lists differ, when a row id appears in two inputs
// with different content (path, label, split, SHA-256, group, augmentation or features: a row
// two engines computed differs in its last bits, and the message then names the engines), when
// an input fails as LoadFeatureCache fails, or when `output` exists and is not a cache of the
// inputs' features (unless options.replace_other_output).
FeatureCacheMergeSummary MergeFeatureCaches(const std::vector<std::filesystem::path>& inputs,
                                            const std::filesystem::path& output,
                                            const FeatureCacheMergeOptions& options = {});

// True when two sets hold the same identity, class names, rows (groups and augmentations
// included) and feature bytes.
bool SameFeatureSet(const FeatureSet& a, const FeatureSet& b);

}  // namespace woc
