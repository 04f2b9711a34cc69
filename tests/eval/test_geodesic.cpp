#include "gfm/eval/geodesic.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include "gfm/mesh/mesh.h"
#include "gfm/mesh/primitives.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::TempDir;

namespace {

// Great-circle distance between two points of the sphere of radius r.
double great_circle(const Eigen::RowVector3d& p, const Eigen::RowVector3d& q, double r) {
  const double c = std::clamp(p.normalized().dot(q.normalized()), -1.0, 1.0);
  return r * std::acos(c);
}

// An asymmetric bumpy closed surface: the icosphere with a radial displacement.
Mesh bumpy_sphere(int levels) {
  Mesh m = icosphere(levels);
  for (int i = 0; i < m.num_vertices(); ++i) {
    const Eigen::RowVector3d p = m.V.row(i);
    const double r = 1.0 + 0.25 * std::sin(3 * p(0) + 1) * std::cos(2 * p(1)) + 0.15 * p(2) * p(2) + 0.1 * p(0);
    m.V.row(i) = r * p;
  }
  return m;
}

// A bumpy height field over a rectangle (open surface with a boundary).
Mesh bumpy_grid() {
  Mesh m = grid_rectangle(24, 18, 2.0, 1.5);
  for (int i = 0; i < m.num_vertices(); ++i)
    m.V(i, 2) = 0.3 * std::sin(4 * m.V(i, 0)) * std::cos(3 * m.V(i, 1)) + 0.1 * m.V(i, 0) * m.V(i, 1);
  return m;
}

// Random pairs: half near (a few rings apart, via a random walk), half uniform.
void random_pairs(const Mesh& m, int count, unsigned seed, Eigen::VectorXi& a, Eigen::VectorXi& b) {
  std::mt19937 rng(seed);
  std::vector<std::vector<int>> nb(static_cast<std::size_t>(m.num_vertices()));
  for (int f = 0; f < m.num_faces(); ++f)
    for (int j = 0; j < 3; ++j) nb[static_cast<std::size_t>(m.F(f, j))].push_back(m.F(f, (j + 1) % 3));
  std::uniform_int_distribution<int> uv(0, m.num_vertices() - 1);
  a.resize(count);
  b.resize(count);
  for (int i = 0; i < count; ++i) {
    a(i) = uv(rng);
    if (i % 2 == 0) {
      int v = a(i);
      const int steps = 2 + i % 7;
      for (int s = 0; s < steps; ++s) {
        const auto& l = nb[static_cast<std::size_t>(v)];
        v = l[std::uniform_int_distribution<std::size_t>(0, l.size() - 1)(rng)];
      }
      b(i) = v;
    } else {
      b(i) = uv(rng);
    }
  }
}

// The oracle's answers against full exact rows.
void expect_oracle_matches_rows(const Mesh& m, const GeodesicOracleOptions& opt, int count, unsigned seed) {
  Eigen::VectorXi a, b;
  random_pairs(m, count, seed, a, b);
  GeodesicOracle oracle(m, opt);
  const Eigen::VectorXd d = oracle.distances(a, b);
  ExactGeodesicSolver exact(m);
  const Eigen::MatrixXd rows = exact.rows(std::vector<int>(a.data(), a.data() + a.size()));
  for (int i = 0; i < a.size(); ++i) EXPECT_NEAR(d(i), rows(i, b(i)), 1e-9) << "pair " << a(i) << " " << b(i);
  EXPECT_GT(oracle.stats().local_pairs, 0);
  EXPECT_GT(oracle.stats().local_groups, 0);
}

}  // namespace

TEST(Geodesic, FlatGridExactIsEuclidean) {
  const Mesh m = grid_rectangle(12, 9, 2.0, 1.5);
  ExactGeodesicSolver solver(m);
  for (int s : {0, 40, m.num_vertices() - 1}) {
    const Eigen::VectorXd d = solver.distances(s);
    for (int v = 0; v < m.num_vertices(); ++v) EXPECT_NEAR(d(v), (m.V.row(v) - m.V.row(s)).norm(), 1e-9);
  }
  const Eigen::VectorXd d0 = exact_geodesic_distances(m, 0);
  EXPECT_NEAR(d0(m.num_vertices() - 1), std::hypot(2.0, 1.5), 1e-9);
}

TEST(Geodesic, SphereApproachesGreatCircleUnderRefinement) {
  double prev = 1e9;
  for (int level : {2, 3, 4}) {
    const double r = 1.5;
    const Mesh m = icosphere(level, r);
    ExactGeodesicSolver solver(m);
    double worst = 0;
    for (int s : {0, 7}) {
      const Eigen::VectorXd d = solver.distances(s);
      for (int v = 0; v < m.num_vertices(); ++v)
        worst = std::max(worst, std::abs(d(v) - great_circle(m.V.row(s), m.V.row(v), r)) / (M_PI * r));
    }
    EXPECT_LT(worst, prev) << "level " << level;
    prev = worst;
  }
  EXPECT_LT(prev, 0.01);  // level 4: within 1% of the half circumference
}

TEST(Geodesic, ExactIsSymmetricAndParallelRowsMatchSerial) {
  const Mesh m = bumpy_sphere(2);
  ExactGeodesicSolver solver(m);
  const std::vector<int> src = {0, 11, 57, 100, 141};
  const Eigen::MatrixXd D = solver.rows(src, 2);
  for (std::size_t i = 0; i < src.size(); ++i) {
    EXPECT_EQ((D.row(static_cast<Eigen::Index>(i)).transpose() - solver.distances(src[i])).cwiseAbs().maxCoeff(), 0.0);
    for (std::size_t j = 0; j < src.size(); ++j)
      EXPECT_NEAR(D(static_cast<Eigen::Index>(i), src[j]), D(static_cast<Eigen::Index>(j), src[i]), 1e-9);
  }
  const Eigen::VectorXi t = (Eigen::VectorXi(3) << 5, 0, 99).finished();
  const Eigen::VectorXd sub = solver.distances(11, t);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(sub(k), D(1, t(k)));
  EXPECT_THROW(solver.distances(-1), gfm::InputError);
  EXPECT_THROW(solver.distances(m.num_vertices()), gfm::InputError);
}

TEST(Geodesic, LocalRouteMatchesFullRowsOnSphere) {
  GeodesicOracleOptions opt;
  opt.local_radius = 1.5;
  opt.local_max_face_fraction = 0.7;
  expect_oracle_matches_rows(icosphere(3), opt, 60, 1);
}

TEST(Geodesic, LocalRouteMatchesFullRowsOnBumpyMeshes) {
  GeodesicOracleOptions opt;
  opt.local_radius = 1.5;
  opt.local_max_face_fraction = 0.7;
  expect_oracle_matches_rows(bumpy_sphere(3), opt, 60, 2);
  expect_oracle_matches_rows(bumpy_grid(), opt, 60, 3);
}

TEST(Geodesic, OracleFarPairsUseRowsAndTrivialRoutes) {
  const Mesh m = icosphere(2);
  GeodesicOracleOptions opt;
  opt.use_local = false;
  GeodesicOracle oracle(m, opt);
  // Vertex 3 is in many pairs: the greedy cover propagates from it once.
  Eigen::VectorXi a(6), b(6);
  a << 3, 3, 3, 10, 20, 7;
  b << 50, 60, 70, 3, 3, 7;
  const Eigen::VectorXd d = oracle.distances(a, b);
  ExactGeodesicSolver exact(m);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(d(i), exact.distances(a(i))(b(i)), 1e-9);
  EXPECT_EQ(d(5), 0.0);
  EXPECT_EQ(oracle.stats().rows_computed, 1);
  EXPECT_THROW(oracle.distances(Eigen::VectorXi::Zero(2), Eigen::VectorXi::Zero(3)), gfm::InputError);
  EXPECT_THROW(oracle.distances(Eigen::VectorXi::Constant(1, m.num_vertices()), Eigen::VectorXi::Zero(1)),
               gfm::InputError);
}

TEST(Geodesic, HeatIsCloseToExactAtLongRange) {
  const Mesh m = icosphere(4);
  HeatGeodesicSolver heat(m);
  ExactGeodesicSolver exact(m);
  double sum = 0;
  int count = 0;
  for (int s : {0, 123}) {
    const Eigen::VectorXd h = heat.distances(s), e = exact.distances(s);
    for (int v = 0; v < m.num_vertices(); ++v)
      if (e(v) > 1.0) {
        sum += std::abs(h(v) - e(v)) / e(v);
        ++count;
      }
  }
  ASSERT_GT(count, 100);
  EXPECT_LT(sum / count, 0.03);
  const Eigen::VectorXd h0 = heat_geodesic_distances(m, 0);
  EXPECT_NEAR(h0(0), 0.0, 1e-9);
}

TEST(Geodesic, HeatOracle) {
  const Mesh m = icosphere(3);
  GeodesicOracleOptions opt;
  opt.method = GeodesicMethod::Heat;
  GeodesicOracle oracle(m, opt);
  Eigen::VectorXi a, b;
  random_pairs(m, 40, 5, a, b);
  const Eigen::VectorXd d = oracle.distances(a, b);
  ExactGeodesicSolver exact(m);
  for (int i = 0; i < a.size(); ++i) {
    const double e = exact.distances(a(i))(b(i));
    EXPECT_NEAR(d(i), e, 0.05 + 0.15 * e);
  }
  EXPECT_GT(oracle.stats().heat_rows, 0);
  EXPECT_EQ(geodesic_method_from_string("heat"), GeodesicMethod::Heat);
  EXPECT_STREQ(to_string(GeodesicMethod::Exact), "exact");
}

TEST(Geodesic, OracleDiskCacheRoundTrip) {
  TempDir dir;
  const Mesh m = bumpy_sphere(2);
  GeodesicOracleOptions opt;
  opt.cache_dir = dir.path.string();
  opt.local_radius = 0.6;
  Eigen::VectorXi a, b;
  random_pairs(m, 60, 9, a, b);
  Eigen::VectorXd first;
  {
    GeodesicOracle oracle(m, opt);
    first = oracle.distances(a, b);
    EXPECT_GT(oracle.stats().rows_computed, 0);  // the uniform pairs are far
    EXPECT_GT(oracle.stats().local_groups, 0);
    EXPECT_FALSE(oracle.cache_folder().empty());
  }
  GeodesicOracle again(m, opt);
  const Eigen::VectorXd second = again.distances(a, b);
  EXPECT_EQ(again.stats().computed(), 0);
  EXPECT_GT(again.stats().rows_loaded + again.stats().from_local_cache, 0);
  for (int i = 0; i < a.size(); ++i) EXPECT_NEAR(first(i), second(i), 1e-9);
  // Another mesh gets another folder.
  Mesh other = m;
  other.V(0, 0) += 1e-3;
  GeodesicOracle third(other, opt);
  EXPECT_NE(third.cache_folder(), again.cache_folder());
}

// Slow (a few seconds of exact rows on a 5000-vertex mesh): the local route against full
// rows on a real FAUST_r shape, for pairs like those of a good map (a few rings apart).
TEST(SlowGeodesic, FaustLocalRouteMatchesRows) {
  GFM_REQUIRE_FAUST_R(root);
  const Mesh m = normalize_unit_area(read_mesh(root + "/off/tr_reg_081.off"));
  Eigen::VectorXi a, b;
  random_pairs(m, 40, 11, a, b);
  for (int i = 1; i < a.size(); i += 2) b(i) = a(i - 1);  // uniform pairs -> ring pairs of another start
  GeodesicOracle oracle(m);
  const Eigen::VectorXd d = oracle.distances(a, b);
  ExactGeodesicSolver exact(m);
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::MatrixXd rows = exact.rows(std::vector<int>(a.data(), a.data() + a.size()));
  const double per_row = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / a.size();
  for (int i = 0; i < a.size(); ++i) EXPECT_NEAR(d(i), rows(i, b(i)), 1e-9) << "pair " << a(i) << " " << b(i);
  std::printf(
      "local route: %.3f s for %d pairs (%ld local groups, %ld rows); full rows: %.3f s/row (wall, all threads)\n",
      oracle.stats().seconds, static_cast<int>(a.size()), oracle.stats().local_groups, oracle.stats().rows_computed,
      per_row);
}
