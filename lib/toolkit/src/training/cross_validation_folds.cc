// Fold assignment for cross-validation: by row (StratifiedFolds) or by whole groups
// (StratifiedGroupFolds), the same for a given seed on every standard library.
#include "woc/toolkit/training/cross_validation_folds.h"

#include <algorithm>
#include <random>
#include <set>
#include <unordered_map>

#include "woc/runtime/base/error.h"

namespace woc {
namespace {

// A portable shuffle: std::shuffle's algorithm differs between standard libraries, and the
// folds must be the same everywhere for a given seed.
void DeterministicShuffle(std::vector<int>& values, std::mt19937_64& rng) {
  for (size_t i = values.size(); i > 1; --i) {
    const size_t j = static_cast<size_t>(rng() % i);
    std::swap(values[i - 1], values[j]);
  }
}

// The rows of each group, groups in the order they first appear; a row of group "" is a group
// of its own.
std::vector<std::vector<int>> GroupMembers(const std::vector<std::string>& groups) {
  std::vector<std::vector<int>> members;
  std::unordered_map<std::string, size_t> index;
  for (size_t i = 0; i < groups.size(); ++i) {
    if (groups[i].empty()) {
      members.push_back({static_cast<int>(i)});
      continue;
    }
    const auto [it, inserted] = index.emplace(groups[i], members.size());
    if (inserted) members.emplace_back();
    members[it->second].push_back(static_cast<int>(i));
  }
  return members;
}

bool AnyGroup(const std::vector<std::string>& groups) {
  return std::any_of(groups.begin(), groups.end(), [](const std::string& g) { return !g.empty(); });
}

// Deals whole groups to folds; see StratifiedGroupFolds in the header for the rule.
class GroupDealer {
 public:
  GroupDealer(const std::vector<int>& labels, int num_classes, int folds)
      : labels_(labels),
        k_(num_classes),
        fold_counts_(static_cast<size_t>(folds), std::vector<int64_t>(num_classes, 0)),
        fold_rows_(static_cast<size_t>(folds), 0),
        weight_(num_classes, 0.0),
        target_(num_classes, 0.0) {
    std::vector<int64_t> totals(num_classes, 0);
    for (const int label : labels) ++totals[label];
    for (int c = 0; c < k_; ++c) {
      target_[c] = static_cast<double>(totals[c]) / folds;
      if (totals[c] > 0) weight_[c] = 1.0 / (target_[c] * target_[c]);
    }
  }

  // The fold group `members` goes to; its rows are counted there.
  int Deal(const std::vector<int>& members) {
    std::vector<int64_t> counts(k_, 0);
    for (const int row : members) ++counts[labels_[row]];
    int best = 0;
    double best_cost = 0;
    for (size_t f = 0; f < fold_counts_.size(); ++f) {
      const double cost = Cost(counts, fold_counts_[f]);
      if (f == 0 || cost < best_cost ||
          (cost == best_cost && fold_rows_[f] < fold_rows_[static_cast<size_t>(best)])) {
        best = static_cast<int>(f);
        best_cost = cost;
      }
    }
    for (int c = 0; c < k_; ++c) fold_counts_[static_cast<size_t>(best)][c] += counts[c];
    fold_rows_[static_cast<size_t>(best)] += static_cast<int64_t>(members.size());
    return best;
  }

 private:
  // How much the weighted squared deviation from the targets grows when `counts` join a fold:
  // (n + g - t)^2 - (n - t)^2 = g (2 (n - t) + g) per class.
  double Cost(const std::vector<int64_t>& counts, const std::vector<int64_t>& fold) const {
    double cost = 0;
    for (int c = 0; c < k_; ++c) {
      if (counts[c] == 0) continue;
      const double g = static_cast<double>(counts[c]);
      cost += weight_[c] * g * (2 * (static_cast<double>(fold[c]) - target_[c]) + g);
    }
    return cost;
  }

  const std::vector<int>& labels_;
  const int k_;
  std::vector<std::vector<int64_t>> fold_counts_;  // Per fold, rows per class.
  std::vector<int64_t> fold_rows_;
  std::vector<double> weight_;  // 1 / target^2 per class (0 for a class without rows).
  std::vector<double> target_;  // Rows per class / folds.
};

}  // namespace

std::vector<int> StratifiedFolds(const std::vector<int>& labels,
                                 int num_classes,
                                 int folds,
                                 uint64_t seed) {
  WOC_CHECK(folds >= 1, "folds must be positive");
  std::vector<int> fold(labels.size(), 0);
  std::mt19937_64 rng(seed);
  int next = 0;
  for (int c = 0; c < num_classes; ++c) {
    std::vector<int> members;
    for (size_t i = 0; i < labels.size(); ++i) {
      if (labels[i] == c) members.push_back(static_cast<int>(i));
    }
    DeterministicShuffle(members, rng);
    for (const int row : members) {
      fold[row] = next;
      next = (next + 1) % folds;
    }
  }
  return fold;
}
int64_t CountFoldGroups(const std::vector<std::string>& groups) {
  return AnyGroup(groups) ? static_cast<int64_t>(GroupMembers(groups).size()) : 0;
}

std::vector<int> StratifiedGroupFolds(const std::vector<int>& labels,
                                      const std::vector<std::string>& groups,
                                      int num_classes,
                                      int folds,
                                      uint64_t seed) {
  WOC_CHECK(folds >= 1, "folds must be positive");
  WOC_CHECK(labels.size() == groups.size(), "labels and groups differ in length");
  for (const int label : labels) {
    WOC_CHECK(label >= 0 && label < num_classes, "label out of range");
  }
  // Dealt by row as before when nothing is grouped, so results without groups do not change.
  if (!AnyGroup(groups)) return StratifiedFolds(labels, num_classes, folds, seed);
  const std::vector<std::vector<int>> members = GroupMembers(groups);
  std::vector<int> order(members.size());
  for (size_t g = 0; g < order.size(); ++g) order[g] = static_cast<int>(g);
  std::mt19937_64 rng(seed);
  DeterministicShuffle(order, rng);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return members[static_cast<size_t>(a)].size() > members[static_cast<size_t>(b)].size();
  });
  GroupDealer dealer(labels, num_classes, folds);
  std::vector<int> fold(labels.size(), 0);
  for (const int g : order) {
    const int f = dealer.Deal(members[static_cast<size_t>(g)]);
    for (const int row : members[static_cast<size_t>(g)]) fold[static_cast<size_t>(row)] = f;
  }
  return fold;
}

std::vector<int64_t> GroupsPerClass(const std::vector<int>& labels,
                                    const std::vector<std::string>& groups,
                                    int num_classes) {
  WOC_CHECK(labels.size() == groups.size(), "labels and groups differ in length");
  std::vector<int64_t> count(num_classes, 0);
  for (const std::vector<int>& members : GroupMembers(groups)) {
    std::set<int> classes;
    for (const int row : members) classes.insert(labels[static_cast<size_t>(row)]);
    for (const int c : classes) {
      WOC_CHECK(c >= 0 && c < num_classes, "label out of range");
      ++count[c];
    }
  }
  return count;
}
}  // namespace woc
