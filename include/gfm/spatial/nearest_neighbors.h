// Exact nearest neighbours among the rows of dense matrices (spectral embeddings): the
// search behind every point map (pointmap_from_fmap, ZoomOut). Float scores with certified
// error bounds decide most candidates; a double re-check decides the rest, so the answer is
// that of a double brute force.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace gfm {

// For each row of `queries` (m by d), the index of the nearest row of `points` (n by d)
// in Euclidean distance: exact, the same as a double brute force (squared distances summed
// in coordinate order). Ties go to the lower index. If `sq_dist` is given it receives the
// squared distances.
Eigen::VectorXi nearest_neighbors(const Eigen::MatrixXd& points, const Eigen::MatrixXd& queries,
                                  Eigen::VectorXd* sq_dist = nullptr);

// Exact nearest neighbours for a sequence of searches whose points and queries change little
// from one search to the next, as in ZoomOut (the embedding Phi_a C^T moves a little, the
// queries gain a column). find() returns exactly what nearest_neighbors returns for the same
// arguments. Between calls the object keeps a clustering of the points (one k-means step per
// call refines it) and the last answer; when the numbers of points and queries are those of the
// previous call, the search starts from them. That state changes the speed, never the result.
class NearestNeighborSearch {
 public:
  Eigen::VectorXi find(const Eigen::Ref<const Eigen::MatrixXd>& points,
                       const Eigen::Ref<const Eigen::MatrixXd>& queries, Eigen::VectorXd* sq_dist = nullptr);
  void reset();  // forget the clustering and the last answer

 private:
  std::vector<int> cluster_;  // cluster of every point, for the next search
  Eigen::VectorXi last_;      // the last answer
};

}  // namespace gfm
