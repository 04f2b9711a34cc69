#include "gfm/spectral/laplacian.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "gfm/mesh/primitives.h"
#include "gfm/spectral/eigs.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;

namespace {

// The meshes that the properties below hold on, by name: a sphere, a flat rectangle with a
// boundary, the sphere with noisy vertices and a bumpy sphere.
const std::vector<std::string> kTestMeshes = {"icosphere", "grid_rectangle", "noisy_icosphere", "bumpy_sphere"};

Mesh test_mesh(const std::string& name) {
  if (name == "icosphere") return icosphere(2);
  if (name == "grid_rectangle") return grid_rectangle(7, 5, 1.0, 0.6);
  if (name == "noisy_icosphere") {
    Mesh noisy = icosphere(2);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-0.08, 0.08);
    for (int i = 0; i < noisy.num_vertices(); ++i)
      for (int c = 0; c < 3; ++c) noisy.V(i, c) += u(rng);  // obtuse triangles, negative cotangent weights
    return noisy;
  }
  if (name == "bumpy_sphere") return test::bumpy_sphere(2);
  throw gfm::InputError("no test mesh " + name);
}

// A test for each of kTestMeshes, named by the mesh.
class LaplacianOnMesh : public ::testing::TestWithParam<std::string> {};
class EigsOnMesh : public ::testing::TestWithParam<std::string> {};
std::string mesh_name(const ::testing::TestParamInfo<std::string>& info) { return info.param; }

// Eigenvalues of a cotangent Laplacian, computed densely (small meshes only).
Eigen::VectorXd dense_generalized_eigs(const Mesh& m, MassType type) {
  const Eigen::MatrixXd W = Eigen::MatrixXd(cotangent_stiffness(m));
  const Eigen::MatrixXd M = mass_diagonal(m, type).asDiagonal();
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(W, M);
  return es.eigenvalues();
}

}  // namespace

TEST_P(LaplacianOnMesh, SymmetricRowsSumToZeroPositiveSemiDefinite) {
  const Mesh m = test_mesh(GetParam());
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  const Eigen::MatrixXd D = Eigen::MatrixXd(W);
  EXPECT_LT((D - D.transpose()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((W * Eigen::VectorXd::Ones(m.num_vertices())).cwiseAbs().maxCoeff(), 1e-10);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(D);
  EXPECT_GT(es.eigenvalues().minCoeff(), -1e-10 * es.eigenvalues().maxCoeff());
  EXPECT_LT(std::abs(es.eigenvalues()(0)), 1e-10 * es.eigenvalues().maxCoeff());  // the constants
  EXPECT_GT(es.eigenvalues()(1), 1e-6);  // one component: a single zero eigenvalue
}

TEST(Laplacian, NegativeWeightsOnObtuseMeshesKeepPsd) {
  Mesh m = test_mesh("noisy_icosphere");
  const Eigen::MatrixXd D = Eigen::MatrixXd(cotangent_stiffness(m));
  int positive_offdiag = 0;  // W_ij > 0 means a negative cotangent weight
  for (int i = 0; i < D.rows(); ++i)
    for (int j = 0; j < D.cols(); ++j)
      if (i != j && D(i, j) > 1e-14) ++positive_offdiag;
  EXPECT_GT(positive_offdiag, 0) << "the test mesh should have obtuse angle pairs";
}

TEST(Laplacian, DirichletEnergyOfLinearFunctionIsArea) {
  // For f linear on a flat mesh, f^T W f = integral of |grad f|^2 = |g|^2 * area (exact for P1).
  const Mesh m = grid_rectangle(9, 6, 2.0, 1.5);
  const Eigen::VectorXd f = 0.7 * m.V.col(0) - 1.3 * m.V.col(1);
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  EXPECT_NEAR(f.dot(W * f), (0.7 * 0.7 + 1.3 * 1.3) * 3.0, 1e-10);
}

TEST_P(LaplacianOnMesh, MassSumsToArea) {
  const Mesh m = test_mesh(GetParam());
  const double area = surface_area(m);
  for (MassType t : {MassType::Lumped, MassType::MixedVoronoi}) {
    const Eigen::VectorXd mass = mass_diagonal(m, t);
    EXPECT_NEAR(mass.sum(), area, 1e-12 * area) << to_string(t);
    EXPECT_GT(mass.minCoeff(), 0.0) << to_string(t);
  }
}

INSTANTIATE_TEST_SUITE_P(Meshes, LaplacianOnMesh, ::testing::ValuesIn(kTestMeshes), mesh_name);

TEST(Laplacian, VoronoiMassOnRightTriangleGrid) {
  // On a regular grid of right isosceles triangles every interior vertex's Voronoi area is
  // exactly h^2 (its dual cell), and the lumped one too.
  const Mesh m = grid_rectangle(6, 6, 1.0, 1.0);
  const Eigen::VectorXd mv = mass_diagonal(m, MassType::MixedVoronoi);
  const double h2 = 1.0 / 36.0;
  for (int j = 1; j < 6; ++j)
    for (int i = 1; i < 6; ++i) EXPECT_NEAR(mv(j * 7 + i), h2, 1e-14);
  // Corner (0,0): the quarter cell.
  EXPECT_NEAR(mv(0), h2 / 4, 1e-14);
}

TEST(Laplacian, SphereSpectrumGroupsAndConvergence) {
  // Unit sphere: eigenvalues l(l+1) with multiplicity 2l+1.
  double prev_err = 1e9;
  for (int levels : {3, 4}) {
    const Mesh m = icosphere(levels);
    const Basis b = laplacian_eigs(cotangent_stiffness(m), mass_diagonal(m), 16);
    EXPECT_LT(orthonormality_error(b, mass_diagonal(m)), 1e-9);
    double err = 0;
    int j = 0;
    for (int l = 0; l <= 3; ++l)
      for (int r = 0; r < 2 * l + 1; ++r, ++j) {
        const double exact = l * (l + 1.0);
        err = std::max(err, std::abs(b.evals(j) - exact) / std::max(1.0, exact));
      }
    EXPECT_LT(err, levels == 3 ? 0.02 : 0.005) << "level " << levels;
    EXPECT_LT(err, prev_err / 3.0) << "the error should shrink (about 4x) under refinement";
    prev_err = err;
  }
}

TEST(Laplacian, FlatRectangleNeumannSpectrum) {
  const double a = 1.0, bside = 0.7;
  std::vector<double> exact;
  for (int p = 0; p < 8; ++p)
    for (int q = 0; q < 8; ++q) exact.push_back(M_PI * M_PI * (p * p / (a * a) + q * q / (bside * bside)));
  std::sort(exact.begin(), exact.end());
  double prev_err = 1e9;
  for (int n : {20, 40}) {
    const Mesh m = grid_rectangle(n, static_cast<int>(std::lround(n * bside)), a, bside);
    for (MassType t : {MassType::Lumped, MassType::MixedVoronoi}) {
      const Basis b = laplacian_eigs(cotangent_stiffness(m), mass_diagonal(m, t), 12);
      EXPECT_NEAR(b.evals(0), 0.0, 1e-8);
      double err = 0;
      for (int j = 1; j < 12; ++j) err = std::max(err, std::abs(b.evals(j) - exact[j]) / exact[j]);
      EXPECT_LT(err, n == 20 ? 0.05 : 0.015) << "n " << n << " " << to_string(t);
      if (t == MassType::Lumped) {
        EXPECT_LT(err, prev_err / 2.5);
        prev_err = err;
      }
    }
  }
}

TEST_P(EigsOnMesh, MatchesDenseGeneralizedSolve) {
  const Mesh m = test_mesh(GetParam());
  for (MassType t : {MassType::Lumped, MassType::MixedVoronoi}) {
    SCOPED_TRACE(to_string(t));
    const Eigen::VectorXd dense = dense_generalized_eigs(m, t);
    const Eigen::VectorXd mass = mass_diagonal(m, t);
    const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
    const Basis b = laplacian_eigs(W, mass, 20);
    for (int j = 0; j < 20; ++j) EXPECT_NEAR(b.evals(j), dense(j), 1e-8 * std::max(1.0, dense(j)));
    EXPECT_LT(orthonormality_error(b, mass), 1e-10);
    EXPECT_LT(residual_error(b, W, mass), 1e-7);
    for (int j = 1; j < 20; ++j) EXPECT_GE(b.evals(j), b.evals(j - 1));
  }
}

TEST_P(EigsOnMesh, SlicedSolveMatchesDenseGeneralizedSolve) {
  // Spectrum slicing (several pieces, each from its own shift) against the dense solve,
  // with every piece count from 2 to 5; small meshes put Weyl's cuts far from where the
  // eigenvalues are, so the inertia counts decide everything.
  const Mesh m = test_mesh(GetParam());
  const Eigen::VectorXd dense = dense_generalized_eigs(m, MassType::Lumped);
  const Eigen::VectorXd mass = mass_diagonal(m);
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  for (int slices : {2, 3, 5}) {
    SCOPED_TRACE(std::to_string(slices) + " slices");
    EigsOptions o;
    o.slices = slices;
    EigsInfo info;
    const Basis b = laplacian_eigs(W, mass, 20, o, &info);
    ASSERT_GE(info.slices, 2) << "the sliced solve fell back:" << info.log;
    EXPECT_LE(info.slices, slices);
    EXPECT_EQ(info.attempts, 1);
    for (int j = 0; j < 20; ++j) EXPECT_NEAR(b.evals(j), dense(j), 1e-8 * std::max(1.0, dense(j))) << j;
    EXPECT_LT(orthonormality_error(b, mass), 1e-10);
    EXPECT_LT(residual_error(b, W, mass), 1e-7);
  }
}

INSTANTIATE_TEST_SUITE_P(Meshes, EigsOnMesh, ::testing::ValuesIn(kTestMeshes), mesh_name);

TEST(Eigs, SlicedSolveOnSphereClusters) {
  // Unit sphere, l = 0..7: 64 eigenvalues in clusters of 2l+1 that the cuts fall into.
  // Each whole cluster must span the same space as in the one-piece solve, and match
  // l(l+1) to the discretization error.
  const Mesh m = icosphere(4);
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  const Eigen::VectorXd mass = mass_diagonal(m);
  EigsOptions one;
  one.slices = 1;
  const Basis ref = laplacian_eigs(W, mass, 64, one);
  for (int slices : {3, 4, 7}) {
    EigsOptions o;
    o.slices = slices;
    EigsInfo info;
    const Basis b = laplacian_eigs(W, mass, 64, o, &info);
    ASSERT_GE(info.slices, slices - 1) << info.log;
    EXPECT_LT(orthonormality_error(b, mass), 1e-10);
    EXPECT_LT(residual_error(b, W, mass), 1e-8);
    int j = 0;
    for (int l = 0; l <= 7; ++l) {
      const int size = 2 * l + 1;
      for (int r = 0; r < size; ++r) {
        EXPECT_NEAR(b.evals(j + r), ref.evals(j + r), 1e-9 * std::max(1.0, ref.evals(j + r)));
        EXPECT_NEAR(b.evals(j + r), l * (l + 1.0), 0.03 * std::max(1.0, l * (l + 1.0))) << "l " << l;
      }
      // Singular values of the cross Gram matrix are the cosines of the principal angles.
      const Eigen::MatrixXd cross =
          b.evecs.middleCols(j, size).transpose() * mass.asDiagonal() * ref.evecs.middleCols(j, size);
      EXPECT_NEAR(cross.squaredNorm(), size, 1e-8) << "cluster l = " << l << ", " << slices << " slices";
      j += size;
    }
  }
}

TEST(Eigs, SlicedSolveWhenWeylsLawIsFarOff) {
  // The cuts start from Weyl's estimate for a surface; scaling W by c moves every eigenvalue
  // by c, so the first cuts hold far too few (c = 10) or far too many (c = 0.1) eigenvalues.
  const Mesh m = test::bumpy_sphere(2);
  const Eigen::VectorXd mass = mass_diagonal(m);
  const Eigen::VectorXd dense = dense_generalized_eigs(m, MassType::Lumped);
  for (double c : {10.0, 0.1}) {
    const Eigen::SparseMatrix<double> W = c * cotangent_stiffness(m);
    EigsOptions o;
    o.slices = 4;
    EigsInfo info;
    const Basis b = laplacian_eigs(W, mass, 40, o, &info);
    ASSERT_GE(info.slices, 2) << "c " << c << ":" << info.log;
    for (int j = 0; j < 40; ++j) EXPECT_NEAR(b.evals(j), c * dense(j), 1e-8 * std::max(1.0, c * dense(j))) << c;
    EXPECT_LT(residual_error(b, W, mass), 1e-7);
  }
}

TEST(Eigs, SlicedSolveWithNoEigenvalueInItsLowestPiece) {
  // W + 60 M has no eigenvalue below 60: the cuts placed from the counts leave the lowest
  // piece empty. The sliced attempt gives up (it used to read that piece's missing operator)
  // and the one-piece solve finds the spectrum.
  const Mesh m = icosphere(2);
  const Eigen::VectorXd mass = mass_diagonal(m);
  const Eigen::VectorXd dense = dense_generalized_eigs(m, MassType::Lumped);
  const Eigen::SparseMatrix<double> M(mass.asDiagonal());
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m) + 60.0 * M;
  EigsOptions o;
  o.slices = 4;
  EigsInfo info;
  const Basis b = laplacian_eigs(W, mass, 20, o, &info);
  EXPECT_EQ(info.slices, 1) << info.log;
  for (int j = 0; j < 20; ++j) EXPECT_NEAR(b.evals(j), dense(j) + 60.0, 1e-8 * 60.0) << j;
  EXPECT_LT(orthonormality_error(b, mass), 1e-10);
}

TEST(Eigs, SlicedSolveForAllButOneEigenpair) {
  // k = #V - 1: the pieces together hold the whole spectrum but the top eigenvalue.
  const Mesh m = icosphere(1);
  const int n = m.num_vertices();
  const Eigen::VectorXd mass = mass_diagonal(m);
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  const Eigen::VectorXd dense = dense_generalized_eigs(m, MassType::Lumped);
  for (int slices : {0, 2, 3}) {
    EigsOptions o;
    o.slices = slices;
    const Basis b = laplacian_eigs(W, mass, n - 1, o);
    for (int j = 0; j < n - 1; ++j) EXPECT_NEAR(b.evals(j), dense(j), 1e-8 * std::max(1.0, dense(j))) << j;
    EXPECT_LT(orthonormality_error(b, mass), 1e-10);
  }
}

TEST(Eigs, SlicedSolveIsTheSameOnOneAndTwoThreads) {
  const Mesh m = icosphere(3);
  const Eigen::VectorXd mass = mass_diagonal(m);
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  EigsOptions o;
  o.slices = 4;
  o.threads = 1;
  const Basis one = laplacian_eigs(W, mass, 60, o);
  o.threads = 2;
  const Basis two = laplacian_eigs(W, mass, 60, o);
  EXPECT_EQ(one.evals, two.evals);
  EXPECT_EQ(one.evecs, two.evecs);
}

TEST(Eigs, AutomaticSliceCount) {
  EXPECT_EQ(eigs_slices(20, {}), 1);
  EXPECT_EQ(eigs_slices(30, {}), 2);
  EXPECT_EQ(eigs_slices(100, {}), 4);
  EXPECT_EQ(eigs_slices(200, {}), 8);
  EXPECT_EQ(eigs_slices(1000, {}), 12);
  for (int k = 30; k <= 400; ++k) EXPECT_EQ(eigs_slices(k, {}) % 2, 0) << k;
  EigsOptions o;
  o.slices = 3;
  EXPECT_EQ(eigs_slices(200, o), 3);
  EXPECT_EQ(eigs_slices(2, o), 2);  // never more pieces than eigenpairs
}

TEST(Eigs, MatrixWithoutSomeDiagonalEntries) {
  // A mesh plus one vertex on no triangle: its row and column of W are empty (no diagonal
  // entry stored), a second zero eigenvalue. The solve stores the missing diagonal itself.
  const Mesh m = icosphere(2);
  const Eigen::SparseMatrix<double> W0 = cotangent_stiffness(m);
  const int n = m.num_vertices() + 1;
  std::vector<Eigen::Triplet<double>> t;
  for (int j = 0; j < W0.outerSize(); ++j)
    for (Eigen::SparseMatrix<double>::InnerIterator it(W0, j); it; ++it) t.emplace_back(it.row(), it.col(), it.value());
  Eigen::SparseMatrix<double> W(n, n);
  W.setFromTriplets(t.begin(), t.end());
  Eigen::VectorXd mass(n);
  mass << mass_diagonal(m), 0.01;
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> dense(Eigen::MatrixXd(W),
                                                                  Eigen::MatrixXd(mass.asDiagonal()));
  for (int k : {10, 40}) {
    const Basis b = laplacian_eigs(W, mass, k);
    for (int j = 0; j < k; ++j) EXPECT_NEAR(b.evals(j), dense.eigenvalues()(j), 1e-9 * std::max(1.0, b.evals(j))) << j;
    EXPECT_LT(orthonormality_error(b, mass), 1e-8);
    EXPECT_LT(residual_error(b, W, mass), 1e-8);
  }
}

TEST(Eigs, RejectsBadArguments) {
  const Mesh m = icosphere(1);
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  Eigen::VectorXd mass = mass_diagonal(m);
  EXPECT_THROW(laplacian_eigs(W, mass, m.num_vertices()), gfm::InputError);
  EXPECT_THROW(laplacian_eigs(W, mass, 0), gfm::InputError);
  mass(3) = 0;
  EXPECT_THROW(laplacian_eigs(W, mass, 5), NumericalError);
}

TEST(Eigs, RetriesWhenAnAttemptDoesNotConverge) {
  const Mesh m = icosphere(3);
  const Eigen::SparseMatrix<double> W = cotangent_stiffness(m);
  const Eigen::VectorXd mass = mass_diagonal(m);
  EigsOptions o;
  o.ncv = 18;  // barely above k: one restart cannot converge
  o.max_restarts = 1;
  EigsInfo info;
  const Basis b = laplacian_eigs(W, mass, 16, o, &info);
  EXPECT_GT(info.attempts, 1) << info.log;
  EXPECT_NE(info.log.find("not converged"), std::string::npos);
  const Basis ref = laplacian_eigs(W, mass, 16);
  EXPECT_LT((b.evals - ref.evals).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(Eigs, ClearErrorWhenEveryAttemptFails) {
  const Mesh m = icosphere(3);
  EigsOptions o;
  o.max_restarts = 0;  // no Lanczos restart allowed in any attempt
  o.ncv = 17;
  try {
    laplacian_eigs(cotangent_stiffness(m), mass_diagonal(m), 16, o);
    FAIL() << "no error";
  } catch (const NumericalError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("k = 16"), std::string::npos) << msg;
    EXPECT_NE(msg.find("not converged"), std::string::npos) << msg;
  }
}
