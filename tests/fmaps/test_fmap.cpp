#include "gfm/fmaps/fmap.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>
#include <string>
#include <tuple>

#include "test_util.h"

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

namespace {

// Each lambda a case of its own (named lambda_0, lambda_0p001, ...).
class RegularizedFmapAtLambda : public ::testing::TestWithParam<double> {};
class RegularizedFmapBackwardAtLambda : public ::testing::TestWithParam<double> {};
std::string lambda_name(const ::testing::TestParamInfo<double>& info) {
  return "lambda_" + test::param_name(info.param);
}

}  // namespace

TEST_P(RegularizedFmapAtLambda, MatchesTheUnsplitObjective) {
  const double lambda = GetParam();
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

INSTANTIATE_TEST_SUITE_P(Lambdas, RegularizedFmapAtLambda, ::testing::Values(0.0, 1e-3, 0.1), lambda_name);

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
  const Eigen::MatrixXf C =
      layer.forward(p.A.cast<float>(), p.B.cast<float>(), p.mu1.cast<float>(), p.mu2.cast<float>());
  EXPECT_TRUE(C.allFinite());
  EXPECT_EQ(layer.ridged_rows, 8);
  EXPECT_LT((C.cast<double>() * p.A - p.B).norm(), 1e-2 * p.B.norm());
}

TEST_P(RegularizedFmapBackwardAtLambda, BackwardMatchesCentralDifferences) {
  const double lambda = GetParam();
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
        const double num =
            which == 0 ? (loss(Xp, p.B) - loss(Xm, p.B)) / (2 * h) : (loss(p.A, Xp) - loss(p.A, Xm)) / (2 * h);
        worst = std::max(worst, std::abs(num - dX(i, j)) / std::max(1.0, std::abs(num)));
      }
  }
  EXPECT_LT(worst, 1e-6) << "lambda " << lambda;
  // Gradients accumulate.
  Mat dA2 = dA, dB2 = dB;
  layer.backward(G, dA2, dB2);
  EXPECT_LT((dA2 - 2 * dA).cwiseAbs().maxCoeff(), 1e-12);
}

INSTANTIATE_TEST_SUITE_P(Lambdas, RegularizedFmapBackwardAtLambda, ::testing::Values(0.0, 1e-2), lambda_name);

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

namespace {

// The oriented objective as one stacked least-squares problem, row by row from its definition
// (no normal equations): residuals of C A - B, sqrt(lambda) (mu1_j - mu2_i) C_ij, and
// sqrt(weight) (C P_f - Q_f C), each a linear function of vec(C).
Mat solve_oriented_by_stacking(const Problem& p, double lambda, const std::vector<Mat>& P, const std::vector<Mat>& Q,
                               double weight) {
  const int k1 = static_cast<int>(p.A.rows()), k2 = static_cast<int>(p.B.rows()), d = static_cast<int>(p.A.cols());
  const int n = k1 * k2;
  auto at = [k2](int i, int j) { return i + j * k2; };
  std::vector<Vec> rows;
  std::vector<double> rhs;
  for (int i = 0; i < k2; ++i)
    for (int c = 0; c < d; ++c) {  // (C A)(i, c) = sum_j C(i, j) A(j, c)
      Vec r = Vec::Zero(n);
      for (int j = 0; j < k1; ++j) r(at(i, j)) = p.A(j, c);
      rows.push_back(r);
      rhs.push_back(p.B(i, c));
    }
  for (int i = 0; i < k2; ++i)
    for (int j = 0; j < k1; ++j) {
      Vec r = Vec::Zero(n);
      r(at(i, j)) = std::sqrt(lambda) * (p.mu1(j) - p.mu2(i));
      rows.push_back(r);
      rhs.push_back(0);
    }
  for (size_t f = 0; f < P.size(); ++f)
    for (int a = 0; a < k2; ++a)
      for (int b = 0; b < k1; ++b) {  // (C P - Q C)(a, b)
        Vec r = Vec::Zero(n);
        for (int m = 0; m < k1; ++m) r(at(a, m)) += std::sqrt(weight) * P[f](m, b);
        for (int m = 0; m < k2; ++m) r(at(m, b)) -= std::sqrt(weight) * Q[f](a, m);
        rows.push_back(r);
        rhs.push_back(0);
      }
  Mat K(static_cast<Eigen::Index>(rows.size()), n);
  for (size_t r = 0; r < rows.size(); ++r) K.row(static_cast<Eigen::Index>(r)) = rows[r].transpose();
  const Vec c = K.colPivHouseholderQr().solve(Eigen::Map<const Vec>(rhs.data(), static_cast<Eigen::Index>(rhs.size())));
  return Eigen::Map<const Mat>(c.data(), k2, k1);
}

std::vector<Mat> random_operators(int k, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  std::vector<Mat> out;
  for (int f = 0; f < count; ++f) out.push_back(Mat::NullaryExpr(k, k, [&] { return g(rng); }));
  return out;
}

}  // namespace

namespace {

// Each (lambda, weight) a case of its own (named lambda_0_weight_0p1, ...).
class OrientedFmapAt : public ::testing::TestWithParam<std::tuple<double, double>> {};
class OrientedFmapBackwardAtWeight : public ::testing::TestWithParam<std::tuple<double, OrientedSolve>> {};

}  // namespace

TEST_P(OrientedFmapAt, MatchesTheStackedLeastSquaresProblem) {
  const double lambda = std::get<0>(GetParam()), weight = std::get<1>(GetParam());
  const Problem p = random_problem(6, 5, 9, 4);
  const auto P = random_operators(6, 3, 5), Q = random_operators(5, 3, 6);
  const Mat ref = solve_oriented_by_stacking(p, lambda, P, Q, weight);
  for (OrientedSolve solve : {OrientedSolve::dense, OrientedSolve::iterative}) {
    // oriented_fmap's weight is relative to the descriptors' scale; the reference takes w itself.
    const Mat C =
        oriented_fmap(p.A, p.B, p.mu1, p.mu2, lambda, P, Q, weight / orientation_weight_scale(p.A, p.B, P, Q), solve);
    ASSERT_EQ(C.rows(), 5);
    ASSERT_EQ(C.cols(), 6);
    EXPECT_LT((C - ref).cwiseAbs().maxCoeff(), 1e-9 * std::max(1.0, ref.cwiseAbs().maxCoeff()))
        << "lambda " << lambda << " weight " << weight << (solve == OrientedSolve::dense ? " dense" : " iterative");
  }
}

// The iterative solve at the pipeline's size (k = 30, 20 operators, more descriptors than
// basis functions) and at a rectangular one: the dense factorization's C to 1e-8, in a few
// dozen iterations.
TEST(OrientedFmap, IterativeSolveAgreesWithTheDenseOne) {
  for (const auto& [k1, k2] : {std::pair<int, int>{30, 30}, {24, 31}}) {
    const Problem p = random_problem(k1, k2, 60, 31);
    const auto P = random_operators(k1, 20, 32), Q = random_operators(k2, 20, 33);
    for (double weight : {0.1, 1.0}) {
      OrientedFmap dense, iterative;
      dense.solve = OrientedSolve::dense;
      iterative.solve = OrientedSolve::iterative;
      dense.weight = iterative.weight = weight;
      const Mat C = dense.forward(p.A, p.B, p.mu1, p.mu2, P, Q);
      const Mat Ci = iterative.forward(p.A, p.B, p.mu1, p.mu2, P, Q);
      ASSERT_TRUE(iterative.iterative());
      EXPECT_FALSE(dense.iterative());
      EXPECT_FALSE(iterative.ridged());
      EXPECT_GT(iterative.iterations(), 0);
      EXPECT_LT(iterative.iterations(), 200) << k1 << " by " << k2 << ", weight " << weight;
      EXPECT_LT((Ci - C).cwiseAbs().maxCoeff(), 1e-8 * std::max(1.0, C.cwiseAbs().maxCoeff()))
          << k1 << " by " << k2 << ", weight " << weight;
    }
  }
}

// The automatic choice: dense up to k1 k2 = 1600, iterative above.
TEST(OrientedFmap, AutomaticSolveTurnsIterativeAboveFortyByForty) {
  for (const auto& [k, iterative] : {std::pair<int, bool>{40, false}, {41, true}}) {
    const Problem p = random_problem(k, k, 2 * k, 41);
    const auto P = random_operators(k, 2, 42), Q = random_operators(k, 2, 43);
    OrientedFmap layer;
    layer.forward(p.A, p.B, p.mu1, p.mu2, P, Q);
    EXPECT_EQ(layer.iterative(), iterative) << "k = " << k;
  }
}

// The iterative solve's memory is estimated first; over the cap it is refused before any work.
TEST(OrientedFmap, IterativeSolveRefusesSizesOverItsMemoryCap) {
  EXPECT_LT(iterative_orientation_bytes(100, 100, 20), 200e6);  // k = 100 within 200 MB
  EXPECT_GT(iterative_orientation_bytes(900, 900, 1), kIterativeOrientationCap);
  const int k = 900;
  Problem p;
  p.A = Mat::Ones(k, 1);
  p.B = Mat::Ones(k, 1);
  p.mu1 = Vec::Zero(k);
  p.mu2 = Vec::Zero(k);
  const std::vector<Mat> P{Mat::Identity(k, k)}, Q{Mat::Identity(k, k)};
  try {
    oriented_fmap(p.A, p.B, p.mu1, p.mu2, 1e-3, P, Q, 1.0);
    FAIL() << "a 900 by 900 orientation solve was not refused";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("GiB"), std::string::npos) << e.what();
  }
}

INSTANTIATE_TEST_SUITE_P(LambdasAndWeights, OrientedFmapAt,
                         ::testing::Combine(::testing::Values(0.0, 1e-3), ::testing::Values(0.1, 2.0)),
                         [](const ::testing::TestParamInfo<std::tuple<double, double>>& c) {
                           return "lambda_" + test::param_name(std::get<0>(c.param)) + "_weight_" +
                                  test::param_name(std::get<1>(c.param));
                         });

TEST(OrientedFmap, WeightZeroIsThePerRowSolve) {
  const Problem p = random_problem(7, 6, 12, 7);
  const auto P = random_operators(7, 4, 8), Q = random_operators(6, 4, 9);
  const Mat C0 = regularized_fmap(p.A, p.B, p.mu1, p.mu2, 1e-3);
  EXPECT_EQ((oriented_fmap(p.A, p.B, p.mu1, p.mu2, 1e-3, P, Q, 0.0) - C0).cwiseAbs().maxCoeff(), 0.0);
  // A tiny weight moves the solution only a little: the two paths solve the same problem.
  const Mat C1 = oriented_fmap(p.A, p.B, p.mu1, p.mu2, 1e-3, P, Q, 1e-12);
  EXPECT_LT((C1 - C0).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(OrientedFmap, RecoversAMapThatTheDescriptorsAloneCannotFix) {
  // Fewer descriptors than basis functions: C A = B has many solutions. Operators that commute
  // with the true map, Q_f = C* P_f C*^T (C* orthogonal), single it out.
  const int k = 6, d = 3;
  std::mt19937 rng(11);
  std::normal_distribution<double> g;
  const Mat Cstar = Eigen::HouseholderQR<Mat>(Mat::NullaryExpr(k, k, [&] { return g(rng); })).householderQ();
  Problem p;
  p.A = Mat::NullaryExpr(k, d, [&] { return g(rng); });
  p.B = Cstar * p.A;
  p.mu1 = Vec::Zero(k);
  p.mu2 = Vec::Zero(k);
  const auto P = random_operators(k, 4, 12);
  std::vector<Mat> Q;
  for (const Mat& op : P) Q.push_back(Cstar * op * Cstar.transpose());
  const Mat C = oriented_fmap(p.A, p.B, p.mu1, p.mu2, 0.0, P, Q, 1.0);
  EXPECT_LT((C - Cstar).cwiseAbs().maxCoeff(), 1e-8);
  // Without the term each row's system has rank d < k, and the ridge picks a solution that is not C*.
  EXPECT_GT((regularized_fmap(p.A, p.B, p.mu1, p.mu2, 0.0) - Cstar).cwiseAbs().maxCoeff(), 0.1);
}

TEST(OrientedFmap, WeightScaleMatchesNorms) {
  const Problem p = random_problem(4, 4, 5, 13);
  const auto P = random_operators(4, 2, 14), Q = random_operators(4, 2, 15);
  const double ops = P[0].squaredNorm() + P[1].squaredNorm() + Q[0].squaredNorm() + Q[1].squaredNorm();
  EXPECT_NEAR(orientation_weight_scale(p.A, p.B, P, Q), (p.A.squaredNorm() + p.B.squaredNorm()) / ops, 1e-12);
  EXPECT_EQ(orientation_weight_scale(p.A, p.B, {Mat::Zero(4, 4)}, {Mat::Zero(4, 4)}), 0.0);
}

TEST_P(OrientedFmapBackwardAtWeight, BackwardMatchesCentralDifferences) {
  // L = <W, C> for a fixed random W; every input perturbed in turn, central differences in double.
  const Problem p = random_problem(5, 4, 7, 21);
  const auto P = random_operators(5, 3, 22), Q = random_operators(4, 3, 23);
  std::mt19937 rng(24);
  std::normal_distribution<double> g;
  const Mat W = Mat::NullaryExpr(4, 5, [&] { return g(rng); });
  const double weight = std::get<0>(GetParam());
  const OrientedSolve solve = std::get<1>(GetParam());
  OrientedFmap layer;
  layer.lambda = 1e-3;
  layer.weight = weight;
  layer.solve = solve;
  layer.forward(p.A, p.B, p.mu1, p.mu2, P, Q);
  Mat dA, dB;
  std::vector<Mat> dP, dQ;
  layer.backward(W, dA, dB, dP, dQ);
  auto loss = [&](const Mat& A, const Mat& B, const std::vector<Mat>& Pp, const std::vector<Mat>& Qq) {
    OrientedFmap l2;
    l2.lambda = 1e-3;
    l2.weight = weight;
    l2.solve = solve;
    return (W.array() * l2.forward(A, B, p.mu1, p.mu2, Pp, Qq).array()).sum();
  };
  const double h = 1e-6;
  // Input `which` (0 A, 1 B, 2 P_f, 3 Q_f), entry e, moved by +-h.
  auto fd = [&](int which, size_t f, Eigen::Index e) {
    auto at = [&](double delta) {
      Mat A2 = p.A, B2 = p.B;
      std::vector<Mat> P2 = P, Q2 = Q;
      if (which == 0) A2(e) += delta;
      if (which == 1) B2(e) += delta;
      if (which == 2) P2[f](e) += delta;
      if (which == 3) Q2[f](e) += delta;
      return loss(A2, B2, P2, Q2);
    };
    return (at(h) - at(-h)) / (2 * h);
  };
  auto compare = [&](int which, size_t f, const Mat& analytic, const char* what) {
    for (Eigen::Index e = 0; e < analytic.size(); ++e) {
      const double num = fd(which, f, e);
      EXPECT_NEAR(analytic(e), num, 1e-6 * std::max(1.0, std::abs(num)))
          << what << " entry " << e << " weight " << weight;
    }
  };
  compare(0, 0, dA, "dA");
  compare(1, 0, dB, "dB");
  for (size_t f = 0; f < P.size(); ++f) {
    compare(2, f, dP[f], "dP");
    compare(3, f, dQ[f], "dQ");
  }
}

INSTANTIATE_TEST_SUITE_P(WeightsAndSolves, OrientedFmapBackwardAtWeight,
                         ::testing::Combine(::testing::Values(0.3, 3.0),
                                            ::testing::Values(OrientedSolve::dense, OrientedSolve::iterative)),
                         [](const ::testing::TestParamInfo<std::tuple<double, OrientedSolve>>& c) {
                           return "weight_" + test::param_name(std::get<0>(c.param)) +
                                  (std::get<1>(c.param) == OrientedSolve::dense ? "_dense" : "_iterative");
                         });
