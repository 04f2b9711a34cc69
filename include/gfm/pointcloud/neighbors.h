// Exact radius and nearest-neighbour search among 3D points (a kd-tree over the support),
// for the neighbour lists of the KPConv feature extractor (method.md, feature extractor 2-3).
#pragma once

#include <Eigen/Core>
#include <memory>

namespace gfm {

// Neighbour lists: one row per query, support indices sorted by distance (ties by lower
// index), padded on the right with the shadow index (the support size, or the stacked
// total in a batch). Row-major so that one query's list is contiguous. The network's layers
// (gfm::nn) take the shadow index's feature as 0.
using NeighborMatrix = Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Distances are computed in double as d2 = dx*dx + dy*dy + dz*dz (in that order), and the
// results are exact for that d2: the tree only proposes candidates, every decision is made
// on d2. A support point is a radius neighbour of a query when d2 < radius^2 (strict).
// The queries of one call run in parallel (OpenMP) when there are many of them; the const
// methods may also be called from several threads at once.
class PointTree {
 public:
  // Builds the tree over `support` (Ns by 3, finite; copied). Ns = 0 is allowed.
  // Throws InputError for a wrong column count or non-finite coordinates.
  explicit PointTree(const Eigen::MatrixXd& support);
  ~PointTree();
  PointTree(PointTree&&) noexcept;
  PointTree& operator=(PointTree&&) noexcept;
  PointTree(const PointTree&) = delete;
  PointTree& operator=(const PointTree&) = delete;

  int size() const;  // Ns

  // Radius neighbours of each row of `queries` (Nq by 3): an Nq by H matrix, row q holding
  // the support points with d2 < radius^2 nearest first (ties by index), at most `limit`
  // of them (0 = no limit), padded with the shadow index Ns. H is the largest row count
  // after the limit (0 if no query has a neighbour). Throws InputError for radius <= 0,
  // limit < 0, or bad queries.
  NeighborMatrix radius_neighbors(const Eigen::MatrixXd& queries, double radius, int limit = 0) const;

  // For each row of `queries` (Nq by 3), the index of the nearest support point (ties by
  // lower index). Throws InputError if the support is empty or the queries are bad.
  Eigen::VectorXi nearest(const Eigen::MatrixXd& queries) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-off forms of PointTree::radius_neighbors and PointTree::nearest (build the tree over
// `support`, query it once). Note the argument order: queries first, then support.
NeighborMatrix radius_neighbors(const Eigen::MatrixXd& queries, const Eigen::MatrixXd& support, double radius,
                                int limit = 0);
Eigen::VectorXi nearest_points(const Eigen::MatrixXd& queries, const Eigen::MatrixXd& support);

// Number of non-shadow entries of each row of a neighbour matrix (Nq), i.e. the position
// of the first entry equal to `shadow` (rows are padded on the right).
Eigen::VectorXi neighbor_counts(const NeighborMatrix& neighbors, int shadow);

// Keeps at most `limit` neighbours per row (0 = keep all): the first columns, which are the
// nearest since rows are sorted. The width shrinks to the largest remaining row count.
// Throws InputError for limit < 0.
NeighborMatrix crop_neighbors(const NeighborMatrix& neighbors, int shadow, int limit);

}  // namespace gfm
