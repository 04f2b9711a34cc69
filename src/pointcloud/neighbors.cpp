#include "gfm/pointcloud/neighbors.h"

#include <flann/algorithms/dist.h>
#include <flann/algorithms/kdtree_single_index.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "gfm/util/error.h"
#include "util/text.h"

namespace gfm {

namespace {

using Index = flann::KDTreeSingleIndex<flann::L2_3D<double>>;

// The toolkit's squared distance: every neighbour decision is made on this value.
inline double squared_distance(const double* a, const double* b) {
  const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return dx * dx + dy * dy + dz * dz;
}

void check_points(const Eigen::MatrixXd& p, const char* what) {
  if (p.cols() != 3)
    throw InputError(std::string("neighbour search: ") + what + " must be N by 3 (got " + std::to_string(p.cols()) +
                     " columns)");
  if (!p.allFinite()) throw InputError(std::string("neighbour search: ") + what + " have NaN or infinite coordinates");
}

// Row-major copy (FLANN and the distance checks read one point's coordinates contiguously).
std::vector<double> row_major(const Eigen::MatrixXd& p) {
  std::vector<double> out(static_cast<size_t>(p.rows()) * 3);
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(out.data(), p.rows(), 3) = p;
  return out;
}

double max_abs(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

// The tree's own distances and pruning bounds may differ from squared_distance by a few
// rounding errors; searching a slightly larger ball keeps every candidate, and the exact
// test is redone on squared_distance.
inline double search_bound(double d2, double scale) {
  if (!std::isfinite(d2)) return d2;
  const double r = std::sqrt(d2) * (1 + 1e-9) + 1e-12 * scale;
  return r * r;
}

// Collects the support points within the radius, tested on squared_distance.
class RadiusCollector : public flann::ResultSet<double> {
 public:
  RadiusCollector(const double* support, const double* query, double r2, double bound,
                  std::vector<std::pair<double, int>>& found)
      : support_(support), query_(query), r2_(r2), bound_(bound), found_(found) {}
  bool full() const override { return true; }
  void addPoint(double, size_t index) override {
    const double d2 = squared_distance(query_, support_ + 3 * index);
    if (d2 < r2_) found_.emplace_back(d2, static_cast<int>(index));
  }
  double worstDist() const override { return bound_; }

 private:
  const double* support_;
  const double* query_;
  double r2_, bound_;
  std::vector<std::pair<double, int>>& found_;
};

// Keeps the nearest support point on squared_distance, the lower index on ties.
class NearestCollector : public flann::ResultSet<double> {
 public:
  NearestCollector(const double* support, const double* query, double scale)
      : support_(support), query_(query), scale_(scale) {}
  bool full() const override { return true; }
  void addPoint(double, size_t index) override {
    const double d2 = squared_distance(query_, support_ + 3 * index);
    const int i = static_cast<int>(index);
    if (d2 < best_d2_ || (d2 == best_d2_ && i < best_)) {
      best_d2_ = d2;
      best_ = i;
      bound_ = search_bound(d2, scale_);
    }
  }
  double worstDist() const override { return bound_; }
  int best() const { return best_; }

 private:
  const double* support_;
  const double* query_;
  double scale_;
  double best_d2_ = std::numeric_limits<double>::infinity();
  double bound_ = std::numeric_limits<double>::infinity();
  int best_ = -1;
};

// Queries below this count run on one thread (the parallel region costs more than it saves).
constexpr Eigen::Index kParallelQueries = 2048;

}  // namespace

struct PointTree::Impl {
  std::vector<double> data;  // Ns by 3, row-major
  int n = 0;
  double scale = 0;  // largest absolute support coordinate
  std::unique_ptr<Index> index;
};

PointTree::PointTree(const Eigen::MatrixXd& support) : impl_(std::make_unique<Impl>()) {
  check_points(support, "support points");
  if (support.rows() >= std::numeric_limits<int>::max()) throw InputError("neighbour search: too many support points");
  impl_->data = row_major(support);
  impl_->n = static_cast<int>(support.rows());
  impl_->scale = max_abs(impl_->data);
  if (impl_->n > 0) {
    flann::Matrix<double> m(impl_->data.data(), static_cast<size_t>(impl_->n), 3);
    impl_->index = std::make_unique<Index>(m, flann::KDTreeSingleIndexParams(10, true));
    impl_->index->buildIndex();
  }
}

PointTree::~PointTree() = default;
PointTree::PointTree(PointTree&&) noexcept = default;
PointTree& PointTree::operator=(PointTree&&) noexcept = default;

int PointTree::size() const { return impl_->n; }

NeighborMatrix PointTree::radius_neighbors(const Eigen::MatrixXd& queries, double radius, int limit) const {
  if (!(radius > 0) || !std::isfinite(radius))
    throw InputError("radius_neighbors: radius must be positive and finite (got " + format_number(radius) + ")");
  if (limit < 0) throw InputError("radius_neighbors: limit must be >= 0 (got " + std::to_string(limit) + ")");
  check_points(queries, "query points");
  const Eigen::Index nq = queries.rows();
  const int ns = impl_->n;
  if (ns == 0) return NeighborMatrix(nq, 0);

  const std::vector<double> q = row_major(queries);
  const double r2 = radius * radius;
  const double bound = search_bound(r2, std::max(impl_->scale, max_abs(q)));
  const flann::SearchParams params(flann::FLANN_CHECKS_UNLIMITED, 0.0f, true);
  std::vector<std::vector<int>> rows(static_cast<size_t>(nq));

#pragma omp parallel if (nq >= kParallelQueries)
  {
    std::vector<std::pair<double, int>> found;
#pragma omp for schedule(static)
    for (Eigen::Index i = 0; i < nq; ++i) {
      found.clear();
      const double* qi = q.data() + 3 * i;
      RadiusCollector collect(impl_->data.data(), qi, r2, bound, found);
      impl_->index->findNeighbors(collect, qi, params);
      std::sort(found.begin(), found.end());
      const size_t keep = limit > 0 ? std::min(found.size(), static_cast<size_t>(limit)) : found.size();
      std::vector<int>& row = rows[static_cast<size_t>(i)];
      row.resize(keep);
      for (size_t j = 0; j < keep; ++j) row[j] = found[j].second;
    }
  }

  size_t width = 0;
  for (const auto& row : rows) width = std::max(width, row.size());
  NeighborMatrix out = NeighborMatrix::Constant(nq, static_cast<Eigen::Index>(width), ns);
  for (Eigen::Index i = 0; i < nq; ++i) {
    const std::vector<int>& row = rows[static_cast<size_t>(i)];
    std::copy(row.begin(), row.end(), out.row(i).data());
  }
  return out;
}

Eigen::VectorXi PointTree::nearest(const Eigen::MatrixXd& queries) const {
  check_points(queries, "query points");
  const Eigen::Index nq = queries.rows();
  if (impl_->n == 0 && nq > 0) throw InputError("nearest_points: the support is empty");
  const std::vector<double> q = row_major(queries);
  const double scale = std::max(impl_->scale, max_abs(q));
  const flann::SearchParams params(flann::FLANN_CHECKS_UNLIMITED, 0.0f, false);
  Eigen::VectorXi out(nq);
#pragma omp parallel for schedule(static) if (nq >= kParallelQueries)
  for (Eigen::Index i = 0; i < nq; ++i) {
    const double* qi = q.data() + 3 * i;
    NearestCollector collect(impl_->data.data(), qi, scale);
    impl_->index->findNeighbors(collect, qi, params);
    out(i) = collect.best();
  }
  return out;
}

NeighborMatrix radius_neighbors(const Eigen::MatrixXd& queries, const Eigen::MatrixXd& support, double radius,
                                int limit) {
  return PointTree(support).radius_neighbors(queries, radius, limit);
}

Eigen::VectorXi nearest_points(const Eigen::MatrixXd& queries, const Eigen::MatrixXd& support) {
  return PointTree(support).nearest(queries);
}

Eigen::VectorXi neighbor_counts(const NeighborMatrix& neighbors, int shadow) {
  Eigen::VectorXi counts(neighbors.rows());
  for (Eigen::Index i = 0; i < neighbors.rows(); ++i) {
    const int* row = neighbors.row(i).data();
    counts(i) = static_cast<int>(std::find(row, row + neighbors.cols(), shadow) - row);
  }
  return counts;
}

NeighborMatrix crop_neighbors(const NeighborMatrix& neighbors, int shadow, int limit) {
  if (limit < 0) throw InputError("crop_neighbors: limit must be >= 0 (got " + std::to_string(limit) + ")");
  const Eigen::Index keep = limit == 0 ? neighbors.cols() : std::min<Eigen::Index>(limit, neighbors.cols());
  const Eigen::VectorXi counts = neighbor_counts(neighbors, shadow);
  const Eigen::Index width = neighbors.rows() > 0 ? std::min<Eigen::Index>(counts.maxCoeff(), keep) : 0;
  return neighbors.leftCols(width);
}

}  // namespace gfm
