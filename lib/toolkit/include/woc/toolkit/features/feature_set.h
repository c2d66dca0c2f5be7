// Labelled feature vectors in memory: what a feature cache holds and what training and
// evaluation consume.
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "woc/runtime/features/feature_extractor.h"
#include "woc/toolkit/dataset/image_dataset.h"

namespace woc {

struct FeatureRow {
  std::string id;      // Stable image id (from the dataset index, or the relative path).
  std::string path;    // Image path relative to the dataset root.
  int label = -1;      // Index into FeatureSet::class_names.
  std::string split;   // "train", "test", "validation", or "" when the dataset has no split.
  std::string sha256;  // SHA-256 of the image file the features came from.
  // Source photo (image_dataset.h); "" = a group of its own. Cross-validation keeps a group in
  // one fold, so a row derived from another (a mirrored crop) must carry its original's group.
  std::string group;
  // "" for the row of a dataset image; for a derived row, the augmentation that made it ("flip":
  // the mirror image of row OriginalImageId(id, augmentation), image_dataset.h). Derived rows
  // are training rows only: cross-validation never holds them out, evaluation skips them.
  std::string augmentation;
};

struct FeatureSet {
  FeatureIdentity identity;              // Which features these are.
  std::vector<std::string> class_names;  // Label i is class_names[i].
  cv::Mat features;                      // rows.size() x identity.dimension, CV_32F.
  std::vector<FeatureRow> rows;          // rows[i] describes features.row(i).
  // The int8 ranges of the network that computed int8 features (the identity names its
  // digest); nullopt for FP32 features and HOG.
  std::optional<Int8Calibration> int8;

  size_t size() const { return rows.size(); }
};

// "'test' x 120, 'train' x 240": the splits present and their row counts, for messages; "no
// rows" for an empty set.
std::string DescribeSplits(const FeatureSet& set);

// How many rows have a group, and how many distinct groups they form.
struct GroupCount {
  size_t rows_with_group = 0;
  size_t groups = 0;
};
GroupCount CountGroups(const std::vector<FeatureRow>& rows);

// How many rows are derived rows (augmentation not "").
size_t CountAugmented(const std::vector<FeatureRow>& rows);

// Throws InputError naming `source` when `augmentation` is not kNone and no row of `set` is one
// of its derived rows: training asked for mirror rows (train --augment flip) that the cache was
// made without, and would otherwise train without them as if asked for nothing.
void RequireDerivedRows(const FeatureSet& set,
                        Augmentation augmentation,
                        const std::string& source);

// The rows whose split equals `split`, in order, with their features copied.
FeatureSet SelectSplit(const FeatureSet& set, const std::string& split);

// Throws InputError when the set is inconsistent: feature matrix not CV_32F or not
// rows.size() x identity.dimension, a label outside class_names, a non-finite value (naming the
// row id and column). `source` names the file the set came from, for the message.
void CheckFeatureSet(const FeatureSet& set, const std::string& source);

}  // namespace woc
