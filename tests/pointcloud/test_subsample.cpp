#include "gfm/pointcloud/subsample.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "gfm/mesh/mesh.h"
#include "gfm/mesh/primitives.h"
#include "gfm/spectral/laplacian.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;

namespace {

// Points at 0.025 + 0.05 i (+ shift) per axis, i < n: two points per 0.1 cell along an axis,
// never near a cell boundary; a partial last cell when n is odd.
Eigen::MatrixXd lattice(int nx, int ny, int nz, const Eigen::Vector3d& shift) {
  Eigen::MatrixXd P(nx * ny * nz, 3);
  int r = 0;
  for (int k = 0; k < nz; ++k)  // z slowest: the input is not in output order
    for (int i = 0; i < nx; ++i)
      for (int j = 0; j < ny; ++j)
        P.row(r++) = Eigen::Vector3d(0.025 + 0.05 * i, 0.025 + 0.05 * j, 0.025 + 0.05 * k) + shift;
  return P;
}

Eigen::MatrixXd uniform(int n, int c, unsigned seed, double lo = -1, double hi = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::MatrixXd X(n, c);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < c; ++j) X(i, j) = u(rng);
  return X;
}

}  // namespace

// The lattice at the origin and shifted, each a case of its own.
namespace {
class GridSubsampleLattice : public ::testing::TestWithParam<std::pair<std::string, Eigen::Vector3d>> {};
}  // namespace

TEST_P(GridSubsampleLattice, VoxelCountsBarycentresAndOrder) {
  // 7 x 8 x 5 points with cell 0.1: per-axis members (2,2,2,1), (2,2,2,2), (2,2,1).
  const int per_x[] = {2, 2, 2, 1}, per_y[] = {2, 2, 2, 2}, per_z[] = {2, 2, 1};
  const Eigen::Vector3d shift = GetParam().second;
  const Eigen::MatrixXd P = lattice(7, 8, 5, shift);
  const GridSubsample g = grid_subsample(P, 0.1);
  ASSERT_EQ(g.points.rows(), 4 * 4 * 3);
  ASSERT_EQ(g.counts.size(), 48);
  int v = 0;
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b)
      for (int c = 0; c < 3; ++c, ++v) {  // lexicographic (ix, iy, iz)
        EXPECT_EQ(g.counts(v), per_x[a] * per_y[b] * per_z[c]);
        // Barycentre: the cell centre, or the single point of a partial cell.
        const double bx = per_x[a] == 2 ? 0.1 * a + 0.05 : 0.1 * a + 0.025;
        const double by = 0.1 * b + 0.05;
        const double bz = per_z[c] == 2 ? 0.1 * c + 0.05 : 0.1 * c + 0.025;
        EXPECT_NEAR(g.points(v, 0), bx + shift.x(), 1e-12);
        EXPECT_NEAR(g.points(v, 1), by + shift.y(), 1e-12);
        EXPECT_NEAR(g.points(v, 2), bz + shift.z(), 1e-12);
      }
  EXPECT_EQ(g.counts.sum(), P.rows());
}

INSTANTIATE_TEST_SUITE_P(Shifts, GridSubsampleLattice,
                         ::testing::Values(std::make_pair(std::string("at_origin"), Eigen::Vector3d(0, 0, 0)),
                                           std::make_pair(std::string("shifted"), Eigen::Vector3d(-1.0, 0.3, -0.7))),
                         [](const ::testing::TestParamInfo<std::pair<std::string, Eigen::Vector3d>>& c) {
                           return c.param.first;
                         });

TEST(GridSubsample, CarriedRowsMeanAndSumByHand) {
  // Cell 1. Voxels: (0,0,-1) holds points 3, 4; (0,0,0) holds 0, 1; (1,0,0) holds 2.
  Eigen::MatrixXd P(5, 3);
  P << 0.1, 0.1, 0.1,  //
      0.9, 0.2, 0.3,   //
      1.5, 0.5, 0.5,   //
      0.5, 0.5, -0.5,  //
      0.2, 0.7, -0.1;
  Eigen::MatrixXd f(5, 2);
  f << 1, 10,  //
      3, 20,   //
      5, 30,   //
      7, 40,   //
      2, 50;
  Eigen::MatrixXd m(5, 1);
  m << 0.5, 0.25, 2, 1, 4;
  const GridSubsample g = grid_subsample(P, 1.0, {{f, Reduction::Mean}, {m, Reduction::Sum}});
  ASSERT_EQ(g.points.rows(), 3);
  EXPECT_EQ(g.assignment, (Eigen::VectorXi(5) << 1, 1, 2, 0, 0).finished());
  EXPECT_EQ(g.counts, (Eigen::VectorXi(3) << 2, 2, 1).finished());
  Eigen::MatrixXd bary(3, 3);
  bary << 0.35, 0.6, -0.3,  //
      0.5, 0.15, 0.2,       //
      1.5, 0.5, 0.5;
  EXPECT_LT((g.points - bary).cwiseAbs().maxCoeff(), 1e-15);
  ASSERT_EQ(g.rows.size(), 2u);
  Eigen::MatrixXd mean(3, 2);
  mean << 4.5, 45,  //
      2, 15,        //
      5, 30;
  EXPECT_LT((g.rows[0] - mean).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(g.rows[1], (Eigen::MatrixXd(3, 1) << 5, 0.75, 2).finished());
}

TEST(GridSubsample, InvariantToInputPermutation) {
  const Eigen::MatrixXd P = uniform(3000, 3, 11);
  const Eigen::MatrixXd R = uniform(3000, 4, 12);
  const GridSubsample g = grid_subsample(P, 0.13, {{R, Reduction::Mean}, {R, Reduction::Sum}});
  const Eigen::VectorXi perm = test::random_permutation(3000, 5);
  Eigen::MatrixXd Pp(3000, 3), Rp(3000, 4);
  for (int i = 0; i < 3000; ++i) {
    Pp.row(i) = P.row(perm(i));
    Rp.row(i) = R.row(perm(i));
  }
  const GridSubsample gp = grid_subsample(Pp, 0.13, {{Rp, Reduction::Mean}, {Rp, Reduction::Sum}});
  ASSERT_EQ(gp.points.rows(), g.points.rows());
  EXPECT_LT((gp.points - g.points).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((gp.rows[0] - g.rows[0]).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((gp.rows[1] - g.rows[1]).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(gp.counts, g.counts);
  for (int i = 0; i < 3000; ++i) ASSERT_EQ(gp.assignment(i), g.assignment(perm(i))) << i;
}

TEST(GridSubsample, AssignmentConsistentWithBarycentresAndVoxels) {
  const double dl = 0.07;
  const Eigen::MatrixXd P = uniform(2000, 3, 3, -0.5, 0.6);
  const GridSubsample g = grid_subsample(P, dl);
  const Eigen::Index n = g.points.rows();
  ASSERT_GT(n, 100);
  ASSERT_LT(n, 2000);
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(n, 3);
  Eigen::VectorXi count = Eigen::VectorXi::Zero(n);
  std::vector<Eigen::Vector3i> key(static_cast<size_t>(n), Eigen::Vector3i::Constant(std::numeric_limits<int>::min()));
  for (int i = 0; i < 2000; ++i) {
    const int v = g.assignment(i);
    ASSERT_GE(v, 0);
    ASSERT_LT(v, n);
    sum.row(v) += P.row(i);
    ++count(v);
    const Eigen::Vector3i k(int(std::floor(P(i, 0) / dl)), int(std::floor(P(i, 1) / dl)),
                            int(std::floor(P(i, 2) / dl)));
    if (key[v].x() == std::numeric_limits<int>::min()) key[v] = k;
    EXPECT_EQ(key[v], k) << "point " << i << " is not in the voxel of its output point";
  }
  EXPECT_EQ(count, g.counts);
  for (Eigen::Index v = 0; v < n; ++v) {
    EXPECT_GT(count(v), 0);
    EXPECT_LT((sum.row(v) / count(v) - g.points.row(v)).cwiseAbs().maxCoeff(), 1e-15);
    if (v > 0) {  // keys strictly increasing: lexicographic voxel order, one point per voxel
      const Eigen::Vector3i& a = key[v - 1];
      const Eigen::Vector3i& b = key[v];
      EXPECT_TRUE(std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3)) << v;
    }
  }
}

TEST(GridSubsample, SubsampledShapeKeepsSpectralCoefficientsOfVoxelConstantFunctions) {
  const Mesh mesh = normalize_unit_area(test::bumpy_sphere(3));
  const Eigen::VectorXd mass = mass_diagonal(mesh);
  const int nv = mesh.num_vertices();
  Eigen::MatrixXd Phi(nv, 5);  // any functions will do: the identity holds for every Phi
  Phi.col(0).setOnes();
  Phi.middleCols(1, 3) = mesh.V;
  Phi.col(4) = mesh.V.col(0).cwiseProduct(mesh.V.col(1));
  const SubsampledShape s = subsample_shape(mesh.V, Phi, mass, 0.05);
  const Eigen::Index n = s.points.rows();
  ASSERT_GT(n, 50);
  ASSERT_LT(n, nv);
  ASSERT_EQ(s.Phi_sub.rows(), n);
  ASSERT_EQ(s.MPhi_sub.rows(), n);
  EXPECT_NEAR(s.MPhi_sub.col(0).sum(), 1.0, 1e-12);                   // total mass: the area
  EXPECT_LT((s.Phi_sub.col(0).array() - 1).abs().maxCoeff(), 1e-15);  // mean of a constant
  // Level 0 barycentres are the voxel means of Phi's coordinate columns.
  EXPECT_LT((s.Phi_sub.middleCols(1, 3) - s.points).cwiseAbs().maxCoeff(), 1e-15);
  const Eigen::MatrixXd Fsub = uniform(static_cast<int>(n), 3, 9);
  Eigen::MatrixXd F(nv, 3);
  for (int i = 0; i < nv; ++i) F.row(i) = Fsub.row(s.assignment(i));
  const Eigen::MatrixXd A_full = Phi.transpose() * mass.asDiagonal() * F;
  const Eigen::MatrixXd A_sub = s.MPhi_sub.transpose() * Fsub;
  EXPECT_LT((A_full - A_sub).cwiseAbs().maxCoeff(), 1e-13);
}

TEST(GridSubsample, EmptyInputAndBadArguments) {
  const Eigen::MatrixXd none(0, 3), rows(0, 2);
  const GridSubsample g = grid_subsample(none, 0.1, {{rows, Reduction::Mean}});
  EXPECT_EQ(g.points.rows(), 0);
  EXPECT_EQ(g.assignment.size(), 0);
  ASSERT_EQ(g.rows.size(), 1u);
  EXPECT_EQ(g.rows[0].cols(), 2);

  const Eigen::MatrixXd P = uniform(10, 3, 1);
  EXPECT_THROW(grid_subsample(P, 0.0), InputError);
  EXPECT_THROW(grid_subsample(P, -1.0), InputError);
  EXPECT_THROW(grid_subsample(P, std::nan("")), InputError);
  EXPECT_THROW(grid_subsample(Eigen::MatrixXd(10, 2), 0.1), InputError);
  const Eigen::MatrixXd short_rows(9, 2);
  EXPECT_THROW(grid_subsample(P, 0.1, {{short_rows, Reduction::Sum}}), InputError);
  Eigen::MatrixXd bad = P;
  bad(3, 1) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(grid_subsample(bad, 0.1), InputError);
  EXPECT_THROW(grid_subsample(P, 1e-9), InputError);  // 2e9 cells per axis: more than the key holds
  EXPECT_THROW(subsample_shape(P, Eigen::MatrixXd(9, 2), Eigen::VectorXd::Ones(10), 0.1), InputError);
}
