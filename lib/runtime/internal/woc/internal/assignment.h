// A global assignment of rows to columns on a cost matrix (the tracker pairs tracks with
// detections with it). Internal: not installed (see ARCHITECTURE.md, "Internal support").
#pragma once

#include <Eigen/Core>
#include <vector>

namespace woc::internal {

struct Assignment {
  std::vector<int> column_of_row;  // Per row its column, -1 when the row is left unpaired.
  std::vector<int> row_of_column;  // Per column its row, -1 when the column is left unpaired.
  int pairs = 0;                   // Rows (= columns) paired.
  double cost = 0;                 // Sum of the paired entries.
};

// Pairs the rows of a rows x columns cost matrix with its columns, each row with at most one
// column and each column with at most one row, using only entries that are not +infinity (an
// infinite entry forbids that pair, e.g. outside a gate). Of all such pairings it returns one
// with the most pairs and, among those, the least total cost. Costs may be negative. The matrix
// may be empty or rectangular either way. Runs in O(n^2 m) time for n = min(rows, columns) and
// m = max(rows, columns). A NaN or -infinity entry is a caller's bug (WOC_CHECK).
Assignment SolveAssignment(const Eigen::MatrixXd& cost);

}  // namespace woc::internal
