// Spatial gradient features (nn/gradient_features.h): the squared gradient of a linear
// function, invariance to the tangent frames, and central differences in double.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "gfm/mesh/primitives.h"
#include "gfm/nn/gradient_features.h"
#include "gradcheck.h"
#include "single_thread.h"

namespace gfm::nn {
namespace {

using namespace gfm::test;
using Mat = Matrix<double>;

struct Block {
  ParamLayout layout;
  SpatialGradientFeatures<double> features;
  std::vector<double> params;
  explicit Block(Eigen::Index channels, std::uint64_t seed = 1) {
    features.declare(layout, "grad", channels);
    params.resize(layout.size());
    std::mt19937_64 rng(seed);
    init_params(layout, params.data(), rng);
  }
};

// The frames of a mesh, each turned about its normal by its own random angle.
TangentFrames turned(const TangentFrames& t, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> angle(0, 2 * M_PI);
  TangentFrames r = t;
  for (Eigen::Index i = 0; i < t.e1.rows(); ++i) {
    const double a = angle(rng);
    r.e1.row(i) = std::cos(a) * t.e1.row(i) + std::sin(a) * t.e2.row(i);
    r.e2.row(i) = -std::sin(a) * t.e1.row(i) + std::cos(a) * t.e2.row(i);
  }
  return r;
}

TEST(SpatialGradientFeatures, WithTheIdentityMapGiveTheSquaredGradient) {
  // A = I: y = tanh(|grad x_c|^2), and the gradient of a linear function a . p of a plane is a.
  const Mesh m = grid_rectangle(6, 4, 1.0, 0.7);
  const GradientOperator<double> g(vertex_gradient(m, tangent_frames(m)));
  Block b(2);
  auto Ar = view(b.params.data(), b.features.A_re);
  Ar.setIdentity();
  view(b.params.data(), b.features.A_im).setZero();
  Mat x(m.num_vertices(), 2);
  x.col(0) = m.V * Eigen::Vector3d(0.6, 0.2, 0);
  x.col(1) = m.V * Eigen::Vector3d(-0.3, 1.1, 0);
  Mat y;
  b.features.forward(y, x, {{0, &g}}, b.params.data());
  for (Eigen::Index i = 0; i < y.rows(); ++i) {
    EXPECT_NEAR(y(i, 0), std::tanh(0.36 + 0.04), 1e-9);
    EXPECT_NEAR(y(i, 1), std::tanh(0.09 + 1.21), 1e-9);
  }
}

TEST(SpatialGradientFeatures, DoNotDependOnTheTangentFrames) {
  const Mesh sphere = icosphere(2), plane = grid_rectangle(5, 5, 1, 1);
  const TangentFrames ts = tangent_frames(sphere), tp = tangent_frames(plane);
  const GradientOperator<double> gs(vertex_gradient(sphere, ts)), gp(vertex_gradient(plane, tp));
  const GradientOperator<double> gs_turned(vertex_gradient(sphere, turned(ts, 3)));
  const GradientOperator<double> gp_turned(vertex_gradient(plane, turned(tp, 4)));
  // The turned operators differ...
  ASSERT_GT(Eigen::MatrixXd(gs.x - gs_turned.x).norm(), 0.1 * Eigen::MatrixXd(gs.x).norm());
  Block b(5);
  const Eigen::Index n = sphere.num_vertices() + plane.num_vertices();
  const Mat x = random_matrix<Mat>(n, 5, 5);
  Mat y, y_turned;
  b.features.forward(y, x, {{0, &gs}, {sphere.num_vertices(), &gp}}, b.params.data());
  b.features.forward(y_turned, x, {{0, &gs_turned}, {sphere.num_vertices(), &gp_turned}}, b.params.data());
  // ... the features do not.
  EXPECT_LT((y - y_turned).norm(), 1e-10 * y.norm());
  EXPECT_GT(y.cwiseAbs().maxCoeff(), 0.1);
}

TEST(SpatialGradientFeatures, GradientsByCentralDifferences) {
  SingleThread one;
  const Mesh sphere = icosphere(1), plane = grid_rectangle(4, 3, 1, 0.8);
  const GradientOperator<double> gs(vertex_gradient(sphere, tangent_frames(sphere)));
  const GradientOperator<double> gp(vertex_gradient(plane, tangent_frames(plane)));
  const std::vector<GradientRows<double>> rows = {{0, &gs}, {sphere.num_vertices(), &gp}};
  Block b(3, 7);
  const Eigen::Index n = sphere.num_vertices() + plane.num_vertices();
  Mat x = 0.3 * random_matrix<Mat>(n, 3, 8);  // small enough that tanh is not saturated
  const Mat R = random_matrix<Mat>(n, 3, 9);
  Mat y, dx;
  b.features.forward(y, x, rows, b.params.data());
  std::vector<double> g(b.params.size(), 0.0);
  b.features.backward(&dx, R, b.params.data(), g.data());
  auto loss = [&] {
    Mat out;
    b.features.forward(out, x, rows, b.params.data());
    return dot(R, out);
  };
  const Eigen::Index np = static_cast<Eigen::Index>(b.params.size());
  const Eigen::VectorXd num_p = numerical_gradient(loss, b.params.data(), np);
  EXPECT_LT(relative_error(num_p, Eigen::Map<const Eigen::VectorXd>(g.data(), np)), 1e-7);
  const Eigen::VectorXd num_x = numerical_gradient(loss, x.data(), x.size());
  EXPECT_LT(relative_error(num_x, Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size())), 1e-7);
  EXPECT_GT(dx.norm(), 0);
}

TEST(SpatialGradientFeatures, FloatFollowsDouble) {
  const Mesh m = icosphere(2);
  const VertexGradient vg = vertex_gradient(m, tangent_frames(m));
  const GradientOperator<double> g(vg);
  const GradientOperator<float> gf(vg);
  Block b(4, 11);
  ParamLayout layout_f;
  SpatialGradientFeatures<float> features_f;
  features_f.declare(layout_f, "grad", 4);
  const std::vector<float> pf(b.params.begin(), b.params.end());
  const Mat x = random_matrix<Mat>(m.num_vertices(), 4, 12);
  Mat y;
  Matrix<float> yf;
  b.features.forward(y, x, {{0, &g}}, b.params.data());
  features_f.forward(yf, x.cast<float>(), {{0, &gf}}, pf.data());
  EXPECT_LT((yf.cast<double>() - y).norm(), 1e-5 * y.norm());
}

TEST(SpatialGradientFeatures, RefuseRowsThatDoNotTileTheFeatures) {
  const Mesh m = grid_rectangle(2, 2, 1, 1);
  const GradientOperator<double> g(vertex_gradient(m, tangent_frames(m)));
  Block b(2);
  Mat y;
  EXPECT_THROW(b.features.forward(y, Mat::Zero(m.num_vertices() + 1, 2), {{0, &g}}, b.params.data()), InputError);
  EXPECT_THROW(b.features.forward(y, Mat::Zero(m.num_vertices(), 3), {{0, &g}}, b.params.data()), InputError);
  EXPECT_THROW(b.features.forward(y, Mat::Zero(m.num_vertices(), 2), {{1, &g}}, b.params.data()), InputError);
}

}  // namespace
}  // namespace gfm::nn
