// gfm::nearest_neighbors must be exact: for every query the index of the nearest point in
// double precision (lowest index on exact ties), whatever float shortcuts it takes inside.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

#include "gfm/spatial/nearest_neighbors.h"
#include "gfm/util/error.h"

namespace {

// Reference: squared distances summed in coordinate order in double, strict < over ascending j.
Eigen::VectorXi naive_nn(const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q, Eigen::VectorXd* dist = nullptr) {
  Eigen::VectorXi idx(Q.rows());
  if (dist) dist->resize(Q.rows());
  for (Eigen::Index q = 0; q < Q.rows(); ++q) {
    double bv = std::numeric_limits<double>::infinity();
    int bj = 0;
    for (Eigen::Index j = 0; j < P.rows(); ++j) {
      double s = 0;
      for (Eigen::Index i = 0; i < P.cols(); ++i) {
        const double t = P(j, i) - Q(q, i);
        s += t * t;
      }
      if (s < bv) {
        bv = s;
        bj = static_cast<int>(j);
      }
    }
    idx(q) = bj;
    if (dist) (*dist)(q) = bv;
  }
  return idx;
}

Eigen::MatrixXd gaussian(Eigen::Index rows, Eigen::Index cols, std::mt19937& rng, double sigma = 1.0) {
  std::normal_distribution<double> g(0.0, sigma);
  Eigen::MatrixXd M(rows, cols);
  for (Eigen::Index j = 0; j < cols; ++j)
    for (Eigen::Index i = 0; i < rows; ++i) M(i, j) = g(rng);
  return M;
}

// Points on a curved 2-surface in R^d (like a spectral embedding: low intrinsic dimension).
Eigen::MatrixXd surface(Eigen::Index rows, Eigen::Index d, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0.0, 2 * M_PI);
  Eigen::MatrixXd M(rows, d);
  for (Eigen::Index r = 0; r < rows; ++r) {
    const double a = u(rng), b = u(rng);
    for (Eigen::Index i = 0; i < d; ++i) M(r, i) = std::cos((i / 2 + 1) * a + (i % 3) * b + i);
  }
  return M;
}

void expect_matches_naive(const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q) {
  Eigen::VectorXd ref_d, got_d;
  const Eigen::VectorXi ref = naive_nn(P, Q, &ref_d);
  const Eigen::VectorXi got = gfm::nearest_neighbors(P, Q, &got_d);
  ASSERT_EQ(got.size(), ref.size());
  int wrong = 0;
  for (Eigen::Index q = 0; q < Q.rows(); ++q) {
    if (got(q) != ref(q) && wrong++ < 5)
      ADD_FAILURE() << "query " << q << ": got " << got(q) << ", expected " << ref(q);
    EXPECT_DOUBLE_EQ(got_d(q), ref_d(q)) << "query " << q;
  }
  EXPECT_EQ(wrong, 0) << "of " << Q.rows() << " queries (n = " << P.rows() << ", d = " << P.cols() << ")";
}

}  // namespace

TEST(NearestNeighbors, RandomPointsMatchNaiveLoop) {
  std::mt19937 rng(1);
  expect_matches_naive(gaussian(300, 7, rng), gaussian(200, 7, rng));      // all-pairs path
  expect_matches_naive(gaussian(2000, 20, rng), gaussian(1500, 20, rng));  // pruned path (large n, m)
  const Eigen::MatrixXd S = surface(3000, 40, rng);
  expect_matches_naive(S.topRows(2000), S.bottomRows(1000) + 0.05 * gaussian(1000, 40, rng));
}

TEST(NearestNeighbors, DuplicatedPointsTieToLowerIndex) {
  std::mt19937 rng(2);
  for (const Eigen::Index n : {50, 2400}) {
    Eigen::MatrixXd base = gaussian(n / 3, 5, rng);
    Eigen::MatrixXd P(n, 5);
    for (Eigen::Index j = 0; j < n; ++j) P.row(j) = base.row(j % base.rows());  // every point three times
    Eigen::MatrixXd Q(n / 2, 5);
    for (Eigen::Index q = 0; q < Q.rows(); ++q)
      Q.row(q) = (q % 2) ? Eigen::RowVectorXd(base.row(q % base.rows())) : Eigen::RowVectorXd(gaussian(1, 5, rng));
    Eigen::VectorXd dist;
    const Eigen::VectorXi got = gfm::nearest_neighbors(P, Q, &dist);
    EXPECT_EQ(got, naive_nn(P, Q));
    for (Eigen::Index q = 0; q < Q.rows(); ++q) {
      EXPECT_LT(got(q), base.rows()) << "a tie must go to the lowest index";
      if (q % 2) {
        EXPECT_EQ(got(q), q % base.rows());
        EXPECT_EQ(dist(q), 0.0);
      }
    }
  }
  // All points identical: always index 0.
  const Eigen::MatrixXd same = Eigen::MatrixXd::Ones(40, 3);
  EXPECT_EQ(gfm::nearest_neighbors(same, gaussian(10, 3, rng)), Eigen::VectorXi::Zero(10));
}

TEST(NearestNeighbors, OneDimension) {
  std::mt19937 rng(3);
  expect_matches_naive(gaussian(500, 1, rng), gaussian(300, 1, rng));
  expect_matches_naive(gaussian(3000, 1, rng), gaussian(3000, 1, rng));
  Eigen::MatrixXd P(4, 1), Q(3, 1);
  P << 0.0, 10.0, 5.0, -3.0;
  Q << 4.0, 7.6, -100.0;
  EXPECT_EQ(gfm::nearest_neighbors(P, Q), (Eigen::VectorXi(3) << 2, 1, 3).finished());
  Q << 2.5, 7.5, 1.5;  // 2.5 and 7.5: exact ties -> lower index
  EXPECT_EQ(gfm::nearest_neighbors(P, Q), (Eigen::VectorXi(3) << 0, 1, 0).finished());
}

TEST(NearestNeighbors, FewerPointsOrQueriesThanABlock) {
  std::mt19937 rng(4);
  expect_matches_naive(gaussian(1, 6, rng), gaussian(9, 6, rng));
  expect_matches_naive(gaussian(3, 6, rng), gaussian(5, 6, rng));
  expect_matches_naive(gaussian(4000, 6, rng), gaussian(1, 6, rng));
  expect_matches_naive(gaussian(7, 30, rng), gaussian(3000, 30, rng));
  expect_matches_naive(gaussian(1100, 12, rng), gaussian(65, 12, rng));
  EXPECT_EQ(gfm::nearest_neighbors(gaussian(5, 3, rng), Eigen::MatrixXd(0, 3)).size(), 0);
  // d = 0: every point is at distance 0.
  Eigen::VectorXd dist;
  EXPECT_EQ(gfm::nearest_neighbors(Eigen::MatrixXd(4, 0), Eigen::MatrixXd(2, 0), &dist), Eigen::VectorXi::Zero(2));
  EXPECT_EQ(dist, Eigen::VectorXd::Zero(2));
}

TEST(NearestNeighbors, QueriesEqualToPoints) {
  std::mt19937 rng(5);
  for (const Eigen::Index n : {100, 2500}) {
    const Eigen::MatrixXd P = surface(n, 30, rng);
    Eigen::VectorXd dist;
    const Eigen::VectorXi got = gfm::nearest_neighbors(P, P, &dist);
    for (Eigen::Index q = 0; q < n; ++q) {
      EXPECT_EQ(got(q), q);
      EXPECT_EQ(dist(q), 0.0);
    }
  }
}

// Two candidates whose squared distances differ by ~1e-9 relative (far below float
// resolution, far above double rounding); the farther one has the lower index, so a float
// argmin that cannot tell them apart picks the wrong one.
TEST(NearestNeighbors, NearTiesThatFloatCannotResolve) {
  std::mt19937 rng(6);
  for (const Eigen::Index m : {20, 1300}) {
    const Eigen::Index d = 24;
    const Eigen::MatrixXd Q = 10.0 * gaussian(m, d, rng);
    Eigen::MatrixXd P(2 * m, d);
    int float_cannot_tell = 0;
    for (Eigen::Index q = 0; q < m; ++q) {
      Eigen::RowVectorXd u = gaussian(1, d, rng), v = gaussian(1, d, rng);
      u.normalize();
      v.normalize();
      P.row(2 * q) = Q.row(q) + 0.5 * (1 + 2e-9) * u;  // farther, lower index
      P.row(2 * q + 1) = Q.row(q) + 0.5 * v;           // nearer
      const float df0 = (P.row(2 * q) - Q.row(q)).cast<float>().squaredNorm();
      const float df1 = (P.row(2 * q + 1) - Q.row(q)).cast<float>().squaredNorm();
      float_cannot_tell += !(df1 < df0);
    }
    EXPECT_GT(float_cannot_tell, 0) << "the construction should defeat plain float";
    const Eigen::VectorXi got = gfm::nearest_neighbors(P, Q);
    const Eigen::VectorXi ref = naive_nn(P, Q);
    for (Eigen::Index q = 0; q < m; ++q) {
      EXPECT_EQ(ref(q), 2 * q + 1);
      EXPECT_EQ(got(q), 2 * q + 1) << "query " << q;
    }
  }
}

TEST(NearestNeighbors, LargeCoordinateOffsets) {
  std::mt19937 rng(7);
  for (const double offset : {1e4, 1e8, 1e20}) {
    for (const Eigen::Index n : {200, 2000}) {
      Eigen::MatrixXd P = surface(n, 10, rng), Q = surface(n / 2, 10, rng);
      P.array() += offset;
      Q.array() += offset;
      const Eigen::VectorXi got = gfm::nearest_neighbors(P, Q);
      EXPECT_EQ(got, naive_nn(P, Q)) << "offset " << offset << ", n " << n;
    }
  }
  // Huge spread (beyond float range): still exact.
  Eigen::MatrixXd P = gaussian(50, 4, rng) * 1e30, Q = gaussian(20, 4, rng) * 1e30;
  EXPECT_EQ(gfm::nearest_neighbors(P, Q), naive_nn(P, Q));
}

TEST(NearestNeighbors, RejectsBadShapes) {
  EXPECT_THROW(gfm::nearest_neighbors(Eigen::MatrixXd::Zero(3, 2), Eigen::MatrixXd::Zero(3, 3)), gfm::InputError);
  EXPECT_THROW(gfm::nearest_neighbors(Eigen::MatrixXd(0, 2), Eigen::MatrixXd::Zero(3, 2)), gfm::InputError);
}

// A NaN distance is never "less", so a search that let one through would send every query to
// point 0; a NaN or Inf on either side is an error instead.
TEST(NearestNeighbors, RefusesNonFiniteValues) {
  Eigen::MatrixXd P = Eigen::MatrixXd::Random(50, 4), Q = Eigen::MatrixXd::Random(20, 4);
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    Eigen::MatrixXd Pb = P, Qb = Q;
    Qb(7, 2) = bad;
    try {
      gfm::nearest_neighbors(P, Qb);
      ADD_FAILURE() << "no error for a non-finite query";
    } catch (const gfm::NumericalError& e) {
      EXPECT_NE(std::string(e.what()).find("queries holds a non-finite value"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("row 7, column 2"), std::string::npos) << e.what();
    }
    Pb(3, 0) = bad;
    EXPECT_THROW(gfm::nearest_neighbors(Pb, Q), gfm::NumericalError);
  }
}

// gfm::NearestNeighborSearch keeps a clustering and the last answer between calls; every
// call must still give exactly what a fresh search (and the naive loop) gives.
namespace {

void expect_search_matches_naive(gfm::NearestNeighborSearch& search, const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q,
                                 const std::string& what) {
  Eigen::VectorXd ref_d, got_d;
  const Eigen::VectorXi ref = naive_nn(P, Q, &ref_d);
  const Eigen::VectorXi got = search.find(P, Q, &got_d);
  ASSERT_EQ(got.size(), ref.size()) << what;
  int wrong = 0;
  for (Eigen::Index q = 0; q < Q.rows(); ++q) {
    if (got(q) != ref(q) && wrong++ < 5)
      ADD_FAILURE() << what << ", query " << q << ": got " << got(q) << ", expected " << ref(q);
    EXPECT_DOUBLE_EQ(got_d(q), ref_d(q)) << what << ", query " << q;
  }
  EXPECT_EQ(wrong, 0) << what << ": of " << Q.rows() << " queries (n = " << P.rows() << ", d = " << P.cols() << ")";
}

}  // namespace

// As in ZoomOut: the points drift a little and gain a column at every search, the queries
// gain a column. Sizes where the clustered search runs (n >= 40 sqrt(n), many queries).
TEST(NearestNeighborSearch, DriftingPointsAndGrowingDimension) {
  std::mt19937 rng(11);
  const Eigen::Index n = 2000, m = 1200, dmax = 48;
  const Eigen::MatrixXd base = surface(n + m, dmax, rng);
  const Eigen::MatrixXd P0 = base.topRows(n), Q = base.bottomRows(m) + 0.05 * gaussian(m, dmax, rng);
  const Eigen::MatrixXd mix = gaussian(dmax, dmax, rng);
  gfm::NearestNeighborSearch search;
  for (Eigen::Index d = 20; d <= dmax; d += 4) {
    const double t = 0.01 * static_cast<double>(d - 20);
    const Eigen::MatrixXd A = Eigen::MatrixXd::Identity(d, d) + t * mix.topLeftCorner(d, d);
    const Eigen::MatrixXd P = P0.leftCols(d) * A.transpose();
    expect_search_matches_naive(search, P, Q.leftCols(d), "d = " + std::to_string(d));
  }
  // Dimension 1 and 2 after higher ones (one cluster can then hold many equal distances).
  expect_search_matches_naive(search, P0.leftCols(2), Q.leftCols(2), "d = 2");
  expect_search_matches_naive(search, P0.leftCols(1), Q.leftCols(1), "d = 1");
}

TEST(NearestNeighborSearch, DuplicatedPointsTieToLowerIndexAcrossSearches) {
  std::mt19937 rng(12);
  const Eigen::Index n = 2400, d = 9;
  const Eigen::MatrixXd base = surface(n / 3, d, rng);
  Eigen::MatrixXd P(n, d);
  for (Eigen::Index j = 0; j < n; ++j) P.row(j) = base.row((j * 7) % base.rows());  // three copies, scattered
  Eigen::MatrixXd Q(1500, d);
  for (Eigen::Index q = 0; q < Q.rows(); ++q)
    Q.row(q) = (q % 2) ? Eigen::RowVectorXd(base.row(q % base.rows())) : Eigen::RowVectorXd(surface(1, d, rng));
  gfm::NearestNeighborSearch search;
  for (int round = 0; round < 3; ++round) {
    const Eigen::Index k = d - 2 + round;  // 7, 8, 9 columns
    expect_search_matches_naive(search, P.leftCols(k), Q.leftCols(k), "round " + std::to_string(round));
    const Eigen::VectorXi got = search.find(P.leftCols(k), Q.leftCols(k));
    for (Eigen::Index q = 1; q < Q.rows(); q += 2) {
      // The lowest of the three copies of base row r: the smallest j with (7 j) % (n / 3) == r.
      const Eigen::Index r = q % base.rows();
      Eigen::Index lowest = 0;
      while ((lowest * 7) % base.rows() != r) ++lowest;
      EXPECT_EQ(got(q), lowest) << "query " << q;
    }
  }
  // Queries equal to the points, twice (the second search starts from the exact answer).
  const Eigen::MatrixXd S = surface(2000, 30, rng);
  gfm::NearestNeighborSearch self;
  for (int round = 0; round < 2; ++round) {
    Eigen::VectorXd dist;
    const Eigen::VectorXi got = self.find(S, S, &dist);
    for (Eigen::Index q = 0; q < S.rows(); ++q) {
      EXPECT_EQ(got(q), q);
      EXPECT_EQ(dist(q), 0.0);
    }
  }
}

// The state is a hint only: unrelated data of the same sizes, other sizes, reset().
TEST(NearestNeighborSearch, StateNeverChangesTheResult) {
  std::mt19937 rng(13);
  gfm::NearestNeighborSearch search;
  expect_search_matches_naive(search, surface(2000, 16, rng), surface(1000, 16, rng), "first");
  expect_search_matches_naive(search, 3.0 * gaussian(2000, 16, rng), gaussian(1000, 16, rng), "unrelated, same sizes");
  // Queries moved far from every point, with the previous answer as the hint.
  const Eigen::MatrixXd P = surface(2000, 16, rng);
  expect_search_matches_naive(search, P, surface(1000, 16, rng), "near");
  expect_search_matches_naive(search, P, surface(1000, 16, rng) + 50.0 * gaussian(1000, 16, rng), "far");
  expect_search_matches_naive(search, surface(2500, 16, rng), surface(1000, 16, rng), "more points");
  expect_search_matches_naive(search, surface(2500, 16, rng), surface(1300, 16, rng), "more queries");
  expect_search_matches_naive(search, surface(300, 16, rng), surface(200, 16, rng), "small (all pairs)");
  expect_search_matches_naive(search, surface(2500, 16, rng), surface(1300, 16, rng), "large again");
  search.reset();
  expect_search_matches_naive(search, surface(2500, 16, rng), surface(1300, 16, rng), "after reset");
  // Large coordinate offsets, twice through the same object.
  for (const double offset : {1e4, 1e8}) {
    Eigen::MatrixXd Po = surface(2000, 10, rng), Qo = surface(1000, 10, rng);
    Po.array() += offset;
    Qo.array() += offset;
    expect_search_matches_naive(search, Po, Qo, "offset " + std::to_string(offset));
    expect_search_matches_naive(search, Po, Qo, "offset, again " + std::to_string(offset));
  }
}

// Near ties that float scores cannot separate (see NearTiesThatFloatCannotResolve), in a
// second search that starts from the first one's answer.
TEST(NearestNeighborSearch, NearTiesInARepeatedSearch) {
  std::mt19937 rng(14);
  const Eigen::Index m = 1300, d = 24;
  const Eigen::MatrixXd Q = 10.0 * gaussian(m, d, rng);
  Eigen::MatrixXd P(2 * m, d);
  for (Eigen::Index q = 0; q < m; ++q) {
    Eigen::RowVectorXd u = gaussian(1, d, rng), v = gaussian(1, d, rng);
    u.normalize();
    v.normalize();
    P.row(2 * q) = Q.row(q) + 0.5 * (1 + 2e-9) * u;  // farther, lower index
    P.row(2 * q + 1) = Q.row(q) + 0.5 * v;           // nearer
  }
  gfm::NearestNeighborSearch search;
  for (int round = 0; round < 2; ++round) {
    const Eigen::VectorXi got = search.find(P, Q);
    for (Eigen::Index q = 0; q < m; ++q) EXPECT_EQ(got(q), 2 * q + 1) << "round " << round << ", query " << q;
  }
}
