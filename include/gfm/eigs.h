// The generalized eigen-problem of the cotangent Laplacian, W Phi = M Phi Lambda.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <string>

namespace gfm {

// Laplace-Beltrami basis of one shape: evals (k, ascending, the first ~0),
// evecs (#V by k), M-orthonormal: evecs^T M evecs = I.
struct Basis {
  Eigen::VectorXd evals;
  Eigen::MatrixXd evecs;
  int size() const { return static_cast<int>(evals.size()); }
};

struct EigsOptions {
  double shift = -0.01;    // shift-invert shift sigma (negative: W - sigma M is positive definite)
  double tol = 1e-10;      // Lanczos convergence tolerance (relative to the Ritz values)
  int max_restarts = 1000; // Lanczos restarts per attempt
  int ncv = 0;             // Krylov dimension; 0 = automatic (max(2k+1, k+30), at most #V)
  bool verbose = false;    // report attempts on stderr
};

// The k smallest eigenpairs of W phi = lambda M phi, with M = diag(mass) positive.
// Shift-invert Lanczos (Spectra) on the symmetric form M^-1/2 W M^-1/2; the factorization
// of W - sigma M is a sparse Cholesky. Retries with a larger Krylov space and a
// different shift when an attempt does not converge or fails its checks
// (M-orthonormality and residual); throws NumericalError when every attempt fails.
// Eigenvector signs: the entry of largest magnitude is made positive.
struct EigsInfo {
  int attempts = 0;  // attempts made (1 when the first one succeeded)
  std::string log;   // why earlier attempts failed
};
Basis laplacian_eigs(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, int k,
                     const EigsOptions& options = {}, EigsInfo* info = nullptr);

// max |Phi^T M Phi - I| and max_j ||W phi_j - lambda_j M phi_j||_M^-1 / max(1, lambda_j):
// the checks laplacian_eigs applies.
double orthonormality_error(const Basis& basis, const Eigen::VectorXd& mass);
double residual_error(const Basis& basis, const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass);

}  // namespace gfm
