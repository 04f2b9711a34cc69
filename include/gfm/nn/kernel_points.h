// Kernel points of the rigid KPConv layer (method.md, "Feature extractor (KPConv, rigid)").
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include "gfm/util/error.h"

namespace gfm::nn {

// K by 3 kernel point positions in the unit ball (a unitless disposition: KPConv scales it
// by the kernel radius 1.5 sigma at use). Row 0 is exactly the origin; the other K - 1
// points are spread by minimising a repulsion energy, sum over pairs of 1 / distance (the
// centre point repels too), plus a weak attraction (1/2) sum ||z||^2 to the centre, by
// projected gradient steps that keep every point in the ball (norm <= 1 up to rounding).
// The optimised set is then turned by a uniform random rotation. All draws come from
// std::mt19937_64(seed) through raw 64-bit outputs and the arithmetic uses only +, -, *, /
// and sqrt (no library transcendentals), so one (K, seed) gives the same points on every
// platform (bit for bit where the compiler does not fuse multiply-adds). The points are
// constants of a model (stored with it), not learned. Throws InputError if K < 1.
Eigen::MatrixXd kernel_points(int K = 15, std::uint64_t seed = 1);

}  // namespace gfm::nn
