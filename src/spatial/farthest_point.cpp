#include "gfm/spatial/farthest_point.h"
#include "gfm/util/error.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace gfm {

FarthestPointSample farthest_point_sampling(const Eigen::MatrixXd& points, int count, int first) {
  const Eigen::Index N = points.rows();
  if (N == 0 || points.cols() == 0) throw InputError("farthest_point_sampling: no points");
  if (count < 1)
    throw InputError("farthest_point_sampling: count must be positive (got " + std::to_string(count) + ")");
  if (first < 0 || first >= N)
    throw InputError("farthest_point_sampling: first point " + std::to_string(first) + " out of range [0, " +
                     std::to_string(N) + ")");
  const int n = static_cast<int>(std::min<Eigen::Index>(count, N));
  FarthestPointSample s;
  s.indices.resize(n);
  s.radius.resize(n);
  s.owner = Eigen::VectorXi::Constant(N, -1);
  // d2(j): squared distance of point j to its nearest chosen point so far. One thread: the
  // loop over the points is short (~0.1 ms at 100k), and a parallel region per choice costs
  // more than that on a loaded machine; callers sample several shapes side by side instead.
  Eigen::VectorXd d2 = Eigen::VectorXd::Constant(N, std::numeric_limits<double>::infinity());
  std::vector<char> chosen(static_cast<size_t>(N), 0);
  const Eigen::Index d = points.cols();
  std::vector<const double*> col(static_cast<size_t>(d));
  for (Eigen::Index c = 0; c < d; ++c) col[static_cast<size_t>(c)] = points.col(c).data();
  std::vector<double> p(static_cast<size_t>(d));
  Eigen::Index next = first;
  for (int i = 0; i < n; ++i) {
    s.indices(i) = static_cast<int>(next);
    chosen[static_cast<size_t>(next)] = 1;
    for (Eigen::Index c = 0; c < d; ++c) p[static_cast<size_t>(c)] = points(next, c);
    // The covering radius (largest d2 over all points) and the next choice (largest d2 among
    // the points not chosen yet, lowest index on ties).
    double cover = 0, far = -1;
    next = -1;
    for (Eigen::Index j = 0; j < N; ++j) {
      double dj = 0;
      for (Eigen::Index c = 0; c < d; ++c) {
        const double t = col[static_cast<size_t>(c)][j] - p[static_cast<size_t>(c)];
        dj += t * t;
      }
      if (dj < d2(j)) {
        d2(j) = dj;
        s.owner(j) = i;
      }
      if (d2(j) > cover) cover = d2(j);
      if (!chosen[static_cast<size_t>(j)] && d2(j) > far) {
        far = d2(j);
        next = j;
      }
    }
    s.radius(i) = std::sqrt(cover);
  }
  return s;
}

}  // namespace gfm
