// The check every per-shape operator layer makes of a stacked batch: the shapes' rows tile the
// features' rows exactly, in order (private to src/nn/).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <string>
#include <vector>

#include "gfm/util/error.h"

namespace gfm::nn::detail {

// shapes: each with `begin` and an operator pointer `op(s)` whose rows() is the shape's row
// count. Throws InputError, with `who` first, on a missing operator, a gap or overlap, or a
// total that is not `rows`.
template <typename Rows, typename Op>
void check_rows_tile(const char* who, const std::vector<Rows>& shapes, Eigen::Index rows, Op op) {
  Eigen::Index next = 0;
  for (const Rows& s : shapes) {
    if (!op(s)) throw InputError(std::string(who) + ": a shape without its operator");
    if (s.begin != next) throw InputError(std::string(who) + ": the shapes' rows do not tile the features in order");
    next += op(s)->rows();
  }
  if (next != rows)
    throw InputError(std::string(who) + ": the shapes cover " + std::to_string(next) + " rows, the features have " +
                     std::to_string(rows));
}

// Y (+)= S X for a row-major sparse S, over an OpenMP team in blocks of rows of Y when the
// product is large enough. Each row of Y is one thread's sum over its row of S, in the row's
// order, so the bits do not depend on the number of threads.
template <typename Sparse, typename XD, typename YD>
void sparse_rows_product(Eigen::MatrixBase<YD>& Y, const Sparse& S, const Eigen::MatrixBase<XD>& X, bool accumulate) {
  const Eigen::Index rows = S.rows();
  constexpr Eigen::Index kBlock = 256;
  const Eigen::Index blocks = (rows + kBlock - 1) / kBlock;
#pragma omp parallel for schedule(static) if (static_cast <double>(S.nonZeros()) * X.cols() > 2e5)
  for (Eigen::Index b = 0; b < blocks; ++b) {
    const Eigen::Index r0 = b * kBlock, len = std::min(kBlock, rows - r0);
    if (accumulate)
      Y.middleRows(r0, len).noalias() += S.middleRows(r0, len) * X;
    else
      Y.middleRows(r0, len).noalias() = S.middleRows(r0, len) * X;
  }
}

}  // namespace gfm::nn::detail
