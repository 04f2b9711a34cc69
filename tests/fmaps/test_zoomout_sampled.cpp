// Sampled ZoomOut (zoomout.h): the whole-shape case is the exact variant, and on samples the
// map is still recovered.
#include <gtest/gtest.h>

#include <random>
#include <stdexcept>

#include "gfm/fmaps/pointmap.h"
#include "gfm/fmaps/zoomout.h"
#include "gfm/mesh/primitives.h"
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

PermutedPair permuted_pair(int levels, int k, unsigned seed) {
  PermutedPair p;
  const Mesh m = test::bumpy_sphere(levels);
  p.perm = test::random_permutation(m.num_vertices(), seed);
  p.a = make_shape(m, test::with_k(k));
  p.b = make_shape(permute_vertices(m, p.perm), test::with_k(k));
  return p;
}

// The true map at size k, perturbed so that its own point map is poor.
Eigen::MatrixXd noisy_true_map(const PermutedPair& p, int k, double noise, unsigned seed) {
  Eigen::MatrixXd C = fmap_from_pointmap(p.perm, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, k, k);
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, noise);
  return C + Eigen::MatrixXd::NullaryExpr(k, k, [&] { return g(rng); });
}

double accuracy(const Eigen::VectorXi& T, const Eigen::VectorXi& truth) {
  return (T.array() == truth.array()).cast<double>().mean();
}

}  // namespace

TEST(ZoomOutSampled, WholeShapesReproduceTheExactVariant) {
  const PermutedPair p = permuted_pair(3, 40, 11);  // 642 vertices
  const Eigen::MatrixXd C0 = noisy_true_map(p, 8, 0.15, 2);
  const ZoomOutSchedule sched = parse_zoomout_schedule("8:40:2");
  const ZoomOutResult exact = zoomout(C0, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, sched);
  for (int samples : {0, 642, 5000}) {
    const ZoomOutResult r =
        zoomout(C0, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, p.a.mesh.V, p.b.mesh.V, sched, samples);
    EXPECT_EQ(r.T, exact.T) << samples;
    EXPECT_TRUE(r.C == exact.C) << samples;  // bit for bit
    EXPECT_EQ(r.iterated_a, 642);
    EXPECT_EQ(r.iterated_b, 642);
  }
}

TEST(ZoomOutSampled, RecoversThePermutationFromSamples) {
  // 2562 vertices on each side, the iterations on 1000 samples of each (different points:
  // the two samplings start from vertex 0 of differently numbered meshes), 25 per basis
  // function at k1 = 40 (the default 3000 at k1 = 80 is 37).
  const PermutedPair p = permuted_pair(4, 40, 5);
  const Eigen::MatrixXd C0 = noisy_true_map(p, 8, 0.15, 3);
  int calls = 0, last_done = -1;
  const ZoomOutResult r = zoomout(C0, p.a.basis.evecs, p.b.basis.evecs, p.b.mass, p.a.mesh.V, p.b.mesh.V,
                                  parse_zoomout_schedule("8:40:1"), 1000, [&](int done, int total) {
                                    ++calls;
                                    last_done = done;
                                    EXPECT_EQ(total, 32);
                                  });
  EXPECT_EQ(r.iterated_a, 1000);
  EXPECT_EQ(r.iterated_b, 1000);
  EXPECT_EQ(r.C.rows(), 40);
  EXPECT_EQ(r.T.size(), p.b.num_vertices());
  EXPECT_EQ(calls, 33);
  EXPECT_EQ(last_done, 32);
  // Mean distance of the found vertex to the true one, in units of the mean edge length.
  // (Measured: 5% of the vertices right at the start, 2.4 edges off on average; 82% right
  // and 0.14 edges after. The exact variant finds every vertex.)
  double err = 0, err_before = 0, edge = 0;
  const Eigen::VectorXi T0 = pointmap_from_fmap(C0, p.a.basis.evecs, p.b.basis.evecs);
  for (Eigen::Index y = 0; y < r.T.size(); ++y) {
    err += (p.a.mesh.V.row(r.T(y)) - p.a.mesh.V.row(p.perm(y))).norm();
    err_before += (p.a.mesh.V.row(T0(y)) - p.a.mesh.V.row(p.perm(y))).norm();
  }
  err /= static_cast<double>(r.T.size());
  err_before /= static_cast<double>(r.T.size());
  for (Eigen::Index f = 0; f < p.a.mesh.F.rows(); ++f)
    edge += (p.a.mesh.V.row(p.a.mesh.F(f, 0)) - p.a.mesh.V.row(p.a.mesh.F(f, 1))).norm();
  edge /= static_cast<double>(p.a.mesh.F.rows());
  const double before = accuracy(T0, p.perm), after = accuracy(r.T, p.perm);
  EXPECT_LT(before, 0.2);
  EXPECT_GT(err_before, 1.5 * edge);
  EXPECT_GT(after, 0.75) << "before " << before << ", mean error " << err / edge << " edges";
  EXPECT_LT(err, 0.25 * edge) << err / edge << " edges";
}

TEST(ZoomOutSampled, RejectsTooFewSamplesAndMismatchedPositions) {
  const PermutedPair p = permuted_pair(2, 30, 1);
  const Eigen::MatrixXd C0 = noisy_true_map(p, 6, 0.0, 1);
  const ZoomOutSchedule sched = parse_zoomout_schedule("6:30:3");
  const auto& A = p.a.basis.evecs;
  const auto& B = p.b.basis.evecs;
  EXPECT_THROW(zoomout(C0, A, B, p.b.mass, p.a.mesh.V, p.b.mesh.V, sched, 29), gfm::InputError);
  EXPECT_THROW(zoomout(C0, A, B, p.b.mass, p.a.mesh.V, p.b.mesh.V, sched, -1), gfm::InputError);
  EXPECT_THROW(zoomout(C0, A, B, p.b.mass, p.a.mesh.V.topRows(10), p.b.mesh.V, sched, 30), gfm::InputError);
  EXPECT_NO_THROW(zoomout(C0, A, B, p.b.mass, p.a.mesh.V, p.b.mesh.V, sched, 30));
}

TEST(ZoomOutSampled, AutomaticChoiceIsExactForSmallShapes) {
  const int big = kZoomOutExactMaxVertices + 1;
  EXPECT_EQ(resolve_zoomout_samples(kZoomOutAutoSamples, 5000, 5000), 0);
  EXPECT_EQ(resolve_zoomout_samples(kZoomOutAutoSamples, kZoomOutExactMaxVertices, kZoomOutExactMaxVertices), 0);
  EXPECT_EQ(resolve_zoomout_samples(kZoomOutAutoSamples, 5000, big), kZoomOutDefaultSamples);
  EXPECT_EQ(resolve_zoomout_samples(kZoomOutAutoSamples, big, 5000), kZoomOutDefaultSamples);
  EXPECT_EQ(resolve_zoomout_samples(0, big, big), 0);
  EXPECT_EQ(resolve_zoomout_samples(1000, 10, 10), 1000);
}
