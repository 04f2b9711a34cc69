// GeomFmaps over two processes (two threads standing in for MPI ranks): the data-parallel
// loss and gradient are those of the whole batch.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <vector>

#include "geomfmaps_family.h"
#include "gfm/nn/geomfmaps.h"
#include "two_processes.h"

namespace gfm::nn {
namespace {

using namespace geomfmaps_test;

// A data-parallel step over two processes (two threads here): rank r runs the batch's shapes
// of its parity through the network, batch norm and the coefficients are summed across, and
// every rank solves every pair. Each rank's loss must be the whole batch's, the ranks'
// gradients must sum to the whole batch's, and that sum must match central differences of
// the two-process loss itself (double, one thread per rank).
TEST(GeomFmaps, DataParallelOverTwoProcessesIsTheWholeBatch) {
  const Family& f = family();
  const GeomFmapsConfig config = tiny_config();
  GeomFmaps<double> whole(config), model0(config), model1(config);
  GeomFmaps<double>* rank_model[2] = {&model0, &model1};
  const std::vector<double> p = initial_params(whole, 3);
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8), C12 = ground_truth(1, 2, 8);
  const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1], &f.prepared[2], &f.prepared[0]};
  std::vector<GeomFmaps<double>::Pair> pairs(3);
  pairs[0].source = 0, pairs[0].target = 1, pairs[0].C_gt = &C01;
  pairs[1].source = 2, pairs[1].target = 1, pairs[1].C_gt = &C21;
  pairs[2].source = 1, pairs[2].target = 2, pairs[2].C_gt = &C12;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const std::vector<Eigen::Matrix3d> rot = {R, Eigen::Matrix3d::Identity(), R.transpose(), R};

  test::TwoProcesses procs;
  GeomFmaps<double>::DataParallel dp[2];
  for (int r = 0; r < 2; ++r) {
    dp[r].sum = procs.sum(r);
    for (size_t s = 0; s < shapes.size(); ++s)
      dp[r].owned.push_back(static_cast<char>(s % 2 == static_cast<size_t>(r)));
  }
  // Both ranks' losses, and the sum of their gradients if g is given (the trainer's all-reduce).
  const auto two_rank_loss = [&](const std::vector<double>& params, std::vector<double>* g, double* other_loss) {
    double losses[2];
    std::vector<double> grads[2];
    procs.run([&](int r) {
      const SingleThread one;  // rank 0 runs on the test's own thread
      if (g) grads[r].assign(params.size(), 0.0);
      losses[r] = rank_model[r]->loss(shapes, pairs, params.data(), g ? grads[r].data() : nullptr, &rot, &dp[r]);
    });
    if (g)
      for (size_t i = 0; i < params.size(); ++i) (*g)[i] = grads[0][i] + grads[1][i];
    if (other_loss) *other_loss = losses[1];
    return losses[0];
  };

  std::vector<double> g_whole(p.size(), 0.0), g_parts(p.size(), 0.0);
  const double l_whole = whole.loss(shapes, pairs, p.data(), g_whole.data(), &rot);
  double l_rank1 = 0;
  const double l_rank0 = two_rank_loss(p, &g_parts, &l_rank1);
  EXPECT_EQ(l_rank0, l_rank1);  // every rank solves every pair from the same summed inputs
  EXPECT_LT(std::abs(l_rank0 - l_whole), 1e-12 * l_whole);
  const Eigen::Map<const Eigen::VectorXd> a(g_whole.data(), static_cast<Eigen::Index>(g_whole.size())),
      b(g_parts.data(), static_cast<Eigen::Index>(g_parts.size()));
  ASSERT_GT(a.norm(), 0.0);
  EXPECT_LT((a - b).norm() / a.norm(), 1e-10);

  // The directional derivative of the two-process loss along a random direction.
  std::mt19937_64 rng(29);
  std::normal_distribution<double> nd;
  std::vector<double> v(p.size()), pp = p, pm = p;
  double gv = 0;
  const double h = 1e-8;  // see directional_gradient_gap
  for (size_t i = 0; i < p.size(); ++i) {
    gv += g_parts[i] * (v[i] = nd(rng));
    pp[i] += h * v[i];
    pm[i] -= h * v[i];
  }
  const double num = (two_rank_loss(pp, nullptr, nullptr) - two_rank_loss(pm, nullptr, nullptr)) / (2 * h);
  EXPECT_LT(std::abs(num - gv) / std::abs(gv), 1e-6);

  // Each rank solving only its pairs (pair i on rank i % 2), their losses and coefficient
  // gradients summed in one slot per pair: the same bits as both ranks solving every pair,
  // the loss on both ranks and each rank's gradient.
  const auto per_rank = [&](const std::vector<double>& params, std::vector<double>(&g)[2], double(&l)[2]) {
    procs.run([&](int r) {
      const SingleThread one;
      g[r].assign(params.size(), 0.0);
      l[r] = rank_model[r]->loss(shapes, pairs, params.data(), g[r].data(), &rot, &dp[r]);
    });
  };
  std::vector<double> g_every[2], g_split[2];
  double l_every[2], l_split[2];
  per_rank(p, g_every, l_every);
  for (int r = 0; r < 2; ++r)
    for (size_t i = 0; i < pairs.size(); ++i) dp[r].pairs_owned.push_back(static_cast<char>(i % 2 == size_t(r)));
  per_rank(p, g_split, l_split);
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(l_split[r], l_every[r]) << "rank " << r;
    EXPECT_EQ(g_split[r], g_every[r]) << "rank " << r;
  }
  // A pair owned by both ranks or by neither is refused, on both; so is a list of the wrong length.
  dp[1].pairs_owned[0] = 1;
  EXPECT_THROW(two_rank_loss(p, nullptr, nullptr), gfm::InternalError);
  dp[1].pairs_owned[0] = 0, dp[0].pairs_owned[0] = 0;
  EXPECT_THROW(two_rank_loss(p, &g_parts, nullptr), gfm::InternalError);
  dp[0].pairs_owned.pop_back();
  EXPECT_THROW(two_rank_loss(p, nullptr, nullptr), gfm::InputError);
  dp[0].pairs_owned.clear(), dp[1].pairs_owned.clear();

  // A shape owned by both ranks or by neither is refused, on both.
  dp[1].owned[0] = 1;
  EXPECT_THROW(two_rank_loss(p, nullptr, nullptr), gfm::InternalError);
}

// With batch norm per process (sync_batch_norm false) each process's shapes are normalized
// by their own statistics: when every pair lies within one process's shapes, the loss is that
// of each process's shapes and pairs as a batch of their own, weighted by their pairs, and so
// is the gradient summed over the processes.
TEST(GeomFmaps, DataParallelWithBatchNormPerProcessIsEachProcessAlone) {
  const Family& f = family();
  const GeomFmapsConfig config = tiny_config();
  GeomFmaps<double> whole(config), model0(config), model1(config);
  GeomFmaps<double>* rank_model[2] = {&model0, &model1};
  const std::vector<double> p = initial_params(whole, 4);
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C10 = ground_truth(1, 0, 8), C20 = ground_truth(2, 0, 8);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()).toRotationMatrix();
  // Rank 0 owns batch entries 0 and 1 (shapes 0 and 1), rank 1 entries 2 and 3 (shapes 2 and 0).
  const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1], &f.prepared[2], &f.prepared[0]};
  const std::vector<Eigen::Matrix3d> rot = {R, Eigen::Matrix3d::Identity(), R.transpose(), R * R};
  std::vector<GeomFmaps<double>::Pair> pairs(3);
  pairs[0].source = 0, pairs[0].target = 1, pairs[0].C_gt = &C01;
  pairs[1].source = 2, pairs[1].target = 3, pairs[1].C_gt = &C20;
  pairs[2].source = 1, pairs[2].target = 0, pairs[2].C_gt = &C10;

  test::TwoProcesses procs;
  GeomFmaps<double>::DataParallel dp[2];
  for (int r = 0; r < 2; ++r) {
    dp[r].sum = procs.sum(r);
    for (size_t s = 0; s < shapes.size(); ++s)
      dp[r].owned.push_back(static_cast<char>(s / 2 == static_cast<size_t>(r)));
  }
  const auto two_rank = [&](bool sync, std::vector<double>& g) {
    double losses[2];
    std::vector<double> grads[2];
    procs.run([&](int r) {
      const SingleThread one;
      dp[r].sync_batch_norm = sync;
      grads[r].assign(p.size(), 0.0);
      losses[r] = rank_model[r]->loss(shapes, pairs, p.data(), grads[r].data(), &rot, &dp[r]);
    });
    EXPECT_EQ(losses[0], losses[1]);
    g.resize(p.size());
    for (size_t i = 0; i < p.size(); ++i) g[i] = grads[0][i] + grads[1][i];
    return losses[0];
  };
  std::vector<double> g_local, g_sync;
  const double l_local = two_rank(false, g_local), l_sync = two_rank(true, g_sync);

  // Rank 0's part alone: shapes 0 and 1, pairs 0 and 2 (2 of the 3 pairs); rank 1's: shapes 2
  // and 0, pair 1.
  std::vector<double> g0(p.size(), 0.0), g1(p.size(), 0.0);
  std::vector<GeomFmaps<double>::Pair> pairs0 = {pairs[0], pairs[2]}, pairs1 = {pairs[1]};
  pairs1[0].source = 0, pairs1[0].target = 1;
  const std::vector<Eigen::Matrix3d> rot0 = {rot[0], rot[1]}, rot1 = {rot[2], rot[3]};
  const double l0 = whole.loss({shapes[0], shapes[1]}, pairs0, p.data(), g0.data(), &rot0);
  const double l1 = whole.loss({shapes[2], shapes[3]}, pairs1, p.data(), g1.data(), &rot1);
  const double expected = (2 * l0 + l1) / 3;
  EXPECT_LT(std::abs(l_local - expected), 1e-12 * expected);
  Eigen::VectorXd a(p.size()), b(p.size());
  for (size_t i = 0; i < p.size(); ++i) {
    a(static_cast<Eigen::Index>(i)) = (2 * g0[i] + g1[i]) / 3;
    b(static_cast<Eigen::Index>(i)) = g_local[i];
  }
  ASSERT_GT(a.norm(), 0.0);
  EXPECT_LT((a - b).norm() / a.norm(), 1e-10);
  // Normalizing over the whole batch is another function of the weights.
  EXPECT_GT(std::abs(l_sync - l_local), 1e-6 * l_local);
  // Each rank solving only its pairs (pair i on rank i % 2, as the trainer does): the same bits.
  for (int r = 0; r < 2; ++r)
    for (size_t i = 0; i < pairs.size(); ++i) dp[r].pairs_owned.push_back(static_cast<char>(i % 2 == size_t(r)));
  std::vector<double> g_split;
  EXPECT_EQ(two_rank(false, g_split), l_local);
  EXPECT_EQ(g_split, g_local);
}

}  // namespace
}  // namespace gfm::nn
