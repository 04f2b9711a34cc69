// The whole learned model on small synthetic shapes: batch loss and its gradient, model
// files, configuration JSON, and training that drives the loss down.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "gfm/data/synth.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/nn/optim.h"
#include "gradcheck.h"
#include "single_thread.h"
#include "test_util.h"
#include "two_processes.h"

namespace gfm::nn {
namespace {

GeomFmapsConfig tiny_config() {
  GeomFmapsConfig c;
  c.network.widths = {8, 16, 32};
  c.network.out_features = 16;
  c.network.dl = 0.08;
  c.k = 8;
  return c;
}

struct Family {
  std::vector<Shape> shapes;
  std::vector<PreparedShape> prepared;
  std::vector<std::vector<int>> vts;
};

// Three shapes of the synthetic family (independent meshes, ground truth by construction).
const Family& family() {
  static const Family f = [] {
    SynthOptions so;
    so.num_shapes = 3;
    so.num_test = 1;
    so.base_levels = 3;
    so.edge_length = 0.08;
    so.num_samples = 200;
    Family fam;
    ShapeOptions opt;
    opt.k = 20;
    for (const SynthShape& s : make_synth_family(so)) {
      fam.shapes.push_back(make_shape(s.mesh, opt, s.name));
      fam.vts.push_back(s.vts);
    }
    for (const Shape& s : fam.shapes) fam.prepared.push_back(prepare_shape(s, tiny_config()));
    return fam;
  }();
  return f;
}

Eigen::MatrixXd ground_truth(int a, int b, int k) {
  const Family& f = family();
  const auto to_vec = [](const std::vector<int>& v) {
    return Eigen::Map<const Eigen::VectorXi>(v.data(), static_cast<Eigen::Index>(v.size())).eval();
  };
  return fmap_from_correspondences(to_vec(f.vts[static_cast<size_t>(a)]), to_vec(f.vts[static_cast<size_t>(b)]),
                                   f.shapes[static_cast<size_t>(a)].basis.evecs,
                                   f.shapes[static_cast<size_t>(b)].basis.evecs, k, k);
}

template <typename Scalar>
std::vector<Scalar> initial_params(const GeomFmaps<Scalar>& model, std::uint64_t seed) {
  std::vector<Scalar> p(model.num_params());
  std::mt19937_64 rng(seed);
  init_params(model.layout(), p.data(), rng);
  return p;
}

using test::SingleThread;

// The relative gap between the gradient g of the batch loss along a random direction of all
// weights and the central difference of the loss along it, on one thread.
double directional_gradient_gap(GeomFmaps<double>& model, const std::vector<const PreparedShape*>& shapes,
                                const std::vector<GeomFmaps<double>::Pair>& pairs, const std::vector<double>& p,
                                const std::vector<double>& g, std::uint64_t seed,
                                const std::vector<Eigen::Matrix3d>* rot = nullptr) {
  const SingleThread one;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd;
  std::vector<double> v(p.size());
  double gv = 0;
  for (size_t i = 0; i < p.size(); ++i) gv += g[i] * (v[i] = nd(rng));
  // The network is piecewise smooth (LeakyReLU, max-pool, KPConv's hat influences): a step
  // that moves one of its many activations across a kink spoils the difference quotient.
  // With h = 1e-6 that happened in a GCC x86-64-v2 build; h = 1e-8 makes it a hundred times
  // less likely, and double's rounding still leaves the quotient good to about 1e-8.
  const double h = 1e-8;
  std::vector<double> pp = p, pm = p;
  for (size_t i = 0; i < p.size(); ++i) {
    pp[i] += h * v[i];
    pm[i] -= h * v[i];
  }
  const double num =
      (model.loss(shapes, pairs, pp.data(), nullptr, rot) - model.loss(shapes, pairs, pm.data(), nullptr, rot)) /
      (2 * h);
  return std::abs(num - gv) / std::abs(gv);
}

TEST(GeomFmapsConfig, JsonRoundTripAndErrors) {
  GeomFmapsConfig c = tiny_config();
  c.lambda = 0.0;
  c.limits.conv = {30, 25, 20};
  c.limits.pool = {31, 26};
  const GeomFmapsConfig d = config_from_json(config_to_json(c), "test");
  EXPECT_EQ(d.network.widths, c.network.widths);
  EXPECT_EQ(d.network.out_features, 16);
  EXPECT_EQ(d.network.dl, 0.08);
  EXPECT_EQ(d.k, 8);
  EXPECT_EQ(d.lambda, 0.0);
  EXPECT_EQ(d.limits.conv, c.limits.conv);
  EXPECT_EQ(d.limits.pool, c.limits.pool);
  const auto msg = [](const std::string& json) {
    try {
      config_from_json(json, "cfg.json");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(msg("{").find("cfg.json: not valid JSON"), std::string::npos);
  EXPECT_NE(msg("[1]").find("JSON object"), std::string::npos);
  EXPECT_NE(msg(R"({"k": "thirty"})").find("'k' must be an integer"), std::string::npos);
  // Integers are not narrowed: out of range or fractional values are refused by name.
  EXPECT_NE(msg(R"({"k": 99999999999})").find("'k' must be an integer between"), std::string::npos);
  EXPECT_NE(msg(R"({"k": 1.7})").find("'k' must be an integer"), std::string::npos);
  EXPECT_NE(msg(R"({"widths": [8, 16.5]})").find("'widths' entry 1 must be an integer"), std::string::npos);
  EXPECT_NE(msg(R"({"lambda": "small"})").find("'lambda' must be a number"), std::string::npos);
  EXPECT_NE(msg(R"({"widths": [8, 10]})").find("multiple of 4"), std::string::npos);
  EXPECT_NE(msg(R"({"lambda": -1})").find("lambda"), std::string::npos);
  EXPECT_NE(msg(R"({"widths": [8, 16], "conv_limits": [3]})").find("conv_limits"), std::string::npos);
  // Values that would allocate without bound, or make no sense, are refused by name.
  EXPECT_NE(msg(R"({"kernel_size": 200000000})").find("cfg.json: 'kernel_size' must be from 1 to 200"),
            std::string::npos);
  EXPECT_NE(msg(R"({"widths": [8, 2000000000]})").find("from 8 to 8192 (got 2000000000)"), std::string::npos);
  EXPECT_NE(msg(R"({"lambda": 1e300})").find("'lambda' must be in [0, 1e6]"), std::string::npos);
  EXPECT_NE(msg(R"({"widths": [8, 16], "conv_limits": [0, 5]})").find("'conv_limits' entries must be from 1"),
            std::string::npos);
  EXPECT_NE(msg(R"({"dl": 1e300})").find("'dl'"), std::string::npos);
  EXPECT_EQ(config_from_json("{}", "x").k, 30);  // defaults
  // A model file written before the orientation term existed has no 'orient': the term is off.
  EXPECT_EQ(config_from_json(R"({"k": 30, "lambda": 0.001})", "old.gfm").orient, 0.0);
  GeomFmapsConfig o = tiny_config();
  o.orient = 0.5;
  o.orient_features = 4;
  const GeomFmapsConfig od = config_from_json(config_to_json(o), "test");
  EXPECT_EQ(od.orient, 0.5);
  EXPECT_EQ(od.orient_features, 4);
  EXPECT_NE(msg(R"({"orient": -1})").find("'orient'"), std::string::npos);
  EXPECT_NE(msg(R"({"orient_features": 0})").find("'orient_features'"), std::string::npos);
}

TEST(GeomFmaps, PreparedShapesCarryTheBasis) {
  const Family& f = family();
  for (size_t s = 0; s < f.prepared.size(); ++s) {
    const PreparedShape& p = f.prepared[s];
    EXPECT_EQ(p.pyramid.num_levels(), 3);
    EXPECT_EQ(p.sub.MPhi_sub.cols(), 8);
    EXPECT_EQ(p.sub.MPhi_sub.rows(), p.pyramid.levels[0].size());
    // Summed M Phi rows project exactly: (M Phi)_sub^T 1 = Phi^T M 1.
    const Eigen::VectorXd full = f.shapes[s].basis.evecs.leftCols(8).transpose() * f.shapes[s].mass;
    EXPECT_LT((p.sub.MPhi_sub.colwise().sum().transpose() - full).norm(), 1e-12);
  }
  Shape small = f.shapes[0];
  small.basis.evals.conservativeResize(5);
  small.basis.evecs.conservativeResize(Eigen::NoChange, 5);
  EXPECT_THROW(prepare_shape(small, tiny_config()), InputError);
}

// What prepare_shape refuses names the shape (its path, else its name), whichever step of
// the preparation refuses it: here the subsampling, whose grid would need more than 2^21 cells
// along an axis at a cell size of 1e-7.
TEST(GeomFmaps, PreparationErrorsNameTheShape) {
  GeomFmapsConfig fine = tiny_config();
  fine.network.dl = 1e-7;
  Shape s = family().shapes[0];
  s.name = "shape_name";
  auto message = [&](const Shape& shape) {
    try {
      (void)prepare_shape(shape, fine);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string by_name = message(s);
  EXPECT_EQ(by_name.rfind("shape_name: grid_subsample: cell size 1e-07 is too small", 0), 0u) << by_name;
  s.path = "meshes/shape_name.off";
  const std::string by_path = message(s);
  EXPECT_EQ(by_path.rfind("meshes/shape_name.off: grid_subsample:", 0), 0u) << by_path;
}

// Training prepares moved copies of the shapes on several threads at once: the results
// are those of a serial preparation, bit for bit, and the moved vertices are used.
TEST(GeomFmaps, ShapesPreparedConcurrentlyAreTheSame) {
  const Family& f = family();
  const int n = static_cast<int>(f.shapes.size());
  std::vector<Eigen::MatrixXd> moved;
  for (const Shape& s : f.shapes) moved.push_back(s.mesh.V * Eigen::Vector3d(1.05, 0.95, 1.0).asDiagonal());
  std::vector<PreparedShape> serial, parallel(f.shapes.size());
  for (int s = 0; s < n; ++s)
    serial.push_back(prepare_shape(f.shapes[static_cast<size_t>(s)], moved[static_cast<size_t>(s)], tiny_config()));
#pragma omp parallel for schedule(dynamic, 1) num_threads(3)
  for (int s = 0; s < n; ++s)
    parallel[static_cast<size_t>(s)] =
        prepare_shape(f.shapes[static_cast<size_t>(s)], moved[static_cast<size_t>(s)], tiny_config());
  for (int s = 0; s < n; ++s) {
    const PreparedShape &a = serial[static_cast<size_t>(s)], &b = parallel[static_cast<size_t>(s)];
    EXPECT_TRUE(gfm::test::same(a.sub.points, b.sub.points));
    EXPECT_TRUE(gfm::test::same(a.sub.MPhi_sub, b.sub.MPhi_sub));
    ASSERT_EQ(a.pyramid.num_levels(), b.pyramid.num_levels());
    for (int l = 0; l < a.pyramid.num_levels(); ++l) {
      const PyramidLevel &la = a.pyramid.levels[static_cast<size_t>(l)], &lb = b.pyramid.levels[static_cast<size_t>(l)];
      EXPECT_TRUE(gfm::test::same(la.points, lb.points));
      EXPECT_TRUE(gfm::test::same(la.conv, lb.conv));
      EXPECT_TRUE(gfm::test::same(la.pool, lb.pool));
      EXPECT_TRUE(gfm::test::same(la.upsample, lb.upsample));
    }
    // The moved vertices, not the shape's own, were subsampled.
    EXPECT_FALSE(gfm::test::same(a.sub.points, f.prepared[static_cast<size_t>(s)].sub.points));
  }
  EXPECT_THROW(prepare_shape(f.shapes[0], moved[0].topRows(3), tiny_config()), gfm::InputError);
}

TEST(GeomFmaps, BatchLossGradient) {
  const Family& f = family();
  GeomFmaps<double> model(tiny_config());
  std::vector<double> p = initial_params(model, 3);
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8), C12 = ground_truth(1, 2, 8),
                        C11 = ground_truth(1, 1, 8);
  // Shape 1 takes part in every pair, in both roles and once as both (a pair with
  // itself); the fourth shape is in no pair (it still enters the batch-norm statistics).
  const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1], &f.prepared[2], &f.prepared[0]};
  std::vector<GeomFmaps<double>::Pair> pairs(4);
  pairs[0].source = 0, pairs[0].target = 1, pairs[0].C_gt = &C01;
  pairs[1].source = 2, pairs[1].target = 1, pairs[1].C_gt = &C21;
  pairs[2].source = 1, pairs[2].target = 2, pairs[2].C_gt = &C12;
  pairs[3].source = 1, pairs[3].target = 1, pairs[3].C_gt = &C11;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const std::vector<Eigen::Matrix3d> rot = {R, Eigen::Matrix3d::Identity(), R.transpose(), R};
  std::vector<double> g(p.size(), 0.0);
  const double l = model.loss(shapes, pairs, p.data(), g.data(), &rot);
  // Mean of the pair losses.
  double sum = 0;
  for (const auto& pr : pairs) {
    const std::vector<const PreparedShape*> all = shapes;
    sum += model.loss(all, {pr}, p.data(), nullptr, &rot);
  }
  EXPECT_NEAR(l, sum / 4, 1e-10 * l);
  // Directional derivative along a random direction of all weights.
  EXPECT_LT(directional_gradient_gap(model, shapes, pairs, p, g, 9, &rot), 1e-6);
  // Rotations change the input features, so they change the loss.
  EXPECT_GT(std::abs(model.loss(shapes, pairs, p.data()) - l), 1e-6 * l);
}

// The same check with the orientation term in the layer: the operators of the chosen feature
// columns come from their coefficients, and their adjoint goes back into dL/dA.
TEST(GeomFmaps, BatchLossGradientWithTheOrientationTerm) {
  const Family& f = family();
  GeomFmapsConfig config = tiny_config();
  config.orient = 1.0;
  config.orient_features = 5;
  std::vector<PreparedShape> prepared;
  for (const Shape& s : f.shapes) prepared.push_back(prepare_shape(s, config));
  ASSERT_EQ(prepared[0].orientation.k(), config.k);
  GeomFmaps<double> model(config);
  const std::vector<double> p = initial_params(model, 3);
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8);
  const std::vector<const PreparedShape*> shapes = {&prepared[0], &prepared[1], &prepared[2]};
  std::vector<GeomFmaps<double>::Pair> pairs(2);
  pairs[0].source = 0, pairs[0].target = 1, pairs[0].C_gt = &C01;
  pairs[1].source = 2, pairs[1].target = 1, pairs[1].C_gt = &C21;
  std::vector<double> g(p.size(), 0.0);
  const double l = model.loss(shapes, pairs, p.data(), g.data());
  EXPECT_LT(directional_gradient_gap(model, shapes, pairs, p, g, 19), 1e-6);
  // The term changes the loss, and a shape prepared without it is refused.
  GeomFmaps<double> plain(tiny_config());
  EXPECT_GT(std::abs(plain.loss(shapes, pairs, p.data()) - l), 1e-8 * l);
  const std::vector<const PreparedShape*> unprepared = {&f.prepared[0], &f.prepared[1], &f.prepared[2]};
  EXPECT_THROW(model.loss(unprepared, pairs, p.data()), gfm::InputError);
}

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

// Shapes and pairs are spread over threads; a shape that takes part in several pairs
// gathers their gradients in pair order, so the thread count changes nothing.
TEST(GeomFmaps, ThreadCountDoesNotChangeTheBatchLoss) {
#ifdef _OPENMP
  const Family& f = family();
  GeomFmaps<double> model(tiny_config());
  const std::vector<double> p = initial_params(model, 5);
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8), C10 = ground_truth(1, 0, 8),
                        C02 = ground_truth(0, 2, 8);
  const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1], &f.prepared[2]};
  std::vector<GeomFmaps<double>::Pair> pairs(4);
  pairs[0].source = 0, pairs[0].target = 1, pairs[0].C_gt = &C01;
  pairs[1].source = 2, pairs[1].target = 1, pairs[1].C_gt = &C21;
  pairs[2].source = 1, pairs[2].target = 0, pairs[2].C_gt = &C10;
  pairs[3].source = 0, pairs[3].target = 2, pairs[3].C_gt = &C02;
  auto run = [&](int threads, std::vector<double>& g) {
    const int saved = omp_get_max_threads();
    omp_set_num_threads(threads);
    g.assign(p.size(), 0.0);
    const double l = model.loss(shapes, pairs, p.data(), g.data());
    omp_set_num_threads(saved);
    return l;
  };
  std::vector<double> g1, g3;
  const double l1 = run(1, g1), l3 = run(3, g3);
  EXPECT_LT(std::abs(l1 - l3) / l1, 1e-12);
  const Eigen::Map<const Eigen::VectorXd> a(g1.data(), static_cast<Eigen::Index>(g1.size())),
      b(g3.data(), static_cast<Eigen::Index>(g3.size()));
  EXPECT_GT(a.norm(), 0.0);
  EXPECT_LT((a - b).norm() / a.norm(), 1e-12);
  // A C_gt of the wrong size is refused before any work is done.
  const Eigen::MatrixXd wrong = Eigen::MatrixXd::Zero(8, 7);
  pairs[3].C_gt = &wrong;
  EXPECT_THROW(model.loss(shapes, pairs, p.data()), gfm::InputError);
#else
  GTEST_SKIP() << "built without OpenMP";
#endif
}

TEST(GeomFmaps, FloatAndDoubleAgree) {
  const Family& f = family();
  GeomFmaps<double> md(tiny_config());
  GeomFmaps<float> mf(tiny_config());
  const std::vector<double> p = initial_params(md, 4);
  const std::vector<float> pf(p.begin(), p.end());
  const Eigen::MatrixXd C = ground_truth(0, 1, 8);
  std::vector<GeomFmaps<double>::Pair> pd(1);
  pd[0].source = 0, pd[0].target = 1, pd[0].C_gt = &C;
  std::vector<GeomFmaps<float>::Pair> pfl(1);
  pfl[0].source = 0, pfl[0].target = 1, pfl[0].C_gt = &C;
  const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1]};
  std::vector<double> gd(p.size(), 0.0);
  std::vector<float> gf(p.size(), 0.0f);
  const double ld = md.loss(shapes, pd, p.data(), gd.data());
  const double lf = mf.loss(shapes, pfl, pf.data(), gf.data());
  EXPECT_LT(std::abs(ld - lf) / ld, 1e-4);
  double num = 0, den = 0;
  for (size_t i = 0; i < gd.size(); ++i) {
    num += (gd[i] - gf[i]) * (gd[i] - gf[i]);
    den += gd[i] * gd[i];
  }
  EXPECT_LT(std::sqrt(num / den), 1e-4);
}

TEST(GeomFmaps, ModelFileRoundTrip) {
  const Family& f = family();
  test::TempDir dir;
  GeomFmaps<float> model(tiny_config());
  const std::vector<float> p = initial_params(model, 5);
  const Eigen::MatrixXd C = model.fmap(f.prepared[0], f.prepared[1], p.data());
  save_model(dir.file("m.gfm"), model.to_model_file(p.data()));
  const ModelFile file = load_model(dir.file("m.gfm"));
  GeomFmapsConfig cfg = config_from_json(file.config_json, file.path);
  cfg.network.kernel_seed = 999;  // kernels must come from the file, not from the seed
  GeomFmaps<float> loaded(cfg);
  std::vector<float> q;
  loaded.load_model_file(file, q);
  EXPECT_EQ(q, p);
  EXPECT_EQ((loaded.fmap(f.prepared[0], f.prepared[1], q.data()) - C).norm(), 0.0);
  // A network of other widths does not fit the file.
  GeomFmapsConfig other = tiny_config();
  other.network.widths = {8, 16, 64};
  GeomFmaps<float> wrong(other);
  EXPECT_THROW(wrong.load_model_file(file, q), InputError);
}

// Population statistics over one shape are that shape's own at every batch norm, so its
// features come out as with per-call statistics; over three shapes they differ. They go
// through a model file bit for bit, a file without them loads with none, one with some of
// them is refused, and the loss refuses them (inference only).
TEST(GeomFmaps, PopulationStatistics) {
  const Family& f = family();
  test::TempDir dir;
  GeomFmaps<double> model(tiny_config());
  const std::vector<double> p = initial_params(model, 9);
  const Matrix<double> own = model.features(f.prepared[0], p.data());
  EXPECT_FALSE(model.has_population());
  EXPECT_THROW(model.use_population(true), gfm::InternalError);
  model.estimate_population({&f.prepared[0]}, p.data());
  ASSERT_TRUE(model.has_population());
  EXPECT_EQ(model.population().size(), model.network().batch_norms().size());
  model.use_population(true);
  const Matrix<double> fixed = model.features(f.prepared[0], p.data());
  EXPECT_LT((fixed - own).cwiseAbs().maxCoeff(), 1e-9 * own.cwiseAbs().maxCoeff());
  std::vector<GeomFmaps<double>::Pair> pr(1);
  const Eigen::MatrixXd Cgt = ground_truth(0, 1, tiny_config().k);
  pr[0].source = 0, pr[0].target = 1, pr[0].C_gt = &Cgt;
  EXPECT_THROW(model.loss({&f.prepared[0], &f.prepared[1]}, pr, p.data()), gfm::InternalError);

  model.estimate_population({&f.prepared[0], &f.prepared[1], &f.prepared[2]}, p.data());
  model.use_population(true);
  const Matrix<double> pooled = model.features(f.prepared[0], p.data());
  EXPECT_GT((pooled - own).cwiseAbs().maxCoeff(), 1e-3 * own.cwiseAbs().maxCoeff());
  model.use_population(false);
  EXPECT_EQ((model.features(f.prepared[0], p.data()) - own).cwiseAbs().maxCoeff(), 0.0);

  GeomFmaps<float> fm(tiny_config());
  const std::vector<float> pf(p.begin(), p.end());
  fm.estimate_population({&f.prepared[0], &f.prepared[1]}, pf.data());
  save_model(dir.file("m.gfm"), fm.to_model_file(pf.data()));
  ModelFile file = load_model(dir.file("m.gfm"));
  GeomFmaps<float> loaded(tiny_config());
  std::vector<float> q;
  loaded.load_model_file(file, q);
  ASSERT_TRUE(loaded.has_population());
  for (size_t i = 0; i < fm.population().size(); ++i) EXPECT_EQ(loaded.population()[i], fm.population()[i]);
  fm.use_population(true);
  loaded.use_population(true);
  EXPECT_EQ((loaded.features(f.prepared[1], q.data()) - fm.features(f.prepared[1], pf.data())).norm(), 0.0f);
  ModelFile partial = file;
  partial.constants.erase(std::find_if(partial.constants.begin(), partial.constants.end(),
                                       [](const auto& c) { return c.first.find("/population") != std::string::npos; }));
  EXPECT_THROW(loaded.load_model_file(partial, q), InputError);
  ModelFile none = file;
  for (auto it = none.constants.begin(); it != none.constants.end();)
    it = it->first.find("/population") != std::string::npos ? none.constants.erase(it) : std::next(it);
  loaded.load_model_file(none, q);
  EXPECT_FALSE(loaded.has_population());
  ModelFile negative = file;
  for (auto& [name, m] : negative.constants)
    if (name.find("/population") != std::string::npos) m(1, 0) = -1.0;
  EXPECT_THROW(loaded.load_model_file(negative, q), InputError);
}

TEST(GeomFmaps, AdamDrivesTheLossDownOnATinyPair) {
  const Family& f = family();
  GeomFmaps<float> model(tiny_config());
  std::vector<float> p = initial_params(model, 6);
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C10 = ground_truth(1, 0, 8);
  const std::vector<const PreparedShape*> shapes = {&f.prepared[0], &f.prepared[1]};
  std::vector<GeomFmaps<float>::Pair> pairs(2);
  pairs[0].source = 0, pairs[0].target = 1, pairs[0].C_gt = &C01;
  pairs[1].source = 1, pairs[1].target = 0, pairs[1].C_gt = &C10;
  AdamOptions ao;
  ao.schedule = LrSchedule::exponential(1e-2, 1e-3, 200);
  Adam<float> adam(model.layout(), ao);
  std::vector<float> g(p.size());
  const double first = model.loss(shapes, pairs, p.data());
  double last = first;
  for (int step = 0; step < 200; ++step) {
    std::fill(g.begin(), g.end(), 0.0f);
    last = model.loss(shapes, pairs, p.data(), g.data());
    adam.step(p.data(), g.data(), p.size());
  }
  EXPECT_LT(last, 0.2 * first) << "first " << first << " last " << last;
}

}  // namespace
}  // namespace gfm::nn
