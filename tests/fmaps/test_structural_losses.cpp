// The structural losses (fmaps/structural_losses.h): zero where the structure holds, and their
// gradients against central differences.
#include <gtest/gtest.h>

#include <Eigen/QR>
#include <Eigen/SVD>
#include <functional>

#include "gfm/fmaps/structural_losses.h"
#include "gfm/util/error.h"
#include "gradcheck.h"

namespace gfm {
namespace {

using test::numerical_gradient;
using test::random_matrix;
using test::relative_error;

Eigen::VectorXd flat(const Eigen::MatrixXd& m) { return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size()); }

TEST(StructuralLosses, VanishWhereTheStructureHolds) {
  // An orthogonal map and its inverse: bijective and orthogonal.
  const Eigen::MatrixXd Q =
      Eigen::HouseholderQR<Eigen::MatrixXd>(random_matrix<Eigen::MatrixXd>(6, 6, 1)).householderQ();
  EXPECT_NEAR(orthogonality_loss(Q), 0, 1e-24);
  EXPECT_NEAR(bijectivity_loss(Q, Q.transpose()), 0, 1e-24);
  // A diagonal map between shapes with the same spectrum commutes with the Laplacians, and a
  // map that mixes two eigenvalues apart does not.
  const Eigen::VectorXd evals = Eigen::VectorXd::LinSpaced(6, 0.0, 5.0);
  EXPECT_EQ(
      laplacian_commutativity_loss(Eigen::MatrixXd(Eigen::VectorXd::Constant(6, -0.7).asDiagonal()), evals, evals),
      0.0);
  Eigen::MatrixXd mix = Eigen::MatrixXd::Zero(6, 6);
  mix(1, 3) = 0.5;  // (lambda_3 - lambda_1)^2 = 4
  EXPECT_DOUBLE_EQ(laplacian_commutativity_loss(mix, evals, evals), 0.25 * 4.0);
  // Orthogonality of a non-square map (kb > ka): its columns are orthonormal.
  EXPECT_NEAR(orthogonality_loss(Q.leftCols(4)), 0, 1e-24);
  EXPECT_GT(orthogonality_loss(2.0 * Q), 1.0);
}

TEST(StructuralLosses, GradientsByCentralDifferences) {
  Eigen::MatrixXd C_ab = random_matrix<Eigen::MatrixXd>(5, 4, 2), C_ba = random_matrix<Eigen::MatrixXd>(4, 5, 3);
  const Eigen::VectorXd ea = Eigen::VectorXd::LinSpaced(6, 0.0, 2.5), eb = Eigen::VectorXd::LinSpaced(5, 0.1, 3.0);
  Eigen::MatrixXd d_ab, d_ba;
  bijectivity_loss(C_ab, C_ba, &d_ab, &d_ba);
  const std::function<double()> bij = [&] { return bijectivity_loss(C_ab, C_ba); };
  EXPECT_LT(relative_error(numerical_gradient(bij, C_ab.data(), C_ab.size()), flat(d_ab)), 1e-8);
  EXPECT_LT(relative_error(numerical_gradient(bij, C_ba.data(), C_ba.size()), flat(d_ba)), 1e-8);
  Eigen::MatrixXd d_orth;
  orthogonality_loss(C_ab, &d_orth);
  const std::function<double()> orth = [&] { return orthogonality_loss(C_ab); };
  EXPECT_LT(relative_error(numerical_gradient(orth, C_ab.data(), C_ab.size()), flat(d_orth)), 1e-8);
  Eigen::MatrixXd d_lap = Eigen::MatrixXd::Ones(5, 4);  // a given buffer is added to
  laplacian_commutativity_loss(C_ab, ea, eb, &d_lap);
  const std::function<double()> lap = [&] { return laplacian_commutativity_loss(C_ab, ea, eb); };
  EXPECT_LT(
      relative_error(numerical_gradient(lap, C_ab.data(), C_ab.size()), flat(d_lap - Eigen::MatrixXd::Ones(5, 4))),
      1e-8);
}

// The coupling term: its gradients in the map and in both feature sets, and the normalization.
TEST(CouplingLoss, GradientsByCentralDifferences) {
  Eigen::MatrixXd C = random_matrix<Eigen::MatrixXd>(4, 3, 4);
  Eigen::MatrixXd Fa = random_matrix<Eigen::MatrixXd>(7, 5, 5), Fb = random_matrix<Eigen::MatrixXd>(6, 5, 6);
  const Eigen::MatrixXd Phi_a = random_matrix<Eigen::MatrixXd>(7, 3, 7);
  const Eigen::MatrixXd Phi_b_pinv = random_matrix<Eigen::MatrixXd>(4, 6, 8);
  for (const double tau : {0.3, 2.0}) {
    Eigen::MatrixXd dC, dFa, dFb;
    (void)coupling_loss(C, Fa, Fb, Phi_a, Phi_b_pinv, tau, &dC, &dFa, &dFb);
    const std::function<double()> f = [&] { return coupling_loss(C, Fa, Fb, Phi_a, Phi_b_pinv, tau); };
    EXPECT_LT(relative_error(numerical_gradient(f, C.data(), C.size()), flat(dC)), 1e-8) << "tau " << tau;
    EXPECT_LT(relative_error(numerical_gradient(f, Fa.data(), Fa.size()), flat(dFa)), 1e-7) << "tau " << tau;
    EXPECT_LT(relative_error(numerical_gradient(f, Fb.data(), Fb.size()), flat(dFb)), 1e-7) << "tau " << tau;
  }
  Eigen::MatrixXd X = random_matrix<Eigen::MatrixXd>(5, 4, 9);
  X.row(2).setZero();  // a zero row stays zero and has a finite gradient
  const Eigen::MatrixXd Y = normalize_rows(X);
  for (Eigen::Index i = 0; i < 5; ++i) EXPECT_NEAR(Y.row(i).norm(), i == 2 ? 0.0 : 1.0, 1e-12);
  const Eigen::MatrixXd W = random_matrix<Eigen::MatrixXd>(5, 4, 10);
  const Eigen::MatrixXd dX = normalize_rows_backward(X, W);
  X.row(2).setConstant(0.3);  // central differences away from the zero row's 1/eps slope
  const Eigen::MatrixXd dX2 = normalize_rows_backward(X, W);
  const std::function<double()> g = [&] { return (normalize_rows(X).array() * W.array()).sum(); };
  EXPECT_LT(relative_error(numerical_gradient(g, X.data(), X.size()), flat(dX2)), 1e-8);
  EXPECT_TRUE(dX.allFinite());
}

// When each sample's features are most like those of the same sample of the other shape, and
// the temperature is low, the soft map is the identity on the samples: the term vanishes at the
// map that the bases carry across, Phi_b^+ Phi_a, and is positive elsewhere.
TEST(CouplingLoss, VanishesAtTheMapThatTheFeaturesGive) {
  const Eigen::MatrixXd F =
      normalize_rows(random_matrix<Eigen::MatrixXd>(8, 8, 11) + 3 * Eigen::MatrixXd::Identity(8, 8));
  const Eigen::MatrixXd Phi_a = random_matrix<Eigen::MatrixXd>(8, 3, 12),
                        Phi_b = random_matrix<Eigen::MatrixXd>(8, 3, 13);
  const Eigen::MatrixXd pinv = Phi_b.completeOrthogonalDecomposition().pseudoInverse();
  const Eigen::MatrixXd C = pinv * Phi_a;
  EXPECT_NEAR(coupling_loss(C, F, F, Phi_a, pinv, 1e-3), 0.0, 1e-20);
  EXPECT_GT(coupling_loss(C + 0.1 * Eigen::MatrixXd::Identity(3, 3), F, F, Phi_a, pinv, 1e-3), 0.02);
  EXPECT_THROW(coupling_loss(C, F, F, Phi_a, pinv, 0.0), InputError);
  EXPECT_THROW(coupling_loss(C, F.leftCols(4), F, Phi_a, pinv, 1.0), InputError);
}

TEST(StructuralLosses, RefuseShapesThatDoNotFit) {
  const Eigen::MatrixXd C = Eigen::MatrixXd::Zero(5, 4);
  EXPECT_THROW(bijectivity_loss(C, C), InputError);
  EXPECT_THROW(laplacian_commutativity_loss(C, Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(5)), InputError);
  Eigen::MatrixXd wrong = Eigen::MatrixXd::Zero(2, 2);
  EXPECT_THROW(orthogonality_loss(C, &wrong), InputError);
}

}  // namespace
}  // namespace gfm
