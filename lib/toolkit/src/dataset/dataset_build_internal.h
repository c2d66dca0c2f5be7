// What the parts of the dataset builder share (internal to woc::toolkit, not installed).
// BuildDataset (dataset_build.cc) runs them in order:
//   dataset_sources.cc  manifests and rejects into records; each record's bytes (cache, file, tar)
//   dataset_folder.cc   what an earlier build left in the dataset folder, and what goes stale
//   dataset_images.cc   decoded images into crops, PNG files and hashes
//   dataset_dedupe.cc   exact duplicates dropped, near-duplicate pairs found
//   dataset_split.cc    groups, leaks, the split
//   dataset_summary.cc  the summary's drops, report and JSON
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "woc/toolkit/dataset/dataset_build.h"
#include "woc/toolkit/support/tar_reader.h"

namespace woc::internal::dataset {

inline constexpr char kIndexName[] = "index.jsonl";
inline constexpr char kImagesFolder[] = "images";
inline constexpr char kCropSeparator = '~';
inline constexpr const char* kSplitPriority[] = {"train", "validation", "test"};

// "RECORD~BOX", the id of a record's crop.
std::string CropId(const std::string& record_id, size_t box);
// A record id, or a crop id with 1..6 digits.
bool IsValidImageId(std::string_view id);

struct Record {
  ManifestRecord manifest_record;
  std::filesystem::path manifest;
  std::filesystem::path local_path;  // Resolved `path` or `archive`.
  std::string origin;                // For reports.
  bool rejected = false;
  std::string reject_reason;
  std::set<size_t> rejected_boxes;
  std::map<size_t, std::string> rejected_box_reasons;
};

struct ImageOut {
  std::string id;
  size_t record = 0;
  int box = -1;   // Index into the record's boxes; -1 for the whole image.
  cv::Rect crop;  // In source pixels; empty for the whole image.
  int width = 0;
  int height = 0;
  std::string sha256;  // Of the PNG.
  uint64_t phash = 0;
  std::string relative_path;
};

struct RecordResult {
  bool attempted = false;
  std::optional<Failure> failure;
  long http_status = 0;
  std::string source_sha256;
  std::vector<ImageOut> images;
  std::vector<std::pair<std::string, Failure>> crop_failures;  // (image id, failure)
};

inline const std::string& ClassOf(const std::vector<Record>& records, const ImageOut& image) {
  return records[image.record].manifest_record.class_name;
}

// The split the manifest gives the image's record ("" for none).
inline const std::string& FixedSplit(const std::vector<Record>& records, const ImageOut& image) {
  return records[image.record].manifest_record.split;
}

// ---- dataset_summary.cc ----

// Lists a dropped image in the summary and counts it under its reason.
void AddDrop(DatasetBuildSummary& summary,
             const std::string& id,
             const std::string& class_name,
             DropReason reason,
             std::string detail);

// ---- dataset_sources.cc ----

// The records of all manifests, in order; throws InputError for an id used twice and for a
// local file outside its manifest's folder (unless allowed).
std::vector<Record> ReadRecords(const std::vector<std::filesystem::path>& manifests,
                                bool allow_outside_paths);

// Marks the records and boxes that the rejects file (if any) names, counts records per source
// and lists every rejected record and box as dropped.
void ApplyRejects(const std::filesystem::path& rejects_file,
                  std::vector<Record>& records,
                  DatasetBuildSummary& summary);

struct SourceBytes {
  std::string bytes;
  std::optional<Failure> failure;
  long http_status = 0;
};

// The bytes of each record: downloaded into the cache, read from a file or from a tar member.
class SourceReader {
 public:
  SourceReader(const std::vector<Record>& records, const DatasetBuildOptions& options)
      : records_(records), options_(options) {}

  // Downloads the URLs of the records that are not rejected into summary.cache_dir (made only
  // when there is a URL) and fills the summary's download counts.
  void Fetch(DatasetBuildSummary& summary,
             ProgressReporter* progress,
             const CancellationToken* cancel);
  // Opens each archive once; one that cannot be opened fails its records.
  void OpenArchives();
  // Safe to call from several threads once Fetch and OpenArchives have run.
  SourceBytes Read(size_t index) const;

 private:
  const std::vector<Record>& records_;
  const DatasetBuildOptions& options_;
  std::map<size_t, size_t> request_of_record_;
  std::vector<FetchResult> fetch_results_;
  std::unique_ptr<DownloadCache> cache_;
  std::map<std::string, std::unique_ptr<TarIndex>> archives_;
  std::map<std::string, Failure> archive_errors_;
};

// ---- dataset_folder.cc ----

struct EarlierDataset {
  std::set<std::string> listed;  // The image files ("images/CLASS/ID.png") its index lists.
};

// Reads what an earlier build left, and refuses a folder the build may not write in.
EarlierDataset InspectDatasetFolder(const std::filesystem::path& out, bool force);

// Deletes the files under DATASET/images that the new index does not list but the earlier
// one did or this build wrote (dropped images, images of records that left the manifests),
// and temporary files of killed runs for woc's files; then the class folders this left
// empty. Whatever else is there, woc did not write, so it stays.
void RemoveStaleImages(const std::filesystem::path& out,
                       const EarlierDataset& earlier,
                       const std::set<std::string>& written,
                       const std::set<std::string>& kept_paths);

// ---- dataset_images.cc ----

// Turns each record's bytes into its images (the whole image, or one crop per box not
// rejected), written as PNG under the dataset folder.
class ImageMaker {
 public:
  ImageMaker(const std::vector<Record>& records,
             const DatasetBuildOptions& options,
             const SourceReader& sources,
             const EarlierDataset& earlier)
      : records_(records), options_(options), sources_(sources), earlier_(earlier) {}

  // Safe to call from several threads for different records.
  RecordResult Make(size_t index);
  // The image files this build wrote (relative to the dataset folder).
  const std::set<std::string>& Written() const { return written_; }

 private:
  std::optional<Failure> Emit(size_t index,
                              const std::string& id,
                              int box,
                              const cv::Rect& crop,
                              const cv::Mat& pixels,
                              RecordResult& result);
  bool IsForeignFile(const std::filesystem::path& target,
                     const std::string& relative,
                     const std::string& sha) const;

  const std::vector<Record>& records_;
  const DatasetBuildOptions& options_;
  const SourceReader& sources_;
  const EarlierDataset& earlier_;
  std::mutex written_mutex_;
  std::set<std::string> written_;
};

// ---- dataset_dedupe.cc ----

// Keeps the smallest id of each set of identical images (`images` is sorted by id) and lists
// the others as duplicates and drops.
void RemoveExactDuplicates(const std::vector<Record>& records,
                           std::vector<ImageOut>& images,
                           DatasetBuildSummary& summary);

struct NearPair {
  size_t a = 0;  // Indices into the images, a < b.
  size_t b = 0;
  int distance = 0;
};

// The pairs of images of different records whose pHashes are at most `max_distance` bits
// apart, ordered by a, then b; none when max_distance < 0.
std::vector<NearPair> FindNearDuplicates(const std::vector<ImageOut>& images, int max_distance);

// ---- dataset_split.cc ----

// Groups images (near duplicates, crops of one record), resolves leaks, splits, and lists
// near duplicates, leaks and drops in the summary. Returns the split per image ("" = dropped).
std::vector<std::string> GroupAndSplit(const std::vector<Record>& records,
                                       const std::vector<ImageOut>& images,
                                       const DatasetBuildOptions& options,
                                       DatasetBuildSummary& summary);

}  // namespace woc::internal::dataset
