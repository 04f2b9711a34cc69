// Point maps and functional maps: one from the other, and functional maps from sparse
// correspondences.
//
// Naming: a functional map C_ab (kb by ka) carries coefficients of functions on shape a
// to coefficients on shape b. The point map it induces is T_ba: for every vertex of b,
// a vertex of a (the pull-back f o T_ba is what C_ab represents). So the map a CLI user
// wants, "for each source vertex its target vertex" (T_12), comes from C_21.
#pragma once

#include <Eigen/Core>

namespace gfm {

// T_ba from C_ab (kb by ka): for every vertex y of b, the vertex x of a whose row of
// Phi_a[:, :ka] C_ab^T is nearest to the row Phi_b[y, :kb] (method.md).
Eigen::VectorXi pointmap_from_fmap(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a,
                                   const Eigen::MatrixXd& Phi_b);

// T_ab from per-vertex features (F_a: #V_a by d, F_b: #V_b by d): for every vertex x of a,
// the vertex y of b whose feature is the most similar in cosine after each shape's features
// are centred on their mean (the coupling term's soft point map at zero temperature;
// method.md, "The point map from the features"). A row equal to its shape's mean has no
// direction and stays zero. Throws InputError for empty, non-finite or differently wide
// features.
Eigen::VectorXi pointmap_from_features(const Eigen::MatrixXd& F_a, const Eigen::MatrixXd& F_b);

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
