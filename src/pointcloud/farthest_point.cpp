#include "gfm/pointcloud/farthest_point.h"

#include <omp.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace gfm {

FarthestPointSample farthest_point_sampling(const Eigen::MatrixXd& points, int count, int first) {
  const Eigen::Index N = points.rows();
  if (N == 0 || points.cols() == 0) throw std::invalid_argument("farthest_point_sampling: no points");
  if (count < 1) throw std::invalid_argument("farthest_point_sampling: count must be positive (got " + std::to_string(count) + ")");
  if (first < 0 || first >= N)
    throw std::invalid_argument("farthest_point_sampling: first point " + std::to_string(first) + " out of range [0, " +
                                std::to_string(N) + ")");
  const int n = static_cast<int>(std::min<Eigen::Index>(count, N));
  FarthestPointSample s;
  s.indices.resize(n);
  s.radius.resize(n);
  s.owner = Eigen::VectorXi::Constant(N, -1);
  // d2(j): squared distance of point j to its nearest chosen point so far.
  Eigen::VectorXd d2 = Eigen::VectorXd::Constant(N, std::numeric_limits<double>::infinity());
  std::vector<char> chosen(static_cast<size_t>(N), 0);
  const int threads = omp_get_max_threads();
  // Per thread: the largest d2 over all points (the covering radius) and, among the points
  // not chosen yet, the largest d2 and its lowest index (the next choice).
  struct Best {
    double cover = 0, far = -1;
    Eigen::Index at = -1;
  };
  std::vector<Best> best(static_cast<size_t>(threads));
  Eigen::Index next = first;
  for (int i = 0; i < n; ++i) {
    s.indices(i) = static_cast<int>(next);
    chosen[static_cast<size_t>(next)] = 1;
    const Eigen::RowVectorXd p = points.row(next);
#pragma omp parallel num_threads(threads)
    {
      const Eigen::Index nt = omp_get_num_threads(), t = omp_get_thread_num();
      const Eigen::Index j0 = N * t / nt, j1 = N * (t + 1) / nt;
      Best b;
      for (Eigen::Index j = j0; j < j1; ++j) {
        const double d = (points.row(j) - p).squaredNorm();
        if (d < d2(j)) {
          d2(j) = d;
          s.owner(j) = i;
        }
        if (d2(j) > b.cover) b.cover = d2(j);
        if (!chosen[static_cast<size_t>(j)] && d2(j) > b.far) {
          b.far = d2(j);
          b.at = j;
        }
      }
      best[static_cast<size_t>(t)] = b;
    }
    // Threads hold consecutive index ranges in order, so the first strict maximum over
    // the threads is the lowest index among the maxima.
    double cover = 0, far = -1;
    next = -1;
    for (const Best& b : best) {
      cover = std::max(cover, b.cover);
      if (b.at >= 0 && b.far > far) {
        far = b.far;
        next = b.at;
      }
    }
    s.radius(i) = std::sqrt(cover);
    for (Best& b : best) b = Best{};
  }
  return s;
}

}  // namespace gfm
