// Spectral point descriptors computed from a Laplacian basis.
#pragma once

#include <Eigen/Core>

#include "gfm/spectral/eigs.h"

namespace gfm {

// Heat kernel signature (Sun et al. 2009), #V by num_times: column t is
// sum_j exp(-lambda_j t) phi_j(x)^2 / sum_j exp(-lambda_j t), for num_times times
// log-spaced in [4 ln 10 / lambda_max, 4 ln 10 / lambda_min] (lambda_min: the smallest
// eigenvalue above 1e-8 * lambda_max). Uses the first `num_eigs` pairs (0 = all).
Eigen::MatrixXd heat_kernel_signature(const Basis& basis, int num_times, int num_eigs = 0);

// Wave kernel signature (Aubry et al. 2011), #V by num_energies: column e is
// sum_j phi_j(x)^2 g_e(lambda_j) / sum_j g_e(lambda_j) with log-normal filters
// g_e(lambda) = exp(-(e - log lambda)^2 / (2 s^2)); energies evenly spaced in
// [log lambda_min + 2s, log lambda_max - 2s], s = variance * (log lambda_max - log lambda_min) / num_energies.
// The zero eigenvalue is skipped. Uses the first `num_eigs` pairs (0 = all).
Eigen::MatrixXd wave_kernel_signature(const Basis& basis, int num_energies, int num_eigs = 0, double variance = 6.0);

// Scales every column f of F to unit M-norm (f^T M f = 1); zero columns are left as they are.
void normalize_descriptor_columns(Eigen::MatrixXd& F, const Eigen::VectorXd& mass);

}  // namespace gfm
