// Farthest-point sampling (spatial/farthest_point.h): each choice is a farthest point from
// the ones before it (against a brute force), the result depends on nothing but the
// arguments, and coincident points come last.
#include "gfm/spatial/farthest_point.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <limits>
#include <set>
#include <stdexcept>

#include "gfm/mesh/primitives.h"
#include "test_util.h"

using namespace gfm;

namespace {

// Brute force: the distance of every point to its nearest among the first m chosen ones.
Eigen::VectorXd distance_to_prefix(const Eigen::MatrixXd& P, const Eigen::VectorXi& chosen, int m) {
  Eigen::VectorXd d = Eigen::VectorXd::Constant(P.rows(), std::numeric_limits<double>::infinity());
  for (int i = 0; i < m; ++i)
    for (Eigen::Index j = 0; j < P.rows(); ++j) d(j) = std::min(d(j), (P.row(j) - P.row(chosen(i))).norm());
  return d;
}

}  // namespace

TEST(FarthestPointSampling, ChoosesDistinctPointsGreedilyFromTheFirst) {
  const Mesh m = test::bumpy_sphere(3);  // 642 vertices
  const int n = 80;
  const FarthestPointSample s = farthest_point_sampling(m.V, n, 5);
  ASSERT_EQ(s.indices.size(), n);
  ASSERT_EQ(s.radius.size(), n);
  ASSERT_EQ(s.owner.size(), m.num_vertices());
  EXPECT_EQ(s.indices(0), 5);
  EXPECT_EQ(std::set<int>(s.indices.data(), s.indices.data() + n).size(), static_cast<size_t>(n));
  for (int i = 0; i + 1 < n; ++i) {
    // Each choice is a farthest point from the ones before it, and the covering radius is
    // that distance.
    const Eigen::VectorXd d = distance_to_prefix(m.V, s.indices, i + 1);
    EXPECT_NEAR(d.maxCoeff(), s.radius(i), 1e-12) << i;
    EXPECT_NEAR(d(s.indices(i + 1)), s.radius(i), 1e-12) << i;
    EXPECT_LE(s.radius(i + 1), s.radius(i)) << i;
  }
  EXPECT_NEAR(distance_to_prefix(m.V, s.indices, n).maxCoeff(), s.radius(n - 1), 1e-12);
  // The covering radius shrinks as samples are added (about as 1/sqrt(n) on a surface).
  EXPECT_LT(s.radius(n - 1), 0.5 * s.radius(9));
  EXPECT_LT(s.radius(9), 0.6 * s.radius(0));
  // owner: the nearest chosen point of every point.
  for (Eigen::Index j = 0; j < m.V.rows(); ++j) {
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n; ++i) best = std::min(best, (m.V.row(j) - m.V.row(s.indices(i))).norm());
    EXPECT_NEAR((m.V.row(j) - m.V.row(s.indices(s.owner(j)))).norm(), best, 1e-12) << j;
  }
  for (int i = 0; i < n; ++i) EXPECT_EQ(s.owner(s.indices(i)), i);
}

TEST(FarthestPointSampling, IsDeterministicWhateverTheThreads) {
  const Mesh m = test::bumpy_sphere(4);  // 2562 vertices
  const int before = omp_get_max_threads();
  omp_set_num_threads(1);
  const FarthestPointSample one = farthest_point_sampling(m.V, 300);
  omp_set_num_threads(3);
  const FarthestPointSample three = farthest_point_sampling(m.V, 300);
  omp_set_num_threads(before);
  const FarthestPointSample again = farthest_point_sampling(m.V, 300);
  EXPECT_EQ(one.indices(0), 0);
  EXPECT_EQ(one.indices, three.indices);
  EXPECT_EQ(one.owner, three.owner);
  EXPECT_EQ(one.indices, again.indices);
  EXPECT_EQ(one.radius, again.radius);
}

TEST(FarthestPointSampling, AllPointsIncludingCoincidentOnes) {
  // Six points, two pairs of them at the same place: asking for more than there are gives
  // every point once, the coincident ones last, and a zero covering radius at the end.
  Eigen::MatrixXd P(6, 2);
  P << 0, 0, 1, 0, 0, 0, 5, 5, 1, 0, 2, 3;
  const FarthestPointSample s = farthest_point_sampling(P, 10);
  ASSERT_EQ(s.indices.size(), 6);
  EXPECT_EQ(std::set<int>(s.indices.data(), s.indices.data() + 6).size(), 6u);
  EXPECT_EQ(s.indices(0), 0);
  EXPECT_EQ(s.indices(1), 3);                                                     // farthest from (0, 0)
  EXPECT_EQ(std::set<int>({s.indices(4), s.indices(5)}), std::set<int>({2, 4}));  // the copies
  EXPECT_EQ(s.radius(3), 0.0);
  EXPECT_EQ(s.radius(5), 0.0);
  EXPECT_EQ(s.owner(2), 0);  // a copy belongs to the earlier of the two
  EXPECT_THROW(farthest_point_sampling(P, 0), gfm::InputError);
  EXPECT_THROW(farthest_point_sampling(P, 3, 6), gfm::InputError);
  EXPECT_THROW(farthest_point_sampling(Eigen::MatrixXd(0, 3), 3), gfm::InputError);
}
