#include "gfm/fmaps/pointmap.h"

#include <gtest/gtest.h>

#include <Eigen/QR>
#include <cmath>
#include <random>

#include "gfm/fmaps/zoomout.h"
#include "gfm/spectral/shape.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;

namespace {

// Shape a and shape b = a with its vertices renumbered: b's vertex y is a's vertex perm(y).
struct PermutedPair {
  Shape a, b;
  Eigen::VectorXi perm;  // the true T_ba
};

PermutedPair permuted_pair(int levels, int k) {
  PermutedPair p;
  const Mesh m = test::bumpy_sphere(levels);
  p.perm = test::random_permutation(m.num_vertices(), 11);
  p.a = make_shape(m, test::with_k(k));
  p.b = make_shape(permute_vertices(m, p.perm), test::with_k(k));
  return p;
}

double accuracy(const Eigen::VectorXi& T, const Eigen::VectorXi& truth) {
  return (T.array() == truth.array()).cast<double>().mean();
}

}  // namespace

TEST(PointMap, FmapOfTrueMapIsSignedIdentityAndBack) {
  const PermutedPair p = permuted_pair(3, 30);
  const Eigen::MatrixXd C = fmap_from_pointmap(p.perm, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, 30, 30);
  // No repeated eigenvalues: C is diagonal with entries +-1.
  EXPECT_LT((C.cwiseAbs() - Eigen::MatrixXd::Identity(30, 30)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ(pointmap_from_fmap(C, p.a.basis.evecs, p.b.basis.evecs), p.perm);
  // Least squares over all correspondences gives the same map.
  Eigen::VectorXi ids(p.perm.size());
  for (int i = 0; i < ids.size(); ++i) ids(i) = i;
  const Eigen::MatrixXd C2 = fmap_from_correspondences(p.perm, ids, p.a.basis.evecs, p.b.basis.evecs, 30, 30);
  EXPECT_LT((C2 - C).cwiseAbs().maxCoeff(), 1e-6);
  // ... and over a subset, too (the true map is exact on any subset of enough rows).
  const Eigen::VectorXi sub_a = p.perm.head(200), sub_b = ids.head(200);
  const Eigen::MatrixXd C3 = fmap_from_correspondences(sub_a, sub_b, p.a.basis.evecs, p.b.basis.evecs, 30, 30);
  EXPECT_LT((C3 - C).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(PointMap, RectangularMapsHaveTheRightShape) {
  const PermutedPair p = permuted_pair(2, 20);
  const Eigen::MatrixXd C = fmap_from_pointmap(p.perm, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, 12, 8);
  EXPECT_EQ(C.rows(), 8);
  EXPECT_EQ(C.cols(), 12);
  EXPECT_EQ(pointmap_from_fmap(C, p.a.basis.evecs, p.b.basis.evecs).size(), p.b.num_vertices());
}

TEST(PointMap, CorrespondencesAgreeWithPointMapOnANonTrivialRectangularMap) {
  // Two different shapes: C is far from diagonal and ka != kb, so a transposed or
  // mis-shaped result cannot pass.
  const Shape a = make_shape(test::bumpy_sphere(2), test::with_k(20));
  const Shape b = make_shape(icosphere(2), test::with_k(20));
  Eigen::VectorXi T_ba(b.num_vertices()), ids(b.num_vertices());
  for (int y = 0; y < b.num_vertices(); ++y) {
    T_ba(y) = (y * 7) % a.num_vertices();
    ids(y) = y;
  }
  const Eigen::MatrixXd C1 = fmap_from_pointmap(T_ba, a.basis.evecs, b.basis.evecs, b.mass, 12, 8);
  // With all vertices, least squares in the Euclidean sense and projection in the M inner
  // product differ only by the non-uniformity of M; compare against the M-weighted solve.
  const Eigen::VectorXd w = b.mass.cwiseSqrt();
  Eigen::MatrixXd Pa(b.num_vertices(), 12), Pb(b.num_vertices(), 8);
  for (int y = 0; y < b.num_vertices(); ++y) {
    Pa.row(y) = a.basis.evecs.row(T_ba(y)).head(12);
    Pb.row(y) = b.basis.evecs.row(y).head(8);
  }
  const Eigen::MatrixXd C_weighted = (w.asDiagonal() * Pb).colPivHouseholderQr().solve(w.asDiagonal() * Pa);
  EXPECT_LT((C_weighted - C1).cwiseAbs().maxCoeff(), 1e-8);  // Phi_b is M-orthonormal: the same map
  const Eigen::MatrixXd C2 = fmap_from_correspondences(T_ba, ids, a.basis.evecs, b.basis.evecs, 12, 8);
  ASSERT_EQ(C2.rows(), 8);
  ASSERT_EQ(C2.cols(), 12);
  EXPECT_LT((C2 - C1).norm() / C1.norm(), 0.1);  // Euclidean vs M-weighted least squares: close
}

// b's vertex y carries a's feature perm(y), scaled by 2.5 and moved by an offset: each
// shape's centring and the cosine undo both, so every vertex of a finds its own.
TEST(PointMap, FromFeaturesFindsPermutedFeaturesUpToOffsetAndScale) {
  const int n = 60, d = 7;
  std::mt19937 rng(3);
  std::normal_distribution<double> nd;
  Eigen::MatrixXd Fa(n, d);
  for (Eigen::Index i = 0; i < Fa.size(); ++i) Fa(i) = nd(rng);
  const Eigen::VectorXi perm = test::random_permutation(n, 5);
  const Eigen::RowVectorXd offset = Eigen::RowVectorXd::LinSpaced(d, -4, 9);
  Eigen::MatrixXd Fb(n, d);
  for (int y = 0; y < n; ++y) Fb.row(y) = 2.5 * Fa.row(perm(y)) + offset;
  const Eigen::VectorXi T_ab = pointmap_from_features(Fa, Fb);
  ASSERT_EQ(T_ab.size(), n);
  for (int y = 0; y < n; ++y) EXPECT_EQ(T_ab(perm(y)), y);
  // Fewer target vertices than source ones: every index is one of b's.
  const Eigen::VectorXi T_short = pointmap_from_features(Fa, Fb.topRows(10));
  EXPECT_EQ(T_short.size(), n);
  EXPECT_GE(T_short.minCoeff(), 0);
  EXPECT_LT(T_short.maxCoeff(), 10);
  EXPECT_THROW(pointmap_from_features(Fa, Fb.leftCols(d - 1)), InputError);
  EXPECT_THROW(pointmap_from_features(Fa.topRows(0), Fb), InputError);
  Eigen::MatrixXd bad = Fb;
  bad(4, 2) = std::nan("");
  EXPECT_THROW(pointmap_from_features(Fa, bad), InputError);
}

TEST(PointMap, RejectsBadInput) {
  const PermutedPair p = permuted_pair(1, 10);
  Eigen::VectorXi bad = p.perm;
  bad(0) = 100000;
  EXPECT_THROW(fmap_from_pointmap(bad, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, 5, 5), gfm::InputError);
  EXPECT_THROW(fmap_from_pointmap(p.perm, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, 50, 5), gfm::InputError);
  EXPECT_THROW(pointmap_from_fmap(Eigen::MatrixXd::Identity(40, 40), p.a.basis.evecs, p.b.basis.evecs),
               gfm::InputError);
}

TEST(ZoomOut, ParsesSchedules) {
  const ZoomOutSchedule s = parse_zoomout_schedule("20:80:5");
  EXPECT_EQ(s.k0, 20);
  EXPECT_EQ(s.k1, 80);
  EXPECT_EQ(s.step, 5);
  EXPECT_EQ(s.iterations(), 12);
  EXPECT_EQ(parse_zoomout_schedule("30:100").step, 1);
  EXPECT_EQ(parse_zoomout_schedule("30:100").iterations(), 70);
  EXPECT_EQ(parse_zoomout_schedule("30:31:7").iterations(), 1);
  for (const char* bad : {"", "30", "a:b", "30:20", "0:10", "10:20:0", "1:2:3:4", "10:2x"})
    EXPECT_THROW(parse_zoomout_schedule(bad), InputError) << bad;
}

TEST(ZoomOut, RecoversThePermutationFromACoarseNoisyMap) {
  const PermutedPair p = permuted_pair(3, 60);
  // The true map at k = 8, perturbed: the point map it induces is poor.
  Eigen::MatrixXd C0 = fmap_from_pointmap(p.perm, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, 8, 8);
  std::mt19937 rng(2);
  std::normal_distribution<double> g(0.0, 0.15);
  C0 += Eigen::MatrixXd::NullaryExpr(8, 8, [&] { return g(rng); });
  const double before = accuracy(pointmap_from_fmap(C0, p.a.basis.evecs, p.b.basis.evecs), p.perm);
  int calls = 0;
  const ZoomOutResult r = zoomout(C0, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, parse_zoomout_schedule("8:60:1"),
                                  [&](int, int) { ++calls; });
  EXPECT_EQ(r.C.rows(), 60);
  EXPECT_EQ(calls, 53);
  const double after = accuracy(r.T, p.perm);
  EXPECT_LT(before, 0.5);
  EXPECT_GT(after, 0.99) << "before " << before;
}

TEST(ZoomOut, EqualsTheReferenceComposition) {
  // zoomout() computes its products in its own way; it must give the same maps as the
  // plain alternation of pointmap_from_fmap and fmap_from_pointmap.
  const PermutedPair p = permuted_pair(2, 30);
  Eigen::MatrixXd C = fmap_from_pointmap(p.perm, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, 6, 6);
  C += 0.2 * Eigen::MatrixXd::Ones(6, 6);
  const ZoomOutResult r = zoomout(C, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, parse_zoomout_schedule("6:30:3"));
  Eigen::VectorXi T;
  for (int k = 6;;) {
    T = pointmap_from_fmap(C, p.a.basis.evecs, p.b.basis.evecs);
    if (k == 30) break;
    k = std::min(k + 3, 30);
    C = fmap_from_pointmap(T, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, k, k);
  }
  EXPECT_EQ(r.T, T);
  EXPECT_LT((r.C - C).cwiseAbs().maxCoeff(), 1e-10);
}

TEST(ZoomOut, EqualsTheReferenceCompositionOnALargerMesh) {
  // 2562 vertices: zoomout()'s searches run clustered, each starting from the previous one.
  const PermutedPair p = permuted_pair(4, 40);
  Eigen::MatrixXd C = fmap_from_pointmap(p.perm, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, 10, 10);
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 0.1);
  C += Eigen::MatrixXd::NullaryExpr(10, 10, [&] { return g(rng); });
  const ZoomOutResult r = zoomout(C, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, parse_zoomout_schedule("10:40:1"));
  Eigen::VectorXi T;
  for (int k = 10;; ++k) {
    T = pointmap_from_fmap(C, p.a.basis.evecs, p.b.basis.evecs);
    if (k == 40) break;
    C = fmap_from_pointmap(T, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, k + 1, k + 1);
  }
  EXPECT_EQ(r.T, T);
  EXPECT_LT((r.C - C).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_GT(accuracy(r.T, p.perm), 0.9);
}
