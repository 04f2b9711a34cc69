#include "gfm/mesh/orientation.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <vector>

#include "gfm/util/error.h"

namespace gfm {

namespace {
// Boundary length, relative to sqrt(area), above which a piece counts as open (a cut across a
// unit-area body is about 0.6; a hole of a scan, a few hundredths).
constexpr double kOpenBoundary = 0.25;
}  // namespace

FaceOrientation orient_faces(const Mesh& mesh, const std::string& name) {
  const int nf = mesh.num_faces();
  const long long nv = mesh.num_vertices();
  // Each undirected edge, with the faces that use it and the direction they traverse it in
  // (+1: from its lower vertex to its higher one).
  struct Use {
    int face;
    int dir;
  };
  std::unordered_map<long long, std::vector<Use>> edges;
  edges.reserve(static_cast<size_t>(nf) * 3 / 2 + 1);
  for (int f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c) {
      const int a = mesh.F(f, c), b = mesh.F(f, (c + 1) % 3);
      const long long key = std::min(a, b) * nv + std::max(a, b);
      edges[key].push_back({f, a < b ? 1 : -1});
    }
  // Face adjacency across manifold edges: neighbour g of f must get sign(g) = relation * sign(f).
  struct Link {
    int face;
    int relation;
  };
  std::vector<std::vector<Link>> links(static_cast<size_t>(nf));
  std::vector<double> boundary(static_cast<size_t>(nf), 0.0);  // the length of a face's edges of its own
  for (const auto& [key, uses] : edges) {
    if (uses.size() == 1)
      boundary[static_cast<size_t>(uses[0].face)] +=
          (mesh.V.row(static_cast<int>(key / nv)) - mesh.V.row(static_cast<int>(key % nv))).norm();
    if (uses.size() != 2) continue;
    const int relation = -uses[0].dir * uses[1].dir;
    links[static_cast<size_t>(uses[0].face)].push_back({uses[1].face, relation});
    links[static_cast<size_t>(uses[1].face)].push_back({uses[0].face, relation});
  }

  FaceOrientation out;
  out.sign = Eigen::VectorXi::Zero(nf);
  std::vector<int> stack, piece;
  for (int seed = 0; seed < nf; ++seed) {
    if (out.sign(seed) != 0) continue;
    ++out.pieces;
    piece.clear();
    out.sign(seed) = 1;
    stack.assign(1, seed);
    while (!stack.empty()) {
      const int f = stack.back();
      stack.pop_back();
      piece.push_back(f);
      for (const Link& l : links[static_cast<size_t>(f)]) {
        const int want = l.relation * out.sign(f);
        if (out.sign(l.face) == 0) {
          out.sign(l.face) = want;
          stack.push_back(l.face);
        } else if (out.sign(l.face) != want) {
          throw InputError(name + ": the surface cannot be oriented (faces " + std::to_string(f) + " and " +
                           std::to_string(l.face) + " cannot wind consistently)");
        }
      }
    }
    // Signed volume of the piece about the mean of its corners, with the winding found.
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (int f : piece)
      for (int c = 0; c < 3; ++c) centre += mesh.V.row(mesh.F(f, c)).transpose();
    centre /= 3.0 * static_cast<double>(piece.size());
    double volume = 0, area = 0;
    for (int f : piece) {
      const Eigen::Vector3d p0 = mesh.V.row(mesh.F(f, 0)).transpose() - centre;
      const Eigen::Vector3d p1 = mesh.V.row(mesh.F(f, 1)).transpose() - centre;
      const Eigen::Vector3d p2 = mesh.V.row(mesh.F(f, 2)).transpose() - centre;
      volume += out.sign(f) * p0.dot(p1.cross(p2));
      area += 0.5 * (p1 - p0).cross(p2 - p0).norm();
    }
    // A piece with a long boundary (a partial scan, a patch: longer than kOpenBoundary sqrt(area))
    // encloses no volume: the file's winding decides, by the majority of its faces. A few
    // holes leave the volume's sign meaningful. 6 x the volume was summed; a sphere of this
    // area has 6 V = area^1.5 / sqrt(pi).
    double rim = 0;
    for (int f : piece) rim += boundary[static_cast<size_t>(f)];
    if (rim > kOpenBoundary * std::sqrt(area)) {
      ++out.pieces_open;
      long kept = 0;
      for (int f : piece) kept += out.sign(f);
      if (kept < 0) {
        ++out.pieces_inverted;
        for (int f : piece) out.sign(f) = -out.sign(f);
      }
      continue;
    }
    if (std::abs(volume) < 1e-3 * std::pow(area, 1.5)) ++out.pieces_flat;
    if (volume < 0) {
      ++out.pieces_inverted;
      for (int f : piece) out.sign(f) = -out.sign(f);
    }
  }
  out.faces_reversed = static_cast<int>((out.sign.array() < 0).count());
  return out;
}

}  // namespace gfm
