// Projection onto the basis, the functional-map head and the spectral loss: gradients
// by central differences (double) and the projection's adjoint.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include "fmap_head.h"
#include "gfm/nn/spectral.h"
#include "gradcheck.h"

namespace gfm::nn {
namespace {

using Mat = Matrix<double>;
using CMat = ColMatrix<double>;
using test::numerical_gradient;
using test::random_matrix;
using test::relative_error;

Eigen::VectorXd ascending_eigenvalues(int k, double top, std::uint64_t seed) {
  Eigen::VectorXd mu = (random_matrix<Eigen::VectorXd>(k, 1, seed).array() + 1.0) * 0.5 * top;
  std::sort(mu.data(), mu.data() + k);
  mu(0) = 0.0;
  return mu;
}

TEST(SpectralProjection, AdjointOfTheProjection) {
  const Eigen::MatrixXd P = random_matrix<Eigen::MatrixXd>(7, 4, 1);
  const Mat F = random_matrix<Mat>(12, 3, 2);
  SpectralProjection<double> proj;
  CMat A;
  proj.forward(A, F, 3, P);
  EXPECT_LT((A - P.transpose() * F.middleRows(3, 7)).norm(), 1e-14);
  const CMat R = random_matrix<CMat>(4, 3, 3);
  Mat dF = Mat::Zero(12, 3);
  proj.backward(&dF, R);
  // <P^T F, R> = <F, P R>, and rows outside the shape get nothing.
  EXPECT_NEAR((A.array() * R.array()).sum(), (F.array() * dF.array()).sum(), 1e-12);
  EXPECT_EQ(dF.topRows(3).norm(), 0.0);
  EXPECT_EQ(dF.bottomRows(2).norm(), 0.0);
  EXPECT_THROW(proj.forward(A, F, 6, P), gfm::InputError);
}

TEST(SpectralLoss, ValueAndGradient) {
  CMat C = random_matrix<CMat>(5, 4, 4);
  const CMat Cgt = random_matrix<CMat>(5, 4, 5);
  CMat dC;
  const double l = spectral_loss(C, Cgt, &dC, 0.25);
  EXPECT_NEAR(l, (C - Cgt).squaredNorm(), 1e-14);
  const Eigen::VectorXd num =
      numerical_gradient([&] { return 0.25 * spectral_loss<double>(C, Cgt); }, C.data(), C.size());
  EXPECT_LT(relative_error(num, Eigen::Map<const Eigen::VectorXd>(dC.data(), dC.size())), 1e-8);
  EXPECT_THROW(spectral_loss<double>(C, CMat(4, 4)), gfm::InputError);
}

// The whole head, d loss / d F, with both shapes in one stacked feature matrix.
void check_head(double lambda) {
  const int n1 = 9, n2 = 11, k1 = 5, k2 = 6, d = 8;
  const Eigen::MatrixXd P1 = random_matrix<Eigen::MatrixXd>(n1, k1, 10),
                        P2 = random_matrix<Eigen::MatrixXd>(n2, k2, 11);
  const Eigen::VectorXd mu1 = ascending_eigenvalues(k1, 300, 12), mu2 = ascending_eigenvalues(k2, 300, 13);
  const Eigen::MatrixXd Cgt = random_matrix<Eigen::MatrixXd>(k2, k1, 14);
  Mat F = random_matrix<Mat>(n1 + n2 + 2, d, 15);  // two spare rows: not part of the pair
  PairSpectra pair;
  pair.source_begin = 2;
  pair.target_begin = 2 + n1;
  pair.source_proj = &P1;
  pair.target_proj = &P2;
  pair.source_evals = &mu1;
  pair.target_evals = &mu2;
  pair.C_gt = &Cgt;
  FmapHead<double> head(lambda);
  auto loss = [&] {
    FmapHead<double> h(lambda);
    return spectral_loss<double>(h.forward(F, pair), Cgt);
  };
  CMat dC;
  spectral_loss<double>(head.forward(F, pair), Cgt, &dC);
  EXPECT_EQ(head.fmap.ridged_rows, 0);
  Mat dF = Mat::Zero(F.rows(), F.cols());
  head.backward(&dF, dC);
  const Eigen::VectorXd num = numerical_gradient(loss, F.data(), F.size());
  EXPECT_LT(relative_error(num, Eigen::Map<const Eigen::VectorXd>(dF.data(), dF.size())), 1e-6);
  EXPECT_EQ(dF.topRows(2).norm(), 0.0);
}

TEST(FmapHead, GradientOfTheRegularizedLayer) { check_head(1e-3); }
TEST(FmapHead, GradientOfTheOldLayer) { check_head(0.0); }

TEST(FmapHead, OldLayerIsLeastSquares) {
  // lambda = 0: C = B A^+ (d >= k1, A of full row rank).
  const Eigen::MatrixXd P1 = random_matrix<Eigen::MatrixXd>(10, 4, 20), P2 = random_matrix<Eigen::MatrixXd>(10, 4, 21);
  const Eigen::VectorXd mu = ascending_eigenvalues(4, 100, 22);
  const Mat F = random_matrix<Mat>(20, 6, 23);
  PairSpectra pair;
  pair.source_begin = 0;
  pair.target_begin = 10;
  pair.source_proj = &P1;
  pair.target_proj = &P2;
  pair.source_evals = &mu;
  pair.target_evals = &mu;
  FmapHead<double> head(0.0);
  const CMat C = head.forward(F, pair);
  const Eigen::MatrixXd A = P1.transpose() * F.topRows(10), B = P2.transpose() * F.bottomRows(10);
  const Eigen::MatrixXd expected = B * A.transpose() * (A * A.transpose()).inverse();
  EXPECT_LT((C - expected).norm() / expected.norm(), 1e-10);
}

TEST(FmapHead, FloatAndDoubleAgree) {
  const Eigen::MatrixXd P1 = random_matrix<Eigen::MatrixXd>(30, 6, 30), P2 = random_matrix<Eigen::MatrixXd>(30, 6, 31);
  const Eigen::VectorXd mu1 = ascending_eigenvalues(6, 200, 32), mu2 = ascending_eigenvalues(6, 200, 33);
  const Mat F = random_matrix<Mat>(60, 16, 34);
  PairSpectra pair;
  pair.source_begin = 0;
  pair.target_begin = 30;
  pair.source_proj = &P1;
  pair.target_proj = &P2;
  pair.source_evals = &mu1;
  pair.target_evals = &mu2;
  FmapHead<double> hd;
  FmapHead<float> hf;
  const CMat Cd = hd.forward(F, pair);
  const Eigen::MatrixXd Cf = hf.forward(F.cast<float>(), pair);
  EXPECT_LT((Cf - Cd).norm() / Cd.norm(), 1e-4);
}

}  // namespace
}  // namespace gfm::nn
