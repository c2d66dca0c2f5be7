// The split: groups of images that must share a split (crops of one record, near duplicates),
// leaks between manifest splits resolved, and each group assigned a split.
#include <algorithm>
#include <cmath>
#include <numeric>

#include "dataset/dataset_build_internal.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/sha256.h"

namespace woc {
namespace internal::dataset {
namespace {

// Shares `total` among weights in proportion (largest remainder; ties to the earlier entry).
// Never gives an entry more than its weight when total <= the sum of the weights.
std::vector<size_t> Apportion(size_t total, const std::vector<size_t>& weights) {
  const size_t sum = std::accumulate(weights.begin(), weights.end(), size_t{0});
  std::vector<size_t> shares(weights.size(), 0);
  if (sum == 0 || total == 0) return shares;
  std::vector<std::pair<size_t, size_t>> remainders;  // (remainder, index)
  size_t given = 0;
  for (size_t i = 0; i < weights.size(); ++i) {
    shares[i] = total * weights[i] / sum;
    given += shares[i];
    remainders.emplace_back(total * weights[i] % sum, i);
  }
  std::stable_sort(remainders.begin(), remainders.end(), [](const auto& a, const auto& b) {
    return a.first > b.first;
  });
  for (size_t k = 0; given < total && k < remainders.size(); ++k) {
    ++shares[remainders[k].second];
    ++given;
  }
  return shares;
}

// The group of each image, named by its smallest member: crops of one record and near
// duplicates are united.
std::vector<size_t> GroupRoots(const std::vector<ImageOut>& images,
                               const std::vector<NearPair>& near) {
  std::vector<size_t> parent(images.size());
  std::iota(parent.begin(), parent.end(), size_t{0});
  const auto find = [&](size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  // The smaller root wins, so a root is always its group's smallest index.
  const auto unite = [&](size_t a, size_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  };
  std::map<size_t, size_t> first_of_record;
  for (size_t i = 0; i < images.size(); ++i) {
    const auto [it, inserted] = first_of_record.emplace(images[i].record, i);
    if (!inserted) unite(it->second, i);
  }
  for (const NearPair& pair : near) unite(pair.a, pair.b);
  std::vector<size_t> roots(images.size());
  for (size_t i = 0; i < images.size(); ++i) roots[i] = find(i);
  return roots;
}

// One group as a unit to split: it keeps the first of train, validation, test that a member's
// manifest gives; members whose manifest split differs are leaks (marked in `leaked`).
SplitUnit UnitOfGroup(const std::vector<Record>& records,
                      const std::vector<ImageOut>& images,
                      const std::vector<size_t>& members,
                      std::vector<bool>& leaked) {
  std::string winner;
  for (const char* candidate : kSplitPriority) {
    for (const size_t i : members) {
      if (FixedSplit(records, images[i]) == candidate) winner = candidate;
    }
    if (!winner.empty()) break;
  }
  size_t kept = 0;
  for (const size_t i : members) {
    const std::string& fixed = FixedSplit(records, images[i]);
    if (!fixed.empty() && fixed != winner) {
      leaked[i] = true;
      continue;
    }
    ++kept;
  }
  SplitUnit unit;
  unit.key = images[members.front()].id;
  for (const size_t i : members) {
    if (!leaked[i]) {
      unit.key = images[i].id;
      unit.class_name = ClassOf(records, images[i]);
      unit.source = std::string(ToString(records[images[i].record].manifest_record.source));
      break;
    }
  }
  unit.fixed_split = winner;
  unit.size = kept;
  return unit;
}

// The split of each image ("" for a leak or surplus), and the leaks marked.
std::vector<std::string> SplitImages(const std::vector<Record>& records,
                                     const std::vector<ImageOut>& images,
                                     const std::vector<size_t>& roots,
                                     const SplitOptions& options,
                                     std::vector<bool>& leaked) {
  // Groups in order of their smallest member (images are sorted by id).
  std::map<size_t, std::vector<size_t>> groups;
  for (size_t i = 0; i < images.size(); ++i) groups[roots[i]].push_back(i);
  std::vector<SplitUnit> units;
  std::vector<size_t> unit_root;
  for (const auto& [root, members] : groups) {
    units.push_back(UnitOfGroup(records, images, members, leaked));
    unit_root.push_back(root);
  }
  const std::vector<std::string> unit_splits = AssignSplits(units, options);
  std::map<size_t, std::string> split_of_root;
  for (size_t u = 0; u < units.size(); ++u) split_of_root[unit_root[u]] = unit_splits[u];
  std::vector<std::string> split(images.size());
  for (size_t i = 0; i < images.size(); ++i) split[i] = leaked[i] ? "" : split_of_root[roots[i]];
  return split;
}

// Lists each near pair in the summary: as a leak when it made one side a leak, else as a near
// duplicate.
void ReportNearPairs(const std::vector<Record>& records,
                     const std::vector<ImageOut>& images,
                     const std::vector<NearPair>& near,
                     const std::vector<bool>& leaked,
                     const std::vector<std::string>& split,
                     DatasetBuildSummary& summary) {
  for (const NearPair& pair : near) {
    DuplicatePair entry;
    // The kept side of a pair is the one that is not a leak, else the smaller id.
    const bool swap = leaked[pair.a] && !leaked[pair.b];
    const size_t kept = swap ? pair.b : pair.a;
    const size_t other = swap ? pair.a : pair.b;
    entry.kept = images[kept].id;
    entry.other = images[other].id;
    entry.distance = pair.distance;
    entry.cross_class = ClassOf(records, images[kept]) != ClassOf(records, images[other]);
    entry.kept_split = split[kept];
    entry.other_split = split[other];
    if (leaked[other] && !leaked[kept]) {
      entry.other_split = FixedSplit(records, images[other]);
      summary.leaks.push_back(entry);
    } else {
      summary.near_duplicates.push_back(entry);
    }
  }
}

// What a leak was dropped for: its first near duplicate that stayed, else its group.
std::string LeakPartner(const std::vector<ImageOut>& images,
                        const std::vector<NearPair>& near,
                        const std::vector<bool>& leaked,
                        const std::vector<std::string>& split,
                        size_t root,
                        size_t i) {
  const size_t n = images.size();
  for (const NearPair& pair : near) {
    const size_t other = pair.a == i ? pair.b : pair.b == i ? pair.a : n;
    if (other < n && !leaked[other]) {
      return images[other].id + " (" + split[other] + ", distance " +
             std::to_string(pair.distance) + ")";
    }
  }
  return "the group of " + images[root].id;
}

void DropLeaksAndSurplus(const std::vector<Record>& records,
                         const std::vector<ImageOut>& images,
                         const std::vector<NearPair>& near,
                         const std::vector<size_t>& roots,
                         const std::vector<bool>& leaked,
                         const std::vector<std::string>& split,
                         DatasetBuildSummary& summary) {
  for (size_t i = 0; i < images.size(); ++i) {
    const std::string& class_name = ClassOf(records, images[i]);
    if (leaked[i]) {
      AddDrop(summary,
              images[i].id,
              class_name,
              DropReason::kLeak,
              "manifest split " + FixedSplit(records, images[i]) + ", but a near duplicate of " +
                  LeakPartner(images, near, leaked, split, roots[i], i));
    } else if (split[i].empty()) {
      AddDrop(summary,
              images[i].id,
              class_name,
              DropReason::kSurplus,
              "beyond the split counts of class " + class_name);
    }
  }
}

}  // namespace

std::vector<std::string> GroupAndSplit(const std::vector<Record>& records,
                                       const std::vector<ImageOut>& images,
                                       const DatasetBuildOptions& options,
                                       DatasetBuildSummary& summary) {
  const std::vector<NearPair> near = FindNearDuplicates(images, options.near_duplicate_distance);
  const std::vector<size_t> roots = GroupRoots(images, near);
  std::vector<bool> leaked(images.size(), false);
  const std::vector<std::string> split = SplitImages(records, images, roots, options.split, leaked);
  ReportNearPairs(records, images, near, leaked, split, summary);
  DropLeaksAndSurplus(records, images, near, roots, leaked, split, summary);
  return split;
}

}  // namespace internal::dataset

using internal::dataset::Apportion;

void SplitOptions::Check() const {
  if (train_count < 0 || test_count < 0) {
    throw UsageError(
        ExpectedFound("train and test counts of at least 0",
                      std::to_string(train_count) + " and " + std::to_string(test_count)));
  }
  const auto in_range = [](double f) { return f >= 0 && f <= 1; };
  if (!in_range(train_fraction) || !in_range(test_fraction) ||
      train_fraction + test_fraction > 1 + 1e-9) {
    throw UsageError(
        ExpectedFound("train and test fractions in [0, 1] summing to at most 1",
                      NumberText(train_fraction) + " and " + NumberText(test_fraction)));
  }
  if ((train_fraction > 0) != (test_fraction > 0)) {
    throw UsageError(ExpectedFound(
        "both a train and a test fraction (or neither)",
        "only the " + std::string(train_fraction > 0 ? "train" : "test") + " fraction"));
  }
}

std::vector<std::string> AssignSplits(const std::vector<SplitUnit>& units,
                                      const SplitOptions& options) {
  options.Check();
  std::vector<std::string> result(units.size());
  std::map<std::string, std::vector<size_t>> by_class;
  for (size_t i = 0; i < units.size(); ++i) by_class[units[i].class_name].push_back(i);
  const bool fractions = options.train_fraction > 0;
  for (const auto& [class_name, members] : by_class) {
    size_t fixed_train = 0, fixed_test = 0, fixed_total = 0, free_total = 0;
    std::map<std::string, std::vector<size_t>> strata;
    for (const size_t i : members) {
      const SplitUnit& unit = units[i];
      if (!unit.fixed_split.empty()) {
        result[i] = unit.fixed_split;
        fixed_total += unit.size;
        if (unit.fixed_split == "train") fixed_train += unit.size;
        if (unit.fixed_split == "test") fixed_test += unit.size;
      } else if (unit.size > 0) {
        strata[unit.source].push_back(i);
        free_total += unit.size;
      }
    }
    size_t train_total = static_cast<size_t>(options.train_count);
    size_t test_total = static_cast<size_t>(options.test_count);
    if (fractions) {
      const double all = static_cast<double>(fixed_total + free_total);
      train_total = static_cast<size_t>(std::llround(all * options.train_fraction));
      test_total = static_cast<size_t>(std::llround(all * options.test_fraction));
      test_total = std::min(
          test_total, fixed_total + free_total - std::min(train_total, fixed_total + free_total));
    }
    size_t train = train_total > fixed_train ? train_total - fixed_train : 0;
    size_t test = test_total > fixed_test ? test_total - fixed_test : 0;
    if (train + test > free_total) {
      const size_t wanted = train + test;
      train = static_cast<size_t>(
          std::llround(static_cast<double>(free_total) * static_cast<double>(train) / wanted));
      test = free_total - train;
    }
    std::vector<size_t> weights;
    for (const auto& [source, stratum] : strata) {
      size_t size = 0;
      for (const size_t i : stratum) size += units[i].size;
      weights.push_back(size);
    }
    const std::vector<size_t> taken = Apportion(train + test, weights);
    const std::vector<size_t> train_shares = Apportion(train, taken);
    size_t s = 0;
    for (auto& [source, stratum] : strata) {
      std::vector<std::pair<std::string, size_t>> order;
      for (const size_t i : stratum)
        order.emplace_back(Sha256Hex(options.seed + "\n" + units[i].key), i);
      std::sort(order.begin(), order.end());
      size_t train_left = train_shares[s];
      size_t test_left = taken[s] - train_shares[s];
      for (const auto& [hash, i] : order) {
        if (train_left > 0) {
          result[i] = "train";
          train_left -= std::min(train_left, units[i].size);
        } else if (test_left > 0) {
          result[i] = "test";
          test_left -= std::min(test_left, units[i].size);
        }
      }
      ++s;
    }
  }
  return result;
}

}  // namespace woc
