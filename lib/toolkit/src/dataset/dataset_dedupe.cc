// Duplicates: identical images dropped, near-duplicate pairs found for the split to group.
#include "dataset/dataset_build_internal.h"

#include "woc/toolkit/dataset/hamming_index.h"

namespace woc::internal::dataset {

void RemoveExactDuplicates(const std::vector<Record>& records,
                           std::vector<ImageOut>& images,
                           DatasetBuildSummary& summary) {
  std::map<std::string, size_t> first_with_hash;
  std::vector<ImageOut> kept;
  for (ImageOut& image : images) {
    const auto [it, inserted] = first_with_hash.emplace(image.sha256, kept.size());
    if (inserted) {
      kept.push_back(std::move(image));
      continue;
    }
    const ImageOut& original = kept[it->second];
    DuplicatePair pair;
    pair.kept = original.id;
    pair.other = image.id;
    pair.cross_class = ClassOf(records, original) != ClassOf(records, image);
    summary.duplicates.push_back(pair);
    AddDrop(summary,
            image.id,
            ClassOf(records, image),
            DropReason::kDuplicate,
            "same pixels as " + original.id +
                (pair.cross_class ? " (class " + ClassOf(records, original) + ")" : ""));
  }
  images = std::move(kept);
}

std::vector<NearPair> FindNearDuplicates(const std::vector<ImageOut>& images, int max_distance) {
  std::vector<NearPair> near;
  if (max_distance < 0) return near;
  std::vector<uint64_t> hashes;
  hashes.reserve(images.size());
  for (const ImageOut& image : images) hashes.push_back(image.phash);
  for (const HammingPair& pair : FindHammingPairs(hashes, max_distance)) {
    // The crops of one record share a group anyway; a pair of them says nothing.
    if (images[pair.first].record == images[pair.second].record) continue;
    near.push_back({pair.first, pair.second, pair.distance});
  }
  return near;
}

}  // namespace woc::internal::dataset
