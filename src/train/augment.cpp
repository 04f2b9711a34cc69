#include "gfm/train/augment.h"

#include <Eigen/Geometry>
#include <cmath>

#include "train/random.h"

namespace gfm {

Eigen::Matrix3d rotation_from_uniforms(double u1, double u2, double u3) {
  const double a = std::sqrt(1.0 - u1), b = std::sqrt(u1);
  const Eigen::Quaterniond q(b * std::cos(2.0 * M_PI * u3), a * std::sin(2.0 * M_PI * u2),
                             a * std::cos(2.0 * M_PI * u2), b * std::sin(2.0 * M_PI * u3));
  return q.normalized().toRotationMatrix();
}

StepMoves draw_moves(const TrainConfig& cfg, const std::vector<const Eigen::MatrixXd*>& vertices,
                     std::mt19937_64& rng) {
  using training::normal;
  using training::uniform01;
  const bool move = cfg.scale_jitter > 0 || cfg.noise > 0;
  StepMoves out;
  for (const Eigen::MatrixXd* V0 : vertices) {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    if (cfg.rotate_all) {
      const double u1 = uniform01(rng), u2 = uniform01(rng), u3 = uniform01(rng);
      R = rotation_from_uniforms(u1, u2, u3);
    } else {
      const double angle = cfg.rotate_up ? 2.0 * M_PI * uniform01(rng) : 0.0;
      R(0, 0) = std::cos(angle), R(0, 2) = std::sin(angle), R(2, 0) = -std::sin(angle), R(2, 2) = std::cos(angle);
    }
    out.rotations.push_back(R);
    if (!move) continue;
    Eigen::Vector3d sc = Eigen::Vector3d::Ones();
    if (cfg.scale_jitter > 0)
      for (int a = 0; a < 3; ++a) sc(a) = 1.0 + cfg.scale_jitter * (2.0 * uniform01(rng) - 1.0);
    Eigen::MatrixXd V = *V0 * sc.asDiagonal();
    if (cfg.noise > 0)
      for (Eigen::Index v = 0; v < V.size(); ++v) V.data()[v] += cfg.noise * normal(rng);
    out.moved.push_back(std::move(V));
  }
  return out;
}

}  // namespace gfm
