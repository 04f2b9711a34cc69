// The losses on functional maps that let a network train without ground truth (Roufosse,
// Sharma and Ovsjanikov 2019: docs/method.md, "Training without ground truth"; the coupling with a point
// map from the features, Cao, Roetzer and Bernard 2023), each with its
// gradient. C_ab (kb by ka) carries functions on shape a to shape b, as everywhere in gfm;
// each function returns the loss and, when given, ADDS its gradient to the d arguments
// (sized as their matrices, or empty: then zero-filled first).
#pragma once

#include <Eigen/Core>

namespace gfm {

// Bijectivity: ||C_ab C_ba - I||_F^2 (I: kb by kb). dC_ab += 2 E C_ba^T, dC_ba += 2 C_ab^T E with
// E = C_ab C_ba - I. Throws InputError unless C_ba is ka by kb.
double bijectivity_loss(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& C_ba, Eigen::MatrixXd* dC_ab = nullptr,
                        Eigen::MatrixXd* dC_ba = nullptr);

// Orthogonality: ||C^T C - I||_F^2 (I: ka by ka; 0 for a map that preserves the L2 inner product
// of the first ka functions). dC += 4 C E with E = C^T C - I (symmetric).
double orthogonality_loss(const Eigen::MatrixXd& C, Eigen::MatrixXd* dC = nullptr);

// Laplacian commutativity: ||C Lambda_a - Lambda_b C||_F^2 = sum_ij C_ij^2 (lambda_a_j - lambda_b_i)^2
// with the first ka and kb eigenvalues. dC += 2 C .* D, D_ij = (lambda_a_j - lambda_b_i)^2. Throws
// InputError when there are fewer eigenvalues than C's columns (evals_a) or rows (evals_b).
double laplacian_commutativity_loss(const Eigen::MatrixXd& C, const Eigen::VectorXd& evals_a,
                                    const Eigen::VectorXd& evals_b, Eigen::MatrixXd* dC = nullptr);

// Coupling of a functional map with the soft point map that two sets of features give (Cao,
// Roetzer and Bernard 2023; docs/method.md, "Training without ground truth"):
//   Pi_ba = the softmax of each row of Fb Fa^T / tau   (m_b by m_a: each sample of b as a
//           weighting of a's samples, its most similar features weighing most)
//   loss  = ||C_ab - Phi_b^+ Pi_ba Phi_a||_F^2
// Fa (m_a by d) and Fb (m_b by d): the features at each shape's samples (gfm scales their rows
// to unit length first, normalize_rows); Phi_a (m_a by ka): shape a's basis at its samples;
// Phi_b_pinv (kb by m_b): the pseudo-inverse of shape b's basis at its samples. tau > 0. The
// gradients are ADDED to dC_ab, dFa and dFb when given (empty: zero-filled first). Cost:
// 2 m_a m_b d flops for the similarities and twice that for their gradient (docs/method.md). Throws
// InputError for sizes that do not fit or tau <= 0.
double coupling_loss(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Fa, const Eigen::MatrixXd& Fb,
                     const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b_pinv, double tau,
                     Eigen::MatrixXd* dC_ab = nullptr, Eigen::MatrixXd* dFa = nullptr, Eigen::MatrixXd* dFb = nullptr);

// Each row x of X scaled to (almost) unit length, x / sqrt(|x|^2 + eps^2) with eps = 1e-8 (a
// zero row stays zero, and the function stays smooth there).
Eigen::MatrixXd normalize_rows(const Eigen::MatrixXd& X);
// The adjoint of normalize_rows at X: dX from dY = dL/d(normalize_rows(X)).
Eigen::MatrixXd normalize_rows_backward(const Eigen::MatrixXd& X, const Eigen::MatrixXd& dY);

}  // namespace gfm
