// Rigid KPConv layer and its kernel points: gradients against central differences, the
// adjoint identity, analytic cases, shadow padding, float against double, and the
// properties of the generated kernel.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <utility>
#include <vector>

#include "gfm/nn/kernel_points.h"
#include "gfm/nn/kpconv.h"

namespace gfm::nn {
namespace {

double uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0); }

Eigen::MatrixXd random_points(Eigen::Index n, double side, std::mt19937_64& rng) {
  Eigen::MatrixXd p(n, 3);
  for (Eigen::Index i = 0; i < n; ++i)
    for (int d = 0; d < 3; ++d) p(i, d) = side * uniform(rng);
  return p;
}

template <typename Scalar>
Matrix<Scalar> random_matrix(Eigen::Index rows, Eigen::Index cols, std::mt19937_64& rng) {
  Matrix<Scalar> m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<Scalar>(2.0 * uniform(rng) - 1.0);
  return m;
}

// Support points within radius of each query, sorted by distance, cropped to H and padded
// with the shadow index Ns.
NeighborMatrix radius_neighbours(const Eigen::MatrixXd& q, const Eigen::MatrixXd& s, double radius, Eigen::Index H) {
  const int ns = static_cast<int>(s.rows());
  NeighborMatrix nbr = NeighborMatrix::Constant(q.rows(), H, ns);
  for (Eigen::Index i = 0; i < q.rows(); ++i) {
    std::vector<std::pair<double, int>> c;
    for (int j = 0; j < ns; ++j) {
      const double d2 = (s.row(j) - q.row(i)).squaredNorm();
      if (d2 < radius * radius) c.emplace_back(d2, j);
    }
    std::sort(c.begin(), c.end());
    for (Eigen::Index t = 0; t < std::min<Eigen::Index>(H, static_cast<Eigen::Index>(c.size())); ++t)
      nbr(i, t) = c[static_cast<std::size_t>(t)].second;
  }
  return nbr;
}

double rel_error(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  const double scale = std::max(a.norm(), b.norm());
  return scale > 0 ? (a - b).norm() / scale : 0.0;
}

// A small random problem: Ns support points in a cube of side 1, Nq queries among them and
// beside them, sigma 0.2 (neighbour radius 2.5 sigma), K = 15 generated kernel points.
struct Problem {
  Eigen::MatrixXd support, query;
  NeighborMatrix nbr;
  double sigma = 0.2;
  Eigen::Index cin = 3, cout = 4;
  ParamLayout layout;
  KPConv<double> conv;
  std::vector<double> params;
  Matrix<double> features;

  explicit Problem(std::uint64_t seed, Eigen::Index ns = 40, Eigen::Index nq = 12, Eigen::Index H = 16,
                   Eigen::Index cin_ = 3, Eigen::Index cout_ = 4)
      : cin(cin_), cout(cout_) {
    std::mt19937_64 rng(seed);
    support = random_points(ns, 1.0, rng);
    query.resize(nq, 3);
    query.topRows(nq / 2) = support.topRows(nq / 2);  // queries on support points (a h = 1 at the centre)
    query.bottomRows(nq - nq / 2) = random_points(nq - nq / 2, 1.0, rng);
    nbr = radius_neighbours(query, support, 2.5 * sigma, H);
    conv.declare(layout, "kp", 15, cin, cout);
    conv.set_kernel(kernel_points(15, seed), sigma);
    params.resize(layout.size());
    init_params(layout, params.data(), rng);
    features = random_matrix<double>(ns, cin, rng);
  }
  Matrix<double> forward(const Matrix<double>& f, const std::vector<double>& p) {
    Matrix<double> out;
    conv.forward(out, query, support, nbr, f, p.data());
    return out;
  }
};

// The formula itself, one term at a time: out = G W with G(i, k-block) = sum_j h_ijk f_j;
// for d_out = R, dW = G^T R and d_features_j = sum_{i,k} h_ijk R_i W_k^T.
struct Reference {
  Matrix<double> out, d_features, dW;
};
Reference reference_kpconv(const Problem& pb, const Matrix<double>& f, const std::vector<double>& p,
                           const Matrix<double>& R) {
  const auto w = view(p.data(), pb.conv.W);
  const Eigen::Index cin = pb.cin;
  Matrix<double> G = Matrix<double>::Zero(pb.query.rows(), pb.conv.K * cin);
  Reference ref;
  ref.d_features = Matrix<double>::Zero(f.rows(), cin);
  for (Eigen::Index i = 0; i < pb.query.rows(); ++i)
    for (Eigen::Index t = 0; t < pb.nbr.cols(); ++t) {
      const int j = pb.nbr(i, t);
      if (j == pb.support.rows()) continue;
      for (int k = 0; k < pb.conv.K; ++k) {
        const double dist = (pb.support.row(j) - pb.query.row(i) - pb.conv.kernel.row(k)).norm();
        const double h = std::max(0.0, 1.0 - dist / pb.sigma);
        if (h == 0.0) continue;
        G.block(i, k * cin, 1, cin) += h * f.row(j);
        ref.d_features.row(j) += h * R.row(i) * w.middleRows(k * cin, cin).transpose();
      }
    }
  ref.out = G * w;
  ref.dW = G.transpose() * R;
  return ref;
}

TEST(KernelPoints, ShapeCentreBallAndSpread) {
  for (int K : {1, 2, 7, 15, 30}) {
    const Eigen::MatrixXd z = kernel_points(K, 3);
    ASSERT_EQ(z.rows(), K);
    ASSERT_EQ(z.cols(), 3);
    EXPECT_EQ(z.row(0).squaredNorm(), 0.0) << "K=" << K;
    for (int i = 0; i < K; ++i) EXPECT_LE(z.row(i).norm(), 1.0 + 1e-12) << "K=" << K << " point " << i;
    double min_dist = 1e9;
    for (int i = 0; i < K; ++i)
      for (int j = i + 1; j < K; ++j) min_dist = std::min(min_dist, (z.row(i) - z.row(j)).norm());
    if (K > 1) {
      EXPECT_GT(min_dist, 0.3) << "K=" << K;
    }
  }
  // The default set: the neighbourhood of one kernel point (radius sigma = 1 / 1.5 in unit
  // terms) holds no other kernel point.
  const Eigen::MatrixXd z = kernel_points();
  for (int i = 0; i < 15; ++i)
    for (int j = i + 1; j < 15; ++j) EXPECT_GT((z.row(i) - z.row(j)).norm(), 1.0 / kKernelRadiusFactor);
}

TEST(KernelPoints, DeterministicPerSeed) {
  const Eigen::MatrixXd a = kernel_points(15, 7), b = kernel_points(15, 7), c = kernel_points(15, 8);
  EXPECT_EQ(a, b);
  EXPECT_GT((a - c).norm(), 1e-3);
  // A rotation changes the points but not their pairwise distances much (same optimum).
  double da = 0, dc = 0;
  for (int i = 0; i < 15; ++i)
    for (int j = 0; j < 15; ++j) {
      da += (a.row(i) - a.row(j)).norm();
      dc += (c.row(i) - c.row(j)).norm();
    }
  EXPECT_NEAR(da, dc, 1e-2 * da);
  EXPECT_THROW(kernel_points(0, 1), gfm::InputError);
}

TEST(KPConv, MatchesTheFormula) {
  Problem pb(11);
  const Matrix<double> out = pb.forward(pb.features, pb.params);
  const Matrix<double> ref = reference_kpconv(pb, pb.features, pb.params, Matrix<double>::Zero(12, 4)).out;
  ASSERT_EQ(out.rows(), pb.query.rows());
  ASSERT_EQ(out.cols(), pb.cout);
  EXPECT_GT(ref.norm(), 0.1);
  EXPECT_LT(rel_error(out, ref), 1e-12);
}

// loss = sum(R .* out): d_out = R; central differences in every feature and weight entry.
TEST(KPConv, GradientsMatchCentralDifferences) {
  Problem pb(5);
  std::mt19937_64 rng(99);
  const Matrix<double> R = random_matrix<double>(pb.query.rows(), pb.cout, rng);
  auto loss = [&](const Matrix<double>& f, const std::vector<double>& p) {
    return (pb.forward(f, p).array() * R.array()).sum();
  };
  pb.forward(pb.features, pb.params);
  Matrix<double> df;
  std::vector<double> grads(pb.layout.size(), 0.0);
  pb.conv.backward(&df, R, pb.params.data(), grads.data());

  const double eps = 1e-6;
  Matrix<double> num_df(df.rows(), df.cols());
  for (Eigen::Index t = 0; t < pb.features.size(); ++t) {
    Matrix<double> fp = pb.features, fm = pb.features;
    fp.data()[t] += eps;
    fm.data()[t] -= eps;
    num_df.data()[t] = (loss(fp, pb.params) - loss(fm, pb.params)) / (2 * eps);
  }
  Matrix<double> num_dw(pb.conv.W.rows, pb.conv.W.cols);
  for (std::size_t t = 0; t < pb.conv.W.size(); ++t) {
    std::vector<double> pp = pb.params, pm = pb.params;
    pp[pb.conv.W.offset + t] += eps;
    pm[pb.conv.W.offset + t] -= eps;
    num_dw.data()[t] = (loss(pb.features, pp) - loss(pb.features, pm)) / (2 * eps);
  }
  const Matrix<double> ana_dw = view(static_cast<const double*>(grads.data()), pb.conv.W);
  EXPECT_GT(num_df.norm(), 0.1);
  EXPECT_GT(num_dw.norm(), 0.1);
  EXPECT_LE(rel_error(num_df, df), 1e-6);
  EXPECT_LE(rel_error(num_dw, ana_dw), 1e-6);
}

// features -> out is linear for fixed W, and so is W -> out for fixed features:
// <out, r> = <f, J_f^T r> = <W, J_W^T r>.
TEST(KPConv, AdjointIdentity) {
  Problem pb(21, 60, 20, 24);
  std::mt19937_64 rng(4);
  const Matrix<double> r = random_matrix<double>(pb.query.rows(), pb.cout, rng);
  const Matrix<double> out = pb.forward(pb.features, pb.params);
  Matrix<double> df;
  std::vector<double> grads(pb.layout.size(), 0.0);
  pb.conv.backward(&df, r, pb.params.data(), grads.data());
  const double lhs = (out.array() * r.array()).sum();
  const double rhs_f = (pb.features.array() * df.array()).sum();
  double rhs_w = 0;
  for (std::size_t t = 0; t < pb.conv.W.size(); ++t)
    rhs_w += pb.params[pb.conv.W.offset + t] * grads[pb.conv.W.offset + t];
  EXPECT_GT(std::abs(lhs), 1e-3);
  EXPECT_NEAR(rhs_f, lhs, 1e-12 * std::abs(lhs));
  EXPECT_NEAR(rhs_w, lhs, 1e-12 * std::abs(lhs));
}

TEST(KPConv, BackwardAccumulates) {
  Problem pb(8);
  std::mt19937_64 rng(1);
  const Matrix<double> r = random_matrix<double>(pb.query.rows(), pb.cout, rng);
  pb.forward(pb.features, pb.params);
  Matrix<double> df1, df2;
  std::vector<double> g1(pb.layout.size(), 0.0), g2(pb.layout.size(), 0.0);
  pb.conv.backward(&df1, r, pb.params.data(), g1.data());
  pb.conv.backward(&df2, r, pb.params.data(), g2.data());
  pb.conv.backward(&df2, r, pb.params.data(), g2.data());
  EXPECT_LT(rel_error(df2, 2 * df1), 1e-14);
  for (std::size_t t = 0; t < g1.size(); ++t) EXPECT_NEAR(g2[t], 2 * g1[t], 1e-14 * (1 + std::abs(g1[t])));
  // Null outputs are skipped.
  pb.conv.backward(nullptr, r, pb.params.data(), g2.data());
  Matrix<double> df3;
  pb.conv.backward(&df3, r, pb.params.data(), nullptr);
  EXPECT_LT(rel_error(df3, df1), 1e-14);
}

// A hand-made kernel: z_0 = 0, z_1 = (1.5 sigma, 0, 0), z_2 = (0, 1.5 sigma, 0).
TEST(KPConv, AnalyticInfluences) {
  const double sigma = 0.1;
  const Eigen::Index cin = 2, cout = 3;
  ParamLayout layout;
  KPConv<double> conv;
  conv.declare(layout, "kp", 3, cin, cout);
  Eigen::MatrixXd unit(3, 3);
  unit << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  conv.set_kernel(unit, sigma);
  std::vector<double> params(layout.size());
  std::mt19937_64 rng(2);
  init_params(layout, params.data(), rng);
  const auto w = view(static_cast<const double*>(params.data()), conv.W);

  const Eigen::RowVector3d x(0.3, -0.2, 0.5);
  Eigen::MatrixXd query(1, 3);
  query.row(0) = x;
  Matrix<double> f(1, cin);
  f << 0.7, -1.3;
  Matrix<double> out;
  for (int k = 0; k < 3; ++k) {
    // One neighbour exactly on x + z_k: h = 1 for k, 0 for the others (1.5 sigma away or more).
    Eigen::MatrixXd support(1, 3);
    support.row(0) = x + conv.kernel.row(k);
    conv.forward(out, query, support, NeighborMatrix::Zero(1, 1), f, params.data());
    const Matrix<double> expected = f * w.middleRows(k * cin, cin);
    EXPECT_LT(rel_error(out, expected), 1e-14) << "k=" << k;
  }
  {
    // Half a sigma from z_1 along x: h_1 = 0.5, and 1 sigma from z_0: h_0 = 0 (the kink).
    Eigen::MatrixXd support = query;
    support(0, 0) += sigma;
    conv.forward(out, query, support, NeighborMatrix::Zero(1, 1), f, params.data());
    EXPECT_LT(rel_error(out, 0.5 * f * w.middleRows(1 * cin, cin)), 1e-12);
  }
  {
    // Farther than sigma from every kernel point: no contribution.
    Eigen::MatrixXd support = query;
    support(0, 2) += 1.2 * sigma;
    conv.forward(out, query, support, NeighborMatrix::Zero(1, 1), f, params.data());
    EXPECT_EQ(out.norm(), 0.0);
    EXPECT_TRUE(conv.influences.empty());
  }
}

TEST(KPConv, GeneratedKernelPointsActOneAtATime) {
  const double sigma = 0.05;
  const Eigen::Index cin = 3, cout = 2;
  ParamLayout layout;
  KPConv<double> conv;
  conv.declare(layout, "kp", 15, cin, cout);
  conv.set_kernel(kernel_points(15, 4), sigma);
  std::vector<double> params(layout.size());
  std::mt19937_64 rng(6);
  init_params(layout, params.data(), rng);
  const auto w = view(static_cast<const double*>(params.data()), conv.W);
  Eigen::MatrixXd query = Eigen::MatrixXd::Zero(1, 3);
  const Matrix<double> f = random_matrix<double>(1, cin, rng);
  Matrix<double> out;
  for (int k = 0; k < 15; ++k) {
    Eigen::MatrixXd support = conv.kernel.row(k);
    conv.forward(out, query, support, NeighborMatrix::Zero(1, 1), f, params.data());
    EXPECT_LT(rel_error(out, f * w.middleRows(k * cin, cin)), 1e-13) << "k=" << k;
  }
}

TEST(KPConv, ShadowPaddingChangesNothing) {
  Problem pb(13);
  std::mt19937_64 rng(3);
  const Matrix<double> r = random_matrix<double>(pb.query.rows(), pb.cout, rng);
  const Matrix<double> out = pb.forward(pb.features, pb.params);
  Matrix<double> df;
  std::vector<double> g(pb.layout.size(), 0.0);
  pb.conv.backward(&df, r, pb.params.data(), g.data());

  const Eigen::Index H = pb.nbr.cols(), ns = pb.support.rows();
  ASSERT_GT((pb.nbr.array() == ns).count(), 0) << "the problem should already hold some padding";
  NeighborMatrix padded = NeighborMatrix::Constant(pb.nbr.rows(), H + 5, static_cast<int>(ns));
  padded.leftCols(H) = pb.nbr;
  pb.nbr = padded;
  const Matrix<double> out_p = pb.forward(pb.features, pb.params);
  Matrix<double> df_p;
  std::vector<double> g_p(pb.layout.size(), 0.0);
  pb.conv.backward(&df_p, r, pb.params.data(), g_p.data());
  EXPECT_EQ(out_p, out);
  EXPECT_EQ(df_p, df);
  EXPECT_EQ(g_p, g);

  // A query with only shadow neighbours gives a zero row.
  pb.nbr.row(0).setConstant(static_cast<int>(ns));
  EXPECT_EQ(pb.forward(pb.features, pb.params).row(0).norm(), 0.0);
}

TEST(KPConv, FloatMatchesDouble) {
  Problem pb(17, 300, 150, 30);
  std::mt19937_64 rng(12);
  const Matrix<double> r = random_matrix<double>(pb.query.rows(), pb.cout, rng);
  const Matrix<double> out = pb.forward(pb.features, pb.params);
  Matrix<double> df;
  std::vector<double> g(pb.layout.size(), 0.0);
  pb.conv.backward(&df, r, pb.params.data(), g.data());

  KPConv<float> cf;
  ParamLayout lf;
  cf.declare(lf, "kp", 15, pb.cin, pb.cout);
  cf.set_kernel(kernel_points(15, 17), pb.sigma);
  std::vector<float> pf(pb.params.begin(), pb.params.end()), gf(lf.size(), 0.0f);
  const Matrix<float> ff = pb.features.cast<float>(), rf = r.cast<float>();
  Matrix<float> out_f, df_f;
  cf.forward(out_f, pb.query, pb.support, pb.nbr, ff, pf.data());
  cf.backward(&df_f, rf, pf.data(), gf.data());
  EXPECT_LT(rel_error(out_f.cast<double>(), out), 1e-4);
  EXPECT_LT(rel_error(df_f.cast<double>(), df), 1e-4);
  const Eigen::Map<const Eigen::VectorXf> gfv(gf.data(), static_cast<Eigen::Index>(gf.size()));
  const Eigen::Map<const Eigen::VectorXd> gdv(g.data(), static_cast<Eigen::Index>(g.size()));
  EXPECT_LT(rel_error(gfv.cast<double>(), gdv), 1e-4);
}

// Sizes large enough for the threaded paths (GEMMs split by rows, then by columns when
// there are few queries; the parallel gather and scatter) against the reference.
TEST(KPConv, ThreadedPathsMatchTheReference) {
  struct Size {
    Eigen::Index ns, nq, H, cin, cout;
  };
  for (const Size& sz : {Size{400, 400, 30, 16, 32}, Size{200, 30, 30, 64, 128}}) {
    Problem pb(31, sz.ns, sz.nq, sz.H, sz.cin, sz.cout);
    std::mt19937_64 rng(5);
    const Matrix<double> r = random_matrix<double>(pb.query.rows(), pb.cout, rng);
    const Reference ref = reference_kpconv(pb, pb.features, pb.params, r);
    const Matrix<double> out = pb.forward(pb.features, pb.params);
    Matrix<double> df;
    std::vector<double> g(pb.layout.size(), 0.0);
    pb.conv.backward(&df, r, pb.params.data(), g.data());
    const Matrix<double> dw = view(static_cast<const double*>(g.data()), pb.conv.W);
    EXPECT_GT(ref.out.norm(), 1.0);
    EXPECT_LT(rel_error(out, ref.out), 1e-12) << "Nq=" << sz.nq;
    EXPECT_LT(rel_error(df, ref.d_features), 1e-12) << "Nq=" << sz.nq;
    EXPECT_LT(rel_error(dw, ref.dW), 1e-12) << "Nq=" << sz.nq;
  }
}

TEST(KPConv, BadArgumentsThrow) {
  Problem pb(2);
  Matrix<double> out;
  const double* p = pb.params.data();
  EXPECT_THROW(pb.conv.forward(out, pb.query, pb.support, pb.nbr, Matrix<double>::Zero(40, 5), p),
               gfm::InputError);  // channels
  EXPECT_THROW(pb.conv.forward(out, pb.query, pb.support, pb.nbr, Matrix<double>::Zero(39, 3), p),
               gfm::InputError);  // rows
  EXPECT_THROW(pb.conv.forward(out, pb.query, pb.support, pb.nbr.topRows(3), pb.features, p),
               gfm::InputError);  // neighbour rows
  NeighborMatrix bad = pb.nbr;
  bad(1, 0) = 41;
  EXPECT_THROW(pb.conv.forward(out, pb.query, pb.support, bad, pb.features, p), gfm::InputError);
  bad(1, 0) = -1;
  EXPECT_THROW(pb.conv.forward(out, pb.query, pb.support, bad, pb.features, p), gfm::InputError);
  EXPECT_THROW(pb.conv.forward(out, pb.query.leftCols(2), pb.support, pb.nbr, pb.features, p), gfm::InputError);
  EXPECT_THROW(pb.conv.set_kernel(Eigen::MatrixXd::Zero(14, 3), 0.1), gfm::InputError);
  EXPECT_THROW(pb.conv.set_kernel(kernel_points(15, 1), 0.0), gfm::InputError);

  KPConv<double> unset;
  ParamLayout layout;
  unset.declare(layout, "u", 15, 3, 4);
  EXPECT_THROW(unset.forward(out, pb.query, pb.support, pb.nbr, pb.features, p), gfm::InputError);
  EXPECT_THROW(unset.declare(layout, "v", 0, 3, 4), gfm::InputError);

  pb.forward(pb.features, pb.params);
  Matrix<double> df;
  std::vector<double> g(pb.layout.size(), 0.0);
  EXPECT_THROW(pb.conv.backward(&df, Matrix<double>::Zero(pb.query.rows(), 5), p, g.data()), gfm::InputError);
}

}  // namespace
}  // namespace gfm::nn
