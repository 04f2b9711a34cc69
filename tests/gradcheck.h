// Central-difference gradient checks for the hand-written backward passes (double precision).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <functional>
#include <random>

namespace gfm::test {

// Relative error max over the whole vector: ||num - ana|| / max(||num||, ||ana||, tiny).
inline double relative_error(const Eigen::VectorXd& num, const Eigen::VectorXd& ana) {
  const double scale = std::max({num.norm(), ana.norm(), 1e-300});
  return (num - ana).norm() / scale;
}

// Numerical gradient of f at x by central differences: (f(x + h e_i) - f(x - h e_i)) / 2h.
// x is perturbed in place and restored.
inline Eigen::VectorXd numerical_gradient(const std::function<double()>& f, double* x, Eigen::Index n,
                                          double h = 1e-6) {
  Eigen::VectorXd g(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double saved = x[i];
    x[i] = saved + h;
    const double fp = f();
    x[i] = saved - h;
    const double fm = f();
    x[i] = saved;
    g(i) = (fp - fm) / (2.0 * h);
  }
  return g;
}

// <a, b> of two matrices of the same shape.
template <typename M>
double dot(const M& a, const M& b) {
  return (a.array() * b.array()).sum();
}

// A fixed random matrix with entries uniform in [-1, 1] (row-major or not, as M).
template <typename M>
M random_matrix(Eigen::Index rows, Eigen::Index cols, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  M m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = u(rng);
  return m;
}

}  // namespace gfm::test
