// GeomFmaps trained without ground truth (nn::LossWeights): the gradient of each structural
// term through both directions' solves and the network, by central differences in double, for
// both backbones, with and without the orientation term; the terms as the maps of matching give
// them; pairs without C_gt; and the data-parallel sum.
#include <gtest/gtest.h>

#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

#include <Eigen/QR>
#include "geomfmaps_family.h"
#include "gfm/fmaps/structural_losses.h"

#include "gfm/nn/geomfmaps.h"
#include "gfm/spatial/farthest_point.h"
#include "two_processes.h"

namespace gfm::nn {
namespace {

using namespace geomfmaps_test;

LossWeights weights(double supervised, double bijectivity, double orthogonality, double laplacian,
                    double coupling = 0) {
  LossWeights w;
  w.coupling = coupling;
  w.coupling_samples = 40;  // of the family's 200-odd points per shape
  w.coupling_temperature = 0.5;
  w.supervised = supervised;
  w.bijectivity = bijectivity;
  w.orthogonality = orthogonality;
  w.laplacian = laplacian;
  return w;
}

// Pairs with shape 1 in both roles and once with itself; no C_gt unless given.
std::vector<GeomFmaps<double>::Pair> pairs_of(const std::vector<const Eigen::MatrixXd*>& C_gt) {
  std::vector<GeomFmaps<double>::Pair> pairs(4);
  pairs[0] = {0, 1, C_gt[0]}, pairs[1] = {2, 1, C_gt[1]}, pairs[2] = {1, 2, C_gt[2]}, pairs[3] = {1, 1, C_gt[3]};
  return pairs;
}

TEST(GeomFmapsUnsupervised, GradientOfEveryTermByCentralDifferences) {
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8), C12 = ground_truth(1, 2, 8),
                        C11 = ground_truth(1, 1, 8);
  // Each term alone, then all of them with the supervised loss. The Laplacian term's
  // eigenvalue gaps are in the hundreds on these unit-area shapes: its weight keeps it in
  // the others' range.
  const std::vector<LossWeights> cases = {weights(0, 1, 0, 0), weights(0, 0, 1, 0), weights(0, 0, 0, 1e-4),
                                          weights(0, 0, 0, 0, 1), weights(1, 0.5, 2, 1e-4, 3)};
  for (const bool diffusion : {false, true})
    for (const double orient : {0.0, 1.0}) {
      GeomFmapsConfig c = diffusion ? diffusion_config() : tiny_config();
      c.orient = orient;
      c.orient_features = 4;
      const std::vector<PreparedShape> prep = prepared(c);
      const std::vector<const PreparedShape*> shapes = {&prep[0], &prep[1], &prep[2]};
      GeomFmaps<double> model(c);
      std::vector<double> p = initial_params(model, 5);
      if (diffusion) lift_times(model, p);
      for (const LossWeights& w : cases) {
        model.set_loss_weights(w);
        std::vector<GeomFmaps<double>::Pair> pairs =
            w.supervised > 0 ? pairs_of({&C01, &C21, &C12, &C11}) : pairs_of({nullptr, nullptr, nullptr, nullptr});
        // With the coupling term, no pair of a shape with itself (training has none): its C is
        // the identity up to the solve's rounding (1e-13, from one set of weights to the next
        // at random with the oriented solve), and that noise times the coupling residual
        // (about 1) is above what a difference quotient at h = 1e-8 can resolve.
        if (w.coupling > 0) pairs.pop_back();
        const SingleThread one;
        std::vector<double> g(p.size(), 0.0);
        const double l = model.loss(shapes, pairs, p.data(), g.data());
        const LossParts parts = model.last_parts();
        EXPECT_NEAR(l,
                    w.supervised * parts.supervised + w.bijectivity * parts.bijectivity +
                        w.orthogonality * parts.orthogonality + w.laplacian * parts.laplacian +
                        w.coupling * parts.coupling,
                    1e-12 * l);
        // The terms that are on are there; those that are off are not computed.
        EXPECT_EQ(parts.supervised > 0, w.supervised > 0);
        EXPECT_EQ(parts.bijectivity > 0, w.bijectivity > 0);
        EXPECT_EQ(parts.orthogonality > 0, w.orthogonality > 0);
        EXPECT_EQ(parts.laplacian > 0, w.laplacian > 0);
        EXPECT_EQ(parts.coupling > 0, w.coupling > 0);
        for (std::uint64_t seed : {1, 2})
          EXPECT_LT(directional_gradient_gap(model, shapes, pairs, p, g, seed), 1e-6)
              << (diffusion ? "diffusionnet" : "kpconv") << ", orient " << orient << ", weights " << w.supervised << " "
              << w.bijectivity << " " << w.orthogonality << " " << w.laplacian << " " << w.coupling << ", direction "
              << seed;
      }
    }
}

// DiffusionNet has no batch norm: a shape's features in a batch are its features alone, so
// the terms of the loss are those of the maps that matching computes (GeomFmaps::fmap), both
// ways, through the functions of fmaps/structural_losses.h.
TEST(GeomFmapsUnsupervised, TheTermsAreThoseOfTheMatchingMapsBothWays) {
  for (const double orient : {0.0, 1.0}) {
    GeomFmapsConfig c = diffusion_config();
    c.orient = orient;
    c.orient_features = 4;
    const std::vector<PreparedShape> prep = prepared(c);
    GeomFmaps<double> model(c);
    const std::vector<double> p = initial_params(model, 7);
    model.set_loss_weights(weights(0, 1, 1, 1, 1));
    std::vector<GeomFmaps<double>::Pair> pairs(1);
    pairs[0] = {0, 1, nullptr};
    const double l = model.loss({&prep[0], &prep[2]}, pairs, p.data());
    const Eigen::MatrixXd C_ab = model.fmap(prep[0], prep[2], p.data()), C_ba = model.fmap(prep[2], prep[0], p.data());
    const double bij = bijectivity_loss(C_ab, C_ba) + bijectivity_loss(C_ba, C_ab);
    const double orth = orthogonality_loss(C_ab) + orthogonality_loss(C_ba);
    const double lap = laplacian_commutativity_loss(C_ab, prep[0].evals, prep[2].evals) +
                       laplacian_commutativity_loss(C_ba, prep[2].evals, prep[0].evals);
    // The coupling: each shape's features on its own, at its farthest points.
    auto sampled = [&](const PreparedShape& s, Eigen::MatrixXd& F, Eigen::MatrixXd& Phi) {
      const Eigen::VectorXi rows = farthest_point_sampling(s.sub.points, 40).indices;
      const Eigen::MatrixXd all = model.features(s, p.data());
      F.resize(rows.size(), all.cols());
      Phi.resize(rows.size(), s.sub.Phi_sub.cols());
      for (Eigen::Index i = 0; i < rows.size(); ++i) {
        F.row(i) = all.row(rows(i));
        Phi.row(i) = s.sub.Phi_sub.row(rows(i));
      }
      F = normalize_rows(F);
    };
    Eigen::MatrixXd Fa, Fb, Phi_a, Phi_b;
    sampled(prep[0], Fa, Phi_a);
    sampled(prep[2], Fb, Phi_b);
    const Eigen::MatrixXd pinv_a = Phi_a.completeOrthogonalDecomposition().pseudoInverse();
    const Eigen::MatrixXd pinv_b = Phi_b.completeOrthogonalDecomposition().pseudoInverse();
    const double couple =
        coupling_loss(C_ab, Fa, Fb, Phi_a, pinv_b, 0.5) + coupling_loss(C_ba, Fb, Fa, Phi_b, pinv_a, 0.5);
    const LossParts& parts = model.last_parts();
    EXPECT_NEAR(parts.coupling, couple, 1e-9 * couple) << "orient " << orient;
    EXPECT_NEAR(parts.bijectivity, bij, 1e-9 * bij) << "orient " << orient;
    EXPECT_NEAR(parts.orthogonality, orth, 1e-9 * orth) << "orient " << orient;
    EXPECT_NEAR(parts.laplacian, lap, 1e-9 * lap) << "orient " << orient;
    EXPECT_NEAR(l, bij + orth + lap + couple, 1e-9 * l);
  }
}

// The coupling term's samples and gradients are per shape and summed in pair order: the thread
// count changes no bit of the loss or the gradient, for either backbone.
TEST(GeomFmapsUnsupervised, ThreadCountDoesNotChangeTheLoss) {
#ifdef _OPENMP
  for (const bool diffusion : {false, true}) {
    GeomFmapsConfig c = diffusion ? diffusion_config() : tiny_config();
    c.orient = 1.0;
    c.orient_features = 4;
    const std::vector<PreparedShape> prep = prepared(c);
    const std::vector<const PreparedShape*> shapes = {&prep[0], &prep[1], &prep[2]};
    GeomFmaps<double> model(c);
    model.set_loss_weights(weights(0, 1, 1, 1e-4, 3));
    const std::vector<double> p = initial_params(model, 5);
    const std::vector<GeomFmaps<double>::Pair> pairs = pairs_of({nullptr, nullptr, nullptr, nullptr});
    const int saved = omp_get_max_threads();
    auto run = [&](int threads, std::vector<double>& g) {
      omp_set_num_threads(threads);
      g.assign(p.size(), 0.0);
      const double l = model.loss(shapes, pairs, p.data(), g.data());
      omp_set_num_threads(saved);
      return l;
    };
    std::vector<double> g1, g3;
    const double l1 = run(1, g1), l3 = run(3, g3);
    EXPECT_EQ(l1, l3) << (diffusion ? "diffusionnet" : "kpconv");
    EXPECT_EQ(g1, g3) << (diffusion ? "diffusionnet" : "kpconv");
  }
#else
  GTEST_SKIP() << "built without OpenMP";
#endif
}

TEST(GeomFmapsUnsupervised, WeightsAndGroundTruthAreChecked) {
  const Family& f = family();
  GeomFmaps<double> model(tiny_config());
  const std::vector<double> p = initial_params(model, 3);
  std::vector<GeomFmaps<double>::Pair> pairs(1);
  pairs[0] = {0, 1, nullptr};
  const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1]};
  // The supervised term needs C_gt; the structural ones do not.
  EXPECT_THROW(model.loss(shapes, pairs, p.data()), gfm::InputError);
  model.set_loss_weights(LossWeights::unsupervised());
  EXPECT_GT(model.loss(shapes, pairs, p.data()), 0.0);
  EXPECT_THROW(model.set_loss_weights(weights(0, 0, 0, 0)), gfm::InputError);
  EXPECT_THROW(model.set_loss_weights(weights(1, -1, 0, 0)), gfm::InputError);
  EXPECT_THROW(model.set_loss_weights(weights(std::nan(""), 1, 0, 0)), gfm::InputError);
  EXPECT_TRUE(model.loss_weights() == LossWeights::unsupervised());  // a refused change changes nothing
}

// Over two processes (shapes and pairs dealt alternately, or every pair solved by both) the
// loss, its terms and the summed gradients are the one-process ones, with the coupling term
// too: its sampled features and their gradients travel between the processes.
TEST(GeomFmapsUnsupervised, DataParallelOverTwoProcessesIsTheWholeBatch) {
  const Family& f = family();
  const GeomFmapsConfig config = tiny_config();
  for (const LossWeights& w : {weights(0, 1, 1, 1e-4), weights(0, 1, 1, 1e-4, 3)})
    for (const bool split_pairs : {true, false}) {
      GeomFmaps<double> whole(config), model0(config), model1(config);
      GeomFmaps<double>* rank_model[2] = {&model0, &model1};
      for (GeomFmaps<double>* m : {&whole, &model0, &model1}) m->set_loss_weights(w);
      const std::vector<double> p = initial_params(whole, 3);
      const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1], &f.prepared[2]};
      const std::vector<GeomFmaps<double>::Pair> pairs = pairs_of({nullptr, nullptr, nullptr, nullptr});
      test::TwoProcesses procs;
      GeomFmaps<double>::DataParallel dp[2];
      for (int r = 0; r < 2; ++r) {
        dp[r].sum = procs.sum(r);
        for (size_t s = 0; s < shapes.size(); ++s) dp[r].owned.push_back(static_cast<char>(s % 2 == size_t(r)));
        if (split_pairs)
          for (size_t i = 0; i < pairs.size(); ++i) dp[r].pairs_owned.push_back(static_cast<char>(i % 2 == size_t(r)));
      }
      std::vector<double> g_whole(p.size(), 0.0), g[2];
      double l[2];
      const double l_whole = whole.loss(shapes, pairs, p.data(), g_whole.data());
      procs.run([&](int r) {
        const SingleThread one;
        g[r].assign(p.size(), 0.0);
        l[r] = rank_model[r]->loss(shapes, pairs, p.data(), g[r].data(), nullptr, &dp[r]);
      });
      const std::string what = std::string(w.coupling > 0 ? "with" : "without") + " the coupling term, " +
                               (split_pairs ? "pairs split" : "every pair on both");
      EXPECT_EQ(l[0], l[1]) << what;
      EXPECT_LT(std::abs(l[0] - l_whole), 1e-12 * l_whole) << what;
      for (const GeomFmaps<double>* m : {&model0, &model1}) {
        EXPECT_NEAR(m->last_parts().bijectivity, whole.last_parts().bijectivity, 1e-12 * l_whole) << what;
        EXPECT_NEAR(m->last_parts().orthogonality, whole.last_parts().orthogonality, 1e-12 * l_whole) << what;
        EXPECT_NEAR(m->last_parts().laplacian, whole.last_parts().laplacian, 1e-12 * l_whole) << what;
        EXPECT_NEAR(m->last_parts().coupling, whole.last_parts().coupling, 1e-12 * l_whole) << what;
      }
      EXPECT_EQ(whole.last_parts().coupling > 0, w.coupling > 0) << what;
      EXPECT_LT(summed_gap(g[0], g[1], g_whole), 1e-10) << what;
    }
}

}  // namespace
}  // namespace gfm::nn
