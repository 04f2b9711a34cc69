#include "gfm/eigs.h"

#include <Eigen/SparseCholesky>
#include <Spectra/SymEigsSolver.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <sstream>

#include "gfm/error.h"

namespace gfm {

namespace {

// y = M^1/2 (W - sigma M)^-1 M^1/2 x: the shift-invert operator of M^-1/2 W M^-1/2.
class ShiftInvertOp {
 public:
  using Scalar = double;
  ShiftInvertOp(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, double sigma)
      : sqrt_mass_(mass.cwiseSqrt()), tmp_(mass.size()) {
    Eigen::SparseMatrix<double> K = W;
    for (int i = 0; i < K.rows(); ++i) K.coeffRef(i, i) -= sigma * mass(i);
    llt_.compute(K);
    ok_ = (llt_.info() == Eigen::Success);
  }
  bool ok() const { return ok_; }
  Eigen::Index rows() const { return sqrt_mass_.size(); }
  Eigen::Index cols() const { return sqrt_mass_.size(); }
  void perform_op(const double* x_in, double* y_out) const {
    Eigen::Map<const Eigen::VectorXd> x(x_in, rows());
    Eigen::Map<Eigen::VectorXd> y(y_out, rows());
    tmp_ = sqrt_mass_.cwiseProduct(x);
    tmp_ = llt_.solve(tmp_);
    y = sqrt_mass_.cwiseProduct(tmp_);
  }

 private:
  Eigen::VectorXd sqrt_mass_;
  mutable Eigen::VectorXd tmp_;
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> llt_;
  bool ok_ = false;
};

}  // namespace

double orthonormality_error(const Basis& basis, const Eigen::VectorXd& mass) {
  const Eigen::MatrixXd G = basis.evecs.transpose() * mass.asDiagonal() * basis.evecs;
  return (G - Eigen::MatrixXd::Identity(G.rows(), G.cols())).cwiseAbs().maxCoeff();
}

double residual_error(const Basis& basis, const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass) {
  const Eigen::MatrixXd R = W * basis.evecs - mass.asDiagonal() * basis.evecs * basis.evals.asDiagonal();
  double worst = 0;
  for (int j = 0; j < basis.size(); ++j) {
    // The M^-1 norm of the residual, relative to the eigenvalue scale.
    const double r = std::sqrt((R.col(j).array().square() / mass.array()).sum());
    worst = std::max(worst, r / std::max(1.0, std::abs(basis.evals(j))));
  }
  return worst;
}

Basis laplacian_eigs(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, int k,
                     const EigsOptions& options, EigsInfo* info) {
  const int n = static_cast<int>(W.rows());
  if (W.rows() != W.cols() || mass.size() != n)
    throw std::invalid_argument("laplacian_eigs: W must be square and mass of the same size");
  if (k < 1 || k >= n)
    throw std::invalid_argument("laplacian_eigs: k = " + std::to_string(k) + " must be in [1, #V) with #V = " +
                                std::to_string(n));
  if (!(mass.array() > 0).all()) throw NumericalError("laplacian_eigs: the mass matrix has non-positive entries");
  if (!(options.shift < 0)) throw std::invalid_argument("laplacian_eigs: the shift must be negative");

  struct Attempt {
    double shift;
    int ncv;
    int restarts;
  };
  const int ncv0 = options.ncv > 0 ? options.ncv : std::max(2 * k + 1, k + 30);
  const Attempt attempts[] = {
      {options.shift, std::min(n, ncv0), options.max_restarts},
      {options.shift, std::min(n, std::max(3 * k, ncv0 + 40)), options.max_restarts * 5},
      {options.shift * 10, std::min(n, std::max(4 * k, ncv0 + 80)), options.max_restarts * 10},
  };
  std::ostringstream log;
  int made = 0;
  for (const Attempt& at : attempts) {
    if (at.ncv <= k) continue;
    ++made;
    ShiftInvertOp op(W, mass, at.shift);
    if (!op.ok()) {
      log << " [shift " << at.shift << ": factorization of W - sigma M failed]";
      continue;
    }
    Spectra::SymEigsSolver<ShiftInvertOp> solver(op, k, at.ncv);
    solver.init();
    solver.compute(Spectra::SortRule::LargestAlge, at.restarts, options.tol, Spectra::SortRule::SmallestAlge);
    if (solver.info() != Spectra::CompInfo::Successful) {
      log << " [shift " << at.shift << ", ncv " << at.ncv << ": not converged after " << solver.num_iterations()
          << " restarts]";
      if (options.verbose) std::cerr << "laplacian_eigs: attempt failed," << log.str() << "\n";
      continue;
    }
    // Ritz values nu = 1 / (lambda - sigma), sorted by SmallestAlge of nu => descending lambda;
    // reverse to get ascending eigenvalues.
    const Eigen::VectorXd nu = solver.eigenvalues();
    const Eigen::MatrixXd Y = solver.eigenvectors();
    Basis basis;
    basis.evals.resize(k);
    basis.evecs.resize(n, k);
    const Eigen::VectorXd inv_sqrt_mass = mass.cwiseSqrt().cwiseInverse();
    for (int j = 0; j < k; ++j) {
      const int src = k - 1 - j;
      basis.evals(j) = at.shift + 1.0 / nu(src);
      basis.evecs.col(j) = inv_sqrt_mass.cwiseProduct(Y.col(src));
      Eigen::Index imax;
      basis.evecs.col(j).cwiseAbs().maxCoeff(&imax);
      if (basis.evecs(imax, j) < 0) basis.evecs.col(j) *= -1.0;
    }
    const double ortho = orthonormality_error(basis, mass);
    const double resid = residual_error(basis, W, mass);
    if (!(ortho < 1e-8) || !(resid < 1e-6)) {
      log << " [shift " << at.shift << ", ncv " << at.ncv << ": checks failed, orthonormality error " << ortho
          << ", residual " << resid << "]";
      continue;
    }
    if (info) {
      info->attempts = made;
      info->log = log.str();
    }
    return basis;
  }
  throw NumericalError("laplacian_eigs: the eigen-solve for k = " + std::to_string(k) + " on " +
                       std::to_string(n) + " vertices failed:" + log.str());
}

}  // namespace gfm
