#include "gfm/nn/kernel_points.h"
#include "gfm/util/error.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace gfm::nn {

namespace {

// Uniform in [-1, 1) from the top 53 bits of one raw output.
double uniform_pm1(std::mt19937_64& rng) {
  const double u = static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);  // [0, 1)
  return 2.0 * u - 1.0;
}

// Uniform in the open unit ball of dimension D, by rejection from the cube (no
// transcendental functions, so the draw is the same everywhere).
template <int D>
Eigen::Matrix<double, D, 1> uniform_in_ball(std::mt19937_64& rng) {
  for (;;) {
    Eigen::Matrix<double, D, 1> v;
    for (int d = 0; d < D; ++d) v(d) = uniform_pm1(rng);
    const double n2 = v.squaredNorm();
    if (n2 < 1.0 && n2 > 1e-6) return v;
  }
}

}  // namespace

Eigen::MatrixXd kernel_points(int K, std::uint64_t seed) {
  if (K < 1) throw InputError("kernel_points: K must be >= 1 (got " + std::to_string(K) + ")");
  std::mt19937_64 rng(seed);
  // Positions as K rows of 3 contiguous coordinates; z_0 stays at the origin.
  std::vector<double> z(static_cast<std::size_t>(3 * K), 0.0);
  for (int i = 1; i < K; ++i) {
    const Eigen::Vector3d p = 0.9 * uniform_in_ball<3>(rng);
    for (int d = 0; d < 3; ++d) z[static_cast<std::size_t>(3 * i + d)] = p(d);
  }

  // Energy E = sum_{i<j} 1/|z_i - z_j| + (a/2) sum_i |z_i|^2, z_0 fixed at the origin.
  // Each step moves every free point against its gradient by at most `step` (the
  // gradient is clipped, so close pairs cannot jump), then projects it into the ball.
  // On the sphere an outward push is useless: its radial part is removed first.
  const double attraction = 1.0;
  const int iterations = 3000;
  double step = 0.05;
  const double decay = 0.998;  // step after the last iteration: 0.05 * 0.998^3000 ~ 1.2e-4
  std::vector<double> grad(static_cast<std::size_t>(3 * K), 0.0);
  for (int it = 0; it < iterations; ++it) {
    for (int i = 1; i < K; ++i) {
      const double* zi = &z[static_cast<std::size_t>(3 * i)];
      double g[3] = {attraction * zi[0], attraction * zi[1], attraction * zi[2]};
      for (int j = 0; j < K; ++j) {
        if (j == i) continue;
        const double* zj = &z[static_cast<std::size_t>(3 * j)];
        const double d0 = zi[0] - zj[0], d1 = zi[1] - zj[1], d2 = zi[2] - zj[2];
        const double r2 = std::max(d0 * d0 + d1 * d1 + d2 * d2, 1e-12);
        const double c = 1.0 / (r2 * std::sqrt(r2));
        g[0] -= c * d0;
        g[1] -= c * d1;
        g[2] -= c * d2;
      }
      const double n2 = zi[0] * zi[0] + zi[1] * zi[1] + zi[2] * zi[2];
      if (n2 >= 1.0 - 1e-12) {
        const double radial = (g[0] * zi[0] + g[1] * zi[1] + g[2] * zi[2]) / n2;
        if (radial < 0.0)  // -g points outward: keep the tangential part
          for (int d = 0; d < 3; ++d) g[d] -= radial * zi[d];
      }
      for (int d = 0; d < 3; ++d) grad[static_cast<std::size_t>(3 * i + d)] = g[d];
    }
    for (int i = 1; i < K; ++i) {
      double* zi = &z[static_cast<std::size_t>(3 * i)];
      double* gi = &grad[static_cast<std::size_t>(3 * i)];
      const double gn = std::sqrt(gi[0] * gi[0] + gi[1] * gi[1] + gi[2] * gi[2]);
      const double scale = gn > step ? step / gn : 1.0;
      for (int d = 0; d < 3; ++d) zi[d] -= scale * gi[d];
      const double n = std::sqrt(zi[0] * zi[0] + zi[1] * zi[1] + zi[2] * zi[2]);
      if (n > 1.0)
        for (int d = 0; d < 3; ++d) zi[d] /= n;
    }
    step *= decay;
  }

  // Uniform random rotation: a uniform unit quaternion (a uniform point of the 4-ball,
  // normalised, is uniform on the 3-sphere; the rotation it gives is Haar distributed).
  const Eigen::Vector4d q = uniform_in_ball<4>(rng).normalized();
  const Eigen::Matrix3d R = Eigen::Quaterniond(q(0), q(1), q(2), q(3)).toRotationMatrix();
  Eigen::MatrixXd out(K, 3);
  for (int i = 0; i < K; ++i)
    out.row(i) = (R * Eigen::Vector3d(z[static_cast<std::size_t>(3 * i)], z[static_cast<std::size_t>(3 * i + 1)],
                                      z[static_cast<std::size_t>(3 * i + 2)]))
                     .transpose();
  out.row(0).setZero();
  for (int i = 1; i < K; ++i) {
    const double n = out.row(i).norm();
    if (n > 1.0) out.row(i) /= n;
  }
  return out;
}

}  // namespace gfm::nn
