// Farthest-point sampling: a well-spread subset of a point set (vertex positions), chosen
// greedily so that each new point is the one farthest (Euclidean) from those already chosen.
// Sampled ZoomOut (fmaps/zoomout.h) runs its iterations on such a subset of each shape.
#pragma once

#include <Eigen/Core>
#include "gfm/util/error.h"

namespace gfm {

struct FarthestPointSample {
  Eigen::VectorXi indices;  // n: the chosen rows of the point set, in the order chosen
  Eigen::VectorXi owner;    // N: for every point, the position in `indices` of its nearest
                            // chosen point (ties: the one chosen first); owner(indices(i)) = i
                            // unless that point coincides with an earlier choice
  Eigen::VectorXd radius;   // n: radius(i) = the covering radius of the first i + 1 choices,
                            // max over all points of the distance to the nearest of them;
                            // non-increasing, 0 once every point is chosen
};

// Farthest-point sampling of the rows of `points` (N by d, d >= 1), starting from row
// `first`. Chooses min(count, N) rows; each next row is the one whose distance to the
// chosen rows is largest, ties to the lowest index. Runs on the calling thread (so the
// result depends on nothing but the arguments); O(count * N * d). Rows that coincide with a chosen row are
// chosen last, lowest index first. Throws InputError when count < 1, the point
// set is empty or `first` is not one of its rows.
FarthestPointSample farthest_point_sampling(const Eigen::MatrixXd& points, int count, int first = 0);

}  // namespace gfm
