#include "gfm/fmaps/fmap.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>

using namespace gfm;
using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;

namespace {

struct Problem {
  Mat A, B;
  Vec mu1, mu2;
};

Problem random_problem(int k1, int k2, int d, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  Problem p;
  p.A = Mat::NullaryExpr(k1, d, [&] { return g(rng); });
  p.B = Mat::NullaryExpr(k2, d, [&] { return g(rng); });
  p.mu1.resize(k1);
  p.mu2.resize(k2);
  for (int j = 0; j < k1; ++j) p.mu1(j) = 12.0 * j + std::abs(g(rng));
  for (int i = 0; i < k2; ++i) p.mu2(i) = 12.0 * i + std::abs(g(rng));
  return p;
}

// The objective minimised directly over vec(C), without the per-row splitting:
// normal equations (kron(A A^T, I) + diag(lambda w)) vec(C) = vec(B A^T), w_ij = (mu1_j - mu2_i)^2.
Mat solve_by_kronecker(const Problem& p, double lambda) {
  const int k1 = static_cast<int>(p.A.rows()), k2 = static_cast<int>(p.B.rows());
  const Mat G = p.A * p.A.transpose();
  Mat N = Mat::Zero(k1 * k2, k1 * k2);
  for (int a = 0; a < k1; ++a)
    for (int b = 0; b < k1; ++b)
      for (int i = 0; i < k2; ++i) N(a * k2 + i, b * k2 + i) = G(a, b);  // column-major vec(C): index j*k2 + i
  for (int j = 0; j < k1; ++j)
    for (int i = 0; i < k2; ++i) N(j * k2 + i, j * k2 + i) += lambda * std::pow(p.mu1(j) - p.mu2(i), 2);
  const Mat rhs = p.B * p.A.transpose();
  const Vec c = N.ldlt().solve(Eigen::Map<const Vec>(rhs.data(), rhs.size()));
  return Eigen::Map<const Mat>(c.data(), k2, k1);
}

double objective(const Problem& p, const Mat& C, double lambda) {
  double reg = 0;
  for (int i = 0; i < C.rows(); ++i)
    for (int j = 0; j < C.cols(); ++j) reg += C(i, j) * C(i, j) * std::pow(p.mu1(j) - p.mu2(i), 2);
  return (C * p.A - p.B).squaredNorm() + lambda * reg;
}

}  // namespace

TEST(RegularizedFmap, MatchesTheUnsplitObjective) {
  for (double lambda : {0.0, 1e-3, 0.1}) {
    const Problem p = random_problem(6, 5, 9, 1);
    RegularizedFmap<double> layer;
    layer.lambda = lambda;
    const Mat C = layer.forward(p.A, p.B, p.mu1, p.mu2);
    ASSERT_EQ(C.rows(), 5);
    ASSERT_EQ(C.cols(), 6);
    EXPECT_LT((C - solve_by_kronecker(p, lambda)).cwiseAbs().maxCoeff(), 1e-10) << lambda;
    // And it is a minimum: random perturbations only increase the objective.
    std::mt19937 rng(3);
    std::normal_distribution<double> g;
    const double f0 = objective(p, C, lambda);
    for (int t = 0; t < 20; ++t) {
      const Mat dC = 1e-3 * Mat::NullaryExpr(5, 6, [&] { return g(rng); });
      EXPECT_GT(objective(p, C + dC, lambda), f0);
    }
  }
}

TEST(RegularizedFmap, LambdaZeroIsLeastSquares) {
  const Problem p = random_problem(7, 7, 20, 2);
  RegularizedFmap<double> layer;
  layer.lambda = 0;
  const Mat C = layer.forward(p.A, p.B, p.mu1, p.mu2);
  const Mat expected = p.B * p.A.completeOrthogonalDecomposition().pseudoInverse();
  EXPECT_LT((C - expected).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_EQ(layer.ridged_rows, 0);
}

TEST(RegularizedFmap, SingularSystemsUseTheRidge) {
  // d < k1 and lambda = 0: A A^T is singular; the ridge keeps the solve finite.
  const Problem p = random_problem(8, 8, 3, 4);
  RegularizedFmap<double> layer;
  layer.lambda = 0;
  const Mat C = layer.forward(p.A, p.B, p.mu1, p.mu2);
  EXPECT_TRUE(C.allFinite());
  EXPECT_EQ(layer.ridged_rows, 8);
  EXPECT_LT((C * p.A - p.B).norm(), 1e-4 * p.B.norm());  // still fits exactly (B is in range)
}

TEST(RegularizedFmap, SingularSystemsUseTheRidgeInFloat) {
  // The same in float: the singular test and the ridge follow float's rounding, so a
  // rank-deficient A A^T is caught (with double's thresholds, 1e-12 and 1e-9 relative, the
  // rounding noise of the pivots hides it and the solve returns noise-sized garbage).
  const Problem p = random_problem(8, 8, 3, 4);
  RegularizedFmap<float> layer;
  layer.lambda = 0;
  const Eigen::MatrixXf C = layer.forward(p.A.cast<float>(), p.B.cast<float>(), p.mu1.cast<float>(), p.mu2.cast<float>());
  EXPECT_TRUE(C.allFinite());
  EXPECT_EQ(layer.ridged_rows, 8);
  EXPECT_LT((C.cast<double>() * p.A - p.B).norm(), 1e-2 * p.B.norm());
}

TEST(RegularizedFmap, BackwardMatchesCentralDifferences) {
  for (double lambda : {0.0, 1e-2}) {
    const Problem p = random_problem(5, 4, 8, 5);
    std::mt19937 rng(9);
    std::normal_distribution<double> g;
    const Mat G = Mat::NullaryExpr(4, 5, [&] { return g(rng); });  // L = <G, C>
    RegularizedFmap<double> layer;
    layer.lambda = lambda;
    layer.forward(p.A, p.B, p.mu1, p.mu2);
    Mat dA, dB;
    layer.backward(G, dA, dB);
    auto loss = [&](const Mat& A, const Mat& B) {
      RegularizedFmap<double> l2;
      l2.lambda = lambda;
      return (G.array() * l2.forward(A, B, p.mu1, p.mu2).array()).sum();
    };
    const double h = 1e-6;
    double worst = 0;
    for (int which = 0; which < 2; ++which) {
      const Mat& X = which == 0 ? p.A : p.B;
      const Mat& dX = which == 0 ? dA : dB;
      for (int i = 0; i < X.rows(); ++i)
        for (int j = 0; j < X.cols(); ++j) {
          Mat Xp = X, Xm = X;
          Xp(i, j) += h;
          Xm(i, j) -= h;
          const double num = which == 0 ? (loss(Xp, p.B) - loss(Xm, p.B)) / (2 * h)
                                        : (loss(p.A, Xp) - loss(p.A, Xm)) / (2 * h);
          worst = std::max(worst, std::abs(num - dX(i, j)) / std::max(1.0, std::abs(num)));
        }
    }
    EXPECT_LT(worst, 1e-6) << "lambda " << lambda;
    // Gradients accumulate.
    Mat dA2 = dA, dB2 = dB;
    layer.backward(G, dA2, dB2);
    EXPECT_LT((dA2 - 2 * dA).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(RegularizedFmap, FloatAgreesWithDouble) {
  const Problem p = random_problem(10, 10, 30, 6);
  RegularizedFmap<double> ld;
  RegularizedFmap<float> lf;
  ld.lambda = 1e-3;
  lf.lambda = 1e-3f;
  const Mat Cd = ld.forward(p.A, p.B, p.mu1, p.mu2);
  const Eigen::MatrixXf Cf = lf.forward(p.A.cast<float>(), p.B.cast<float>(), p.mu1.cast<float>(), p.mu2.cast<float>());
  EXPECT_LT((Cf.cast<double>() - Cd).norm() / Cd.norm(), 1e-4);
}
