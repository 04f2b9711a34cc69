#include "gfm/mesh/orientation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <map>
#include <random>

#include "gfm/mesh/primitives.h"
#include "gfm/util/error.h"

using namespace gfm;

namespace {

Mesh with_signs(const Mesh& m, const Eigen::VectorXi& sign) {
  Mesh out = m;
  for (int f = 0; f < m.num_faces(); ++f)
    if (sign(f) < 0) std::swap(out.F(f, 1), out.F(f, 2));
  return out;
}

// True when every edge shared by two faces is traversed in opposite directions.
bool consistent(const Mesh& m) {
  std::map<std::pair<int, int>, int> directed;
  for (int f = 0; f < m.num_faces(); ++f)
    for (int c = 0; c < 3; ++c)
      if (++directed[{m.F(f, c), m.F(f, (c + 1) % 3)}] > 1) return false;
  return true;
}

double signed_volume(const Mesh& m) {
  double v = 0;
  for (int f = 0; f < m.num_faces(); ++f)
    v += Eigen::Vector3d(m.V.row(m.F(f, 0)))
             .dot(Eigen::Vector3d(m.V.row(m.F(f, 1))).cross(Eigen::Vector3d(m.V.row(m.F(f, 2)))));
  return v / 6;
}

}  // namespace

TEST(OrientFaces, RestoresAScrambledSphere) {
  const Mesh sphere = icosphere(2);
  ASSERT_GT(signed_volume(sphere), 0);
  std::mt19937 rng(1);
  Eigen::VectorXi flip(sphere.num_faces());
  for (int f = 0; f < sphere.num_faces(); ++f) flip(f) = (rng() % 3 == 0) ? -1 : 1;
  flip(0) = -1;  // the first face is wrong too: the piece must then be inverted as a whole
  const Mesh scrambled = with_signs(sphere, flip);
  ASSERT_FALSE(consistent(scrambled));
  const FaceOrientation o = orient_faces(scrambled);
  EXPECT_EQ(o.pieces, 1);
  EXPECT_EQ(o.pieces_inverted, 1);
  EXPECT_EQ(o.faces_reversed, static_cast<int>((flip.array() < 0).count()));
  const Mesh fixed = with_signs(scrambled, o.sign);
  EXPECT_TRUE(consistent(fixed));
  EXPECT_GT(signed_volume(fixed), 0);
  EXPECT_EQ(fixed.F, sphere.F);
}

TEST(OrientFaces, LeavesAGoodMeshAlone) {
  const FaceOrientation o = orient_faces(icosphere(1));
  EXPECT_EQ(o.faces_reversed, 0);
  EXPECT_EQ(o.pieces, 1);
  EXPECT_EQ(o.pieces_inverted, 0);
  // A flat patch has no volume: it keeps its first face's winding.
  const Mesh grid = grid_rectangle(3, 3, 1, 1);
  const Mesh flipped = with_signs(grid, -Eigen::VectorXi::Ones(grid.num_faces()));
  EXPECT_EQ(orient_faces(flipped).faces_reversed, 0);
}

TEST(OrientFaces, OrientsEachPieceOnItsOwn) {
  const Mesh a = icosphere(1);
  Mesh two;
  two.V.resize(2 * a.num_vertices(), 3);
  two.V << a.V, a.V.rowwise() + Eigen::RowVector3d(3, 0, 0);
  two.F.resize(2 * a.num_faces(), 3);
  Eigen::MatrixXi second = a.F.array() + a.num_vertices();
  second.col(1).swap(second.col(2));  // the second sphere wound inwards
  two.F << a.F, second;
  const FaceOrientation o = orient_faces(two);
  EXPECT_EQ(o.pieces, 2);
  EXPECT_EQ(o.pieces_inverted, 1);
  EXPECT_EQ(o.sign.head(a.num_faces()).minCoeff(), 1);
  EXPECT_EQ(o.sign.tail(a.num_faces()).maxCoeff(), -1);
}

// An open surface (half a sphere, as a partial scan is half a body) encloses no volume: the
// file's winding decides, by the majority of the faces, whichever way it turns. Scrambled
// faces are put back to it.
TEST(OrientFaces, AnOpenSurfaceKeepsTheFilesWinding) {
  const Mesh sphere = icosphere(2);
  Mesh cup = sphere;
  int kept = 0;
  for (int f = 0; f < sphere.num_faces(); ++f) {
    const double z = (sphere.V(sphere.F(f, 0), 2) + sphere.V(sphere.F(f, 1), 2) + sphere.V(sphere.F(f, 2), 2)) / 3;
    if (z > 0.2) cup.F.row(kept++) = sphere.F.row(f);
  }
  cup.F.conservativeResize(kept, 3);
  for (const int way : {1, -1}) {  // wound outwards, then inwards
    const Mesh file = with_signs(cup, Eigen::VectorXi::Constant(kept, way));
    const FaceOrientation o = orient_faces(file);
    EXPECT_EQ(o.pieces, 1);
    EXPECT_EQ(o.pieces_open, 1);
    EXPECT_EQ(o.faces_reversed, 0) << "way " << way;
    std::mt19937 rng(3);
    Eigen::VectorXi flip(kept);
    for (int f = 0; f < kept; ++f) flip(f) = (rng() % 4 == 0) ? -1 : 1;
    flip(0) = -1;  // the first face too
    const FaceOrientation s = orient_faces(with_signs(file, flip));
    EXPECT_EQ(s.faces_reversed, static_cast<int>((flip.array() < 0).count()));
    EXPECT_EQ(with_signs(with_signs(file, flip), s.sign).F, file.F);
  }
  // A sphere with a pinhole (one face missing) still has an inside: wound inwards, it is turned.
  Mesh holed = sphere;
  holed.F.row(0) = sphere.F.row(sphere.num_faces() - 1);
  holed.F.conservativeResize(sphere.num_faces() - 1, 3);
  const FaceOrientation p = orient_faces(with_signs(holed, -Eigen::VectorXi::Ones(holed.num_faces())));
  EXPECT_EQ(p.pieces_open, 0);
  EXPECT_EQ(p.pieces_inverted, 1);
  EXPECT_EQ(p.faces_reversed, holed.num_faces());
  // A closed surface with next to no volume is counted: its inside is a guess.
  EXPECT_EQ(orient_faces(sphere).pieces_flat, 0);
  Mesh flat = sphere;
  flat.V.col(2) *= 1e-4;
  const FaceOrientation o = orient_faces(flat);
  EXPECT_EQ(o.pieces_open, 0);
  EXPECT_EQ(o.pieces_flat, 1);
}

TEST(OrientFaces, RefusesAMoebiusStrip) {
  // A strip of 8 quads (16 triangles) closed with a half twist.
  const int n = 8;
  Mesh m;
  m.V.resize(2 * n, 3);
  for (int i = 0; i < n; ++i) {
    const double t = 2 * M_PI * i / n, w = 0.3 * std::cos(t / 2), h = 0.3 * std::sin(t / 2);
    const Eigen::Vector3d c(std::cos(t), std::sin(t), 0), r(std::cos(t), std::sin(t), 0);
    m.V.row(2 * i) = (c + w * r + Eigen::Vector3d(0, 0, h)).transpose();
    m.V.row(2 * i + 1) = (c - w * r - Eigen::Vector3d(0, 0, h)).transpose();
  }
  m.F.resize(2 * n, 3);
  for (int i = 0; i < n; ++i) {
    const int a = 2 * i, b = 2 * i + 1;
    int c = 2 * ((i + 1) % n), d = c + 1;
    if (i == n - 1) std::swap(c, d);  // the half twist
    m.F.row(2 * i) << a, b, d;
    m.F.row(2 * i + 1) << a, d, c;
  }
  try {
    orient_faces(m, "strip.off");
    FAIL() << "a Moebius strip was oriented";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("strip.off"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("cannot be oriented"), std::string::npos) << e.what();
  }
}
