#include "gfm/eval/geodesic.h"

#include <CGAL/Heat_method_3/Surface_mesh_geodesic_distances_3.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_shortest_path.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <queue>
#include <stdexcept>
#include <unordered_map>
#include <utility>

#include "eval/geodesic_local.h"
#include "gfm/util/error.h"
#include "util/union_find.h"

namespace gfm {
namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using SMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using VD = SMesh::Vertex_index;
using SPTraits = CGAL::Surface_mesh_shortest_path_traits<Kernel, SMesh>;
using ShortestPath = CGAL::Surface_mesh_shortest_path<SPTraits>;
using HeatMethod =
    CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SMesh, CGAL::Heat_method_3::Intrinsic_Delaunay>;
constexpr double kInf = kGeodesicInf;

// Builds a CGAL mesh; returns false if a face cannot be added (non-manifold input).
bool build_smesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, SMesh& m) {
  m.clear();
  m.reserve(static_cast<SMesh::size_type>(V.rows()), static_cast<SMesh::size_type>(3 * F.rows()),
            static_cast<SMesh::size_type>(F.rows()));
  for (int i = 0; i < V.rows(); ++i) m.add_vertex(Kernel::Point_3(V(i, 0), V(i, 1), V(i, 2)));
  for (int f = 0; f < F.rows(); ++f) {
    if (m.add_face(VD(F(f, 0)), VD(F(f, 1)), VD(F(f, 2))) == SMesh::null_face()) return false;
  }
  return true;
}

SMesh build_smesh_or_throw(const Mesh& mesh) {
  SMesh m;
  if (mesh.num_vertices() == 0 || mesh.num_faces() == 0) throw InputError("geodesic: empty mesh");
  if (!build_smesh(mesh.V, mesh.F, m))
    throw InputError("geodesic: the mesh is not an oriented 2-manifold (a face could not be added)");
  return m;
}

// Exact distances from one source, for the listed vertices (all when `targets` is null).
Eigen::VectorXd exact_row(const SMesh& m, int source, const Eigen::VectorXi* targets) {
  ShortestPath sp(m);
  sp.add_source_point(VD(source));
  sp.build_sequence_tree();
  const int n = targets ? static_cast<int>(targets->size()) : static_cast<int>(m.number_of_vertices());
  Eigen::VectorXd d(n);
  for (int i = 0; i < n; ++i) {
    const int v = targets ? (*targets)(i) : i;
    const double x = sp.shortest_distance_to_source_points(VD(v)).first;
    d(i) = x < 0 ? kInf : x;
  }
  return d;
}

}  // namespace

void check_geodesic_vertex(int v, int n, const char* what) {
  if (v < 0 || v >= n)
    throw InputError(std::string("geodesic: ") + what + " vertex " + std::to_string(v) + " out of range [0, " +
                     std::to_string(n) + ")");
}

// ------------------------------------------------------------------------------ exact

struct ExactGeodesicSolver::Impl {
  SMesh mesh;
};

ExactGeodesicSolver::ExactGeodesicSolver(const Mesh& mesh) : impl_(std::make_unique<Impl>()) {
  impl_->mesh = build_smesh_or_throw(mesh);
}
ExactGeodesicSolver::~ExactGeodesicSolver() = default;

int ExactGeodesicSolver::num_vertices() const { return static_cast<int>(impl_->mesh.number_of_vertices()); }

Eigen::VectorXd ExactGeodesicSolver::distances(int source) const {
  check_geodesic_vertex(source, num_vertices(), "source");
  return exact_row(impl_->mesh, source, nullptr);
}

Eigen::VectorXd ExactGeodesicSolver::distances(int source, const Eigen::VectorXi& targets) const {
  check_geodesic_vertex(source, num_vertices(), "source");
  for (int i = 0; i < targets.size(); ++i) check_geodesic_vertex(targets(i), num_vertices(), "target");
  return exact_row(impl_->mesh, source, &targets);
}

Eigen::MatrixXd ExactGeodesicSolver::rows(const std::vector<int>& sources, int threads,
                                          const std::function<void(int done)>& row_done) const {
  for (int s : sources) check_geodesic_vertex(s, num_vertices(), "source");
  Eigen::MatrixXd D(static_cast<Eigen::Index>(sources.size()), num_vertices());
  std::mutex mu;
  int done = 0;
  parallel_for(static_cast<int>(sources.size()), threads, [&](int i) {
    D.row(i) = exact_row(impl_->mesh, sources[static_cast<std::size_t>(i)], nullptr).transpose();
    if (row_done) {
      std::lock_guard<std::mutex> lock(mu);
      row_done(++done);
    }
  });
  return D;
}

Eigen::VectorXd exact_geodesic_distances(const Mesh& mesh, int source) {
  return ExactGeodesicSolver(mesh).distances(source);
}

// ------------------------------------------------------------------------------- heat

struct HeatGeodesicSolver::Impl {
  SMesh mesh;
  std::unique_ptr<HeatMethod> hm;
  SMesh::Property_map<VD, double> dist;
};

HeatGeodesicSolver::HeatGeodesicSolver(const Mesh& mesh) : impl_(std::make_unique<Impl>()) {
  impl_->mesh = build_smesh_or_throw(mesh);
  impl_->dist = impl_->mesh.add_property_map<VD, double>("v:gfm_heat_distance", 0.0).first;
  impl_->hm = std::make_unique<HeatMethod>(impl_->mesh);
}
HeatGeodesicSolver::~HeatGeodesicSolver() = default;

int HeatGeodesicSolver::num_vertices() const { return static_cast<int>(impl_->mesh.number_of_vertices()); }

Eigen::VectorXd HeatGeodesicSolver::distances(int source) {
  check_geodesic_vertex(source, num_vertices(), "source");
  impl_->hm->clear_sources();
  impl_->hm->add_source(VD(source));
  impl_->hm->estimate_geodesic_distances(impl_->dist);
  Eigen::VectorXd d(num_vertices());
  for (int i = 0; i < d.size(); ++i) d(i) = impl_->dist[VD(i)];
  return d;
}

Eigen::VectorXd heat_geodesic_distances(const Mesh& mesh, int source) {
  return HeatGeodesicSolver(mesh).distances(source);
}

// ------------------------------------------------------------------------- local route

EdgeGraph::EdgeGraph(const Mesh& mesh) {
  const int n = mesh.num_vertices();
  const int nf = mesh.num_faces();
  std::vector<std::vector<std::pair<int, double>>> nb(static_cast<std::size_t>(n));
  std::unordered_map<std::uint64_t, int> half;  // directed edge (u -> w) -> corner 3f+j
  half.reserve(static_cast<std::size_t>(3 * nf));
  for (int f = 0; f < nf; ++f)
    for (int j = 0; j < 3; ++j) {
      const int u = mesh.F(f, j), w = mesh.F(f, (j + 1) % 3);
      half[(static_cast<std::uint64_t>(u) << 32) | static_cast<std::uint32_t>(w)] = 3 * f + j;
    }
  across.assign(static_cast<std::size_t>(3 * nf), -1);
  for (int f = 0; f < nf; ++f)
    for (int j = 0; j < 3; ++j) {
      const int u = mesh.F(f, j), w = mesh.F(f, (j + 1) % 3);
      auto it = half.find((static_cast<std::uint64_t>(w) << 32) | static_cast<std::uint32_t>(u));
      if (it != half.end()) across[static_cast<std::size_t>(3 * f + j)] = it->second;
      const double len = (mesh.V.row(u) - mesh.V.row(w)).norm();
      longest_edge = std::max(longest_edge, len);
      // Each undirected edge once from each side (boundary edges only from their face).
      nb[static_cast<std::size_t>(u)].push_back({w, len});
      if (it == half.end()) nb[static_cast<std::size_t>(w)].push_back({u, len});
    }
  adj_start.assign(static_cast<std::size_t>(n) + 1, 0);
  for (int v = 0; v < n; ++v) {
    auto& l = nb[static_cast<std::size_t>(v)];
    std::sort(l.begin(), l.end());
    l.erase(std::unique(l.begin(), l.end(), [](auto& x, auto& y) { return x.first == y.first; }), l.end());
    adj_start[static_cast<std::size_t>(v) + 1] = adj_start[static_cast<std::size_t>(v)] + static_cast<int>(l.size());
  }
  for (int v = 0; v < n; ++v)
    for (auto& [w, len] : nb[static_cast<std::size_t>(v)]) {
      adj.push_back(w);
      adj_len.push_back(len);
    }
}

double EdgeGraph::edge_length(int a, int b) const {
  for (int k = adj_start[static_cast<std::size_t>(a)]; k < adj_start[static_cast<std::size_t>(a) + 1]; ++k)
    if (adj[static_cast<std::size_t>(k)] == b) return adj_len[static_cast<std::size_t>(k)];
  return -1;
}

void dijkstra_bounds(const EdgeGraph& graph, int a, const std::vector<int>& bs, double radius, LocalScratch& s,
                     std::vector<double>& out) {
  const auto& adj_start = graph.adj_start;
  const auto& adj = graph.adj;
  const auto& adj_len = graph.adj_len;
  const int n = static_cast<int>(adj_start.size()) - 1;
  if (s.dist.size() != static_cast<std::size_t>(n)) s.dist.assign(static_cast<std::size_t>(n), kInf);
  std::unordered_map<int, int> want;  // vertex -> count of bs equal to it
  for (int b : bs) ++want[b];
  std::size_t remaining = want.size();
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> pq;
  s.dist[static_cast<std::size_t>(a)] = 0;
  s.touched.push_back(a);
  pq.push({0.0, a});
  while (!pq.empty() && remaining > 0) {
    const auto [d, v] = pq.top();
    pq.pop();
    if (d > s.dist[static_cast<std::size_t>(v)]) continue;
    if (d > radius) break;
    if (want.count(v)) --remaining;
    for (int k = adj_start[static_cast<std::size_t>(v)]; k < adj_start[static_cast<std::size_t>(v) + 1]; ++k) {
      const int w = adj[static_cast<std::size_t>(k)];
      const double nd = d + adj_len[static_cast<std::size_t>(k)];
      double& dw = s.dist[static_cast<std::size_t>(w)];
      if (nd < dw) {
        if (dw == kInf) s.touched.push_back(w);
        dw = nd;
        pq.push({nd, w});
      }
    }
  }
  out.resize(bs.size());
  for (std::size_t i = 0; i < bs.size(); ++i) {
    const double d = s.dist[static_cast<std::size_t>(bs[i])];
    out[i] = d <= radius ? d : kInf;
  }
  for (int v : s.touched) s.dist[static_cast<std::size_t>(v)] = kInf;
  s.touched.clear();
}

bool local_exact_group(const Mesh& mesh, const EdgeGraph& graph, int a, const std::vector<int>& bs,
                       const std::vector<double>& bounds, double max_face_fraction, LocalScratch& s,
                       std::vector<double>& out, long& faces_used) {
  const auto& across = graph.across;
  const double longest_edge = graph.longest_edge;
  const int n = mesh.num_vertices();
  const int nf = mesh.num_faces();
  // Vertices in the union of the ellipsoids |v-a| + |v-b| <= R_b + 2L.
  s.vflag.assign(static_cast<std::size_t>(n), 0);
  const Eigen::RowVector3d pa = mesh.V.row(a);
  double max_extent = 0;  // quick reject: |v-a| <= max (R_b + 2L)
  for (double r : bounds) max_extent = std::max(max_extent, r + 2 * longest_edge);
  for (int v = 0; v < n; ++v) {
    const double da = (mesh.V.row(v) - pa).norm();
    if (da > max_extent) continue;
    for (std::size_t i = 0; i < bs.size(); ++i)
      if (da + (mesh.V.row(v) - mesh.V.row(bs[i])).norm() <= bounds[i] + 2 * longest_edge) {
        s.vflag[static_cast<std::size_t>(v)] = 1;
        break;
      }
  }
  std::vector<int> faces;
  for (int f = 0; f < nf; ++f)
    if (s.vflag[static_cast<std::size_t>(mesh.F(f, 0))] || s.vflag[static_cast<std::size_t>(mesh.F(f, 1))] ||
        s.vflag[static_cast<std::size_t>(mesh.F(f, 2))])
      faces.push_back(f);
  if (static_cast<double>(faces.size()) > max_face_fraction * nf) return false;

  // Split pinched vertices: union-find over face corners, joining the two corners of a
  // vertex in two submesh faces that share an edge through it.
  const int m = static_cast<int>(faces.size());
  if (s.face_local.size() != static_cast<std::size_t>(nf)) s.face_local.assign(static_cast<std::size_t>(nf), -1);
  for (int k = 0; k < m; ++k) s.face_local[static_cast<std::size_t>(faces[static_cast<std::size_t>(k)])] = k;
  UnionFind corners(3 * m);
  for (int k = 0; k < m; ++k) {
    const int f = faces[static_cast<std::size_t>(k)];
    for (int j = 0; j < 3; ++j) {
      const int c = across[static_cast<std::size_t>(3 * f + j)];
      if (c < 0) continue;
      const int g = c / 3, jg = c % 3;
      const int kg = s.face_local[static_cast<std::size_t>(g)];
      if (kg < 0) continue;
      // Edge (F(f,j) -> F(f,j+1)) is (F(g,jg) -> F(g,jg+1)) reversed.
      corners.unite(3 * k + j, 3 * kg + (jg + 1) % 3);
      corners.unite(3 * k + (j + 1) % 3, 3 * kg + jg);
    }
  }
  for (int f : faces) s.face_local[static_cast<std::size_t>(f)] = -1;

  // New vertex per corner class; then the component of a.
  std::unordered_map<int, int> root_to_vertex;
  std::vector<int> corner_vertex(static_cast<std::size_t>(3 * m));
  std::vector<int> orig;  // new vertex -> original vertex
  for (int c = 0; c < 3 * m; ++c) {
    const int r = corners.find(c);
    auto [it, inserted] = root_to_vertex.emplace(r, static_cast<int>(orig.size()));
    if (inserted) orig.push_back(mesh.F(faces[static_cast<std::size_t>(c / 3)], c % 3));
    corner_vertex[static_cast<std::size_t>(c)] = it->second;
  }
  const int nv = static_cast<int>(orig.size());
  UnionFind vsets(nv);
  for (int k = 0; k < m; ++k)
    for (int j = 1; j < 3; ++j)
      vsets.unite(corner_vertex[static_cast<std::size_t>(3 * k)], corner_vertex[static_cast<std::size_t>(3 * k + j)]);
  // a's whole one-ring is in the submesh, so a is a single new vertex.
  int a_new = -1;
  for (int v = 0; v < nv && a_new < 0; ++v)
    if (orig[static_cast<std::size_t>(v)] == a) a_new = v;
  if (a_new < 0) return false;
  const int comp = vsets.find(a_new);
  std::vector<int> compact(static_cast<std::size_t>(nv), -1);
  std::vector<int> kept_orig;
  for (int v = 0; v < nv; ++v)
    if (vsets.find(v) == comp) {
      compact[static_cast<std::size_t>(v)] = static_cast<int>(kept_orig.size());
      kept_orig.push_back(orig[static_cast<std::size_t>(v)]);
    }
  Eigen::MatrixXd SV(static_cast<Eigen::Index>(kept_orig.size()), 3);
  for (std::size_t i = 0; i < kept_orig.size(); ++i) SV.row(static_cast<Eigen::Index>(i)) = mesh.V.row(kept_orig[i]);
  std::vector<int> kept_faces;
  for (int k = 0; k < m; ++k)
    if (compact[static_cast<std::size_t>(corner_vertex[static_cast<std::size_t>(3 * k)])] >= 0) kept_faces.push_back(k);
  Eigen::MatrixXi SF(static_cast<Eigen::Index>(kept_faces.size()), 3);
  for (std::size_t i = 0; i < kept_faces.size(); ++i)
    for (int j = 0; j < 3; ++j)
      SF(static_cast<Eigen::Index>(i), j) =
          compact[static_cast<std::size_t>(corner_vertex[static_cast<std::size_t>(3 * kept_faces[i] + j)])];
  // Targets in the submesh: each b has its whole one-ring inside, so one copy.
  std::unordered_map<int, int> orig_to_new;
  for (std::size_t i = 0; i < kept_orig.size(); ++i) orig_to_new.emplace(kept_orig[i], static_cast<int>(i));
  Eigen::VectorXi targets(static_cast<Eigen::Index>(bs.size()));
  for (std::size_t i = 0; i < bs.size(); ++i) {
    auto it = orig_to_new.find(bs[i]);
    if (it == orig_to_new.end()) return false;  // cannot happen (the Dijkstra path is inside)
    targets(static_cast<Eigen::Index>(i)) = it->second;
  }
  SMesh sm;
  if (!build_smesh(SV, SF, sm)) return false;
  const Eigen::VectorXd d = exact_row(sm, compact[static_cast<std::size_t>(a_new)], &targets);
  out.assign(d.data(), d.data() + d.size());
  for (double x : out)
    if (!std::isfinite(x)) return false;
  faces_used = static_cast<long>(kept_faces.size());
  return true;
}

}  // namespace gfm
