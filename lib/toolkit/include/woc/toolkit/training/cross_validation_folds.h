// Cross-validation folds for training: each row's held-out fold, dealt by row within each class
// or by whole groups (the source photos), from a seed alone, so the folds are the same on every
// machine and standard library.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace woc {

// The fold (0 .. folds-1) of each row: each class's rows are shuffled with the seed and dealt
// round-robin, continuing where the previous class stopped, so folds differ in size by at most
// one row and in each class's count by at most one.
std::vector<int> StratifiedFolds(const std::vector<int>& labels,
                                 int num_classes,
                                 int folds,
                                 uint64_t seed);

// The fold (0 .. folds-1) of each row with every row of a group in one fold; a row of group ""
// is a group of its own, and when no row has a group the result is StratifiedFolds'. The groups
// are shuffled with the seed, sorted by size (largest first, ties in shuffled order) and each is
// given to the fold where it least raises the squared deviation of the folds' class counts from
// their targets (a class's rows / folds), each class weighted by 1 / target^2 so a small class
// counts as much as a large one; ties go to the fold with fewer rows, then the lower index. For
// groups of one class each, a class's counts in two folds then differ by at most its largest
// group; a fold stays empty only when there are fewer groups than folds, and a class with fewer
// groups than folds is missing from some folds (TrainLinearSvm refuses that; GroupsPerClass
// counts them). WOC_CHECKs equal lengths and labels in 0 .. num_classes-1.
std::vector<int> StratifiedGroupFolds(const std::vector<int>& labels,
                                      const std::vector<std::string>& groups,
                                      int num_classes,
                                      int folds,
                                      uint64_t seed);

// For each class, the number of distinct groups holding a row of it (a row of group "" counts
// as a group of its own).
std::vector<int64_t> GroupsPerClass(const std::vector<int>& labels,
                                    const std::vector<std::string>& groups,
                                    int num_classes);

// The groups rows are dealt by: the distinct groups, a row of group "" counting as one of its
// own; 0 when no row has a group (the folds are then dealt by row).
int64_t CountFoldGroups(const std::vector<std::string>& groups);

}  // namespace woc
