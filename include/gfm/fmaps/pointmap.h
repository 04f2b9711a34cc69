// Point maps and functional maps, and exact nearest neighbours in spectral embeddings.
//
// Naming: a functional map C_ab (kb by ka) carries coefficients of functions on shape a
// to coefficients on shape b. The point map it induces is T_ba: for every vertex of b,
// a vertex of a (the pull-back f o T_ba is what C_ab represents). So the map a CLI user
// wants, "for each source vertex its target vertex" (T_12), comes from C_21.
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

// T_ba from C_ab (kb by ka): for every vertex y of b, the vertex x of a whose row of
// Phi_a[:, :ka] C_ab^T is nearest to the row Phi_b[y, :kb] (method.md).
Eigen::VectorXi pointmap_from_fmap(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a,
                                   const Eigen::MatrixXd& Phi_b);

// C_ab (kb by ka) from the point map T_ba (#V_b entries, each a vertex of a):
// C_ab = Phi_b[:, :kb]^T M_b Pi_ba Phi_a[:, :ka], Pi_ba the #V_b by #V_a matrix of T_ba.
// (Phi_b^T M_b is the pseudo-inverse of Phi_b in the M_b inner product.)
Eigen::MatrixXd fmap_from_pointmap(const Eigen::VectorXi& T_ba, const Eigen::MatrixXd& Phi_a,
                                   const Eigen::MatrixXd& Phi_b, const Eigen::VectorXd& mass_b, int ka, int kb);

// C_ab (kb by ka) from sparse correspondences (idx_a[l] on a matches idx_b[l] on b):
// least squares over the corresponding rows, C_ab = Phi_b[idx_b, :kb]^+ Phi_a[idx_a, :ka]
// (method.md's ground-truth map C_gt).
Eigen::MatrixXd fmap_from_correspondences(const Eigen::VectorXi& idx_a, const Eigen::VectorXi& idx_b,
                                          const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b, int ka, int kb);

}  // namespace gfm
