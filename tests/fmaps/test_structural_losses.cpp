// The structural losses (fmaps/structural_losses.h): zero where the structure holds, and their
// gradients against central differences.
#include <gtest/gtest.h>

#include <Eigen/QR>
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

TEST(StructuralLosses, RefuseShapesThatDoNotFit) {
  const Eigen::MatrixXd C = Eigen::MatrixXd::Zero(5, 4);
  EXPECT_THROW(bijectivity_loss(C, C), InputError);
  EXPECT_THROW(laplacian_commutativity_loss(C, Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(5)), InputError);
  Eigen::MatrixXd wrong = Eigen::MatrixXd::Zero(2, 2);
  EXPECT_THROW(orthogonality_loss(C, &wrong), InputError);
}

}  // namespace
}  // namespace gfm
