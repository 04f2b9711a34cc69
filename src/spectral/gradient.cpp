// Tangent frames and the least-squares vertex gradient (include/gfm/spectral/gradient.h).
#include "gfm/spectral/gradient.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <string>
#include <vector>

#include "gfm/util/error.h"

namespace gfm {

namespace {

// Each vertex's neighbours through the edges of the faces, sorted and without repeats.
std::vector<std::vector<int>> vertex_neighbours(const Mesh& mesh) {
  std::vector<std::vector<int>> nbrs(static_cast<size_t>(mesh.num_vertices()));
  for (int f = 0; f < mesh.num_faces(); ++f)
    for (int c = 0; c < 3; ++c) {
      const int a = mesh.F(f, c), b = mesh.F(f, (c + 1) % 3);
      nbrs[static_cast<size_t>(a)].push_back(b);
      nbrs[static_cast<size_t>(b)].push_back(a);
    }
  for (auto& n : nbrs) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return nbrs;
}

}  // namespace

// A vertex's normals cancel when their sum is shorter than this fraction of their lengths' sum.
constexpr double kFoldTolerance = 1e-6;

TangentFrames tangent_frames(const Mesh& mesh) {
  const int nv = mesh.num_vertices();
  TangentFrames t;
  Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(nv, 3);  // of the area normals around each vertex
  Eigen::VectorXd area = Eigen::VectorXd::Zero(nv);    // of the faces around each vertex
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Eigen::Vector3d p0 = mesh.V.row(mesh.F(f, 0)), p1 = mesh.V.row(mesh.F(f, 1)), p2 = mesh.V.row(mesh.F(f, 2));
    const Eigen::RowVector3d area_normal = 0.5 * (p1 - p0).cross(p2 - p0).transpose();  // |.| = the face's area
    for (int c = 0; c < 3; ++c) {
      sum.row(mesh.F(f, c)) += area_normal;
      area(mesh.F(f, c)) += area_normal.norm();
    }
  }
  const std::vector<std::vector<int>> nbrs = vertex_neighbours(mesh);
  t.normal.resize(nv, 3);
  t.e1.resize(nv, 3);
  t.e2.resize(nv, 3);
  for (int i = 0; i < nv; ++i) {
    const std::vector<int>& ring = nbrs[static_cast<size_t>(i)];
    if (ring.empty()) throw InputError("tangent_frames: vertex " + std::to_string(i) + " belongs to no face");
    Eigen::Vector3d normal = sum.row(i).transpose();
    // Faces folded back onto each other (a zero-volume fin, met in re-meshed scans) cancel
    // their normals: the neighbours' sums, which see the surface around the fold, stand in.
    if (!(normal.norm() > kFoldTolerance * area(i))) {
      for (int j : ring) normal += sum.row(j).transpose();
      double ring_area = area(i);
      for (int j : ring) ring_area += area(j);
      if (!(normal.norm() > kFoldTolerance * ring_area))
        throw InputError("tangent_frames: the face normals around vertex " + std::to_string(i) +
                         " and around its neighbours cancel");
    }
    const Eigen::Vector3d n = normal.normalized();
    const Eigen::Vector3d edge = (mesh.V.row(nbrs[static_cast<size_t>(i)].front()) - mesh.V.row(i)).transpose();
    Eigen::Vector3d e1 = edge - edge.dot(n) * n;
    if (!(e1.norm() > 1e-12 * edge.norm())) {  // the edge along the normal: any tangent will do
      e1 = n.unitOrthogonal();
    }
    e1.normalize();
    t.normal.row(i) = n.transpose();
    t.e1.row(i) = e1.transpose();
    t.e2.row(i) = n.cross(e1).transpose();
  }
  return t;
}

VertexGradient vertex_gradient(const Mesh& mesh, const TangentFrames& frames) {
  const int nv = mesh.num_vertices();
  if (frames.e1.rows() != nv || frames.e2.rows() != nv)
    throw InputError("vertex_gradient: the frames are for " + std::to_string(frames.e1.rows()) +
                     " vertices, the mesh has " + std::to_string(nv));
  const std::vector<std::vector<int>> nbrs = vertex_neighbours(mesh);
  std::vector<Eigen::Triplet<double>> tx, ty;
  for (int i = 0; i < nv; ++i) {
    const std::vector<int>& n = nbrs[static_cast<size_t>(i)];
    if (n.empty()) throw InputError("vertex_gradient: vertex " + std::to_string(i) + " belongs to no face");
    Eigen::MatrixXd A(static_cast<Eigen::Index>(n.size()), 2);  // one row a_ij per edge
    for (size_t s = 0; s < n.size(); ++s) {
      const Eigen::RowVector3d d = mesh.V.row(n[s]) - mesh.V.row(i);
      A(static_cast<Eigen::Index>(s), 0) = d.dot(frames.e1.row(i));
      A(static_cast<Eigen::Index>(s), 1) = d.dot(frames.e2.row(i));
    }
    Eigen::Matrix2d N = A.transpose() * A;
    N.diagonal().array() += 1e-10 * N.trace();
    // g_i = N^-1 A^T (f_N - f_i): column s of W = N^-1 A^T weighs f_{n[s]} - f_i.
    const Eigen::MatrixXd W = N.inverse() * A.transpose();
    for (size_t s = 0; s < n.size(); ++s) {
      const Eigen::Index col = static_cast<Eigen::Index>(s);
      tx.emplace_back(i, n[s], W(0, col));
      tx.emplace_back(i, i, -W(0, col));
      ty.emplace_back(i, n[s], W(1, col));
      ty.emplace_back(i, i, -W(1, col));
    }
  }
  VertexGradient g;
  g.x.resize(nv, nv);
  g.y.resize(nv, nv);
  g.x.setFromTriplets(tx.begin(), tx.end());
  g.y.setFromTriplets(ty.begin(), ty.end());
  return g;
}

}  // namespace gfm
