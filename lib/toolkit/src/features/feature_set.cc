#include "woc/toolkit/features/feature_set.h"

#include <cmath>
#include <map>
#include <unordered_set>

#include "woc/runtime/base/error.h"

namespace woc {

FeatureSet SelectSplit(const FeatureSet& set, const std::string& split) {
  FeatureSet selected;
  selected.identity = set.identity;
  selected.int8 = set.int8;
  selected.class_names = set.class_names;
  std::vector<int> indices;
  for (size_t i = 0; i < set.rows.size(); ++i) {
    if (set.rows[i].split == split) indices.push_back(static_cast<int>(i));
  }
  selected.features.create(static_cast<int>(indices.size()), set.features.cols, CV_32F);
  for (size_t k = 0; k < indices.size(); ++k) {
    set.features.row(indices[k]).copyTo(selected.features.row(static_cast<int>(k)));
    selected.rows.push_back(set.rows[indices[k]]);
  }
  return selected;
}

void CheckFeatureSet(const FeatureSet& set, const std::string& source) {
  if (set.features.type() != CV_32F && !set.rows.empty()) {
    throw InputError(ExpectedFound("float32 features", "another element type"), {source});
  }
  if (static_cast<size_t>(set.features.rows) != set.rows.size() ||
      (!set.rows.empty() && set.features.cols != set.identity.dimension)) {
    throw InputError(ExpectedFound(std::to_string(set.rows.size()) + " x " +
                                       std::to_string(set.identity.dimension) + " features",
                                   std::to_string(set.features.rows) + " x " +
                                       std::to_string(set.features.cols)),
                     {source});
  }
  for (size_t i = 0; i < set.rows.size(); ++i) {
    const FeatureRow& row = set.rows[i];
    if (row.label < 0 || static_cast<size_t>(row.label) >= set.class_names.size()) {
      throw InputError(ExpectedFound("a label below " + std::to_string(set.class_names.size()),
                                     std::to_string(row.label)),
                       {source, 0, "row '" + row.id + "'"});
    }
    const float* values = set.features.ptr<float>(static_cast<int>(i));
    for (int j = 0; j < set.features.cols; ++j) {
      if (!std::isfinite(values[j])) {
        throw InputError(
            "feature " + std::to_string(j) + " is not finite (" + std::to_string(values[j]) + ")",
            {source, 0, "row '" + row.id + "'"});
      }
    }
  }
}

GroupCount CountGroups(const std::vector<FeatureRow>& rows) {
  GroupCount count;
  std::unordered_set<std::string> groups;
  for (const FeatureRow& row : rows) {
    if (row.group.empty()) continue;
    ++count.rows_with_group;
    groups.insert(row.group);
  }
  count.groups = groups.size();
  return count;
}

size_t CountAugmented(const std::vector<FeatureRow>& rows) {
  size_t count = 0;
  for (const FeatureRow& row : rows) count += row.augmentation.empty() ? 0 : 1;
  return count;
}

void RequireDerivedRows(const FeatureSet& set,
                        Augmentation augmentation,
                        const std::string& source) {
  if (augmentation == Augmentation::kNone) return;
  const std::string name(ToString(augmentation));
  for (const FeatureRow& row : set.rows) {
    if (row.augmentation == name) return;
  }
  throw InputError("--augment " + name + ": the cache has no " + name +
                       " rows (mirror images) to train on; make them with woc features DATASET "
                       "--out CACHE --augment " +
                       name + ", or train without --augment",
                   {source});
}

std::string DescribeSplits(const FeatureSet& set) {
  std::map<std::string, int> counts;
  for (const FeatureRow& row : set.rows) ++counts[row.split];
  std::string list;
  for (const auto& [split, count] : counts) {
    list += (list.empty() ? "" : ", ") + ("'" + split + "' x " + std::to_string(count));
  }
  return list.empty() ? "no rows" : list;
}

}  // namespace woc
