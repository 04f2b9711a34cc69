// The augmentation of a training step (method.md, "Training"): a random rotation of every
// shape, about the up axis y or about every axis, and with scale jitter or noise the shape's
// moved vertices, which are then subsampled again.
#pragma once

#include <Eigen/Core>
#include <random>
#include <vector>

#include "gfm/train/config.h"

namespace gfm {

// The rotation of the unit quaternion that Shoemake's construction ("Uniform random rotations",
// Graphics Gems III, 1992) makes of three numbers in [0, 1): uniform over all rotations
// when they are independent and uniform. rotate_all's draw.
Eigen::Matrix3d rotation_from_uniforms(double u1, double u2, double u3);

struct StepMoves {
  std::vector<Eigen::Matrix3d> rotations;  // one per shape (the identity with neither rotation)
  std::vector<Eigen::MatrixXd> moved;      // #V by 3 per shape, with scale jitter or noise; else empty
};

// The moves of a step's shapes (their vertex positions, #V by 3 each), drawn from `rng` shape
// by shape: the rotation (three uniforms with rotate_all, one angle with rotate_up), then the
// three scales in [1 - s, 1 + s] (scale_jitter s), then the Gaussian noise of every coordinate.
StepMoves draw_moves(const TrainConfig& cfg, const std::vector<const Eigen::MatrixXd*>& vertices, std::mt19937_64& rng);

}  // namespace gfm
