// The structural losses and their gradients (include/gfm/fmaps/structural_losses.h).
#include "gfm/fmaps/structural_losses.h"

#include <cmath>
#include <string>

#include "gfm/util/error.h"

namespace gfm {

namespace {

// An empty gradient buffer becomes zeros of the given shape; a given one must have it.
void prepare(Eigen::MatrixXd* d, Eigen::Index rows, Eigen::Index cols, const char* who) {
  if (!d) return;
  if (d->size() == 0)
    d->setZero(rows, cols);
  else if (d->rows() != rows || d->cols() != cols)
    throw InputError(std::string(who) + ": a gradient buffer of the wrong shape");
}

}  // namespace

double bijectivity_loss(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& C_ba, Eigen::MatrixXd* dC_ab,
                        Eigen::MatrixXd* dC_ba) {
  if (C_ba.rows() != C_ab.cols() || C_ba.cols() != C_ab.rows())
    throw InputError("bijectivity_loss: C_ba is " + std::to_string(C_ba.rows()) + " by " + std::to_string(C_ba.cols()) +
                     ", the transpose of C_ab's shape was expected");
  Eigen::MatrixXd E = C_ab * C_ba;
  E.diagonal().array() -= 1.0;
  prepare(dC_ab, C_ab.rows(), C_ab.cols(), "bijectivity_loss");
  prepare(dC_ba, C_ba.rows(), C_ba.cols(), "bijectivity_loss");
  if (dC_ab) dC_ab->noalias() += 2.0 * E * C_ba.transpose();
  if (dC_ba) dC_ba->noalias() += 2.0 * C_ab.transpose() * E;
  return E.squaredNorm();
}

double orthogonality_loss(const Eigen::MatrixXd& C, Eigen::MatrixXd* dC) {
  Eigen::MatrixXd E = C.transpose() * C;
  E.diagonal().array() -= 1.0;
  prepare(dC, C.rows(), C.cols(), "orthogonality_loss");
  if (dC) dC->noalias() += 4.0 * C * E;
  return E.squaredNorm();
}

double laplacian_commutativity_loss(const Eigen::MatrixXd& C, const Eigen::VectorXd& evals_a,
                                    const Eigen::VectorXd& evals_b, Eigen::MatrixXd* dC) {
  if (evals_a.size() < C.cols() || evals_b.size() < C.rows())
    throw InputError("laplacian_commutativity_loss: " + std::to_string(evals_a.size()) + " and " +
                     std::to_string(evals_b.size()) + " eigenvalues for a " + std::to_string(C.rows()) + " by " +
                     std::to_string(C.cols()) + " map");
  prepare(dC, C.rows(), C.cols(), "laplacian_commutativity_loss");
  double loss = 0;
  for (Eigen::Index j = 0; j < C.cols(); ++j)
    for (Eigen::Index i = 0; i < C.rows(); ++i) {
      const double gap = evals_a(j) - evals_b(i), D = gap * gap;
      loss += C(i, j) * C(i, j) * D;
      if (dC) (*dC)(i, j) += 2.0 * C(i, j) * D;
    }
  return loss;
}

double coupling_loss(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Fa, const Eigen::MatrixXd& Fb,
                     const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b_pinv, double tau,
                     Eigen::MatrixXd* dC_ab, Eigen::MatrixXd* dFa, Eigen::MatrixXd* dFb) {
  if (!(tau > 0)) throw InputError("coupling_loss: the temperature must be positive");
  if (Fa.cols() != Fb.cols() || Phi_a.rows() != Fa.rows() || Phi_b_pinv.cols() != Fb.rows() ||
      C_ab.rows() != Phi_b_pinv.rows() || C_ab.cols() != Phi_a.cols())
    throw InputError("coupling_loss: the map (" + std::to_string(C_ab.rows()) + " by " + std::to_string(C_ab.cols()) +
                     "), the features (" + std::to_string(Fa.rows()) + " and " + std::to_string(Fb.rows()) +
                     " samples) and the bases at the samples do not fit");
  // Pi = row-wise softmax of S = Fb Fa^T / tau, each row shifted by its largest entry.
  Eigen::MatrixXd Pi = (Fb * Fa.transpose()) / tau;
  for (Eigen::Index i = 0; i < Pi.rows(); ++i) {
    Pi.row(i).array() = (Pi.row(i).array() - Pi.row(i).maxCoeff()).exp();
    Pi.row(i) /= Pi.row(i).sum();
  }
  const Eigen::MatrixXd E = C_ab - Phi_b_pinv * Pi * Phi_a;
  prepare(dC_ab, C_ab.rows(), C_ab.cols(), "coupling_loss");
  prepare(dFa, Fa.rows(), Fa.cols(), "coupling_loss");
  prepare(dFb, Fb.rows(), Fb.cols(), "coupling_loss");
  if (dC_ab) *dC_ab += 2.0 * E;
  if (dFa || dFb) {
    // dPi = Phi_b^+T (-2 E) Phi_a^T; through the softmax, dS_ij = Pi_ij (dPi_ij - sum_l dPi_il Pi_il).
    Eigen::MatrixXd dS = -2.0 * Phi_b_pinv.transpose() * E * Phi_a.transpose();
    for (Eigen::Index i = 0; i < dS.rows(); ++i) {
      const double inner = dS.row(i).dot(Pi.row(i));
      dS.row(i) = (Pi.row(i).array() * (dS.row(i).array() - inner)).matrix();
    }
    dS /= tau;
    if (dFb) dFb->noalias() += dS * Fa;
    if (dFa) dFa->noalias() += dS.transpose() * Fb;
  }
  return E.squaredNorm();
}

namespace {
constexpr double kNormEps2 = 1e-16;  // eps^2 of normalize_rows
}  // namespace

Eigen::MatrixXd normalize_rows(const Eigen::MatrixXd& X) {
  Eigen::MatrixXd Y(X.rows(), X.cols());
  for (Eigen::Index i = 0; i < X.rows(); ++i) Y.row(i) = X.row(i) / std::sqrt(X.row(i).squaredNorm() + kNormEps2);
  return Y;
}

Eigen::MatrixXd normalize_rows_backward(const Eigen::MatrixXd& X, const Eigen::MatrixXd& dY) {
  if (dY.rows() != X.rows() || dY.cols() != X.cols())
    throw InputError("normalize_rows_backward: the gradient's shape is not the input's");
  // y = x / r, r = sqrt(|x|^2 + eps^2): dx = (dy - x (x . dy) / r^2) / r.
  Eigen::MatrixXd dX(X.rows(), X.cols());
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    const double r2 = X.row(i).squaredNorm() + kNormEps2, r = std::sqrt(r2);
    dX.row(i) = (dY.row(i) - X.row(i) * (X.row(i).dot(dY.row(i)) / r2)) / r;
  }
  return dX;
}

}  // namespace gfm
