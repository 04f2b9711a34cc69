// A check that a matrix holds only finite numbers, for the stages where a NaN or an Inf
// would otherwise turn silently into a wrong map (a nearest-neighbour search never prefers
// a NaN distance, so every query would go to vertex 0).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <string>

#include "gfm/util/error.h"

namespace gfm {

// Throws NumericalError naming `what` and the first non-finite entry.
template <class Derived>
void require_finite(const Eigen::DenseBase<Derived>& X, const std::string& what) {
  for (Eigen::Index j = 0; j < X.cols(); ++j)
    for (Eigen::Index i = 0; i < X.rows(); ++i)
      if (!std::isfinite(X(i, j)))
        throw NumericalError(what + " holds a non-finite value (" + std::to_string(X(i, j)) + ") at row " +
                             std::to_string(i) + ", column " + std::to_string(j));
}

}  // namespace gfm
