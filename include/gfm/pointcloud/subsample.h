// Grid subsampling of point clouds (step 1 of the feature extractor in method.md): one
// point per non-empty voxel, the barycentre of its points, with per-point rows carried
// along. The output is sorted by voxel key, so it does not depend on the input order.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace gfm {

// How a carried per-point row is reduced over the points of a voxel.
//   Mean: average (function values: the basis rows Phi, a descriptor, a colour).
//   Sum:  total (additive quantities: the mass-weighted rows M Phi). With Phi_sub the Mean
//         of Phi and MPhi_sub the Sum of M Phi, MPhi_sub^T f_sub = Phi^T M f exactly for
//         every f that is constant on each voxel (f_i = f_sub(voxel of i)): the spectral
//         coefficients A = Phi^T M F of method.md can be computed from features that live
//         on the subsampled points only.
enum class Reduction { Mean, Sum };

// One matrix of per-point rows to carry: N by c (row i belongs to input point i).
struct CarriedRows {
  const Eigen::MatrixXd& rows;
  Reduction reduction;
};

struct GridSubsample {
  Eigen::MatrixXd points;             // n by 3: barycentre of each non-empty voxel
  std::vector<Eigen::MatrixXd> rows;  // one n by c_j matrix per carried input, reduced
  Eigen::VectorXi assignment;         // N: output point (voxel) of each input point
  Eigen::VectorXi counts;             // n: number of input points in each voxel
};

// Grid subsampling of `points` (N by 3, finite) at cell size dl > 0.
// Voxel of point p: floor(p / dl) per coordinate (the same partition as
// floor((p - origin) / dl) with origin = floor(min_coords / dl) * dl). Output points are
// ordered by voxel key, lexicographically on (ix, iy, iz); within a voxel every sum runs in
// increasing input index, so the result is bit-reproducible and, up to rounding, invariant
// to a permutation of the input. `carried` rows must each have N rows. N = 0 gives empty
// outputs. Throws InputError for dl <= 0, non-finite coordinates, a wrong row count, or a
// grid with more than 2^21 cells along an axis (or coordinates beyond 2^62 cells).
GridSubsample grid_subsample(const Eigen::MatrixXd& points, double dl, const std::vector<CarriedRows>& carried = {});

// A shape's vertices subsampled for the feature extractor, with its basis carried along.
struct SubsampledShape {
  Eigen::MatrixXd points;      // n by 3: voxel barycentres
  Eigen::MatrixXd Phi_sub;     // n by k: voxel means of the rows of Phi
  Eigen::MatrixXd MPhi_sub;    // n by k: voxel sums of the rows of M Phi (M = diag(mass))
  Eigen::VectorXi assignment;  // #V: subsampled point of each vertex
};

// grid_subsample of the vertices V (#V by 3) at cell dl, carrying Phi (#V by k, Mean) and
// diag(mass) * Phi (Sum); `mass` is the diagonal of M (#V). Features F_sub computed on
// the subsampled points give spectral coefficients A = MPhi_sub^T F_sub (see Reduction).
// Phi may have 0 columns (then Phi_sub and MPhi_sub are n by 0 and mass is unused).
// Throws InputError for mismatched sizes (and the errors of grid_subsample).
SubsampledShape subsample_shape(const Eigen::MatrixXd& V, const Eigen::MatrixXd& Phi, const Eigen::VectorXd& mass,
                                double dl);

}  // namespace gfm
