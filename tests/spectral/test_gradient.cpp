// Tangent frames and vertex gradients (spectral/gradient.h): exact on linear functions of a
// flat mesh, converging on the sphere, and moving with the surface under a rigid motion.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <string>

#include "gfm/mesh/primitives.h"
#include "gfm/spectral/gradient.h"
#include "gfm/util/error.h"

namespace gfm {
namespace {

TEST(TangentFrames, AreOrthonormalAndRightHanded) {
  const Mesh m = icosphere(2);
  const TangentFrames t = tangent_frames(m);
  for (int i = 0; i < m.num_vertices(); ++i) {
    const Eigen::Vector3d n = t.normal.row(i), a = t.e1.row(i), b = t.e2.row(i);
    EXPECT_NEAR(n.norm(), 1, 1e-12);
    EXPECT_NEAR(a.norm(), 1, 1e-12);
    EXPECT_NEAR(b.norm(), 1, 1e-12);
    EXPECT_NEAR(a.dot(n), 0, 1e-12);
    EXPECT_NEAR((a.cross(b) - n).norm(), 0, 1e-12);
    // The sphere's faces wind outwards: the normal points away from the centre.
    EXPECT_GT(n.dot(Eigen::Vector3d(m.V.row(i)).normalized()), 0.99);
  }
}

// Vertex 0's four faces fold back onto each other in the plane z = 0, two by two (as a vertex
// of a re-meshed FAUST scan does): their normals cancel exactly. Two of its neighbours share a
// face that rises out of the plane, so their normals do not cancel, and they give vertex 0 the
// normal of that face. Without it the neighbours' normals cancel as well, and the frames are
// refused.
TEST(TangentFrames, AVertexWhoseFacesFoldBackTakesItsNeighboursNormals) {
  Mesh m;
  m.V.resize(6, 3);
  m.V << 0, 0, 0,   // the folded vertex
      1, 0, 0,      // a
      0, 1, 0,      // b
      1, 1, 0,      // c = a + b
      2, 0, 0,      // d = 2 a
      1.5, 0.5, 1;  // above the plane
  Eigen::MatrixXi folded(4, 3);
  folded << 0, 1, 2, 0, 3, 1, 0, 2, 4, 0, 4, 3;
  m.F.resize(5, 3);
  m.F << folded, Eigen::RowVector3i(1, 4, 5);
  const TangentFrames t = tangent_frames(m);
  EXPECT_LT((t.normal.row(0) - Eigen::RowVector3d(0, -2, 1) / std::sqrt(5.0)).norm(), 1e-12) << t.normal.row(0);
  EXPECT_NEAR(t.normal.row(0).dot(t.e1.row(0)), 0.0, 1e-12);
  EXPECT_NEAR(t.normal.row(0).dot(t.e2.row(0)), 0.0, 1e-12);
  EXPECT_NEAR(t.e1.row(0).norm(), 1.0, 1e-12);
  Mesh fold_only{m.V.topRows(5), folded};
  try {
    (void)tangent_frames(fold_only);
    ADD_FAILURE() << "a surface whose normals cancel everywhere was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("and around its neighbours cancel"), std::string::npos) << e.what();
  }
}

TEST(VertexGradient, IsExactOnLinearFunctionsOfAPlane) {
  const Mesh m = grid_rectangle(7, 5, 1.4, 0.9);
  const TangentFrames t = tangent_frames(m);
  const VertexGradient g = vertex_gradient(m, t);
  const Eigen::Vector3d a(0.7, -1.3, 0.0);  // f = a . p + 2
  const Eigen::VectorXd f = (m.V * a).array() + 2.0;
  const Eigen::VectorXd gx = g.x * f, gy = g.y * f;
  for (int i = 0; i < m.num_vertices(); ++i) {  // corners and edges included
    EXPECT_NEAR(gx(i), a.dot(t.e1.row(i).transpose()), 1e-9) << "vertex " << i;
    EXPECT_NEAR(gy(i), a.dot(t.e2.row(i).transpose()), 1e-9) << "vertex " << i;
    EXPECT_NEAR(std::abs(t.normal(i, 2)), 1.0, 1e-12);
    EXPECT_EQ(t.normal(i, 2), t.normal(0, 2));  // one side for the whole plane
  }
  // Constants have no gradient: every row sums to 0.
  EXPECT_LT((g.x * Eigen::VectorXd::Ones(m.num_vertices())).norm(), 1e-9);
  EXPECT_LT((g.y * Eigen::VectorXd::Ones(m.num_vertices())).norm(), 1e-9);
}

// Largest error of the gradient of f = z on a unit icosphere against the exact one, the
// tangential part of e_z at the sphere's normal p / |p|.
double sphere_gradient_error(int levels) {
  const Mesh m = icosphere(levels);
  const TangentFrames t = tangent_frames(m);
  const VertexGradient g = vertex_gradient(m, t);
  const Eigen::VectorXd f = m.V.col(2);
  const Eigen::VectorXd gx = g.x * f, gy = g.y * f;
  double worst = 0;
  for (int i = 0; i < m.num_vertices(); ++i) {
    const Eigen::Vector3d n = Eigen::Vector3d(m.V.row(i)).normalized();
    const Eigen::Vector3d exact = Eigen::Vector3d::UnitZ() - n.z() * n;
    const Eigen::Vector3d estimate = gx(i) * t.e1.row(i).transpose() + gy(i) * t.e2.row(i).transpose();
    worst = std::max(worst, (estimate - exact).norm());
  }
  return worst;
}

TEST(VertexGradient, ConvergesOnTheSphere) {
  const double e2 = sphere_gradient_error(2), e3 = sphere_gradient_error(3), e4 = sphere_gradient_error(4);
  EXPECT_LT(e2, 0.2);
  EXPECT_LT(e3, 0.7 * e2);
  EXPECT_LT(e4, 0.7 * e3);
}

TEST(VertexGradient, MovesWithTheSurfaceUnderARigidMotion) {
  // The frames turn with the mesh, so the operators do not change.
  const Mesh m = icosphere(2, 0.8);
  Mesh moved = m;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.9, Eigen::Vector3d(1, 2, -1).normalized()).toRotationMatrix();
  moved.V = (m.V * R.transpose()).rowwise() + Eigen::RowVector3d(0.3, -2.0, 1.1);
  const TangentFrames t = tangent_frames(m), tm = tangent_frames(moved);
  EXPECT_LT((t.e1 * R.transpose() - tm.e1).norm(), 1e-10);
  const VertexGradient g = vertex_gradient(m, t), gm = vertex_gradient(moved, tm);
  EXPECT_LT(Eigen::MatrixXd(g.x - gm.x).norm(), 1e-9 * Eigen::MatrixXd(g.x).norm());
  EXPECT_LT(Eigen::MatrixXd(g.y - gm.y).norm(), 1e-9 * Eigen::MatrixXd(g.y).norm());
}

TEST(VertexGradient, RefusesAVertexWithoutFaces) {
  Mesh m = grid_rectangle(2, 2, 1, 1);
  m.V.conservativeResize(m.V.rows() + 1, 3);
  m.V.row(m.V.rows() - 1) << 5, 5, 5;
  EXPECT_THROW(tangent_frames(m), InputError);
}

}  // namespace
}  // namespace gfm
