#include "gfm/spectral/sparse_ldlt.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <cmath>
#include <memory>
#include <random>
#include <stdexcept>
#include <vector>

#include "gfm/mesh/primitives.h"
#include "gfm/spectral/laplacian.h"
#include "test_util.h"

using namespace gfm;

namespace {

using SpMat = Eigen::SparseMatrix<double>;

// A random symmetric matrix with both triangles stored: `edges` random off-diagonal pairs in
// [-1, 1], and the diagonal set to (row's absolute sum + margin), minus shift. margin > 0 and
// shift = 0 give a positive definite matrix; a shift inside the spectrum an indefinite one.
SpMat random_symmetric(int n, int edges, double shift, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Triplet<double>> t;
  Eigen::VectorXd row_sum = Eigen::VectorXd::Zero(n);
  for (int e = 0; e < edges; ++e) {
    const int i = pick(rng), j = pick(rng);
    if (i == j) continue;
    const double v = u(rng);
    t.emplace_back(i, j, v);
    t.emplace_back(j, i, v);
    row_sum(i) += std::abs(v);
    row_sum(j) += std::abs(v);
  }
  for (int i = 0; i < n; ++i) t.emplace_back(i, i, row_sum(i) + 0.1 - shift);
  SpMat A(n, n);
  A.setFromTriplets(t.begin(), t.end());  // duplicates summed
  A.makeCompressed();
  return A;
}

// [[a00 a10] [a10 a11]], all four entries stored.
SpMat two_by_two(double a00, double a10, double a11) {
  SpMat A(2, 2);
  A.insert(0, 0) = a00;
  A.insert(1, 0) = a10;
  A.insert(0, 1) = a10;
  A.insert(1, 1) = a11;
  A.makeCompressed();
  return A;
}

// What any correct factorization of A must give: A x = b solved to rounding, the number of
// negative pivots equal to the number of negative eigenvalues, and the product of the pivots
// equal to det A (in log-magnitude and sign).
void expect_factorization_of(const SpMat& A, const char* what) {
  SCOPED_TRACE(what);
  const int n = static_cast<int>(A.rows());
  auto pattern = std::make_shared<const LdltPattern>(A);
  SparseLdlt ldlt(pattern);
  ASSERT_TRUE(ldlt.factorize(A));
  const Eigen::MatrixXd dense(A);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(dense);
  const Eigen::VectorXd lambda = eig.eigenvalues();
  EXPECT_EQ(ldlt.negative_pivots(), static_cast<int>((lambda.array() < 0).count()));
  const double log_det = lambda.array().abs().log().sum();
  EXPECT_NEAR(ldlt.pivots().array().abs().log().sum(), log_det, 1e-9 * std::max(1.0, std::abs(log_det)));
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  const Eigen::VectorXd b = Eigen::VectorXd::NullaryExpr(n, [&]() { return g(rng); });
  Eigen::VectorXd x = b;
  ldlt.solve_in_place(x);
  // Without pivoting the backward error of an indefinite factorization grows with the pivots'
  // growth |L| |D| |L^T|, not with A: the bound is relative to that.
  Eigen::SimplicialLDLT<SpMat, Eigen::Lower, Eigen::NaturalOrdering<int>> simplicial(A);
  ASSERT_EQ(simplicial.info(), Eigen::Success);
  const Eigen::MatrixXd L = Eigen::MatrixXd(SpMat(simplicial.matrixL()));
  const double growth =
      (L.cwiseAbs() * simplicial.vectorD().cwiseAbs().asDiagonal() * L.cwiseAbs().transpose()).cwiseAbs().maxCoeff() /
      dense.cwiseAbs().maxCoeff();
  const double cond = lambda.cwiseAbs().maxCoeff() / lambda.cwiseAbs().minCoeff();
  ASSERT_LT(1e-14 * cond * growth, 1e-4) << "a test matrix too ill-conditioned for the residual to mean anything";
  EXPECT_LT((dense * x - b).norm() / b.norm(), 1e-14 * cond * growth)
      << "condition number " << cond << ", growth " << growth;
  // Non-zeros of L: those of a simplicial factorization in the same (natural) order, which
  // a postorder of the elimination tree does not change.
  EXPECT_EQ(pattern->factor_nonzeros(), SpMat(simplicial.matrixL()).nonZeros() - n);
  EXPECT_GE(pattern->stored_entries(), pattern->factor_nonzeros() + n);
}

}  // namespace

TEST(SparseLdlt, RandomPositiveDefiniteAndIndefiniteMatrices) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    expect_factorization_of(random_symmetric(120, 200, 0.0, seed), "sparse, positive definite");
    expect_factorization_of(random_symmetric(120, 200, 1.7, seed), "sparse, indefinite");
    expect_factorization_of(random_symmetric(60, 1500, 0.0, seed), "nearly dense, positive definite");
    expect_factorization_of(random_symmetric(60, 1500, 9.0, seed), "nearly dense, indefinite");
  }
}

TEST(SparseLdlt, ShapesOfTheEliminationTree) {
  // Diagonal: n one-column supernodes, nothing below; a path (tridiagonal): one chain;
  // two disconnected blocks: a forest; a dense matrix: one supernode.
  const int n = 50;
  std::vector<Eigen::Triplet<double>> diag, path, dense;
  for (int i = 0; i < n; ++i) {
    diag.emplace_back(i, i, 1.0 + i);
    path.emplace_back(i, i, i % 3 == 0 ? -2.5 : 2.5);
    if (i + 1 < n) {
      path.emplace_back(i, i + 1, 1.0);
      path.emplace_back(i + 1, i, 1.0);
    }
    for (int j = 0; j < n; ++j) dense.emplace_back(i, j, i == j ? n : 1.0 / (1 + i + j));
  }
  SpMat D(n, n), P(n, n), F(n, n);
  D.setFromTriplets(diag.begin(), diag.end());
  P.setFromTriplets(path.begin(), path.end());
  F.setFromTriplets(dense.begin(), dense.end());
  expect_factorization_of(D, "diagonal");
  expect_factorization_of(P, "path, indefinite");
  expect_factorization_of(F, "dense");
  EXPECT_EQ(LdltPattern(D).supernodes(), n);
  EXPECT_EQ(LdltPattern(F).supernodes(), 1);
  // The path's factor has one non-zero below each pivot, so no two columns share a structure
  // exactly: its supernodes come from merging alone, with explicit zeros.
  const LdltPattern path_pattern(P);
  EXPECT_EQ(path_pattern.factor_nonzeros(), n - 1);
  EXPECT_LT(path_pattern.supernodes(), n / 4);
  EXPECT_GT(path_pattern.stored_entries(), path_pattern.factor_nonzeros() + n);
  // Two copies of the path interleaved (one on the even indices, one on the odd ones): a forest
  // of two trees whose postorder is not the identity.
  std::vector<Eigen::Triplet<double>> forest;
  for (const auto& t : path) {
    forest.emplace_back(2 * t.row(), 2 * t.col(), t.value());
    forest.emplace_back(2 * t.row() + 1, 2 * t.col() + 1, t.value() + 0.25);
  }
  SpMat T(2 * n, 2 * n);
  T.setFromTriplets(forest.begin(), forest.end());
  expect_factorization_of(T, "forest");
  // One row and column.
  SpMat one(1, 1);
  one.insert(0, 0) = -3;
  one.makeCompressed();
  expect_factorization_of(one, "1 by 1");
  // A diagonal entry not stored, which elimination fills: [[2 1 0] [1 . 1] [0 1 2]], pivots 2, -1/2, 4.
  SpMat hole(3, 3);
  hole.insert(0, 0) = 2;
  hole.insert(1, 0) = 1;
  hole.insert(0, 1) = 1;
  hole.insert(2, 1) = 1;
  hole.insert(1, 2) = 1;
  hole.insert(2, 2) = 2;
  hole.makeCompressed();
  expect_factorization_of(hole, "missing diagonal entry");
  // Explicit zeros off the diagonal.
  SpMat zeros = random_symmetric(90, 160, 0.9, 21);
  for (int j = 0; j < zeros.outerSize(); j += 3)
    for (SpMat::InnerIterator it(zeros, j); it; ++it)
      if (it.row() != it.col()) {
        zeros.coeffRef(it.row(), it.col()) = 0;
        zeros.coeffRef(it.col(), it.row()) = 0;
      }
  expect_factorization_of(zeros, "explicit zeros");
}

TEST(SparseLdlt, ShiftedMeshLaplacianCountsEigenvaluesBelowTheShift) {
  // W - sigma M of a sphere mesh: the inertia counts the generalized eigenvalues below sigma.
  const Mesh m = icosphere(2);
  const SpMat W = cotangent_stiffness(m);
  const Eigen::VectorXd mass = mass_diagonal(m, MassType::MixedVoronoi);
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> dense(Eigen::MatrixXd(W),
                                                                  Eigen::MatrixXd(mass.asDiagonal()));
  const Eigen::VectorXd lambda = dense.eigenvalues();
  auto pattern = std::make_shared<const LdltPattern>(W);
  for (double sigma : {-0.01, 1.0, 4.5, 13.0, 40.0}) {
    SpMat K = W;
    for (int i = 0; i < K.rows(); ++i) K.coeffRef(i, i) -= sigma * mass(i);
    SparseLdlt ldlt(pattern);
    ASSERT_TRUE(ldlt.factorize(K)) << sigma;
    EXPECT_EQ(ldlt.negative_pivots(), static_cast<int>((lambda.array() < sigma).count())) << sigma;
    SparseLdlt count(pattern);  // pivots only: the same inertia, no solve
    ASSERT_TRUE(count.factorize(K, false));
    EXPECT_EQ(count.negative_pivots(), ldlt.negative_pivots());
    EXPECT_EQ(count.pivots(), ldlt.pivots());
    Eigen::VectorXd x = Eigen::VectorXd::Ones(K.rows());
    EXPECT_THROW(count.solve_in_place(x), gfm::InternalError);
    expect_factorization_of(K, "shifted sphere Laplacian");
  }
}

TEST(SparseLdlt, OnlyTheLowerTriangleIsRead) {
  const SpMat A = random_symmetric(80, 150, 0.7, 11);
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(80, -1, 2);
  // The lower triangle alone, and the whole matrix with junk in its upper triangle: both are
  // the symmetric matrix of the lower triangle.
  SpMat lower = A.triangularView<Eigen::Lower>();
  lower.makeCompressed();
  SpMat junk = A;
  for (int j = 0; j < junk.outerSize(); ++j)
    for (SpMat::InnerIterator it(junk, j); it; ++it)
      if (it.row() < it.col()) it.valueRef() = 100.0 + it.row();
  for (const SpMat* M : {&lower, &junk}) {
    SparseLdlt ldlt(std::make_shared<const LdltPattern>(*M));
    ASSERT_TRUE(ldlt.factorize(*M));
    Eigen::VectorXd x = b;
    ldlt.solve_in_place(x);
    EXPECT_LT((Eigen::MatrixXd(A) * x - b).norm() / b.norm(), 1e-10);
  }
  // The upper triangle alone would read as the diagonal: refused.
  SpMat upper = A.triangularView<Eigen::Upper>();
  upper.makeCompressed();
  EXPECT_THROW(LdltPattern{upper}, gfm::InputError);
}

TEST(SparseLdlt, AmdOrderedMeshMatrixInTwoThreads) {
  // The eigen-solve's case: W - sigma M of a mesh, AMD-ordered (wide supernodes, a deep stack
  // of updates), several shifts factorized at once on one shared pattern.
  const Mesh m = icosphere(3);
  const SpMat W0 = cotangent_stiffness(m);
  const Eigen::VectorXd mass0 = mass_diagonal(m, MassType::Lumped);
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> to_original;
  Eigen::AMDOrdering<int>()(W0, to_original);
  const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> to_permuted = to_original.inverse();
  SpMat W;
  W = W0.twistedBy(to_permuted);
  const Eigen::VectorXd mass = to_permuted * mass0;
  auto pattern = std::make_shared<const LdltPattern>(W);
  EXPECT_LT(pattern->supernodes(), W.rows() / 2);
  const std::vector<double> shifts = {-0.01, 2.0, 6.5, 19.0};
  std::vector<SpMat> K(shifts.size(), W);
  for (std::size_t u = 0; u < shifts.size(); ++u)
    for (int i = 0; i < W.rows(); ++i) K[u].coeffRef(i, i) -= shifts[u] * mass(i);
  std::vector<Eigen::VectorXd> serial(shifts.size()), parallel(shifts.size());
  for (std::size_t u = 0; u < shifts.size(); ++u) {
    SparseLdlt f(pattern);
    ASSERT_TRUE(f.factorize(K[u]));
    serial[u] = f.pivots();
    expect_factorization_of(K[u], "AMD-ordered shifted sphere Laplacian");
  }
#pragma omp parallel for num_threads(2) schedule(static, 1)
  for (int u = 0; u < static_cast<int>(shifts.size()); ++u) {
    SparseLdlt f(pattern);
    if (f.factorize(K[static_cast<std::size_t>(u)])) parallel[static_cast<std::size_t>(u)] = f.pivots();
  }
  for (std::size_t u = 0; u < shifts.size(); ++u) EXPECT_EQ(parallel[u], serial[u]) << shifts[u];
}

TEST(SparseLdlt, OneObjectFactorizesAgain) {
  // [[2 1] [1 1]] succeeds, [[1 1] [1 1]] (same pattern) has a zero pivot, a pivots-only
  // factorization cannot solve: each outcome replaces the one before.
  const SpMat good = two_by_two(2, 1, 1), bad = two_by_two(1, 1, 1);
  SparseLdlt f(std::make_shared<const LdltPattern>(good));
  double x[2] = {3, 2};
  ASSERT_TRUE(f.factorize(good));
  f.solve_in_place(x);
  EXPECT_NEAR(x[0], 1, 1e-15);
  EXPECT_NEAR(x[1], 1, 1e-15);
  EXPECT_FALSE(f.factorize(bad));
  EXPECT_THROW(f.solve_in_place(x), gfm::InternalError);
  ASSERT_TRUE(f.factorize(good, false));
  EXPECT_EQ(f.negative_pivots(), 0);
  EXPECT_THROW(f.solve_in_place(x), gfm::InternalError);
  ASSERT_TRUE(f.factorize(good));
  f.solve_in_place(x);
  EXPECT_TRUE(std::isfinite(x[0]));
}

TEST(SparseLdlt, ReportsZeroPivotsAndRejectsAnotherPattern) {
  // An exact zero pivot: diag(1, 0, 2), and [[1, 1], [1, 1]] whose second pivot is 1 - 1 = 0.
  SpMat Z(3, 3);
  Z.insert(0, 0) = 1;
  Z.insert(1, 1) = 0;
  Z.insert(2, 2) = 2;
  Z.makeCompressed();
  SparseLdlt z(std::make_shared<const LdltPattern>(Z));
  EXPECT_FALSE(z.factorize(Z));
  EXPECT_FALSE(z.ok());
  double x[3] = {1, 1, 1};
  EXPECT_THROW(z.solve_in_place(x), gfm::InternalError);
  const SpMat O = two_by_two(1, 1, 1);
  SparseLdlt o(std::make_shared<const LdltPattern>(O));
  EXPECT_FALSE(o.factorize(O));
  SpMat nan = O;
  nan.coeffRef(1, 1) = std::nan("");
  EXPECT_FALSE(o.factorize(nan));
  // Another pattern, or another size, is refused.
  SpMat A = random_symmetric(30, 40, 0.0, 5), B = random_symmetric(30, 41, 0.0, 6);
  SparseLdlt a(std::make_shared<const LdltPattern>(A));
  EXPECT_THROW(a.factorize(B), gfm::InputError);
  EXPECT_THROW(a.factorize(random_symmetric(31, 40, 0.0, 5)), gfm::InputError);
  EXPECT_THROW(LdltPattern(SpMat(3, 4)), gfm::InputError);
  EXPECT_THROW(SparseLdlt(nullptr), gfm::InputError);
}
