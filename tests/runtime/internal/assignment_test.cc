#include "woc/internal/assignment.h"

#include <gtest/gtest.h>
#include <limits>
#include <random>
#include <vector>

#include "woc/runtime/base/error.h"

namespace woc::internal {
namespace {

constexpr double kForbidden = std::numeric_limits<double>::infinity();

struct Best {
  int pairs = 0;
  double cost = 0;
};

// Tries every way of giving each row a distinct column or none: the most pairs, then the least
// cost.
void Search(const Eigen::MatrixXd& cost,
            int row,
            std::vector<bool>& used,
            int pairs,
            double sum,
            Best& best) {
  if (row == cost.rows()) {
    if (pairs > best.pairs || (pairs == best.pairs && sum < best.cost)) best = {pairs, sum};
    return;
  }
  Search(cost, row + 1, used, pairs, sum, best);
  for (int column = 0; column < cost.cols(); ++column) {
    if (used[column] || cost(row, column) == kForbidden) continue;
    used[column] = true;
    Search(cost, row + 1, used, pairs + 1, sum + cost(row, column), best);
    used[column] = false;
  }
}

Best BruteForce(const Eigen::MatrixXd& cost) {
  Best best;
  std::vector<bool> used(static_cast<size_t>(cost.cols()), false);
  Search(cost, 0, used, 0, 0, best);
  return best;
}

// The pairing is consistent both ways, uses only allowed entries, and its totals are right.
void ExpectValid(const Eigen::MatrixXd& cost, const Assignment& result) {
  ASSERT_EQ(result.column_of_row.size(), static_cast<size_t>(cost.rows()));
  ASSERT_EQ(result.row_of_column.size(), static_cast<size_t>(cost.cols()));
  int pairs = 0;
  double sum = 0;
  for (int row = 0; row < cost.rows(); ++row) {
    const int column = result.column_of_row[row];
    if (column < 0) continue;
    ASSERT_LT(column, cost.cols());
    EXPECT_EQ(result.row_of_column[column], row);
    EXPECT_NE(cost(row, column), kForbidden) << "row " << row << " column " << column;
    ++pairs;
    sum += cost(row, column);
  }
  int paired_columns = 0;
  for (const int row : result.row_of_column) paired_columns += row >= 0 ? 1 : 0;
  EXPECT_EQ(paired_columns, pairs);
  EXPECT_EQ(result.pairs, pairs);
  EXPECT_NEAR(result.cost, sum, 1e-9);
}

TEST(AssignmentTest, MatchesBruteForceOnRandomGatedMatrices) {
  std::mt19937 random(20240614);
  std::uniform_int_distribution<int> side(0, 6);
  std::uniform_real_distribution<double> value(-2.0, 10.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 3000; ++trial) {
    const int rows = side(random);
    const int columns = side(random);
    const double forbidden_share = unit(random);  // From nearly open to nearly all gated.
    Eigen::MatrixXd cost(rows, columns);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < columns; ++c) {
        // Some integer costs, so that ties between pairings occur.
        const double v = trial % 3 == 0 ? std::floor(value(random) / 3) : value(random);
        cost(r, c) = unit(random) < forbidden_share ? kForbidden : v;
      }
    }
    const Assignment result = SolveAssignment(cost);
    SCOPED_TRACE(::testing::Message()
                 << "trial " << trial << ", " << rows << "x" << columns << ":\n"
                 << cost);
    ExpectValid(cost, result);
    const Best best = BruteForce(cost);
    EXPECT_EQ(result.pairs, best.pairs);
    EXPECT_NEAR(result.cost, best.cost, 1e-9);
  }
}

TEST(AssignmentTest, PrefersMorePairsOverACheaperSinglePair) {
  // Row 0 alone on column 0 costs 0.1, but then row 1 (which may only use column 0) is left out.
  Eigen::MatrixXd cost(2, 2);
  cost << 0.1, 5.0, 1.0, kForbidden;
  const Assignment result = SolveAssignment(cost);
  EXPECT_EQ(result.pairs, 2);
  EXPECT_EQ(result.column_of_row, (std::vector<int>{1, 0}));
  EXPECT_DOUBLE_EQ(result.cost, 6.0);
}

TEST(AssignmentTest, EmptyAndFullyForbiddenMatricesPairNothing) {
  EXPECT_EQ(SolveAssignment(Eigen::MatrixXd(0, 3)).row_of_column, (std::vector<int>{-1, -1, -1}));
  EXPECT_EQ(SolveAssignment(Eigen::MatrixXd(2, 0)).column_of_row, (std::vector<int>{-1, -1}));
  const Assignment none = SolveAssignment(Eigen::MatrixXd::Constant(3, 2, kForbidden));
  EXPECT_EQ(none.pairs, 0);
  EXPECT_EQ(none.column_of_row, (std::vector<int>{-1, -1, -1}));
}

TEST(AssignmentTest, ANanCostIsABug) {
  Eigen::MatrixXd cost(1, 1);
  cost << std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(SolveAssignment(cost), InternalError);
}

}  // namespace
}  // namespace woc::internal
