// GeomFmaps with the DiffusionNet backbone (nn/backbone.h): its configuration's JSON, the
// gradient of the whole model by central differences in double, the invariance of
// intrinsic inputs to a rigid motion, dropout, the model file and two processes.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "geomfmaps_family.h"
#include "gfm/nn/geomfmaps.h"
#include "test_util.h"
#include "two_processes.h"

namespace gfm::nn {
namespace {

using namespace geomfmaps_test;

TEST(GeomFmapsDiffusion, ConfigurationJsonHoldsItsBackbonesFieldsOnly) {
  const nlohmann::json kp = nlohmann::json::parse(config_to_json(GeomFmapsConfig()));
  // A KPConv configuration is written as before there were backbones: the same text.
  EXPECT_EQ(config_to_json(GeomFmapsConfig()),
            R"({"conv_limits":[],"dl":0.03,"in_features":4,"k":30,"kernel_seed":1,"kernel_size":15,"lambda":0.001,)"
            R"("orient":0.0,"orient_features":16,"out_features":128,"pool_limits":[],"widths":[32,64,128,256,512]})");
  std::set<std::string> keys;
  for (auto it = kp.begin(); it != kp.end(); ++it) keys.insert(it.key());
  EXPECT_EQ(keys, (std::set<std::string>{"widths", "in_features", "out_features", "kernel_size", "kernel_seed", "dl",
                                         "k", "lambda", "orient", "orient_features", "conv_limits", "pool_limits"}));

  GeomFmapsConfig c = diffusion_config(InputType::Hks);
  c.diffusion.dropout = 0.25;
  const std::string text = config_to_json(c);
  const nlohmann::json j = nlohmann::json::parse(text);
  EXPECT_EQ(j.at("backbone"), "diffusionnet");
  EXPECT_EQ(j.at("input"), "hks");
  EXPECT_FALSE(j.contains("widths"));
  const GeomFmapsConfig back = config_from_json(text, "test");
  EXPECT_EQ(back.backbone, BackboneType::DiffusionNet);
  EXPECT_EQ(back.diffusion.input, InputType::Hks);
  EXPECT_EQ(back.diffusion.eigs, 16);
  EXPECT_EQ(back.diffusion.blocks, 2);
  EXPECT_EQ(back.diffusion.dropout, 0.25);
  EXPECT_EQ(config_to_json(back), text);

  const auto refused = [](const std::string& json, const std::string& what) {
    try {
      (void)config_from_json(json, "model.json");
      ADD_FAILURE() << "accepted " << json;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  refused(R"({"backbone": "diffusionnet", "widths": [8, 16]})", "field 'widths' is not one of the diffusionnet");
  refused(R"({"input": "wks"})", "field 'input' is not one of the kpconv");
  refused(R"({"backbone": "pointnet"})", "\"kpconv\" or \"diffusionnet\"");
  refused(R"({"backbone": "diffusionnet", "input": "rgb"})", "\"wks\", \"hks\" or \"xyz\"");
  refused(R"({"backbone": "diffusionnet", "dropout": 1.0})", "'dropout' must be in [0, 1)");
  refused(R"({"backbone": "diffusionnet", "diffusion_eigs": 2})", "'diffusion_eigs' must be from 3");
  const std::vector<std::string> names = config_field_names();
  for (const char* key : {"backbone", "input", "diffusion_blocks", "widths", "k"})
    EXPECT_EQ(std::count(names.begin(), names.end(), key), 1) << key;
}

TEST(GeomFmapsDiffusion, PreparedShapesReadEveryVertex) {
  const Family& f = family();
  const GeomFmapsConfig c = diffusion_config();
  const PreparedShape p = prepare_shape<double>(f.shapes[0], c);
  const Shape& s = f.shapes[0];
  EXPECT_EQ(p.size(), s.num_vertices());
  EXPECT_TRUE(p.pyramid.levels.empty());
  ASSERT_NE(p.surface<double>(), nullptr);
  EXPECT_EQ(p.surface<float>(), nullptr);
  EXPECT_EQ(p.surface<double>()->features.cols(), 8);
  EXPECT_EQ(p.surface<double>()->operators.basis.k(), 16);
  // The projection is (M Phi)^T itself: Phi's own coefficients are the identity.
  const Eigen::MatrixXd I = p.sub.MPhi_sub.transpose() * p.sub.Phi_sub;
  EXPECT_LT((I - Eigen::MatrixXd::Identity(8, 8)).norm(), 1e-9);
  // A basis too small for the diffusion is refused by name.
  GeomFmapsConfig big = c;
  big.diffusion.eigs = s.basis.size() + 1;
  try {
    (void)prepare_shape(s, big);
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("diffusion_eigs = 21"), std::string::npos) << e.what();
  }
  // A shape prepared for the other backbone, or in the other precision, is refused by the model.
  GeomFmaps<double> model(c);
  const std::vector<double> params = initial_params(model, 1);
  const PreparedShape kp = prepare_shape<double>(s, tiny_config());
  const PreparedShape single = prepare_shape<float>(s, c);
  EXPECT_THROW(model.features(kp, params.data()), InputError);
  EXPECT_THROW(model.features(single, params.data()), InputError);
  GeomFmaps<double> kpconv(tiny_config());
  EXPECT_THROW(kpconv.features(p, initial_params(kpconv, 1).data()), InputError);
}

TEST(GeomFmapsDiffusion, GradientOfTheWholeModelByCentralDifferences) {
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8), C12 = ground_truth(1, 2, 8);
  std::vector<GeomFmaps<double>::Pair> pairs(3);
  pairs[0] = {0, 1, &C01}, pairs[1] = {2, 1, &C21}, pairs[2] = {1, 2, &C12};
  for (const double orient : {0.0, 1.0}) {
    GeomFmapsConfig c = diffusion_config();
    c.orient = orient;
    c.orient_features = 4;
    const std::vector<PreparedShape> with = prepared(c);
    const std::vector<const PreparedShape*> s3 = {&with[0], &with[1], &with[2]};
    GeomFmaps<double> model(c);
    std::vector<double> p = initial_params(model, 11);
    lift_times(model, p);
    for (const std::optional<std::uint64_t> dropout :
         {std::optional<std::uint64_t>(), std::optional<std::uint64_t>(5)}) {
      const SingleThread one;
      std::vector<double> g(p.size(), 0.0);
      (void)model.loss(s3, pairs, p.data(), g.data(), nullptr, nullptr, dropout);
      for (std::uint64_t seed : {1, 2})
        EXPECT_LT(directional_gradient_gap(model, s3, pairs, p, g, seed, nullptr, dropout), 1e-6)
            << "orient " << orient << ", dropout " << dropout.has_value() << ", direction " << seed;
    }
  }
}

TEST(GeomFmapsDiffusion, DropoutOnlyInTrainingAndAsItsSeedSays) {
  const std::vector<PreparedShape> prep = prepared(diffusion_config());
  const std::vector<const PreparedShape*> shapes = {&prep[0], &prep[1]};
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8);
  const std::vector<GeomFmaps<double>::Pair> pairs = {{0, 1, &C01}};
  GeomFmaps<double> model(diffusion_config());
  const std::vector<double> p = initial_params(model, 2);
  const double off = model.loss(shapes, pairs, p.data());
  EXPECT_EQ(model.loss(shapes, pairs, p.data()), off);
  const double a = model.loss(shapes, pairs, p.data(), nullptr, nullptr, nullptr, 7);
  EXPECT_NE(a, off);
  EXPECT_EQ(model.loss(shapes, pairs, p.data(), nullptr, nullptr, nullptr, 7), a);
  EXPECT_NE(model.loss(shapes, pairs, p.data(), nullptr, nullptr, nullptr, 8), a);
  // The map of a test pair has no dropout.
  const Eigen::MatrixXd C = model.fmap(prep[0], prep[1], p.data());
  EXPECT_EQ(model.fmap(prep[0], prep[1], p.data()), C);
}

// On WKS the features of a shape do not change when it is turned and moved: the input is
// the basis's, and the gradient features do not depend on the frames that the motion turns.
// On xyz they do (the test can fail), unless the loss is given the rotation back.
TEST(GeomFmapsDiffusion, IntrinsicInputIgnoresARigidMotion) {
  const Shape& s = family().shapes[1];
  const Eigen::Matrix3d R =
      (Eigen::AngleAxisd(0.9, Eigen::Vector3d(1, 2, 3).normalized()) * Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  const Eigen::MatrixXd moved = (s.mesh.V * R.transpose()).rowwise() + Eigen::RowVector3d(0.3, -1.0, 2.0);
  for (const InputType input : {InputType::Wks, InputType::Hks, InputType::Xyz}) {
    const GeomFmapsConfig c = diffusion_config(input);
    GeomFmaps<double> model(c);
    const std::vector<double> p = initial_params(model, 4);
    const Matrix<double> F = model.features(prepare_shape<double>(s, c), p.data());
    const Matrix<double> G = model.features(prepare_shape<double>(s, moved, c), p.data());
    const double gap = (F - G).norm() / F.norm();
    if (input == InputType::Xyz)
      EXPECT_GT(gap, 1e-2);
    else
      EXPECT_LT(gap, 1e-10) << enum_name(input);
  }
}

// The faces are wound outwards before the frames are made: a file that lists every face the
// other way round gives the same features (the gradient features' sign follows the normals).
TEST(GeomFmapsDiffusion, TheFilesWindingDoesNotMatter) {
  const Shape& s = family().shapes[0];
  Shape reversed = s;
  reversed.mesh.F.col(1).swap(reversed.mesh.F.col(2));
  const GeomFmapsConfig c = diffusion_config();
  GeomFmaps<double> model(c);
  const std::vector<double> p = initial_params(model, 6);
  EXPECT_EQ(model.features(prepare_shape<double>(reversed, c), p.data()),
            model.features(prepare_shape<double>(s, c), p.data()));
}

// With xyz input a rotation given to the loss turns the input, as preparing the turned shape
// does; the rest of the network does not see it.
TEST(GeomFmapsDiffusion, ARotationGivenToTheLossTurnsXyzInput) {
  const GeomFmapsConfig c = diffusion_config(InputType::Xyz);
  const Family& f = family();
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Eigen::Vector3d(1, -1, 2).normalized()).toRotationMatrix();
  const std::vector<PreparedShape> plain = prepared(c);
  std::vector<PreparedShape> turned;
  for (const Shape& s : f.shapes) turned.push_back(prepare_shape<double>(s, s.mesh.V * R.transpose(), c));
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8);
  const std::vector<GeomFmaps<double>::Pair> pairs = {{0, 1, &C01}, {2, 1, &C21}};
  GeomFmaps<double> model(c);
  const std::vector<double> p = initial_params(model, 8);
  const std::vector<Eigen::Matrix3d> rot(3, R);
  const double by_loss = model.loss({&plain[0], &plain[1], &plain[2]}, pairs, p.data(), nullptr, &rot);
  const double by_shape = model.loss({&turned[0], &turned[1], &turned[2]}, pairs, p.data());
  const double unturned = model.loss({&plain[0], &plain[1], &plain[2]}, pairs, p.data());
  EXPECT_LT(std::abs(by_loss - by_shape), 1e-10 * by_shape);
  EXPECT_GT(std::abs(by_loss - unturned), 1e-6 * unturned);  // the rotation does reach the input
}

TEST(GeomFmapsDiffusion, ModelFileOfVersionTwoRoundTrips) {
  const test::TempDir dir;
  const GeomFmapsConfig c = diffusion_config();
  GeomFmaps<float> model(c);
  std::vector<float> p = initial_params(model, 9);
  const std::string path = (dir.path / "m.gfm").string();
  save_model(path, model.to_model_file(p.data()));
  const ModelFile file = load_model(path);
  EXPECT_EQ(file.version, 2u);
  GeomFmaps<float> kpconv(tiny_config());
  const std::string kp_path = (dir.path / "kp.gfm").string();
  save_model(kp_path, kpconv.to_model_file(initial_params(kpconv, 9).data()));
  EXPECT_EQ(load_model(kp_path).version, 1u);  // as before there were backbones
  const GeomFmapsConfig back = config_from_json(file.config_json, path);
  GeomFmaps<float> loaded(back);
  std::vector<float> q;
  loaded.load_model_file(file, q);
  EXPECT_EQ(q, p);
  const PreparedShape a = prepare_shape(family().shapes[0], back), b = prepare_shape(family().shapes[2], back);
  EXPECT_EQ(loaded.fmap(a, b, q.data()), model.fmap(a, b, p.data()));
  EXPECT_FALSE(loaded.has_population());
  // A DiffusionNet configuration in a version-1 file is refused as damaged.
  ModelFile old = file;
  old.version = 1;
  EXPECT_THROW(loaded.load_model_file(old, q), InputError);
}

// Two processes (threads), each running half of the batch's shapes with dropout on: the masks
// follow each shape's place in the whole batch, so the loss is the whole batch's, and the
// gradients add up to the whole batch's.
TEST(GeomFmapsDiffusion, DataParallelWithDropoutIsTheWholeBatch) {
  const std::vector<PreparedShape> prep = prepared(diffusion_config());
  const std::vector<const PreparedShape*> shapes = {&prep[0], &prep[1], &prep[2], &prep[0]};
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8), C12 = ground_truth(1, 2, 8);
  std::vector<GeomFmaps<double>::Pair> pairs(3);
  pairs[0] = {0, 1, &C01}, pairs[1] = {2, 1, &C21}, pairs[2] = {1, 2, &C12};
  GeomFmaps<double> whole(diffusion_config()), model0(diffusion_config()), model1(diffusion_config());
  GeomFmaps<double>* rank_model[2] = {&model0, &model1};
  const std::vector<double> p = initial_params(whole, 3);
  test::TwoProcesses procs;
  GeomFmaps<double>::DataParallel dp[2];
  for (int r = 0; r < 2; ++r) {
    dp[r].sum = procs.sum(r);
    for (size_t s = 0; s < shapes.size(); ++s) dp[r].owned.push_back(static_cast<char>(s % 2 == size_t(r)));
  }
  std::vector<double> g_whole(p.size(), 0.0), g[2];
  double l[2];
  const double l_whole = whole.loss(shapes, pairs, p.data(), g_whole.data(), nullptr, nullptr, 17);
  procs.run([&](int r) {
    const SingleThread one;
    g[r].assign(p.size(), 0.0);
    l[r] = rank_model[r]->loss(shapes, pairs, p.data(), g[r].data(), nullptr, &dp[r], 17);
  });
  EXPECT_EQ(l[0], l[1]);
  EXPECT_LT(std::abs(l[0] - l_whole), 1e-12 * l_whole);
  EXPECT_LT(summed_gap(g[0], g[1], g_whole), 1e-10);
}

// The weights and their gradients live in plain buffers (a std::vector, a model file's), at
// whatever address the heap gives: the loss and the gradient must not depend on it. They did
// once (a bias's sum added straight into the gradient buffer, whose first entries before an
// aligned address Eigen summed another way), and a resumed run then parted from the
// uninterrupted one by a rounding.
TEST(GeomFmapsDiffusion, LossAndGradientDoNotDependOnWhereTheBuffersLie) {
  std::vector<PreparedShape> prep;
  for (const Shape& s : family().shapes) prep.push_back(prepare_shape<float>(s, diffusion_config()));
  const std::vector<const PreparedShape*> shapes = {&prep[0], &prep[1], &prep[2]};
  const Eigen::MatrixXd C01 = ground_truth(0, 1, 8), C21 = ground_truth(2, 1, 8);
  const std::vector<GeomFmaps<float>::Pair> pairs = {{0, 1, &C01}, {2, 1, &C21}};
  GeomFmaps<float> model(diffusion_config());
  const std::vector<float> p = initial_params(model, 3);
  const size_t n = p.size();
  double first_loss = 0;
  std::vector<float> first_grad;
  for (const size_t shift : {0, 1, 2, 3, 5, 7}) {
    std::vector<float> params(n + 8, 0.f), grads(n + 8, 0.f);
    std::copy(p.begin(), p.end(), params.begin() + static_cast<std::ptrdiff_t>(shift));
    const double loss = model.loss(shapes, pairs, params.data() + shift, grads.data() + (7 - shift), nullptr, nullptr,
                                   std::uint64_t(3));
    const std::vector<float> g(grads.begin() + static_cast<std::ptrdiff_t>(7 - shift),
                               grads.begin() + static_cast<std::ptrdiff_t>(7 - shift + n));
    if (shift == 0) {
      first_loss = loss, first_grad = g;
      continue;
    }
    EXPECT_EQ(loss, first_loss) << "shift " << shift;
    EXPECT_EQ(g, first_grad) << "shift " << shift;
  }
}

}  // namespace
}  // namespace gfm::nn
