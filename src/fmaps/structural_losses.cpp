// The structural losses and their gradients (include/gfm/fmaps/structural_losses.h).
#include "gfm/fmaps/structural_losses.h"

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

}  // namespace gfm
