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
  double shift = -0.01;     // shift-invert shift sigma (negative: W - sigma M is positive definite)
  double tol = 1e-10;       // Lanczos convergence tolerance (relative to the Ritz values)
  int max_restarts = 1000;  // Lanczos restarts per attempt
  int ncv = 0;              // Krylov dimension of a one-piece solve; 0 = automatic (max(2k+1, k+30),
                            // at most #V). Setting it turns slicing off.
  int slices = 0;           // pieces the spectrum is cut into; 0 = automatic (eigs_slices), 1 = none
  int threads = 0;          // pieces solved at once; 0 = OpenMP's default (nested regions: one)
  bool verbose = false;     // report attempts on stderr
};

// The number of pieces laplacian_eigs cuts the wanted spectrum into: options.slices (at
// most k) when set, otherwise an even number of pieces of about 25 eigenpairs (1 for k < 30, 2 for
// k = 30 to 74, 4 for k = 75 to 124, 8 for k = 200, at most 12). Even, because the pieces run two at
// a time on two cores, and an odd count leaves one core idle in the last round; the count never
// depends on the thread count, so results do not either. Measured on 5k- and 110k-vertex meshes,
// bench/README.md.
int eigs_slices(int k, const EigsOptions& options);

// The k smallest eigenpairs of W phi = lambda M phi, with M = diag(mass) positive.
// Shift-invert Lanczos (Spectra) on the symmetric form M^-1/2 W M^-1/2; W - sigma M is
// factorized by a sparse L D L^T. For larger k the spectrum is cut into pieces that are
// solved in parallel (spectrum slicing: the inertia of each cut's factorization counts the
// eigenvalues below it), followed by a Rayleigh-Ritz step on their union. When that fails,
// or an attempt does not converge or fails its checks (M-orthonormality and residual), one
// solve for all k is retried with a larger Krylov space and then a different shift; throws
// NumericalError when every attempt fails.
// Eigenvector signs: the entry of largest magnitude is made positive.
struct EigsInfo {
  int attempts = 0;  // attempts made (1 when the first one succeeded)
  int slices = 1;    // pieces solved in the attempt that succeeded (1: one solve for all k)
  std::string log;   // why earlier attempts failed
};
Basis laplacian_eigs(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, int k,
                     const EigsOptions& options = {}, EigsInfo* info = nullptr);

// max |Phi^T M Phi - I| and max_j ||W phi_j - lambda_j M phi_j||_M^-1 / max(1, lambda_j):
// the checks laplacian_eigs applies.
double orthonormality_error(const Basis& basis, const Eigen::VectorXd& mass);
double residual_error(const Basis& basis, const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass);

}  // namespace gfm
