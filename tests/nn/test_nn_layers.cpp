// Elementary layers: central-difference gradients (double), adjoint tests for the linear
// gathers, and hand-checkable forward values.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "gfm/nn/layers.h"
#include "gradcheck.h"
#include "two_processes.h"

namespace gfm::nn {
namespace {

using Mat = Matrix<double>;
using test::numerical_gradient;
using test::random_matrix;
using test::relative_error;

using test::dot;

// Checks d(sum(R .* y))/dx and /dparams of a layer with forward(y, x, params).
template <typename ForwardFn, typename BackwardFn>
void check_layer(Mat x, std::vector<double> params, Eigen::Index out_rows, Eigen::Index out_cols, ForwardFn fwd,
                 BackwardFn bwd, double tol = 1e-6) {
  const Mat R = random_matrix<Mat>(out_rows, out_cols, 99);
  Mat y;
  fwd(y, x, params.data());
  ASSERT_EQ(y.rows(), out_rows);
  ASSERT_EQ(y.cols(), out_cols);
  Mat dx;
  std::vector<double> grads(params.size(), 0.0);
  bwd(&dx, R, params.data(), grads.data());
  auto loss = [&] {
    Mat yy;
    fwd(yy, x, params.data());
    return dot(R, yy);
  };
  const Eigen::VectorXd num_x = numerical_gradient(loss, x.data(), x.size());
  EXPECT_LT(relative_error(num_x, Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size())), tol);
  if (!params.empty()) {
    const Eigen::VectorXd num_p = numerical_gradient(loss, params.data(), static_cast<Eigen::Index>(params.size()));
    EXPECT_LT(relative_error(num_p, Eigen::Map<const Eigen::VectorXd>(grads.data(), grads.size())), tol);
  }
}

std::vector<double> init(const ParamLayout& layout, std::uint64_t seed) {
  std::vector<double> p(layout.size());
  std::mt19937_64 rng(seed);
  init_params(layout, p.data(), rng);
  return p;
}

TEST(ParamLayout, OffsetsAreContiguousAndNamesUnique) {
  ParamLayout layout;
  const ParamRef a = layout.add("a", 2, 3, Init::Zero);
  const ParamRef b = layout.add("b", 4, 1, Init::One);
  EXPECT_EQ(a.offset, 0u);
  EXPECT_EQ(b.offset, 6u);
  EXPECT_EQ(layout.size(), 10u);
  EXPECT_THROW(layout.add("a", 1, 1, Init::Zero), gfm::InputError);
  EXPECT_THROW(layout.add("c", 0, 1, Init::Zero), gfm::InputError);
}

TEST(ParamLayout, InitFollowsTheSpecAndTheSeed) {
  ParamLayout layout;
  layout.add("w", 50, 40, Init::KaimingUniform, 50);
  layout.add("gamma", 1, 40, Init::One);
  layout.add("beta", 1, 40, Init::Zero);
  const std::vector<double> p = init(layout, 7);
  const double bound = std::sqrt(6.0 / 50.0);
  double mean = 0, sq = 0;
  for (int i = 0; i < 2000; ++i) {
    ASSERT_LE(std::abs(p[i]), bound);
    mean += p[i];
    sq += p[i] * p[i];
  }
  mean /= 2000;
  // Uniform on [-b, b]: mean 0, variance b^2 / 3.
  EXPECT_NEAR(mean, 0.0, 0.05 * bound);
  EXPECT_NEAR(sq / 2000, bound * bound / 3, 0.1 * bound * bound / 3);
  for (int i = 2000; i < 2040; ++i) EXPECT_EQ(p[i], 1.0);
  for (int i = 2040; i < 2080; ++i) EXPECT_EQ(p[i], 0.0);
  EXPECT_EQ(init(layout, 7), p);
  EXPECT_NE(init(layout, 8), p);
}

TEST(Linear, ForwardIsTheMatrixProduct) {
  ParamLayout layout;
  Linear<double> lin;
  lin.declare(layout, "lin", 2, 3);
  std::vector<double> p = {1, 2, 3, 4, 5, 6};  // W = [[1,2,3],[4,5,6]]
  Mat x(1, 2);
  x << 1, -1;
  Mat y;
  lin.forward(y, x, p.data());
  EXPECT_EQ(y(0, 0), -3);
  EXPECT_EQ(y(0, 1), -3);
  EXPECT_EQ(y(0, 2), -3);
}

TEST(Linear, Gradients) {
  ParamLayout layout;
  Linear<double> lin;
  lin.declare(layout, "lin", 5, 7);
  check_layer(
      random_matrix<Mat>(11, 5, 1), init(layout, 3), 11, 7,
      [&](Mat& y, const Mat& x, const double* p) { lin.forward(y, x, p); },
      [&](Mat* dx, const Mat& dy, const double* p, double* g) { lin.backward(dx, dy, p, g); });
}

TEST(BatchNorm, NormalizesEachChannel) {
  ParamLayout layout;
  BatchNorm<double> bn;
  bn.declare(layout, "bn", 3);
  const std::vector<double> p = init(layout, 1);  // gamma 1, beta 0
  const Mat x = random_matrix<Mat>(40, 3, 5) * 7.0 + Mat::Constant(40, 3, 3.0);
  Mat y;
  bn.forward(y, x, p.data());
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(y.col(c).mean(), 0.0, 1e-12);
    EXPECT_NEAR(y.col(c).squaredNorm() / 40, 1.0, 1e-6);  // eps = 1e-5 against variance ~16
  }
}

TEST(BatchNorm, Gradients) {
  ParamLayout layout;
  BatchNorm<double> bn;
  bn.declare(layout, "bn", 4);
  std::vector<double> p = init(layout, 1);
  // Non-trivial gamma and beta so their gradients and the input gradient mix.
  for (size_t i = 0; i < p.size(); ++i) p[i] += 0.3 * std::sin(1.7 * static_cast<double>(i) + 0.2);
  check_layer(
      random_matrix<Mat>(9, 4, 2) * 2.0, p, 9, 4, [&](Mat& y, const Mat& x, const double* pp) { bn.forward(y, x, pp); },
      [&](Mat* dx, const Mat& dy, const double* pp, double* g) { bn.backward(dx, dy, pp, g); });
}

// Population statistics: the sums observed over two calls give the mean and the biased
// variance of all their rows together, and normalizing a call with its own statistics
// through `fixed` gives what the call's statistics give; backward is refused then.
TEST(BatchNorm, PopulationStatisticsArePooledOverCalls) {
  ParamLayout layout;
  BatchNorm<double> bn;
  bn.declare(layout, "bn", 3);
  std::vector<double> p = init(layout, 1);
  for (size_t i = 0; i < p.size(); ++i) p[i] += 0.2 * std::cos(1.3 * static_cast<double>(i));
  const Mat a = random_matrix<Mat>(30, 3, 11) * 3.0 + Mat::Constant(30, 3, 50.0);
  const Mat b = random_matrix<Mat>(17, 3, 12) * 0.5 - Mat::Constant(17, 3, 2.0);
  BatchNormSums sums;
  bn.observe = &sums;
  Mat y;
  bn.forward(y, a, p.data());
  bn.forward(y, b, p.data());
  bn.observe = nullptr;
  Mat ab(47, 3);
  ab << a, b;
  const Eigen::RowVectorXd mean = ab.colwise().mean();
  const Eigen::RowVectorXd var = (ab.rowwise() - mean).colwise().squaredNorm() / 47.0;
  const Eigen::MatrixXd mv = sums.mean_var();
  EXPECT_EQ(sums.count, 47.0);
  EXPECT_LT((mv.row(0) - mean).norm(), 1e-12 * mean.norm());
  EXPECT_LT((mv.row(1) - var).norm(), 1e-12 * var.norm());
  // A channel far from 0 with a small spread, over two calls: the pooled variance keeps its
  // digits (a sum of squares differenced would lose all of them: 1e12 * 1e-16 against 1e-6).
  BatchNormSums offset;
  const Mat c1 = random_matrix<Mat>(25, 3, 13) * 1e-3 + Mat::Constant(25, 3, 1e6);
  const Mat c2 = random_matrix<Mat>(20, 3, 14) * 1e-3 + Mat::Constant(20, 3, 1e6 + 2e-3);
  bn.observe = &offset;
  bn.forward(y, c1, p.data());
  bn.forward(y, c2, p.data());
  bn.observe = nullptr;
  Mat cc(45, 3);
  cc << c1, c2;
  const Eigen::RowVectorXd cvar = (cc.rowwise() - cc.colwise().mean()).colwise().squaredNorm() / 45.0;
  EXPECT_LT((offset.mean_var().row(1) - cvar).norm(), 1e-6 * cvar.norm()) << offset.mean_var() << "\n" << cvar;
  // Fixed to a's own statistics, a normalizes as with its call's.
  Mat own, with_fixed;
  bn.forward(own, a, p.data());
  BatchNormSums only_a;
  bn.observe = &only_a;
  bn.forward(own, a, p.data());
  bn.observe = nullptr;
  const Eigen::MatrixXd a_stats = only_a.mean_var();
  bn.fixed = &a_stats;
  bn.forward(with_fixed, a, p.data());
  EXPECT_LT((with_fixed - own).cwiseAbs().maxCoeff(), 1e-12);
  // Fixed to the pooled statistics, b's outputs are gamma (x - mean) / sqrt(var + eps) + beta.
  bn.fixed = &mv;
  bn.forward(with_fixed, b, p.data());
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 17; ++r)
      EXPECT_NEAR(
          with_fixed(r, c),
          p[static_cast<size_t>(c)] * (b(r, c) - mv(0, c)) / std::sqrt(mv(1, c) + 1e-5) + p[static_cast<size_t>(3 + c)],
          1e-12);
  Mat dx;
  std::vector<double> g(p.size());
  EXPECT_THROW(bn.backward(&dx, with_fixed, p.data(), g.data()), gfm::InternalError);
  const Eigen::MatrixXd wrong = Eigen::MatrixXd::Zero(2, 4);
  bn.fixed = &wrong;
  EXPECT_THROW(bn.forward(y, a, p.data()), gfm::InputError);
}

// Batch norm with its statistics summed over two processes (two threads here), each holding
// some of the rows: the backward pass is checked by central differences of the two-process
// forward, and both directions must give what one call over all the rows gives.
TEST(BatchNorm, AcrossTwoProcessesIsTheWholeBatch) {
  ParamLayout layout;
  BatchNorm<double> whole, part[2];
  whole.declare(layout, "bn", 4);
  part[0].gamma = part[1].gamma = whole.gamma;
  part[0].beta = part[1].beta = whole.beta;
  std::vector<double> p = init(layout, 1);
  for (size_t i = 0; i < p.size(); ++i) p[i] += 0.3 * std::sin(1.7 * static_cast<double>(i) + 0.2);
  const Eigen::Index np = static_cast<Eigen::Index>(p.size());
  test::TwoProcesses procs;
  const AcrossProcesses sum0 = procs.sum(0), sum1 = procs.sum(1);
  part[0].across = &sum0;
  part[1].across = &sum1;
  const Eigen::Index rows[2] = {5, 4}, first[2] = {0, 5};  // rank r holds rows first[r] ..
  const auto forward = [&](Mat& y, const Mat& x, const double* pp) {
    Mat out[2];
    procs.run([&](int r) { part[r].forward(out[r], x.middleRows(first[r], rows[r]), pp); });
    y.resize(x.rows(), x.cols());
    y << out[0], out[1];
  };
  const auto backward = [&](Mat* dx, const Mat& dy, const double* pp, double* g) {
    Mat out[2];
    Eigen::VectorXd grads[2] = {Eigen::VectorXd::Zero(np), Eigen::VectorXd::Zero(np)};
    procs.run([&](int r) { part[r].backward(&out[r], dy.middleRows(first[r], rows[r]), pp, grads[r].data()); });
    dx->resize(dy.rows(), dy.cols());
    *dx << out[0], out[1];
    Eigen::Map<Eigen::VectorXd>(g, np) += grads[0] + grads[1];  // the trainer's all-reduce
  };
  const Mat x = random_matrix<Mat>(9, 4, 2) * 2.0 + Mat::Constant(9, 4, 0.5);
  check_layer(x, p, 9, 4, forward, backward);

  Mat y_whole, y_parts, dx_whole, dx_parts;
  whole.forward(y_whole, x, p.data());
  const long before = procs.rendezvous();
  forward(y_parts, x, p.data());
  EXPECT_EQ(procs.rendezvous() - before, 1);  // the sums of x and of x^2, together
  EXPECT_LT((y_parts - y_whole).norm(), 1e-13 * y_whole.norm());
  const Mat dy = random_matrix<Mat>(9, 4, 3);
  Eigen::VectorXd g_whole = Eigen::VectorXd::Zero(np), g_parts = Eigen::VectorXd::Zero(np);
  whole.backward(&dx_whole, dy, p.data(), g_whole.data());
  backward(&dx_parts, dy, p.data(), g_parts.data());
  EXPECT_EQ(procs.rendezvous() - before, 2);  // and one of dy and dy * xhat together
  EXPECT_LT((dx_parts - dx_whole).norm(), 1e-13 * dx_whole.norm());
  EXPECT_LT((g_parts - g_whole).norm(), 1e-13 * g_whole.norm());
}

// The statistics over two processes are summed in one all-reduce as E[x^2] - mean^2: a channel
// far from 0 with a variance below eps must still get the variance of the two-pass sum, and a
// constant channel must come out as beta, finite.
TEST(BatchNorm, AcrossTwoProcessesKeepsTheVarianceOfAnOffsetChannel) {
  ParamLayout layout;
  BatchNorm<double> part[2];
  part[0].declare(layout, "bn", 2);
  part[1].gamma = part[0].gamma, part[1].beta = part[0].beta;
  std::vector<double> p = init(layout, 1);
  p[part[0].beta.offset + 1] = 0.25;
  test::TwoProcesses procs;
  const AcrossProcesses sum0 = procs.sum(0), sum1 = procs.sum(1);
  part[0].across = &sum0;
  part[1].across = &sum1;
  const Eigen::Index n = 20000, half = 11000;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> N(0.0, 1.0);
  Mat x(n, 2);
  for (Eigen::Index i = 0; i < n; ++i) x(i, 0) = 100.0 + 1e-3 * N(rng), x(i, 1) = 0.1;
  const double mean = x.col(0).mean(), var = (x.col(0).array() - mean).square().mean();  // two-pass
  Mat out[2];
  procs.run(
      [&](int r) { part[r].forward(out[r], r == 0 ? Mat(x.topRows(half)) : Mat(x.bottomRows(n - half)), p.data()); });
  for (int r = 0; r < 2; ++r) {
    EXPECT_NEAR(part[r].inv_std(0), 1.0 / std::sqrt(var + part[r].eps), 1e-6 * part[r].inv_std(0));
    EXPECT_TRUE(out[r].allFinite());
    EXPECT_NEAR(out[r].col(1).maxCoeff(), 0.25, 1e-12);  // (0.1 - 0.1) * inv_std + beta
    EXPECT_NEAR(out[r].col(1).minCoeff(), 0.25, 1e-12);
  }
}

TEST(LeakyReLU, ValuesAndGradients) {
  LeakyReLU<double> act;
  Mat x(1, 3);
  x << -2, 0.5, 3;
  Mat y;
  act.forward(y, x);
  EXPECT_DOUBLE_EQ(y(0, 0), -0.2);
  EXPECT_DOUBLE_EQ(y(0, 1), 0.5);
  EXPECT_DOUBLE_EQ(y(0, 2), 3.0);
  check_layer(
      random_matrix<Mat>(8, 6, 4), {}, 8, 6, [&](Mat& yy, const Mat& xx, const double*) { act.forward(yy, xx); },
      [&](Mat* dx, const Mat& dy, const double*, double*) { act.backward(dx, dy); });
}

TEST(MaxPool, TakesTheMaximumOverRealNeighbours) {
  MaxPool<double> pool;
  Mat x(3, 2);
  x << 1, -5, 2, -7, -3, -6;
  NeighborMatrix nbr(2, 3);
  nbr << 0, 1, 3,  // 3 is the shadow index
      2, 3, 3;
  Mat y;
  pool.forward(y, x, nbr);
  EXPECT_EQ(y(0, 0), 2);
  EXPECT_EQ(y(0, 1), -5);  // a negative maximum: the shadow's 0 is not a candidate
  EXPECT_EQ(y(1, 0), -3);
  EXPECT_EQ(y(1, 1), -6);
  NeighborMatrix only_shadow(1, 2);
  only_shadow << 3, 3;
  pool.forward(y, x, only_shadow);
  EXPECT_EQ(y(0, 0), 0);
}

TEST(MaxPool, Gradients) {
  MaxPool<double> pool;
  NeighborMatrix nbr(5, 4);
  nbr << 0, 1, 2, 9, 3, 4, 9, 9, 5, 6, 7, 8, 8, 0, 2, 4, 1, 9, 9, 9;
  check_layer(
      random_matrix<Mat>(9, 3, 6), {}, 5, 3, [&](Mat& y, const Mat& x, const double*) { pool.forward(y, x, nbr); },
      [&](Mat* dx, const Mat& dy, const double*, double*) { pool.backward(dx, dy); });
}

TEST(NearestUpsample, IsAGatherAndItsAdjointAScatter) {
  NearestUpsample<double> up;
  Eigen::VectorXi idx(6);
  idx << 2, 0, 2, 1, 1, 2;
  const Mat x = random_matrix<Mat>(3, 4, 8);
  const Mat r = random_matrix<Mat>(6, 4, 9);
  Mat y;
  up.forward(y, x, idx);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(y.row(i), x.row(idx(i)));
  Mat dx;
  up.backward(&dx, r);
  // <up(x), r> = <x, up^T(r)>
  EXPECT_NEAR(dot(y, r), dot(x, dx), 1e-12);
  Eigen::VectorXi bad(1);
  bad << 3;
  EXPECT_THROW(up.forward(y, x, bad), gfm::InputError);
}

TEST(NearestUpsample, Gradients) {
  NearestUpsample<double> up;
  Eigen::VectorXi idx(7);
  idx << 1, 0, 3, 3, 2, 0, 1;
  check_layer(
      random_matrix<Mat>(4, 3, 18), {}, 7, 3, [&](Mat& y, const Mat& x, const double*) { up.forward(y, x, idx); },
      [&](Mat* dx, const Mat& dy, const double*, double*) { up.backward(dx, dy); });
}

TEST(Concat, Gradients) {
  const Mat b = random_matrix<Mat>(5, 2, 19);
  check_layer(
      random_matrix<Mat>(5, 3, 20), {}, 5, 5, [&](Mat& y, const Mat& x, const double*) { concat_forward(y, x, b); },
      [&](Mat* dx, const Mat& dy, const double*, double*) { concat_backward<double>(dx, nullptr, dy, 3); });
}

TEST(MaxPool, AdjointOfTheSelectedGather) {
  // For a fixed selection (argmax), pooling is linear in x: check <P x, r> = <x, P^T r>.
  MaxPool<double> pool;
  NeighborMatrix nbr(4, 3);
  nbr << 0, 1, 2, 2, 3, 6, 4, 5, 6, 1, 6, 6;
  const Mat x = random_matrix<Mat>(6, 5, 10);
  const Mat r = random_matrix<Mat>(4, 5, 11);
  Mat y, dx;
  pool.forward(y, x, nbr);
  pool.backward(&dx, r);
  EXPECT_NEAR(dot(y, r), dot(x, dx), 1e-12);
}

TEST(Concat, SplitsTheGradient) {
  const Mat a = random_matrix<Mat>(4, 2, 12), b = random_matrix<Mat>(4, 3, 13);
  Mat y;
  concat_forward(y, a, b);
  EXPECT_EQ(y.leftCols(2), a);
  EXPECT_EQ(y.rightCols(3), b);
  const Mat r = random_matrix<Mat>(4, 5, 14);
  Mat da, db;
  concat_backward(&da, &db, r, 2);
  EXPECT_NEAR(dot(y, r), dot(a, da) + dot(b, db), 1e-12);
  EXPECT_THROW(concat_forward(y, a, Mat(3, 1)), gfm::InputError);
}

TEST(Layers, BackwardAccumulatesIntoExistingGradients) {
  ParamLayout layout;
  Linear<double> lin;
  lin.declare(layout, "lin", 3, 2);
  const std::vector<double> p = init(layout, 1);
  const Mat x = random_matrix<Mat>(4, 3, 15), r = random_matrix<Mat>(4, 2, 16);
  Mat y;
  lin.forward(y, x, p.data());
  Mat dx1, dx2;
  std::vector<double> g1(layout.size(), 0.0), g2(layout.size(), 0.0);
  lin.backward(&dx1, r, p.data(), g1.data());
  lin.backward(&dx2, r, p.data(), g2.data());
  lin.backward(&dx2, r, p.data(), g2.data());
  EXPECT_NEAR((dx2 - 2 * dx1).norm(), 0.0, 1e-12);
  for (size_t i = 0; i < g1.size(); ++i) EXPECT_NEAR(g2[i], 2 * g1[i], 1e-12);
  Mat wrong = Mat::Zero(1, 1);
  EXPECT_THROW(lin.backward(&wrong, r, p.data(), g1.data()), gfm::InputError);
}

TEST(Layers, FloatAndDoubleAgree) {
  ParamLayout layout;
  Linear<double> lind;
  Linear<float> linf;
  BatchNorm<double> bnd;
  BatchNorm<float> bnf;
  lind.declare(layout, "lin", 6, 5);
  bnd.declare(layout, "bn", 5);
  ParamLayout layout_f;
  linf.declare(layout_f, "lin", 6, 5);
  bnf.declare(layout_f, "bn", 5);
  const std::vector<double> pd = init(layout, 2);
  const std::vector<float> pf(pd.begin(), pd.end());
  const Mat x = random_matrix<Mat>(30, 6, 17);
  const Matrix<float> xf = x.cast<float>();
  Mat y1, y2;
  Matrix<float> z1, z2;
  lind.forward(y1, x, pd.data());
  bnd.forward(y2, y1, pd.data());
  linf.forward(z1, xf, pf.data());
  bnf.forward(z2, z1, pf.data());
  EXPECT_LT((z2.cast<double>() - y2).norm() / y2.norm(), 1e-4);
}

}  // namespace
}  // namespace gfm::nn
