// The structural losses on functional maps that let a network train without ground truth
// (Roufosse, Sharma and Ovsjanikov 2019; docs/method.md, "Structural losses"), each with its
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

}  // namespace gfm
