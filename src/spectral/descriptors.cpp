#include "gfm/spectral/descriptors.h"
#include "gfm/util/error.h"

#include <cmath>
#include <stdexcept>

namespace gfm {

namespace {

int usable_eigs(const Basis& basis, int num_eigs) {
  if (basis.size() < 2) throw InputError("descriptors need a basis of at least 2 eigenpairs");
  return (num_eigs <= 0 || num_eigs > basis.size()) ? basis.size() : num_eigs;
}

// First index whose eigenvalue is clearly non-zero (skips the constant functions).
int first_nonzero(const Eigen::VectorXd& evals, int k) {
  const double tiny = 1e-8 * std::abs(evals(k - 1));
  int j = 0;
  while (j < k && evals(j) <= tiny) ++j;
  if (j >= k) throw InputError("descriptors: every eigenvalue is zero");
  return j;
}

// F(x, c) = sum_j Phi(x, j)^2 weights(j, c) / sum_j weights(j, c).
Eigen::MatrixXd weighted_squares(const Basis& basis, int j0, int k, Eigen::MatrixXd weights) {
  for (int c = 0; c < weights.cols(); ++c) {
    const double s = weights.col(c).sum();
    if (s > 0) weights.col(c) /= s;
  }
  const Eigen::MatrixXd sq = basis.evecs.middleCols(j0, k - j0).array().square().matrix();
  return sq * weights;
}

}  // namespace

Eigen::MatrixXd heat_kernel_signature(const Basis& basis, int num_times, int num_eigs) {
  if (num_times < 1) throw InputError("heat_kernel_signature: num_times must be positive");
  const int k = usable_eigs(basis, num_eigs);
  const int j0 = first_nonzero(basis.evals, k);
  const double lmin = basis.evals(j0), lmax = basis.evals(k - 1);
  const double tmin = 4.0 * std::log(10.0) / lmax, tmax = 4.0 * std::log(10.0) / lmin;
  // The constant eigenfunctions contribute the same value at every point; include them
  // in the sum (they are part of the heat kernel) but not in the time range.
  Eigen::MatrixXd w(k, num_times);
  for (int t = 0; t < num_times; ++t) {
    const double frac = num_times == 1 ? 0.0 : double(t) / (num_times - 1);
    const double time = std::exp(std::log(tmin) + frac * (std::log(tmax) - std::log(tmin)));
    for (int j = 0; j < k; ++j) w(j, t) = std::exp(-std::max(0.0, basis.evals(j)) * time);
  }
  return weighted_squares(basis, 0, k, w);
}

Eigen::MatrixXd wave_kernel_signature(const Basis& basis, int num_energies, int num_eigs, double variance) {
  if (num_energies < 1) throw InputError("wave_kernel_signature: num_energies must be positive");
  const int k = usable_eigs(basis, num_eigs);
  const int j0 = first_nonzero(basis.evals, k);
  const double emin = std::log(basis.evals(j0)), emax = std::log(basis.evals(k - 1));
  const double sigma = variance * (emax - emin) / num_energies;
  const double lo = emin + 2 * sigma, hi = emax - 2 * sigma;
  Eigen::MatrixXd w(k - j0, num_energies);
  for (int e = 0; e < num_energies; ++e) {
    const double energy = num_energies == 1 ? 0.5 * (lo + hi) : lo + (hi - lo) * double(e) / (num_energies - 1);
    for (int j = j0; j < k; ++j) {
      const double d = energy - std::log(basis.evals(j));
      w(j - j0, e) = std::exp(-d * d / (2 * sigma * sigma));
    }
  }
  return weighted_squares(basis, j0, k, w);
}

void normalize_descriptor_columns(Eigen::MatrixXd& F, const Eigen::VectorXd& mass) {
  for (int c = 0; c < F.cols(); ++c) {
    const double n2 = F.col(c).cwiseProduct(mass).dot(F.col(c));
    if (n2 > 0) F.col(c) /= std::sqrt(n2);
  }
}

}  // namespace gfm
