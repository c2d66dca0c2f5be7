#include "woc/internal/assignment.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "woc/runtime/base/error.h"

namespace woc::internal {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// Successive shortest augmenting paths with dual potentials (the augmentation phase of
// Jonker-Volgenant) on a matrix with no more rows than columns, so every row ends up paired.
// `work` holds no infinities: the caller has priced forbidden pairs high instead.
class ShortestPathSolver {
 public:
  explicit ShortestPathSolver(const Eigen::MatrixXd& work)
      : work_(work),
        rows_(static_cast<int>(work.rows())),
        columns_(static_cast<int>(work.cols())),
        row_potential_(rows_, 0),
        column_potential_(columns_, 0),
        column_of_row_(rows_, -1),
        row_of_column_(columns_, -1) {}

  std::vector<int> Solve() {
    for (int row = 0; row < rows_; ++row) AddRow(row);
    return column_of_row_;
  }

 private:
  // Reduced cost: never negative (up to rounding) and zero on every pair already made.
  double Reduced(int row, int column) const {
    return work_(row, column) - row_potential_[row] - column_potential_[column];
  }

  // Dijkstra from the unpaired `start` row over alternating paths (any edge into a column, then
  // the paired edge back out of it) until a free column is reached; then the potentials are
  // moved so that path is tight and the pairs along it are flipped.
  void AddRow(int start) {
    std::vector<double> reach(columns_, kInfinity);  // Shortest reduced path to each column.
    std::vector<int> reached_from(columns_, -1);     // The row that path enters the column from.
    std::vector<bool> settled(columns_, false);
    std::vector<int> settled_order;
    int row = start;
    double row_distance = 0;
    int free_column = -1;
    while (free_column < 0) {
      int nearest = -1;
      for (int column = 0; column < columns_; ++column) {
        if (settled[column]) continue;
        const double distance = row_distance + Reduced(row, column);
        if (distance < reach[column]) {
          reach[column] = distance;
          reached_from[column] = row;
        }
        if (nearest < 0 || reach[column] < reach[nearest]) nearest = column;
      }
      settled[nearest] = true;
      settled_order.push_back(nearest);
      if (row_of_column_[nearest] < 0) {
        free_column = nearest;
      } else {
        row = row_of_column_[nearest];
        row_distance = reach[nearest];
      }
    }
    // Rows in the search tree are `start` (distance 0) and the partners of the settled columns
    // (the distance of their column); shifting each by the slack to the free column keeps every
    // reduced cost non-negative and makes the path and the existing pairs zero.
    const double total = reach[free_column];
    row_potential_[start] += total;
    for (const int column : settled_order) {
      const double slack = total - reach[column];
      column_potential_[column] -= slack;
      if (column != free_column) row_potential_[row_of_column_[column]] += slack;
    }
    for (int column = free_column; column >= 0;) {
      const int from = reached_from[column];
      const int previous = column_of_row_[from];
      column_of_row_[from] = column;
      row_of_column_[column] = from;
      column = (from == start) ? -1 : previous;
    }
  }

  const Eigen::MatrixXd& work_;
  const int rows_;
  const int columns_;
  std::vector<double> row_potential_;
  std::vector<double> column_potential_;
  std::vector<int> column_of_row_;
  std::vector<int> row_of_column_;
};

}  // namespace

Assignment SolveAssignment(const Eigen::MatrixXd& cost) {
  Assignment result;
  result.column_of_row.assign(static_cast<size_t>(cost.rows()), -1);
  result.row_of_column.assign(static_cast<size_t>(cost.cols()), -1);
  double lowest = kInfinity;
  double highest = -kInfinity;
  for (Eigen::Index r = 0; r < cost.rows(); ++r) {
    for (Eigen::Index c = 0; c < cost.cols(); ++c) {
      const double value = cost(r, c);
      WOC_CHECK(!std::isnan(value) && value != -kInfinity,
                "assignment costs must be numbers or +infinity");
      if (value == kInfinity) continue;
      lowest = std::min(lowest, value);
      highest = std::max(highest, value);
    }
  }
  if (lowest == kInfinity) return result;

  // The solver pairs every row of a matrix that is not taller than wide, so it works on the
  // transpose of a tall matrix. A forbidden pair is priced above any sum of allowed ones: with
  // allowed costs shifted into [0, range], n pairs cost at most n * range < forbidden, so the
  // cheapest complete pairing uses as few forbidden pairs as possible (the most allowed pairs),
  // and among those the least allowed cost; the shift is the same for every pairing with the
  // same number of pairs, so it does not change which one wins.
  const bool transposed = cost.rows() > cost.cols();
  const Eigen::MatrixXd oriented = transposed ? Eigen::MatrixXd(cost.transpose()) : cost;
  const double range = highest - lowest;
  const double forbidden = (static_cast<double>(oriented.rows()) + 1) * (range + 1);
  const Eigen::MatrixXd work = oriented.unaryExpr(
      [&](double value) { return value == kInfinity ? forbidden : value - lowest; });
  const std::vector<int> column_of_row = ShortestPathSolver(work).Solve();

  for (size_t i = 0; i < column_of_row.size(); ++i) {
    const int j = column_of_row[i];
    const double value = oriented(static_cast<Eigen::Index>(i), j);
    if (value == kInfinity) continue;
    const int row = transposed ? j : static_cast<int>(i);
    const int column = transposed ? static_cast<int>(i) : j;
    result.column_of_row[static_cast<size_t>(row)] = column;
    result.row_of_column[static_cast<size_t>(column)] = row;
    ++result.pairs;
    result.cost += value;
  }
  return result;
}

}  // namespace woc::internal
