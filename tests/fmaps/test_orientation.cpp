#include "gfm/fmaps/orientation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "gfm/mesh/orientation.h"
#include "gfm/mesh/primitives.h"

using namespace gfm;
using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;

namespace {

// X_f from its definition with explicit geometry: per triangle, the unit normal n, the
// gradients grad h = sum_c h(p_c) n x e_c / (2 |T|) (e_c the edge opposite corner c, wound
// with the face) and the integral of phi_i, |T| / 3 times its corner sum.
Mat operator_by_geometry(const Mesh& mesh, const Mat& Phi, const Vec& f) {
  const int k = static_cast<int>(Phi.cols());
  Mat X = Mat::Zero(k, k);
  for (int t = 0; t < mesh.num_faces(); ++t) {
    Eigen::Vector3d p[3];
    for (int c = 0; c < 3; ++c) p[c] = mesh.V.row(mesh.F(t, c)).transpose();
    const Eigen::Vector3d cr = (p[1] - p[0]).cross(p[2] - p[0]);
    const double area = 0.5 * cr.norm();
    const Eigen::Vector3d n = cr.normalized();
    auto grad = [&](auto value) {
      Eigen::Vector3d gsum = Eigen::Vector3d::Zero();
      for (int c = 0; c < 3; ++c) gsum += value(mesh.F(t, c)) * n.cross(p[(c + 2) % 3] - p[(c + 1) % 3]);
      return Eigen::Vector3d(gsum / (2 * area));
    };
    const Eigen::Vector3d rotated = n.cross(grad([&](int v) { return f(v); }));
    for (int j = 0; j < k; ++j) {
      const double dot = rotated.dot(grad([&](int v) { return Phi(v, j); }));
      for (int i = 0; i < k; ++i) {
        const double integral = area / 3 * (Phi(mesh.F(t, 0), i) + Phi(mesh.F(t, 1), i) + Phi(mesh.F(t, 2), i));
        X(i, j) += integral * dot;
      }
    }
  }
  return X;
}

Mesh bumpy_sphere() {
  Mesh m = icosphere(2);
  for (int v = 0; v < m.num_vertices(); ++v) {
    const Eigen::Vector3d p = m.V.row(v).transpose();
    m.V.row(v) *= 1.0 + 0.2 * std::sin(3 * p.x()) * std::cos(2 * p.y()) + 0.1 * p.z();
  }
  return m;
}

Mat smooth_functions(const Mesh& m, int k) {
  Mat Phi(m.num_vertices(), k);
  for (int v = 0; v < m.num_vertices(); ++v) {
    const Eigen::Vector3d p = m.V.row(v).transpose();
    for (int j = 0; j < k; ++j) Phi(v, j) = std::cos((j + 1) * p.x() + 0.5 * j * p.y()) + 0.3 * j * p.z() * p.x();
  }
  return Phi;
}

}  // namespace

TEST(OrientationOperators, AgreeWithTheGeometricDefinition) {
  const Mesh m = bumpy_sphere();
  const Mat Phi = smooth_functions(m, 6);
  const Vec f = m.V.col(0).array().square() + m.V.col(1).array() * m.V.col(2).array();
  const OrientationOperators ops(m, Phi, Eigen::VectorXi::Ones(m.num_faces()));
  const Mat X = ops.of(f), ref = operator_by_geometry(m, Phi, f);
  EXPECT_LT((X - ref).cwiseAbs().maxCoeff(), 1e-12 * ref.cwiseAbs().maxCoeff());
  EXPECT_GT(ref.cwiseAbs().maxCoeff(), 1e-3);
}

TEST(OrientationOperators, FlatGridAnalytic) {
  // In the z = 0 plane wound counter-clockwise about +z: n x grad x = y-hat, so the operator of
  // f = x takes g = y to 1 and g = x or 1 to 0; X(i, j) = integral of phi_i times that.
  const Mesh m = grid_rectangle(6, 4, 1.5, 1.0);
  Mat Phi(m.num_vertices(), 3);
  Phi.col(0).setOnes();
  Phi.col(1) = m.V.col(0);
  Phi.col(2) = m.V.col(1);
  const OrientationOperators ops(m, Phi, Eigen::VectorXi::Ones(m.num_faces()));
  const Mat X = ops.of(m.V.col(0));
  const double area = 1.5, integral_x = 1.5 * 1.5 / 2, integral_y = 1.5 / 2;  // integrals of 1, x, y
  Mat expected = Mat::Zero(3, 3);
  expected.col(2) << area, integral_x, integral_y;
  EXPECT_LT((X - expected).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(OrientationOperators, AReflectionNegatesThem) {
  // The mirror image (x -> -x), wound outwards again, carries the same functions at the same
  // vertices: each operator changes sign. Winding the mirror's faces with orient_faces gives
  // the same result as reversing them by hand.
  const Mesh m = bumpy_sphere();
  Mesh mirror = m;
  mirror.V.col(0) *= -1;  // same faces: now wound inwards
  const Mat Phi = smooth_functions(m, 5);
  const Vec f = m.V.col(1) + 0.5 * m.V.col(0).cwiseProduct(m.V.col(2));
  const FaceOrientation o = orient_faces(mirror);
  EXPECT_EQ(o.pieces_inverted, 1);
  EXPECT_EQ(o.faces_reversed, mirror.num_faces());
  const Mat X = OrientationOperators(m, Phi, orient_faces(m).sign).of(f);
  const Mat Xm = OrientationOperators(mirror, Phi, o.sign).of(f);
  EXPECT_LT((X + Xm).cwiseAbs().maxCoeff(), 1e-12 * X.cwiseAbs().maxCoeff());
}

TEST(OrientationOperators, LinearInTheFunction) {
  const Mesh m = bumpy_sphere();
  const Mat Phi = smooth_functions(m, 4);
  const OrientationOperators ops(m, Phi, Eigen::VectorXi::Ones(m.num_faces()));
  const Vec f = m.V.col(0), g = m.V.col(1).array().square();
  EXPECT_LT((ops.of(2 * f - 3 * g) - (2 * ops.of(f) - 3 * ops.of(g))).cwiseAbs().maxCoeff(), 1e-12);
  // Constant functions have no gradient.
  EXPECT_LT(ops.of(Vec::Constant(m.num_vertices(), 4.0)).cwiseAbs().maxCoeff(), 1e-14);
  const auto all = ops.of_columns(Phi);
  ASSERT_EQ(all.size(), 4u);
  EXPECT_EQ((all[2] - ops.of(Phi.col(2))).cwiseAbs().maxCoeff(), 0.0);
}

TEST(SpectralOrientation, IsTheOperatorOfTheExpandedFunction) {
  const Mesh m = bumpy_sphere();
  const Mat Phi = smooth_functions(m, 5);
  const Eigen::VectorXi sign = Eigen::VectorXi::Ones(m.num_faces());
  const SpectralOrientation spec(m, Phi, sign);
  ASSERT_EQ(spec.k(), 5);
  const Vec a = (Vec(5) << 0.3, -1.0, 2.0, 0.5, -0.7).finished();
  const Mat direct = OrientationOperators(m, Phi, sign).of(Phi * a);
  EXPECT_LT((spec.of(a) - direct).cwiseAbs().maxCoeff(), 1e-12 * direct.cwiseAbs().maxCoeff());
  // Adjoint (dot-product) test: <of(a), Y> = <a, backward(Y)>.
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  const Mat Y = Mat::NullaryExpr(5, 5, [&] { return g(rng); });
  EXPECT_NEAR((spec.of(a).array() * Y.array()).sum(), a.dot(spec.backward(Y)), 1e-12 * Y.norm() * direct.norm());
}

TEST(SpectralOrientation, ColumnsAreEvenlySpreadOver) {
  EXPECT_EQ(orientation_columns(100, 1), std::vector<int>({0}));
  EXPECT_EQ(orientation_columns(100, 3), std::vector<int>({0, 50, 99}));
  EXPECT_EQ(orientation_columns(4, 10), std::vector<int>({0, 1, 2, 3}));
  EXPECT_EQ(orientation_columns(10, 4), std::vector<int>({0, 3, 6, 9}));
}
