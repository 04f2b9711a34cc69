#include "gfm/pointcloud/neighbors.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;

namespace {

using gfm::test::same;

double sq(const Eigen::MatrixXd& A, Eigen::Index i, const Eigen::MatrixXd& B, Eigen::Index j) {
  const double dx = A(i, 0) - B(j, 0), dy = A(i, 1) - B(j, 1), dz = A(i, 2) - B(j, 2);
  return dx * dx + dy * dy + dz * dz;
}

// Reference: every support point with d2 < r^2, sorted by (d2, index).
std::vector<std::vector<int>> brute_radius(const Eigen::MatrixXd& Q, const Eigen::MatrixXd& S, double r) {
  std::vector<std::vector<int>> out(static_cast<size_t>(Q.rows()));
  for (Eigen::Index q = 0; q < Q.rows(); ++q) {
    std::vector<std::pair<double, int>> found;
    for (Eigen::Index j = 0; j < S.rows(); ++j) {
      const double d2 = sq(Q, q, S, j);
      if (d2 < r * r) found.emplace_back(d2, static_cast<int>(j));
    }
    std::sort(found.begin(), found.end());
    for (const auto& f : found) out[static_cast<size_t>(q)].push_back(f.second);
  }
  return out;
}

Eigen::MatrixXd uniform(int n, unsigned seed, double lo = 0, double hi = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::MatrixXd X(n, 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < 3; ++j) X(i, j) = u(rng);
  return X;
}

// Integer lattice {0..n-1}^3 (many exactly tied distances), rows shuffled.
Eigen::MatrixXd shuffled_lattice(int n, unsigned seed) {
  Eigen::MatrixXd P(n * n * n, 3);
  int r = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) P.row(r++) = Eigen::Vector3d(i, j, k);
  const Eigen::VectorXi perm = test::random_permutation(static_cast<int>(P.rows()), seed);
  Eigen::MatrixXd out(P.rows(), 3);
  for (Eigen::Index i = 0; i < P.rows(); ++i) out.row(i) = P.row(perm(i));
  return out;
}

void expect_matches(const NeighborMatrix& N, const std::vector<std::vector<int>>& ref, int shadow, size_t limit = 0) {
  size_t width = 0;
  for (const auto& row : ref) width = std::max(width, limit ? std::min(row.size(), limit) : row.size());
  ASSERT_EQ(N.rows(), static_cast<Eigen::Index>(ref.size()));
  ASSERT_EQ(N.cols(), static_cast<Eigen::Index>(width));
  for (size_t q = 0; q < ref.size(); ++q) {
    const size_t keep = limit ? std::min(ref[q].size(), limit) : ref[q].size();
    for (size_t j = 0; j < width; ++j) {
      const int expected = j < keep ? ref[q][j] : shadow;
      ASSERT_EQ(N(static_cast<Eigen::Index>(q), static_cast<Eigen::Index>(j)), expected)
          << "query " << q << " column " << j;
    }
  }
}

}  // namespace

// Each radius a case of its own (named r_0p04, ...).
namespace {
class RadiusNeighborsAtRadius : public ::testing::TestWithParam<double> {};
}  // namespace

TEST_P(RadiusNeighborsAtRadius, EqualsBruteForceSetsAndOrder) {
  const Eigen::MatrixXd S = uniform(2000, 1);
  Eigen::MatrixXd Q(2100, 3);       // more than the threshold of the parallel loop
  Q.topRows(600) = S.topRows(600);  // queries on support points: the point itself comes first
  Q.bottomRows(1500) = uniform(1500, 2, -0.1, 1.1);
  const double r = GetParam();
  const NeighborMatrix N = radius_neighbors(Q, S, r);
  expect_matches(N, brute_radius(Q, S, r), 2000);
  for (int q = 0; q < 600; ++q) EXPECT_EQ(N(q, 0), q);
}

INSTANTIATE_TEST_SUITE_P(Radii, RadiusNeighborsAtRadius, ::testing::Values(0.04, 0.15),
                         [](const ::testing::TestParamInfo<double>& c) { return "r_" + test::param_name(c.param); });

TEST(RadiusNeighbors, TiesOrderedByIndexAndStrictRadius) {
  const Eigen::MatrixXd S = shuffled_lattice(6, 3);
  const Eigen::MatrixXd Q = S.topRows(40);
  // Radius exactly 1: the six lattice neighbours at distance 1 are excluded (d2 < r^2).
  const NeighborMatrix self_only = radius_neighbors(Q, S, 1.0);
  ASSERT_EQ(self_only.cols(), 1);
  for (int q = 0; q < 40; ++q) EXPECT_EQ(self_only(q, 0), q);
  // Radius sqrt(3) + 0.01: up to 27 points at 4 distinct distances, ties broken by index.
  const NeighborMatrix N = radius_neighbors(Q, S, std::sqrt(3.0) + 0.01);
  expect_matches(N, brute_radius(Q, S, std::sqrt(3.0) + 0.01), static_cast<int>(S.rows()));
  EXPECT_EQ(N.cols(), 27);
  for (int q = 0; q < 40; ++q) {
    for (Eigen::Index j = 1; j < N.cols() && N(q, j) < S.rows(); ++j) {
      const double a = sq(Q, q, S, N(q, j - 1)), b = sq(Q, q, S, N(q, j));
      EXPECT_TRUE(a < b || (a == b && N(q, j - 1) < N(q, j))) << q << " " << j;
    }
  }
}

TEST(RadiusNeighbors, ShadowPaddingAndCropKeepsNearest) {
  const Eigen::MatrixXd S = uniform(800, 4);
  const Eigen::MatrixXd Q = uniform(300, 5, -0.2, 1.2);  // some queries outside: short rows
  const double r = 0.15;
  const auto ref = brute_radius(Q, S, r);
  const NeighborMatrix full = radius_neighbors(Q, S, r);
  const Eigen::VectorXi counts = neighbor_counts(full, 800);
  for (int q = 0; q < 300; ++q) {
    EXPECT_EQ(counts(q), static_cast<int>(ref[static_cast<size_t>(q)].size()));
    for (Eigen::Index j = counts(q); j < full.cols(); ++j) EXPECT_EQ(full(q, j), 800);
  }
  EXPECT_EQ(full.cols(), counts.maxCoeff());
  EXPECT_EQ(counts.minCoeff(), 0);  // queries far outside the cube have no neighbour
  for (int limit : {1, 5, 12}) {
    const NeighborMatrix cropped = radius_neighbors(Q, S, r, limit);
    expect_matches(cropped, ref, 800, static_cast<size_t>(limit));
    EXPECT_TRUE(same(crop_neighbors(full, 800, limit), cropped));
  }
  EXPECT_TRUE(same(crop_neighbors(full, 800, 0), full));
  // Excess padding columns go: the width is the largest remaining count.
  NeighborMatrix padded = NeighborMatrix::Constant(2, 5, 9);
  padded(0, 0) = 4;
  padded(1, 0) = 2;
  padded(1, 1) = 7;
  EXPECT_TRUE(same(crop_neighbors(padded, 9, 0), padded.leftCols(2)));
  EXPECT_TRUE(same(crop_neighbors(padded, 9, 3), padded.leftCols(2)));
  EXPECT_TRUE(same(crop_neighbors(padded, 9, 1), padded.leftCols(1)));
  EXPECT_TRUE(same(neighbor_counts(padded, 9), Eigen::Vector2i(1, 2)));
  EXPECT_TRUE(same(crop_neighbors(full, 800, 10000), full));
  // A limit larger than every count leaves the matrix as it is.
  EXPECT_TRUE(same(radius_neighbors(Q, S, r, 10000), full));
}

TEST(RadiusNeighbors, ReusedTreeAndEmptyCases) {
  const Eigen::MatrixXd S = uniform(500, 6);
  const PointTree tree(S);
  EXPECT_EQ(tree.size(), 500);
  const Eigen::MatrixXd Q1 = uniform(50, 7), Q2 = uniform(70, 8);
  expect_matches(tree.radius_neighbors(Q1, 0.2), brute_radius(Q1, S, 0.2), 500);
  expect_matches(tree.radius_neighbors(Q2, 0.1), brute_radius(Q2, S, 0.1), 500);
  EXPECT_EQ(tree.radius_neighbors(Eigen::MatrixXd(0, 3), 0.1).rows(), 0);

  const NeighborMatrix none = radius_neighbors(Q1, Eigen::MatrixXd(0, 3), 0.5);
  EXPECT_EQ(none.rows(), 50);
  EXPECT_EQ(none.cols(), 0);
  EXPECT_THROW(nearest_points(Q1, Eigen::MatrixXd(0, 3)), InputError);
  EXPECT_THROW(radius_neighbors(Q1, S, 0.0), InputError);
  EXPECT_THROW(radius_neighbors(Q1, S, 0.1, -1), InputError);
  EXPECT_THROW(radius_neighbors(Eigen::MatrixXd(4, 2), S, 0.1), InputError);
  Eigen::MatrixXd bad = S;
  bad(2, 2) = std::nan("");
  EXPECT_THROW(PointTree{bad}, InputError);
  EXPECT_THROW(crop_neighbors(NeighborMatrix(2, 2), 5, -1), InputError);
}

// A refused radius is printed as given (6 significant digits), not rounded to "0.000000".
TEST(RadiusNeighbors, ARefusedRadiusIsPrintedAsGiven) {
  const Eigen::MatrixXd S = uniform(20, 11);
  try {
    (void)radius_neighbors(S, S, -1e-9);
    FAIL() << "a negative radius was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("(got -1e-09)"), std::string::npos) << e.what();
  }
}

TEST(NearestPoints, EqualsBruteForceWithTiesToLowerIndex) {
  const Eigen::MatrixXd S = uniform(1500, 9);
  const Eigen::MatrixXd Q = uniform(2100, 10, -0.3, 1.3);  // above the parallel threshold
  const Eigen::VectorXi nn = nearest_points(Q, S);
  ASSERT_EQ(nn.size(), 2100);
  for (int q = 0; q < 2100; ++q) {
    int best = 0;
    double best_d2 = sq(Q, q, S, 0);
    for (int j = 1; j < 1500; ++j)
      if (const double d2 = sq(Q, q, S, j); d2 < best_d2) {
        best_d2 = d2;
        best = j;
      }
    ASSERT_EQ(nn(q), best) << q;
  }
  // Midpoints of lattice edges and cell centres: 2 and 8 points tied at the same distance.
  const Eigen::MatrixXd L = shuffled_lattice(4, 2);
  Eigen::MatrixXd M(2, 3);
  M << 1.5, 1, 2,  //
      1.5, 0.5, 2.5;
  const Eigen::VectorXi t = nearest_points(M, L);
  for (int q = 0; q < 2; ++q) {
    double best = std::numeric_limits<double>::infinity();
    int lowest = -1, ties = 0;
    for (int j = 0; j < L.rows(); ++j) {
      const double d = sq(M, q, L, j);
      if (d < best) {
        best = d;
        lowest = j;
        ties = 1;
      } else if (d == best) {
        ++ties;
      }
    }
    EXPECT_EQ(ties, q == 0 ? 2 : 8);
    EXPECT_EQ(t(q), lowest);
  }
}
