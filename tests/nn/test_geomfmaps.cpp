// The whole learned model on small synthetic shapes: batch loss and its gradient, model
// files, configuration JSON, and training that drives the loss down.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "geomfmaps_family.h"
#include "gfm/data/synth.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/nn/optim.h"
#include "gradcheck.h"
#include "single_thread.h"
#include "test_util.h"

namespace gfm::nn {
namespace {

using namespace geomfmaps_test;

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
