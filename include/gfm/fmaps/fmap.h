// The regularized functional-map solve (method.md, the paper's eq. 4-5) and its adjoint.
//
//   minimise_C  ||C A - B||_F^2 + lambda * sum_ij C_ij^2 (mu1_j - mu2_i)^2
//
// A (k1 by d): source descriptor coefficients, A = Phi1^T M1 F1.
// B (k2 by d): target descriptor coefficients, B = Phi2^T M2 F2.
// mu1 (k1), mu2 (k2): source and target eigenvalues. C (k2 by k1) carries source
// coefficients to target coefficients: C A ~ B. lambda = 0 gives the plain least-squares
// layer (FMNet's "old" layer, C = B A^+).
//
// Row i of C solves the k1 by k1 system (A A^T + lambda diag_j((mu1_j - mu2_i)^2)) c_i = A b_i
// (b_i = row i of B); each system is factorized once (LDL^T) and kept for the backward pass.
// Training and matching both run it in double (nn/spectral.h); float is kept for tests.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>
#include "gfm/util/error.h"

namespace gfm {

template <typename Scalar>
struct RegularizedFmap {
  using Mat = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;
  using Vec = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  Scalar lambda = Scalar(1e-3);

  // A system counts as singular when its smallest LDL^T pivot is below kSingular times its
  // largest; it is then solved again with kRidge * max(trace(A A^T) / k1, 1) added to its
  // diagonal (the same ridge for every row). Both thresholds follow the scalar's rounding:
  // 1e-12 and 1e-9 in double, and in float (whose epsilon, 1.2e-7, is above both) 100 and
  // 1000 epsilons, so that the test can fire and the ridge is felt.
  static constexpr Scalar kEps = std::numeric_limits<Scalar>::epsilon();
  static constexpr Scalar kSingular = std::max(Scalar(1e-12), Scalar(100) * kEps);
  static constexpr Scalar kRidge = std::max(Scalar(1e-9), Scalar(1000) * kEps);

  // Cache of the last forward call (what backward needs).
  Mat A, B, C;
  std::vector<Eigen::LDLT<Mat>> systems;  // one factorization per row of C
  int ridged_rows = 0;                    // rows whose system needed the ridge fallback

  // C = argmin of the objective above.
  const Mat& forward(const Mat& A_in, const Mat& B_in, const Vec& mu1, const Vec& mu2) {
    if (A_in.cols() != B_in.cols()) throw InputError("RegularizedFmap: A and B need the same number of columns");
    if (mu1.size() != A_in.rows() || mu2.size() != B_in.rows())
      throw InputError("RegularizedFmap: eigenvalue counts must match the rows of A and B");
    A = A_in;
    B = B_in;
    const Eigen::Index k1 = A.rows(), k2 = B.rows();
    const Mat G = A * A.transpose();
    const Mat AB = A * B.transpose();  // column i = A b_i
    // Ridge fallback for singular systems, relative to the scale of A A^T.
    const Scalar ridge = std::max(G.trace() / Scalar(k1), Scalar(1)) * kRidge;
    C.resize(k2, k1);
    // Fresh factorizations, built in place: a copy of an uncomputed LDLT reads its unset status.
    systems.clear();
    systems.resize(static_cast<size_t>(k2));
    ridged_rows = 0;
    for (Eigen::Index i = 0; i < k2; ++i) {
      Mat Mi = G;
      for (Eigen::Index j = 0; j < k1; ++j) Mi(j, j) += lambda * (mu1(j) - mu2(i)) * (mu1(j) - mu2(i));
      auto& ldlt = systems[static_cast<size_t>(i)];
      ldlt.compute(Mi);
      if (ldlt.info() != Eigen::Success || !ldlt.isPositive() ||
          ldlt.vectorD().minCoeff() <= ldlt.vectorD().maxCoeff() * kSingular) {
        Mi.diagonal().array() += ridge;
        ldlt.compute(Mi);
        ++ridged_rows;
      }
      C.row(i) = ldlt.solve(AB.col(i)).transpose();
    }
    return C;
  }

  // Given dC = dL/dC (k2 by k1), accumulates dA += dL/dA and dB += dL/dB.
  void backward(const Mat& dC, Mat& dA, Mat& dB) const {
    const Eigen::Index k1 = A.rows(), k2 = B.rows();
    if (dC.rows() != k2 || dC.cols() != k1) throw InputError("RegularizedFmap::backward: dC has the wrong shape");
    if (dA.size() == 0) dA = Mat::Zero(A.rows(), A.cols());
    if (dB.size() == 0) dB = Mat::Zero(B.rows(), B.cols());
    Mat U(k1, k2);  // column i = u_i = K_i^-1 g_i, K_i the system of row i (docs/method.md)
    for (Eigen::Index i = 0; i < k2; ++i) U.col(i) = systems[static_cast<size_t>(i)].solve(dC.row(i).transpose());
    // dA += sum_i u_i b_i^T - (u_i c_i^T + c_i u_i^T) A;  dB row i += (A^T u_i)^T
    const Mat S = U * C;  // sum_i u_i c_i^T  (k1 by k1)
    dA += U * B - (S + S.transpose()) * A;
    dB += U.transpose() * A;
  }
};

// The layer's C (k2 by k1, C A ~ B) for one pair, in double, with nothing kept for a backward
// pass: what matching uses.
inline Eigen::MatrixXd regularized_fmap(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::VectorXd& mu1,
                                        const Eigen::VectorXd& mu2, double lambda) {
  RegularizedFmap<double> layer;
  layer.lambda = lambda;
  return layer.forward(A, B, mu1, mu2);
}

// The solve with the orientation-preserving term of Ren et al. 2018 (docs/method.md,
// "Orientation"):
//
//   minimise_C  ||C A - B||_F^2 + lambda * sum_ij C_ij^2 (mu1_j - mu2_i)^2
//               + w * sum_f ||C P_f - Q_f C||_F^2,   w = weight * s,
//
// P_f (k1 by k1) and Q_f (k2 by k2) are the orientation operators of descriptor f on the
// shape of A and on the shape of B (fmaps/orientation.h): C must carry "derivative along f's
// turned level lines, then map" to "map, then derivative", which a map that reverses
// orientation cannot do. `weight` is relative: s = (||A||^2 + ||B||^2) / sum_f (||P_f||^2 +
// ||Q_f||^2) gives the operators the squared size of the descriptors (0 when every operator
// is zero).
//
// The term couples the rows of C, so the normal equations are solved as one system of order
// k1 k2 in vec(C) (column-major, C(i, j) at i + j k2), H vec(C) = vec(B A^T) with
//
//   H = kron(A A^T, I) + diag(lambda (mu1_j - mu2_i)^2)
//       + w * sum_f [kron(P P^T, I) - kron(P, Q) - kron(P^T, Q^T) + kron(I, Q^T Q)],
//
// either by a dense Cholesky factorization of H ((k1 k2)^3 / 3 flops, 2.4e8 at k1 = k2 = 30;
// 24 (k1 k2)^2 bytes) or, without forming H, by conjugate gradients on the operator
//
//   H(C) = C (A A^T + w sum_f P P^T) + w (sum_f Q^T Q) C + lambda D o C
//          - w sum_f (Q_f^T C P_f + Q_f C P_f^T),   D_ij = (mu1_j - mu2_i)^2,
//
// preconditioned by its blocks of one row of C each (k2 Cholesky factorizations of order k1):
// 4 d k1 k2 max(k1, k2) multiply-adds an iteration and about 8 (k2 k1^2 + 4 d (k1 k2 + k1^2 +
// k2^2)) bytes (iterative_orientation_bytes), solved to a relative residual of 1e-12. The
// automatic choice is the dense factorization up to k1 k2 = 1600 (k = 40) and the iterative
// solve above it; the two agree to 1e-8 (tests/fmaps/test_fmap.cpp). A singular H is solved
// again with a ridge, as the per-row layer does (iterative: when a row block is singular or the
// iteration does not converge). With weight 0 (or no operators) forward gives the per-row
// layer's C.
//
// Adjoint (docs/method.md, "Orientation"): with U = unvec(H^-1 vec(dL/dC)) (k2 by k1),
// R_f = C P_f - Q_f C and S_f = U P_f - Q_f U,
//   dL/dA = U^T B - (C^T U + U^T C) A,  dL/dB = U A,
//   dL/dP_f = -w (U^T R_f + C^T S_f),  dL/dQ_f = w (R_f U^T + S_f C^T),
//   dL/dw = -sum_f <S_f, R_f>, carried on through s to A, B, P and Q.
enum class OrientedSolve { automatic, dense, iterative };

// The iterative solve's memory (bytes) for k1, k2 and d operators; it refuses to start above
// kIterativeOrientationCap (InputError naming the sizes).
double iterative_orientation_bytes(Eigen::Index k1, Eigen::Index k2, Eigen::Index d);
constexpr double kIterativeOrientationCap = 4.0 * (1 << 30);

class OrientedFmap {
 public:
  double lambda = 1e-3;
  double weight = 1;  // relative weight of the orientation term (w = weight * s)
  OrientedSolve solve = OrientedSolve::automatic;

  const Eigen::MatrixXd& forward(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::VectorXd& mu1,
                                 const Eigen::VectorXd& mu2, const std::vector<Eigen::MatrixXd>& P,
                                 const std::vector<Eigen::MatrixXd>& Q);

  // Given dC = dL/dC (k2 by k1): accumulates dA and dB (sized on first use, as the per-row
  // layer does) and sets dP and dQ (one matrix per operator; zero when the per-row layer ran,
  // with weight 0 or every operator zero).
  void backward(const Eigen::MatrixXd& dC, Eigen::MatrixXd& dA, Eigen::MatrixXd& dB, std::vector<Eigen::MatrixXd>& dP,
                std::vector<Eigen::MatrixXd>& dQ) const;

  const Eigen::MatrixXd& C() const { return C_; }
  double effective_weight() const { return w_; }  // w = weight * s of the last forward call
  bool ridged() const { return ridged_; }
  bool iterative() const { return system_ != nullptr; }  // the last forward call solved iteratively
  int iterations() const { return iterations_; }         // its conjugate-gradient iterations (0: dense)

 private:
  class System;                           // the operator H, its preconditioner and the conjugate-gradient solve
  std::shared_ptr<const System> system_;  // set by an iterative forward call (immutable after it)
  int iterations_ = 0;
  Eigen::MatrixXd A_, B_, C_;
  std::vector<Eigen::MatrixXd> P_, Q_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  RegularizedFmap<double> plain_;            // the per-row layer, when the term is off
  double w_ = 0, norms_ = 0, op_norms_ = 0;  // w, ||A||^2 + ||B||^2, sum_f ||P_f||^2 + ||Q_f||^2
  bool ridged_ = false, coupled_ = false;
};

// OrientedFmap's C with nothing kept for a backward pass: what matching uses.
Eigen::MatrixXd oriented_fmap(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::VectorXd& mu1,
                              const Eigen::VectorXd& mu2, double lambda, const std::vector<Eigen::MatrixXd>& P,
                              const std::vector<Eigen::MatrixXd>& Q, double weight,
                              OrientedSolve solve = OrientedSolve::automatic);

// The factor s above: (||A||^2 + ||B||^2) / sum_f (||P_f||^2 + ||Q_f||^2), Frobenius norms;
// 0 when every operator is zero.
double orientation_weight_scale(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                                const std::vector<Eigen::MatrixXd>& P, const std::vector<Eigen::MatrixXd>& Q);

}  // namespace gfm
