#include "gfm/pointcloud/pyramid.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <vector>

#include "gfm/mesh/mesh.h"
#include "gfm/mesh/primitives.h"
#include "gfm/pointcloud/subsample.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;

namespace {

using gfm::test::same;

// Level 0 points of a unit-area mesh (grid subsampling of its vertices at dl).
Eigen::MatrixXd level0(const Mesh& mesh, double dl = 0.03) {
  return grid_subsample(normalize_unit_area(mesh).V, dl).points;
}

double dist(const Eigen::MatrixXd& A, Eigen::Index i, const Eigen::MatrixXd& B, Eigen::Index j) {
  return (A.row(i) - B.row(j)).norm();
}

// A neighbour matrix with the given row counts (entries 0, 1, ...), padded with `shadow`.
NeighborMatrix with_counts(const std::vector<int>& counts, int shadow) {
  int width = 0;
  for (int c : counts) width = std::max(width, c);
  NeighborMatrix N = NeighborMatrix::Constant(static_cast<Eigen::Index>(counts.size()), width, shadow);
  for (size_t i = 0; i < counts.size(); ++i)
    for (int j = 0; j < counts[i]; ++j) N(static_cast<Eigen::Index>(i), j) = j;
  return N;
}

}  // namespace

TEST(Pyramid, UnitAreaSphereLevelSizesAndRadii) {
  const Eigen::MatrixXd P0 = level0(test::bumpy_sphere(4));
  const Pyramid pyr = build_pyramid(P0);
  ASSERT_EQ(pyr.num_levels(), 5);
  EXPECT_EQ(pyr.num_shapes(), 1);
  // A surface of area 1 meets between 1/dl^2 and about 3/dl^2 cells of side dl (1 for
  // a surface aligned with the grid, sqrt(3) on average for random planes; the bumps add
  // some); each level has about a quarter of the points of the one below.
  const double cells0 = 1.0 / (0.03 * 0.03);
  EXPECT_GT(pyr.levels[0].size(), 1.0 * cells0);
  EXPECT_LT(pyr.levels[0].size(), 3.0 * cells0);
  for (int l = 0; l < 5; ++l) {
    const PyramidLevel& lev = pyr.levels[l];
    EXPECT_DOUBLE_EQ(lev.cell, 0.03 * std::pow(2.0, l));
    EXPECT_DOUBLE_EQ(lev.radius, 2.5 * 0.03 * std::pow(2.0, l));
    EXPECT_DOUBLE_EQ(lev.sigma, 0.03 * std::pow(2.0, l));
    EXPECT_EQ(lev.lengths, std::vector<int>{lev.size()});
    EXPECT_EQ(lev.offsets, std::vector<int>{0});
    if (l > 0) {
      const double ratio = double(pyr.levels[l - 1].size()) / lev.size();
      EXPECT_GT(ratio, l < 3 ? 2.5 : 1.2) << "level " << l;
      EXPECT_LT(ratio, 6.0) << "level " << l;
    }
  }
  EXPECT_GE(pyr.levels[4].size(), 2);
  EXPECT_EQ(pyr.levels[4].pool.size(), 0);
  EXPECT_EQ(pyr.levels[4].upsample.size(), 0);
}

TEST(Pyramid, NeighbourListsHoldTheirInvariants) {
  const Pyramid pyr = build_pyramid(level0(test::bumpy_sphere(4)));
  for (int l = 0; l < pyr.num_levels(); ++l) {
    const PyramidLevel& lev = pyr.levels[l];
    const int n = lev.size();
    ASSERT_EQ(lev.conv.rows(), n);
    const Eigen::VectorXi cc = neighbor_counts(lev.conv, n);
    EXPECT_EQ(lev.conv.cols(), cc.maxCoeff());
    for (int i = 0; i < n; ++i) {
      EXPECT_EQ(lev.conv(i, 0), i) << "level " << l;  // each point is its own nearest neighbour
      int inside = 0;
      for (int j = 0; j < n; ++j) inside += dist(lev.points, i, lev.points, j) < lev.radius;
      EXPECT_EQ(cc(i), inside) << "level " << l << " point " << i;  // uncropped: the whole ball
      for (int j = 1; j < cc(i); ++j)
        EXPECT_LE(dist(lev.points, i, lev.points, lev.conv(i, j - 1)), dist(lev.points, i, lev.points, lev.conv(i, j)));
    }
    if (l + 1 == pyr.num_levels()) continue;
    const PyramidLevel& next = pyr.levels[l + 1];
    ASSERT_EQ(lev.pool.rows(), next.size());
    // A level l+1 point is the barycentre of level l points in a cube of side 2 cell_l, so
    // its nearest member is within sqrt(3) cell_l < r_l = 2.5 cell_l (the mean squared
    // distance to the members is at most 3 (cell_l)^2): no pool list is empty.
    const Eigen::VectorXi pc = neighbor_counts(lev.pool, n);
    const GridSubsample g = grid_subsample(lev.points, next.cell);
    ASSERT_EQ(g.points.rows(), next.size());
    for (int q = 0; q < next.size(); ++q) {
      EXPECT_GE(pc(q), 1) << "level " << l << " pool row " << q;
      double nearest_member = std::numeric_limits<double>::infinity();
      for (int i = 0; i < n; ++i)
        if (g.assignment(i) == q) nearest_member = std::min(nearest_member, dist(next.points, q, lev.points, i));
      EXPECT_LE(nearest_member, std::sqrt(3.0) * lev.cell);
      EXPECT_LE(dist(next.points, q, lev.points, lev.pool(q, 0)), nearest_member);
      for (int j = 0; j < lev.pool.cols(); ++j) {
        const int s = lev.pool(q, j);
        EXPECT_TRUE(j < pc(q) ? (s >= 0 && s < n && dist(next.points, q, lev.points, s) < lev.radius) : s == n);
      }
    }
    // Upsampling: the nearest level l+1 point, never farther than the own voxel's barycentre
    // (same cube of side cell_{l+1}).
    ASSERT_EQ(lev.upsample.size(), n);
    for (int i = 0; i < n; ++i) {
      const int u = lev.upsample(i);
      ASSERT_GE(u, 0);
      ASSERT_LT(u, next.size());
      double best = std::numeric_limits<double>::infinity();
      for (int j = 0; j < next.size(); ++j) best = std::min(best, dist(lev.points, i, next.points, j));
      EXPECT_EQ(dist(lev.points, i, next.points, u), best);
      EXPECT_LE(best, dist(lev.points, i, next.points, g.assignment(i)));
      EXPECT_LE(best, std::sqrt(3.0) * next.cell);
    }
  }
}

TEST(Pyramid, CountPercentileOnHandMadeCounts) {
  const std::vector<int> counts = {4, 1, 3, 2, 4, 3, 4, 2, 3, 4};  // sorted: 1 2 2 3 3 3 4 4 4 4
  EXPECT_EQ(count_percentile(counts, 0.8), 4);
  EXPECT_EQ(count_percentile(counts, 0.6), 3);   // 6 of 10 are <= 3
  EXPECT_EQ(count_percentile(counts, 0.61), 4);  // 6.1 of 10 needs a 7th
  EXPECT_EQ(count_percentile(counts, 0.7), 4);
  std::vector<int> hundred(100);
  for (int i = 0; i < 100; ++i) hundred[i] = 100 - i;  // 100 .. 1
  EXPECT_EQ(count_percentile(hundred, 0.07), 7);       // 0.07 * 100 is 7.000000000000001 in double
  EXPECT_EQ(count_percentile(hundred, 0.8), 80);
  EXPECT_EQ(count_percentile(counts, 0.3), 2);
  EXPECT_EQ(count_percentile(counts, 0.05), 1);
  EXPECT_EQ(count_percentile(counts, 1.0), 4);
  EXPECT_EQ(count_percentile({}, 0.8), 0);
  EXPECT_THROW(count_percentile(counts, 0.0), InputError);
  EXPECT_THROW(count_percentile(counts, 1.5), InputError);
}

TEST(Pyramid, CalibrationPoolsTheCountsOfAllPyramids) {
  // Two hand-made two-level pyramids; level 0 has 10 + 10 points, level 1 has 4 + 6.
  auto make = [](const std::vector<int>& conv0, const std::vector<int>& pool0, const std::vector<int>& conv1) {
    Pyramid p;
    p.levels.resize(2);
    p.levels[0].points = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(conv0.size()), 3);
    p.levels[1].points = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(conv1.size()), 3);
    p.levels[0].conv = with_counts(conv0, static_cast<int>(conv0.size()));
    p.levels[0].pool = with_counts(pool0, static_cast<int>(conv0.size()));
    p.levels[1].conv = with_counts(conv1, static_cast<int>(conv1.size()));
    return p;
  };
  const Pyramid a = make({1, 1, 1, 1, 1, 1, 1, 1, 1, 1}, {2, 2, 2, 2}, {1, 2, 3, 4});
  const Pyramid b = make({9, 9, 9, 9, 9, 9, 9, 9, 9, 9}, {5, 5, 5, 5, 5, 7}, {1, 1, 1, 1, 1, 1});
  const NeighborLimits one = calibrate_neighbor_limits({a});
  EXPECT_EQ(one.conv, (std::vector<int>{1, 4}));
  EXPECT_EQ(one.pool, (std::vector<int>{2}));
  // Pooled: level 0 conv 10 x 1 and 10 x 9 (80% -> 9); pool 4 x 2, 5 x 5, 1 x 7 (8 of 10
  // counts <= 5); level 1 conv 1 1 1 1 1 1 1 2 3 4 (8th is 2).
  const NeighborLimits both = calibrate_neighbor_limits({a, b}, 0.8);
  EXPECT_EQ(both.conv, (std::vector<int>{9, 2}));
  EXPECT_EQ(both.pool, (std::vector<int>{5}));
  EXPECT_EQ(calibrate_neighbor_limits({a, b}, 0.5).conv, (std::vector<int>{1, 1}));
  Pyramid three = a;
  three.levels.resize(3);
  EXPECT_THROW(calibrate_neighbor_limits({a, three}), InputError);
}

TEST(Pyramid, CroppingKeepsTheNearestAndMatchesCroppingAtBuild) {
  const Eigen::MatrixXd P0 = level0(test::bumpy_sphere(3), 0.05);
  PyramidOptions opt;
  opt.dl = 0.05;
  opt.levels = 4;
  const Pyramid full = build_pyramid(P0, opt);
  const NeighborLimits lim = calibrate_neighbor_limits({full}, 0.8);
  ASSERT_EQ(lim.conv.size(), 4u);
  ASSERT_EQ(lim.pool.size(), 3u);
  const Pyramid cropped = crop_pyramid(full, lim);
  for (int l = 0; l < 4; ++l) {
    const PyramidLevel& f = full.levels[l];
    const PyramidLevel& c = cropped.levels[l];
    const Eigen::VectorXi fc = neighbor_counts(f.conv, f.size());
    EXPECT_LE(c.conv.cols(), lim.conv[l]);
    EXPECT_EQ(c.conv.cols(), std::min(fc.maxCoeff(), lim.conv[l]));
    EXPECT_TRUE(same(c.conv, f.conv.leftCols(c.conv.cols())));  // a prefix of the sorted rows
    // At least 80% of the rows kept all their neighbours.
    int untouched = 0;
    for (int i = 0; i < f.size(); ++i) untouched += fc(i) <= lim.conv[l];
    EXPECT_GE(untouched, 0.8 * f.size());
    if (l < 3) {
      EXPECT_TRUE(same(c.pool, f.pool.leftCols(c.pool.cols())));
      EXPECT_LE(c.pool.cols(), lim.pool[l]);
    }
  }
  EXPECT_LT(cropped.levels[0].conv.cols(), full.levels[0].conv.cols());
  opt.limits = lim;
  const Pyramid built = build_pyramid(P0, opt);
  for (int l = 0; l < 4; ++l) {
    EXPECT_TRUE(same(built.levels[l].conv, cropped.levels[l].conv));
    EXPECT_TRUE(same(built.levels[l].pool, cropped.levels[l].pool));
  }
  NeighborLimits wrong = lim;
  wrong.pool.push_back(3);
  EXPECT_THROW(crop_pyramid(full, wrong), InputError);
  wrong = lim;
  wrong.conv[1] = -2;
  EXPECT_THROW(crop_pyramid(full, wrong), InputError);
  opt.limits = wrong;
  EXPECT_THROW(build_pyramid(P0, opt), InputError);
}

TEST(Pyramid, StackingShiftsIndicesAndRemapsShadows) {
  PyramidOptions opt;
  opt.dl = 0.05;
  opt.levels = 3;
  const Pyramid a = build_pyramid(level0(icosphere(3), 0.05), opt);
  const Pyramid b = build_pyramid(level0(test::bumpy_sphere(3), 0.05), opt);
  const Pyramid c = build_pyramid(level0(grid_rectangle(12, 8, 1.0, 0.7), 0.05), opt);
  const Pyramid ab = stack_pyramids({&a, &b});
  ASSERT_EQ(ab.num_levels(), 3);
  EXPECT_EQ(ab.num_shapes(), 2);
  for (int l = 0; l < 3; ++l) {
    const PyramidLevel& s = ab.levels[l];
    const int na = a.levels[l].size(), nb = b.levels[l].size(), total = na + nb;
    EXPECT_EQ(s.size(), total);
    EXPECT_EQ(s.lengths, (std::vector<int>{na, nb}));
    EXPECT_EQ(s.offsets, (std::vector<int>{0, na}));
    EXPECT_TRUE(same(s.points.topRows(na), a.levels[l].points));
    EXPECT_TRUE(same(s.points.bottomRows(nb), b.levels[l].points));
    EXPECT_EQ(s.conv.cols(), std::max(a.levels[l].conv.cols(), b.levels[l].conv.cols()));
    // Entry by entry: part indices shifted by the part's offset, part shadows -> total.
    auto check = [&](const NeighborMatrix& st, Eigen::Index row0, const NeighborMatrix& part, int part_shadow,
                     int shift) {
      for (Eigen::Index i = 0; i < part.rows(); ++i)
        for (Eigen::Index j = 0; j < st.cols(); ++j) {
          const int v = j < part.cols() ? part(i, j) : part_shadow;
          ASSERT_EQ(st(row0 + i, j), v == part_shadow ? total : v + shift) << "level " << l;
        }
    };
    check(s.conv, 0, a.levels[l].conv, na, 0);
    check(s.conv, na, b.levels[l].conv, nb, na);
    // Every stacked conv neighbour of a shape-b point is a shape-b point (or the shadow).
    for (int i = na; i < total; ++i)
      for (int j = 0; j < s.conv.cols(); ++j) EXPECT_TRUE(s.conv(i, j) >= na && s.conv(i, j) <= total);
    if (l < 2) {
      const int na1 = a.levels[l + 1].size();
      ASSERT_EQ(s.pool.rows(), na1 + b.levels[l + 1].size());
      check(s.pool, 0, a.levels[l].pool, na, 0);
      check(s.pool, na1, b.levels[l].pool, nb, na);
      EXPECT_TRUE(same(s.upsample.head(na), a.levels[l].upsample));
      EXPECT_TRUE(same(s.upsample.tail(nb), (b.levels[l].upsample.array() + na1).matrix()));
    }
  }
  // Stacking is associative: (a b) c and a b c are the same batch.
  const Pyramid abc = stack_pyramids({&a, &b, &c});
  const Pyramid ab_c = stack_pyramids({&ab, &c});
  EXPECT_EQ(abc.num_shapes(), 3);
  for (int l = 0; l < 3; ++l) {
    EXPECT_TRUE(same(abc.levels[l].points, ab_c.levels[l].points));
    EXPECT_TRUE(same(abc.levels[l].conv, ab_c.levels[l].conv));
    EXPECT_TRUE(same(abc.levels[l].pool, ab_c.levels[l].pool));
    EXPECT_TRUE(same(abc.levels[l].upsample, ab_c.levels[l].upsample));
    EXPECT_EQ(abc.levels[l].offsets, ab_c.levels[l].offsets);
    EXPECT_EQ(abc.levels[l].offsets[2], a.levels[l].size() + b.levels[l].size());
  }
  PyramidOptions other = opt;
  other.dl = 0.06;
  const Pyramid d = build_pyramid(level0(icosphere(3), 0.06), other);
  EXPECT_THROW(stack_pyramids({&a, &d}), InputError);
  EXPECT_THROW(stack_pyramids(std::vector<const Pyramid*>{}), InputError);
}

TEST(Pyramid, BadOptions) {
  const Eigen::MatrixXd P0 = level0(icosphere(2), 0.05);
  PyramidOptions opt;
  opt.levels = 0;
  EXPECT_THROW(build_pyramid(P0, opt), InputError);
  opt = PyramidOptions();
  opt.dl = 0;
  EXPECT_THROW(build_pyramid(P0, opt), InputError);
  opt = PyramidOptions();
  opt.radius_factor = -1;
  EXPECT_THROW(build_pyramid(P0, opt), InputError);
  EXPECT_THROW(build_pyramid(Eigen::MatrixXd(0, 3)), InputError);
  opt = PyramidOptions();
  opt.limits.conv = {10, 10};  // 5 levels need 5 entries
  EXPECT_THROW(build_pyramid(P0, opt), InputError);
}
