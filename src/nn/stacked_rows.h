// The check every per-shape operator layer makes of a stacked batch: the shapes' rows tile the
// features' rows exactly, in order (private to src/nn/).
#pragma once

#include <Eigen/Core>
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

}  // namespace gfm::nn::detail
