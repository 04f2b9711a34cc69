// CGAL's isotropic re-meshing as the toolkit wraps it: a clean closed manifold with edges
// near the target, on the input surface, with the input's orientation; deterministic; and
// clear errors for what it cannot re-mesh.
#include "gfm/mesh/remesh.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "gfm/mesh/primitives.h"
#include "gfm/util/error.h"

using namespace gfm;

namespace {

double signed_volume(const Mesh& m) {
  double v = 0;
  for (int f = 0; f < m.num_faces(); ++f) {
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    v += a.dot(b.cross(c)) / 6.0;
  }
  return v;
}

}  // namespace

TEST(Remesh, MeanEdgeLengthCountsEachEdgeOnce) {
  Mesh square;
  square.V.resize(4, 3);
  square.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  square.F.resize(2, 3);
  square.F << 0, 1, 2, 0, 2, 3;
  // Four sides of length 1 and one diagonal of length sqrt(2), the diagonal shared.
  EXPECT_NEAR(mean_edge_length(square), (4.0 + std::sqrt(2.0)) / 5.0, 1e-15);
  Mesh scaled = square;
  scaled.V *= 3.0;
  EXPECT_NEAR(mean_edge_length(scaled), 3.0 * (4.0 + std::sqrt(2.0)) / 5.0, 1e-14);
}

TEST(Remesh, ASphereComesOutCleanNearTheTargetAndOnTheSurface) {
  const Mesh in = icosphere(3);  // 642 vertices, mean edge about 0.15
  for (const double target : {0.12, 0.25}) {
    const Mesh out = remesh_isotropic(in, target, 3, "sphere");
    SCOPED_TRACE(target);
    const MeshReport report = check_mesh(out, {}, "re-meshed sphere");  // manifold, no degenerate face
    EXPECT_EQ(report.components, 1);
    EXPECT_EQ(out.num_vertices() - 3 * out.num_faces() / 2 + out.num_faces(), 2);  // closed, genus 0: V - E + F
    const double mean = mean_edge_length(out);
    EXPECT_GT(mean, 0.75 * target);
    EXPECT_LT(mean, 1.25 * target);
    // New vertices are projected onto the input polyhedron, which lies within its sagitta
    // (edge^2 / 8, under 0.005 here) inside the unit sphere.
    for (int v = 0; v < out.num_vertices(); ++v) {
      const double r = out.V.row(v).norm();
      ASSERT_LT(r, 1.0 + 1e-9) << v;
      ASSERT_GT(r, 0.99) << v;
    }
    EXPECT_NEAR(surface_area(out), surface_area(in), 0.02 * surface_area(in));
    EXPECT_GT(signed_volume(out), 0.0);  // faces still wound counter-clockwise seen from outside
    // Vertex counts follow the density: about area / (edge^2 * sqrt(3) / 4) / 2.
    const double expect = surface_area(in) / (target * target * std::sqrt(3.0) / 4.0) / 2.0;
    EXPECT_GT(out.num_vertices(), 0.6 * expect);
    EXPECT_LT(out.num_vertices(), 1.6 * expect);
    const Mesh again = remesh_isotropic(in, target, 3, "sphere");
    EXPECT_EQ(again.V, out.V);
    EXPECT_EQ(again.F, out.F);
  }
}

TEST(Remesh, RefusesWhatItCannotRemesh) {
  const Mesh in = icosphere(1);
  for (const double bad : {0.0, -0.1, std::nan("")}) {
    try {
      remesh_isotropic(in, bad, 1, "ball.off");
      ADD_FAILURE() << "edge length " << bad << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("ball.off: re-meshing needs a positive edge length"), std::string::npos)
          << e.what();
    }
  }
  // Three triangles on one edge: not a 2-manifold.
  Mesh fin;
  fin.V.resize(5, 3);
  fin.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1;
  fin.F.resize(3, 3);
  fin.F << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  try {
    remesh_isotropic(fin, 0.2, 1, "fin.off");
    ADD_FAILURE() << "a non-manifold mesh was re-meshed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("fin.off: face 2 cannot join the others"), std::string::npos) << e.what();
  }
}
