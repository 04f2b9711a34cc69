// Pieces of the geodesic solvers that the oracle shares (private to the library): argument
// checks, the parallel loop, the mesh's edge graph, Dijkstra bounds along edges and the
// exact distances on a local submesh (routes 4 and 5 of GeodesicOracle, geodesic.h).
// Defined in geodesic.cpp, next to the CGAL wrappers they use.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "gfm/mesh/mesh.h"
#include "gfm/util/error.h"
#include "util/threads.h"

namespace gfm {

constexpr double kGeodesicInf = std::numeric_limits<double>::infinity();

// Throws InputError unless 0 <= v < n; `what` names the role ("source", "pair").
void check_geodesic_vertex(int v, int n, const char* what);

// Key of the unordered pair {a, b}: (min << 32) | max.
inline std::uint64_t pair_key(int a, int b) {
  const auto lo = static_cast<std::uint32_t>(std::min(a, b)), hi = static_cast<std::uint32_t>(std::max(a, b));
  return (static_cast<std::uint64_t>(lo) << 32) | hi;
}

// Edge graph (CSR) with lengths, and for each face corner the face across the edge
// (F(f, j), F(f, j+1)) with its corner index of F(f, j), -1 on a boundary.
struct EdgeGraph {
  std::vector<int> adj_start, adj;
  std::vector<double> adj_len;
  std::vector<int> across;  // 3 * #F
  double longest_edge = 0;

  explicit EdgeGraph(const Mesh& mesh);
  // Length of the edge (a, b), or -1 when a and b are not adjacent.
  double edge_length(int a, int b) const;
};

// Per-thread work space of the local route.
struct LocalScratch {
  std::vector<double> dist;
  std::vector<int> touched;
  std::vector<int> face_local;  // global face -> local face, -1
  std::vector<char> vflag;
};

// Dijkstra distances along the edges from a to each of bs (same order), +infinity beyond
// `radius`.
void dijkstra_bounds(const EdgeGraph& graph, int a, const std::vector<int>& bs, double radius, LocalScratch& s,
                     std::vector<double>& out);

// Local route for one group: source a, targets bs with their Dijkstra bounds. Returns false
// if the group should go to full rows (submesh above max_face_fraction of the faces, or not
// buildable); else fills out (same order as bs) and faces_used.
bool local_exact_group(const Mesh& mesh, const EdgeGraph& graph, int a, const std::vector<int>& bs,
                       const std::vector<double>& bounds, double max_face_fraction, LocalScratch& s,
                       std::vector<double>& out, long& faces_used);

}  // namespace gfm
