// The DiffusionNet block (nn/diffusion_net.h) and the two layers it adds, bias and dropout:
// central differences in double over every weight and the input, dropout's masks.
#include <gtest/gtest.h>

#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "gfm/data/synth.h"
#include "gfm/mesh/primitives.h"
#include "gfm/nn/diffusion_net.h"
#include "gfm/spectral/descriptors.h"
#include "gfm/spectral/shape.h"
#include "gradcheck.h"
#include "single_thread.h"

namespace gfm::nn {
namespace {

using namespace gfm::test;
using Mat = Matrix<double>;

// A sphere and a plane, each with its basis and gradient operator, stacked in that order.
struct TwoSurfaces {
  Shape sphere, plane;
  DiffusionBasis<double> sphere_basis, plane_basis;
  GradientOperator<double> sphere_gradient, plane_gradient;
  static Shape shape(const Mesh& m) {
    ShapeOptions o;
    o.k = 12;
    return make_shape(m, o);
  }
  TwoSurfaces()
      : sphere(shape(icosphere(1))),
        plane(shape(grid_rectangle(5, 4, 1.0, 0.8))),
        sphere_basis(sphere.basis.evecs, sphere.mass, sphere.basis.evals, 10),
        plane_basis(plane.basis.evecs, plane.mass, plane.basis.evals, 8),
        sphere_gradient(vertex_gradient(sphere.mesh, tangent_frames(sphere.mesh))),
        plane_gradient(vertex_gradient(plane.mesh, tangent_frames(plane.mesh))) {}
  BatchOperators<double> ops() const {
    BatchOperators<double> o;
    o.diffusion = {{0, &sphere_basis}, {sphere_basis.rows(), &plane_basis}};
    o.gradient = {{0, &sphere_gradient}, {sphere_basis.rows(), &plane_gradient}};
    return o;
  }
  Eigen::Index rows() const { return sphere_basis.rows() + plane_basis.rows(); }
};

// Every diffusion time of a layout to step, 2 step, 3 step, ... (per tensor).
void set_diffusion_times(const ParamLayout& layout, std::vector<double>& p, double step) {
  for (const auto& spec : layout.specs())
    if (spec.name.size() > 5 && spec.name.compare(spec.name.size() - 5, 5, "/time") == 0)
      for (size_t i = 0; i < spec.ref.size(); ++i) p[spec.ref.offset + i] = step * static_cast<double>(i + 1);
}

TEST(DiffusionNetBlock, GradientsByCentralDifferences) {
  SingleThread one;
  const TwoSurfaces s;
  const BatchOperators<double> ops = s.ops();
  ParamLayout layout;
  DiffusionNetBlock<double> block;
  block.declare(layout, "block0", 4);
  std::vector<double> p(layout.size());
  std::mt19937_64 rng(3);
  init_params(layout, p.data(), rng);
  for (Eigen::Index c = 0; c < 4; ++c) p[block.diffusion.theta.offset + static_cast<size_t>(c)] = 0.002 * (c + 1);
  Mat x = random_matrix<Mat>(s.rows(), 4, 4);
  const Mat R = random_matrix<Mat>(s.rows(), 4, 5);
  const DropoutDraw draw{true, 77, {}};  // a fixed mask: the loss is a smooth function of the weights
  block.forward(x, ops, p.data(), draw);
  std::vector<double> g(p.size(), 0.0);
  Mat dx;
  block.backward(&dx, R, p.data(), g.data());
  auto loss = [&] { return dot(R, block.forward(x, ops, p.data(), draw)); };
  const Eigen::Index np = static_cast<Eigen::Index>(p.size());
  const Eigen::VectorXd num_p = numerical_gradient(loss, p.data(), np);
  const Eigen::Map<const Eigen::VectorXd> ana_p(g.data(), np);
  EXPECT_LT(relative_error(num_p, ana_p), 1e-6);
  // Every tensor receives a gradient (none is cut off from the loss).
  for (const auto& spec : layout.specs()) {
    double norm = 0;
    for (size_t i = 0; i < spec.ref.size(); ++i) norm += std::abs(g[spec.ref.offset + i]);
    EXPECT_GT(norm, 0) << spec.name;
  }
  const Eigen::VectorXd num_x = numerical_gradient(loss, x.data(), x.size());
  EXPECT_LT(relative_error(num_x, Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size())), 1e-6);
}

TEST(DiffusionNetBlock, AtInferenceDropoutIsOffAndTheSeedDoesNotMatter) {
  const TwoSurfaces s;
  ParamLayout layout;
  DiffusionNetBlock<double> block;
  block.declare(layout, "block0", 3);
  std::vector<double> p(layout.size());
  std::mt19937_64 rng(8);
  init_params(layout, p.data(), rng);
  const Mat x = random_matrix<Mat>(s.rows(), 3, 9);
  const Mat y1 = block.forward(x, s.ops(), p.data(), {false, 1, {}});
  const Mat y2 = block.forward(x, s.ops(), p.data(), {false, 2, {}});
  EXPECT_TRUE(y1 == y2);
  const Mat t1 = block.forward(x, s.ops(), p.data(), {true, 1, {}});
  const Mat t1_again = block.forward(x, s.ops(), p.data(), {true, 1, {}});
  const Mat t2 = block.forward(x, s.ops(), p.data(), {true, 2, {}});
  EXPECT_TRUE(t1 == t1_again);
  EXPECT_FALSE(t1 == t2);
  EXPECT_FALSE(t1 == y1);
}

TEST(Dropout, DropsAboutPAndKeepsTheMean) {
  Dropout<double> dropout;
  dropout.p = 0.3;
  const Mat x = Mat::Ones(200, 50);
  Mat y;
  dropout.forward(y, x, true, 12345);
  const double dropped = static_cast<double>((y.array() == 0).count()) / static_cast<double>(y.size());
  EXPECT_NEAR(dropped, 0.3, 0.02);  // 10,000 draws: a standard deviation of 0.005
  EXPECT_NEAR(y.mean(), 1.0, 0.03);
  EXPECT_TRUE(((y.array() == 0) || (y.array() - 1.0 / 0.7).abs() < 1e-15).all());
  // The backward pass uses the forward's mask.
  Mat dx;
  dropout.backward(&dx, x);
  EXPECT_TRUE(dx == y);
  dropout.p = 1.0;
  EXPECT_THROW(dropout.forward(y, x, true, 1), InputError);
}

TEST(Bias, AddsAShiftPerChannelAndSumsItsGradient) {
  ParamLayout layout;
  Bias<double> bias;
  bias.declare(layout, "lin", 3, 10);
  std::vector<double> p = {0.5, -1.0, 2.0}, g(3, 0.0);
  Mat x = Mat::Zero(4, 3);
  bias.forward(x, p.data());
  EXPECT_EQ(x(3, 2), 2.0);
  EXPECT_EQ(x(0, 1), -1.0);
  bias.backward(Mat::Ones(4, 3), g.data());
  EXPECT_EQ(g, std::vector<double>({4.0, 4.0, 4.0}));
  // PyTorch's bias start: uniform in +-1/sqrt(fan_in).
  std::vector<double> init(layout.size());
  std::mt19937_64 rng(1);
  init_params(layout, init.data(), rng);
  for (double v : init) EXPECT_LE(std::abs(v), 1.0 / std::sqrt(10.0));
  Mat wrong = Mat::Zero(2, 4);
  EXPECT_THROW(bias.forward(wrong, p.data()), InputError);
}

TEST(DiffusionNet, GradientsOfTheWholeNetwork) {
  SingleThread one;
  const TwoSurfaces s;
  const BatchOperators<double> ops = s.ops();
  DiffusionNetConfig config;
  config.in_features = 3;
  config.width = 4;
  config.blocks = 2;
  config.out_features = 5;
  ParamLayout layout;
  DiffusionNet<double> net(config, layout);
  std::vector<double> p(layout.size());
  std::mt19937_64 rng(21);
  init_params(layout, p.data(), rng);
  set_diffusion_times(layout, p, 0.001);  // times > 0, away from the kink of max(theta, 0)
  Mat x = random_matrix<Mat>(s.rows(), 3, 22);
  const Mat R = random_matrix<Mat>(s.rows(), 5, 23);
  const DropoutDraw draw{true, 5, {}};
  net.forward(x, ops, p.data(), draw);
  std::vector<double> g(p.size(), 0.0);
  Mat dx;
  net.backward(&dx, R, p.data(), g.data());
  auto loss = [&] { return dot(R, net.forward(x, ops, p.data(), draw)); };
  const Eigen::Index np = static_cast<Eigen::Index>(p.size());
  EXPECT_LT(relative_error(numerical_gradient(loss, p.data(), np), Eigen::Map<const Eigen::VectorXd>(g.data(), np)),
            1e-6);
  EXPECT_LT(relative_error(numerical_gradient(loss, x.data(), x.size()),
                           Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size())),
            1e-6);
}

TEST(DiffusionNet, OnWaveKernelSignaturesIgnoresARigidMotion) {
  // WKS, the basis, the mass and the gradient operators are all intrinsic or move with the
  // surface: a shape and its rotated, shifted copy get the same features.
  SynthOptions so;
  so.num_shapes = 2;
  so.num_test = 1;
  so.base_levels = 3;
  so.edge_length = 0.08;
  so.num_samples = 10;
  const Mesh mesh = make_synth_family(so)[0].mesh;
  Mesh moved = mesh;
  const Eigen::Matrix3d Rot = Eigen::AngleAxisd(2.1, Eigen::Vector3d(0.3, -1.0, 0.5).normalized()).toRotationMatrix();
  moved.V = (mesh.V * Rot.transpose()).rowwise() + Eigen::RowVector3d(1.0, 2.0, -3.0);
  ShapeOptions o;
  o.k = 30;
  const Shape a = make_shape(mesh, o), b = make_shape(moved, o);
  const SurfaceOperators<double> oa(a, 24), ob(b, 24);
  DiffusionNetConfig config;
  config.in_features = 16;
  config.width = 8;
  config.blocks = 2;
  config.out_features = 6;
  ParamLayout layout;
  DiffusionNet<double> net(config, layout);
  std::vector<double> p(layout.size());
  std::mt19937_64 rng(31);
  init_params(layout, p.data(), rng);
  set_diffusion_times(layout, p, 0.002);
  const Mat wa = wave_kernel_signature(a.basis, 16), wb = wave_kernel_signature(b.basis, 16);
  ASSERT_LT((wa - wb).norm(), 1e-8 * wa.norm());
  const Mat ya = net.forward(wa, stack<double>({&oa}), p.data(), {});
  const Mat yb = net.forward(wb, stack<double>({&ob}), p.data(), {});
  EXPECT_LT((ya - yb).norm(), 1e-7 * ya.norm());
  // xyz input is not invariant: the same network on the coordinates tells the copies apart.
  DiffusionNetConfig xyz = config;
  xyz.in_features = 3;
  ParamLayout layout3;
  DiffusionNet<double> net3(xyz, layout3);
  std::vector<double> p3(layout3.size());
  init_params(layout3, p3.data(), rng);
  const Mat za = net3.forward(mesh.V * (1.0 / std::sqrt(surface_area(mesh))), stack<double>({&oa}), p3.data(), {});
  const Mat zb = net3.forward(moved.V * (1.0 / std::sqrt(surface_area(moved))), stack<double>({&ob}), p3.data(), {});
  EXPECT_GT((za - zb).norm(), 1e-3 * za.norm());
}

}  // namespace
}  // namespace gfm::nn
