// Learned diffusion (nn/diffusion.h): against the heat equation's solution on the basis, the
// semigroup law, the adjoint of its backward, and central differences in double.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "gfm/mesh/primitives.h"
#include "gfm/nn/diffusion.h"
#include "gfm/spectral/shape.h"
#include "gradcheck.h"
#include "single_thread.h"

namespace gfm::nn {
namespace {

using namespace gfm::test;
using Mat = Matrix<double>;

// Two shapes with their bases: a sphere and a flat rectangle (different sizes, so that the
// stacked rows of a batch are not symmetric).
struct TwoShapes {
  Shape sphere, plane;
  DiffusionBasis<double> a, b;
  static Shape shape(const Mesh& m, int k) {
    ShapeOptions o;
    o.k = k;
    return make_shape(m, o);
  }
  TwoShapes()
      : sphere(shape(icosphere(2), 20)),
        plane(shape(grid_rectangle(9, 7, 1.0, 0.8), 16)),
        a(sphere.basis.evecs, sphere.mass, sphere.basis.evals, 16),
        b(plane.basis.evecs, plane.mass, plane.basis.evals, 12) {}
  std::vector<ShapeRows<double>> rows() const { return {{0, &a}, {a.rows(), &b}}; }
  Eigen::Index total_rows() const { return a.rows() + b.rows(); }
};

const TwoShapes& shapes() {
  static const TwoShapes s;
  return s;
}

struct Layer {
  ParamLayout layout;
  LearnedDiffusion<double> diffusion;
  std::vector<double> params;
  Layer(Eigen::Index channels, const std::vector<double>& times) {
    diffusion.declare(layout, "diffusion", channels);
    params.assign(layout.size(), 0.0);
    for (size_t c = 0; c < times.size(); ++c) params[diffusion.theta.offset + c] = times[c];
  }
};

TEST(LearnedDiffusion, AnEigenfunctionDecaysAsTheHeatEquationSays) {
  // The heat equation u_t = -Delta u takes phi_j to exp(-lambda_j t) phi_j; the basis holds phi_j
  // exactly, so the layer must too, whatever the shape.
  const TwoShapes& s = shapes();
  const std::vector<double> times = {0.0, 0.01, 0.1};
  Layer layer(3, times);
  for (const int j : {0, 3, 11}) {
    Mat x(s.total_rows(), 3);
    for (int c = 0; c < 3; ++c) {
      x.col(c).head(s.a.rows()) = s.a.Phi.col(j);
      x.col(c).tail(s.b.rows()) = s.b.Phi.col(j);
    }
    Mat y;
    layer.diffusion.forward(y, x, s.rows(), layer.params.data());
    for (int c = 0; c < 3; ++c) {
      const double da = std::exp(-s.a.evals(j) * times[c]), db = std::exp(-s.b.evals(j) * times[c]);
      EXPECT_LT((y.col(c).head(s.a.rows()) - da * x.col(c).head(s.a.rows())).norm(), 1e-9 * x.col(c).norm())
          << "sphere, function " << j << ", t " << times[c];
      EXPECT_LT((y.col(c).tail(s.b.rows()) - db * x.col(c).tail(s.b.rows())).norm(), 1e-9 * x.col(c).norm())
          << "plane, function " << j << ", t " << times[c];
    }
  }
  // The sphere's eigenvalues are l (l + 1) / R^2 in groups of 2l + 1: the decay rates of the
  // first group (l = 1) agree.
  EXPECT_NEAR(s.a.evals(1) / s.a.evals(3), 1.0, 1e-6);
  EXPECT_GT(s.a.evals(4) / s.a.evals(3), 2.5);  // l = 2: 6 / R^2 against 2 / R^2
}

TEST(LearnedDiffusion, DiffusingTwiceAddsTheTimes) {
  // Phi E(t1) Phi^T M Phi E(t2) Phi^T M = Phi E(t1 + t2) Phi^T M, since Phi^T M Phi = I.
  const TwoShapes& s = shapes();
  const Mat x = random_matrix<Mat>(s.total_rows(), 2, 3);
  Layer first(2, {0.02, 0.3}), second(2, {0.05, 0.0}), sum(2, {0.07, 0.3});
  Mat y1, y2, y;
  first.diffusion.forward(y1, x, s.rows(), first.params.data());
  second.diffusion.forward(y2, y1, s.rows(), second.params.data());
  sum.diffusion.forward(y, x, s.rows(), sum.params.data());
  EXPECT_LT((y2 - y).norm(), 1e-10 * y.norm());
}

TEST(LearnedDiffusion, BackwardIsTheAdjoint) {
  // <A x, w> = <x, A^T w> with A^T w the input gradient of backward (A = Phi E Phi^T M).
  const TwoShapes& s = shapes();
  Layer layer(4, {0.0, 0.01, 0.04, 0.5});
  const Mat x = random_matrix<Mat>(s.total_rows(), 4, 5), w = random_matrix<Mat>(s.total_rows(), 4, 6);
  Mat y, dx;
  layer.diffusion.forward(y, x, s.rows(), layer.params.data());
  layer.diffusion.backward(&dx, w, layer.params.data(), nullptr);
  EXPECT_NEAR(dot(y, w), dot(x, dx), 1e-12 * std::abs(dot(y, w)) + 1e-14);
}

TEST(LearnedDiffusion, GradientsByCentralDifferences) {
  SingleThread one;
  const TwoShapes& s = shapes();
  Layer layer(3, {0.005, 0.03, 0.2});
  Mat x = random_matrix<Mat>(s.total_rows(), 3, 7);
  const Mat R = random_matrix<Mat>(s.total_rows(), 3, 8);
  Mat y, dx;
  layer.diffusion.forward(y, x, s.rows(), layer.params.data());
  std::vector<double> g(layer.params.size(), 0.0);
  layer.diffusion.backward(&dx, R, layer.params.data(), g.data());
  auto loss = [&] {
    Mat out;
    layer.diffusion.forward(out, x, s.rows(), layer.params.data());
    return dot(R, out);
  };
  const Eigen::VectorXd num_t = numerical_gradient(loss, layer.params.data() + layer.diffusion.theta.offset, 3);
  const Eigen::VectorXd ana_t = Eigen::Map<const Eigen::VectorXd>(g.data() + layer.diffusion.theta.offset, 3);
  EXPECT_LT(relative_error(num_t, ana_t), 1e-7) << num_t.transpose() << " vs " << ana_t.transpose();
  EXPECT_TRUE((ana_t.array() != 0).all());
  const Eigen::VectorXd num_x = numerical_gradient(loss, x.data(), x.size());
  EXPECT_LT(relative_error(num_x, Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size())), 1e-7);
}

TEST(LearnedDiffusion, ANegativeTimeDiffusesAsZeroAndIsPulledBack) {
  const TwoShapes& s = shapes();
  const Mat x = random_matrix<Mat>(s.total_rows(), 1, 9), R = random_matrix<Mat>(s.total_rows(), 1, 10);
  Layer negative(1, {-0.3}), zero(1, {0.0}), positive(1, {1e-7});
  Mat yn, yz;
  negative.diffusion.forward(yn, x, s.rows(), negative.params.data());
  zero.diffusion.forward(yz, x, s.rows(), zero.params.data());
  EXPECT_TRUE(yn == yz);
  // Its derivative is the one at t = 0 (straight through), the limit from above: not 0.
  std::vector<double> gn(1, 0.0), gp(1, 0.0);
  negative.diffusion.backward(nullptr, R, negative.params.data(), gn.data());
  Mat yp;
  positive.diffusion.forward(yp, x, s.rows(), positive.params.data());
  positive.diffusion.backward(nullptr, R, positive.params.data(), gp.data());
  EXPECT_NE(gn[0], 0.0);
  EXPECT_NEAR(gn[0], gp[0], 1e-5 * std::abs(gp[0]));
}

TEST(LearnedDiffusion, FloatFollowsDouble) {
  const TwoShapes& s = shapes();
  const DiffusionBasis<float> af(s.sphere.basis.evecs, s.sphere.mass, s.sphere.basis.evals, 16);
  const DiffusionBasis<float> bf(s.plane.basis.evecs, s.plane.mass, s.plane.basis.evals, 12);
  const std::vector<ShapeRows<float>> rows = {{0, &af}, {af.rows(), &bf}};
  Layer layer(2, {0.01, 0.1});
  ParamLayout layout_f;
  LearnedDiffusion<float> diffusion_f;
  diffusion_f.declare(layout_f, "diffusion", 2);
  const std::vector<float> pf(layer.params.begin(), layer.params.end());
  const Mat x = random_matrix<Mat>(s.total_rows(), 2, 11);
  Mat y;
  Matrix<float> yf;
  layer.diffusion.forward(y, x, s.rows(), layer.params.data());
  diffusion_f.forward(yf, x.cast<float>(), rows, pf.data());
  EXPECT_LT((yf.cast<double>() - y).norm(), 1e-5 * y.norm());
}

TEST(LearnedDiffusion, RefusesRowsThatDoNotTileTheFeatures) {
  const TwoShapes& s = shapes();
  Layer layer(2, {0.0, 0.0});
  Mat y;
  const Mat x = Mat::Zero(s.total_rows(), 2);
  EXPECT_THROW(layer.diffusion.forward(y, Mat::Zero(s.total_rows() + 1, 2), s.rows(), layer.params.data()), InputError);
  EXPECT_THROW(layer.diffusion.forward(y, Mat::Zero(s.total_rows(), 3), s.rows(), layer.params.data()), InputError);
  EXPECT_THROW(layer.diffusion.forward(y, x, {{0, &s.a}, {s.a.rows() + 1, &s.b}}, layer.params.data()), InputError);
  EXPECT_THROW(layer.diffusion.forward(y, x, {{0, &s.a}, {s.a.rows(), nullptr}}, layer.params.data()), InputError);
  EXPECT_THROW(DiffusionBasis<double>(s.sphere.basis.evecs, s.sphere.mass, s.sphere.basis.evals, 21), InputError);
  EXPECT_THROW(DiffusionBasis<double>(s.sphere.basis.evecs, -s.sphere.mass, s.sphere.basis.evals, 4), InputError);
}

}  // namespace
}  // namespace gfm::nn
