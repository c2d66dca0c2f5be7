// A labelled image dataset on disk, read into a list of images: what `woc features` extracts
// features from.
//
// Three forms are read:
//  * the dataset index `ROOT/index.jsonl` that `woc dataset build` writes: one JSON object per
//    line with at least "id", "class", "split", "path" (relative to ROOT) and "sha256", and
//    optionally "group" (a string: the source photo the image was cut from; below);
//  * class folders `ROOT/CLASS/*` (no split: every image's split is "");
//  * split folders `ROOT/SPLIT/CLASS/*`, as in ../shared/realdata/crops (train/test).
// In the folder forms an image is a file whose extension is one of ImageDatasetOptions::
// extensions (case-insensitive); other files and names starting with '.' are ignored, and an
// image's id is its path relative to ROOT with '/' separators.
//
// Groups: crops cut from one source photo share a group, so that cross-validation keeps them in
// one fold (svm_training.h) instead of testing on a near-copy of a training crop. An image's
// group comes from the index's "group" field or from a groups file (ImageDatasetOptions::
// groups_file), which works with every form; "" means no group: the image is a group of its own.
// A derived row (a mirrored crop, an augmentation) belongs in its original's group.
//
// Augmentation: with ImageDatasetOptions::augmentation kFlip, every image is followed by a
// virtual twin, its mirror image: id "<id>#flip", the same file, SHA-256, class, split and group,
// and DatasetImage::augmentation "flip"; the feature computation mirrors the decoded pixels
// (left-right). Twins are ordinary rows of a feature cache (keyed by id), so incremental
// updates, the journal, shards and merges treat them like any image. They are training rows
// only: training (svm_training.h) ties each to its original's cross-validation fold and never
// scores it, and evaluation skips them.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace woc {

enum class DatasetLayout {
  kAuto,               // Index when ROOT/index.jsonl exists, else the folder form found.
  kIndex,              // ROOT/index.jsonl.
  kClassFolders,       // ROOT/CLASS/*.
  kSplitClassFolders,  // ROOT/SPLIT/CLASS/*.
};

// "auto", "index", "class-folders", "split-class-folders".
std::string_view ToString(DatasetLayout layout);
// The inverse of ToString; throws UsageError listing the valid names.
DatasetLayout DatasetLayoutFromString(std::string_view text);

// Derived images made from each image's file (see the top of this file).
enum class Augmentation {
  kNone,  // The images only.
  kFlip,  // Each image and its mirror image ("<id>#flip").
};

// "none", "flip". An augmented row's FeatureRow::augmentation is this name ("" for none).
std::string_view ToString(Augmentation augmentation);
// The inverse of ToString; throws UsageError listing the valid names.
Augmentation AugmentationFromString(std::string_view text);
// The id of the twin of image `id`: "<id>#<name>" ("<id>#flip"); `id` itself for kNone.
std::string AugmentedImageId(const std::string& id, Augmentation augmentation);
// The id of the image a twin was made from: `id` without its "#<augmentation>" suffix, or ""
// when it has none (not a twin's id). `id` itself for augmentation "".
std::string OriginalImageId(const std::string& id, std::string_view augmentation);

struct ImageDatasetOptions {
  DatasetLayout layout = DatasetLayout::kAuto;  // Which form to read; kAuto detects it.
  // Class order (label i = class_names[i]); empty = the classes found, sorted by name. When
  // given, an image of a class not in the list is an error.
  std::vector<std::string> class_names;
  // File extensions (lower case, with the dot) that count as images in the folder forms.
  std::vector<std::string> extensions = {
      ".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm"};
  // A CSV file (csv_reader.h) giving images their group; empty = none. Its header names a
  // "path" column and a "group" column (or, when it has none, a "photo" column). A path is
  // relative to the CSV file's folder (or absolute) and names an image by its lexically normal
  // absolute path, as ../shared/realdata/crops.csv names the images of crops/. An empty group
  // cell gives no group. Rows naming no image of the dataset are counted, not refused; images
  // the file does not list keep the index's group or "" and are counted too.
  std::filesystem::path groups_file;
  Augmentation augmentation = Augmentation::kNone;  // Twins to add (see the top of this file).

  // Throws UsageError for duplicate or empty class names or a malformed extension.
  void Check() const;
};

struct DatasetImage {
  std::string id;              // Stable id: from the index, or the relative path.
  std::string relative_path;   // Path relative to the dataset root, '/'-separated.
  std::string class_name;      // Class of the image.
  int label = -1;              // Index into ImageDataset::class_names.
  std::string split;           // "train", "test", ... or "" when the dataset has no split.
  std::filesystem::path path;  // Absolute path of the image file.
  std::string sha256;          // SHA-256 from the index (lower case); "" in the folder forms.
  std::string group;           // Source photo (see the top of this file); "" = its own group.
  // "" for an image of the dataset; for a twin, how it is derived from its file ("flip": the
  // decoded pixels mirrored left-right).
  std::string augmentation;
};

// What a groups file matched (ImageDatasetOptions::groups_file).
struct DatasetGroupsFile {
  std::filesystem::path path;       // Absolute path of the file; empty when none was given.
  std::string column;               // The column the groups came from: "group" or "photo".
  size_t rows = 0;                  // Data rows in the file.
  size_t paths_not_in_dataset = 0;  // Distinct paths of the file naming no image of the dataset.
  size_t images_listed = 0;         // Images of the dataset the file lists.
  size_t images_unlisted = 0;       // Images of the dataset the file does not list.
};

struct ImageDataset {
  std::filesystem::path root;                   // Absolute path of the dataset root.
  DatasetLayout layout = DatasetLayout::kAuto;  // The form that was read (never kAuto).
  std::vector<std::string> class_names;         // Label i is class_names[i].
  std::vector<DatasetImage> images;             // Sorted by id (byte-wise), twins included.
  DatasetGroupsFile groups_file;                // What the groups file gave, if one was read.
};

// Reads the dataset at `root`. Throws IoError when `root`, the index or the groups file cannot
// be read, and InputError naming the file (and line for the index and the groups file) for an
// empty dataset, a mixed or unrecognised folder layout, an image of an unlisted class, a
// malformed index record or duplicate ids; and for a groups file without a "path" column or
// without a "group" or "photo" column, a malformed CSV (csv_reader.h), an empty path, a path
// listed twice with different groups, or a group that differs from the index's "group" for the
// same image; and, with an augmentation, for an image whose id is that of another image's twin
// ("a.png#flip" beside "a.png"). Image files are not opened: an index entry whose file is
// missing is found when the features are computed.
ImageDataset ReadImageDataset(const std::filesystem::path& root,
                              const ImageDatasetOptions& options = {});

// One record of an index.jsonl, as written by the dataset builder.
struct DatasetIndexRecord {
  int64_t line = 0;        // 1-based line in the index.
  std::string id;          // Non-empty.
  std::string class_name;  // "class"; non-empty.
  std::string split;       // May be "".
  std::string path;        // Relative, inside the root: no "..", not absolute.
  std::string sha256;      // 64 hex digits, lower-cased.
  std::string group;       // "group" when present (a string), else "".
};

// Parses the text of an index.jsonl. Blank lines are skipped; other fields of a record are
// ignored. Throws InputError with ErrorContext{source, line} for a line that is not a JSON
// object, a missing or mistyped field (a "group" that is present but not a string, too), an
// unsafe path or a malformed SHA-256, and for an id or path that appears twice (naming both
// lines). Never throws anything else on any input.
std::vector<DatasetIndexRecord> ParseDatasetIndex(std::string_view text, const std::string& source);

// Reads an index.jsonl as ParseDatasetIndex parses one, streamed line by line (memory is one
// line of at most 1 MiB plus the records). Throws IoError for a file that cannot be read or is
// not a regular file, InputError as ParseDatasetIndex does and for a longer line.
std::vector<DatasetIndexRecord> ReadDatasetIndex(const std::filesystem::path& index_path);

}  // namespace woc
