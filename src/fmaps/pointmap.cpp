#include "gfm/fmaps/pointmap.h"

#include <Eigen/QR>
#include <stdexcept>
#include <string>

#include "gfm/spatial/nearest_neighbors.h"
#include "gfm/util/error.h"

namespace gfm {

Eigen::VectorXi pointmap_from_fmap(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a,
                                   const Eigen::MatrixXd& Phi_b) {
  const Eigen::Index kb = C_ab.rows(), ka = C_ab.cols();
  if (Phi_a.cols() < ka || Phi_b.cols() < kb)
    throw InputError("pointmap_from_fmap: the bases have fewer columns than the functional map");
  const Eigen::MatrixXd emb_a = Phi_a.leftCols(ka) * C_ab.transpose();  // #V_a by kb
  return nearest_neighbors(emb_a, Phi_b.leftCols(kb));
}

namespace {

// Rows centred on their column means, then scaled to unit length (zero rows stay zero).
Eigen::MatrixXd centred_unit_rows(const Eigen::MatrixXd& F) {
  Eigen::MatrixXd X = F.rowwise() - F.colwise().mean();
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    const double n = X.row(i).norm();
    if (n > 0) X.row(i) /= n;
  }
  return X;
}

}  // namespace

Eigen::VectorXi pointmap_from_features(const Eigen::MatrixXd& F_a, const Eigen::MatrixXd& F_b) {
  if (F_a.rows() == 0 || F_b.rows() == 0 || F_a.cols() == 0) throw InputError("pointmap_from_features: empty features");
  if (F_a.cols() != F_b.cols())
    throw InputError("pointmap_from_features: features of different widths (" + std::to_string(F_a.cols()) + " and " +
                     std::to_string(F_b.cols()) + ")");
  if (!F_a.allFinite() || !F_b.allFinite()) throw InputError("pointmap_from_features: features are not finite");
  // Between unit vectors the Euclidean nearest is the most similar in cosine.
  return nearest_neighbors(centred_unit_rows(F_b), centred_unit_rows(F_a));
}

Eigen::MatrixXd fmap_from_pointmap(const Eigen::VectorXi& T_ba, const Eigen::MatrixXd& Phi_a,
                                   const Eigen::MatrixXd& Phi_b, const Eigen::VectorXd& mass_b, int ka, int kb) {
  if (T_ba.size() != Phi_b.rows() || mass_b.size() != Phi_b.rows())
    throw InputError("fmap_from_pointmap: the point map needs one entry per vertex of b");
  if (Phi_a.cols() < ka || Phi_b.cols() < kb) throw InputError("fmap_from_pointmap: k exceeds the basis size");
  Eigen::MatrixXd pulled(Phi_b.rows(), ka);  // Pi_ba Phi_a[:, :ka]
  for (Eigen::Index y = 0; y < Phi_b.rows(); ++y) {
    const int x = T_ba(y);
    if (x < 0 || x >= Phi_a.rows()) throw InputError("fmap_from_pointmap: point map index out of range");
    pulled.row(y) = Phi_a.row(x).head(ka);
  }
  // Materialize M_b Phi_b first: a diagonal factor inside a matrix product is otherwise
  // re-evaluated while packing, which is several times slower than the product itself.
  const Eigen::MatrixXd MPhi_b = mass_b.asDiagonal() * Phi_b.leftCols(kb);
  return MPhi_b.transpose() * pulled;
}

Eigen::MatrixXd fmap_from_correspondences(const Eigen::VectorXi& idx_a, const Eigen::VectorXi& idx_b,
                                          const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b, int ka, int kb) {
  if (idx_a.size() != idx_b.size() || idx_a.size() == 0)
    throw InputError("fmap_from_correspondences: index lists must be non-empty and of equal length");
  const Eigen::Index L = idx_a.size();
  Eigen::MatrixXd Pa(L, ka), Pb(L, kb);
  for (Eigen::Index l = 0; l < L; ++l) {
    if (idx_a(l) < 0 || idx_a(l) >= Phi_a.rows() || idx_b(l) < 0 || idx_b(l) >= Phi_b.rows())
      throw InputError("fmap_from_correspondences: index out of range");
    Pa.row(l) = Phi_a.row(idx_a(l)).head(ka);
    Pb.row(l) = Phi_b.row(idx_b(l)).head(kb);
  }
  // Pb C = Pa in the least-squares sense (the pull-back relation Pi_ba Phi_a = Phi_b C_ab
  // restricted to the corresponding rows): C = Pb^+ Pa, kb by ka.
  return Pb.colPivHouseholderQr().solve(Pa);
}

}  // namespace gfm
