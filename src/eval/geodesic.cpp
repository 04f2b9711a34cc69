#include "gfm/eval/geodesic.h"

#include <CGAL/Heat_method_3/Surface_mesh_geodesic_distances_3.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_shortest_path.h>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <queue>
#include <sstream>
#include <stdexcept>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "gfm/spectral/shape.h"
#include "util/union_find.h"
#include "util/threads.h"

namespace gfm {
namespace {

namespace fs = std::filesystem;
using Kernel = CGAL::Simple_cartesian<double>;
using SMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using VD = SMesh::Vertex_index;
using SPTraits = CGAL::Surface_mesh_shortest_path_traits<Kernel, SMesh>;
using ShortestPath = CGAL::Surface_mesh_shortest_path<SPTraits>;
using HeatMethod = CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SMesh, CGAL::Heat_method_3::Intrinsic_Delaunay>;
constexpr double kInf = std::numeric_limits<double>::infinity();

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
  if (mesh.num_vertices() == 0 || mesh.num_faces() == 0)
    throw std::invalid_argument("geodesic: empty mesh");
  if (!build_smesh(mesh.V, mesh.F, m))
    throw InputError("geodesic: the mesh is not an oriented 2-manifold (a face could not be added)");
  return m;
}

void check_vertex(int v, int n, const char* what) {
  if (v < 0 || v >= n)
    throw std::invalid_argument(std::string("geodesic: ") + what + " vertex " + std::to_string(v) +
                                " out of range [0, " + std::to_string(n) + ")");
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

// Runs body(i) for i in [0, n) on `threads` OpenMP threads; rethrows the first exception.
template <typename Body>
void parallel_for(int n, int threads, const Body& body) {
  std::exception_ptr error;
  std::mutex mu;
#pragma omp parallel for schedule(dynamic, 1) num_threads(resolve_threads(threads))
  for (int i = 0; i < n; ++i) {
    try {
      body(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mu);
      if (!error) error = std::current_exception();
    }
  }
  if (error) std::rethrow_exception(error);
}

std::uint64_t pair_key(int a, int b) {
  const auto lo = static_cast<std::uint32_t>(std::min(a, b)), hi = static_cast<std::uint32_t>(std::max(a, b));
  return (static_cast<std::uint64_t>(lo) << 32) | hi;
}

// Cache file formats (little-endian host layout):
//   row-<v>.bin:   magic "GFMGROW1", int64 #V, int64 source, #V doubles
//   pairs-*.bin:   magic "GFMGPRS1", int64 #V, int64 count, count x (int32 a, int32 b, double d)
constexpr char kRowMagic[8] = {'G', 'F', 'M', 'G', 'R', 'O', 'W', '1'};
constexpr char kPairsMagic[8] = {'G', 'F', 'M', 'G', 'P', 'R', 'S', '1'};

template <typename T>
void put(std::string& s, const T& x) {
  s.append(reinterpret_cast<const char*>(&x), sizeof(T));
}
template <typename T>
bool get(const std::string& s, std::size_t& pos, T& x) {
  if (pos + sizeof(T) > s.size()) return false;
  std::memcpy(&x, s.data() + pos, sizeof(T));
  pos += sizeof(T);
  return true;
}

// A cache file's bytes; false when it cannot be read (a missing entry is not an error).
bool read_bytes(const fs::path& p, std::string& out) {
  try {
    out = read_file_bytes(p.string());
    return true;
  } catch (const InputError&) {
    return false;
  }
}

}  // namespace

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
  check_vertex(source, num_vertices(), "source");
  return exact_row(impl_->mesh, source, nullptr);
}

Eigen::VectorXd ExactGeodesicSolver::distances(int source, const Eigen::VectorXi& targets) const {
  check_vertex(source, num_vertices(), "source");
  for (int i = 0; i < targets.size(); ++i) check_vertex(targets(i), num_vertices(), "target");
  return exact_row(impl_->mesh, source, &targets);
}

Eigen::MatrixXd ExactGeodesicSolver::rows(const std::vector<int>& sources, int threads) const {
  for (int s : sources) check_vertex(s, num_vertices(), "source");
  Eigen::MatrixXd D(static_cast<Eigen::Index>(sources.size()), num_vertices());
  parallel_for(static_cast<int>(sources.size()), threads,
               [&](int i) { D.row(i) = exact_row(impl_->mesh, sources[static_cast<std::size_t>(i)], nullptr).transpose(); });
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
  check_vertex(source, num_vertices(), "source");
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

// ----------------------------------------------------------------------------- oracle

GeodesicMethod geodesic_method_from_string(const std::string& s) {
  if (s == "exact") return GeodesicMethod::Exact;
  if (s == "heat") return GeodesicMethod::Heat;
  throw InputError("geodesic method '" + s + "': expected exact or heat");
}
std::string to_string(GeodesicMethod m) { return m == GeodesicMethod::Exact ? "exact" : "heat"; }

std::string geodesic_cache_key(const Mesh& mesh) {
  std::uint64_t h = hash_bytes("gfm-geodesic-v1", 15);
  const std::int64_t nv = mesh.V.rows(), nf = mesh.F.rows();
  h = hash_bytes(&nv, sizeof nv, h);
  h = hash_bytes(&nf, sizeof nf, h);
  h = hash_bytes(mesh.V.data(), sizeof(double) * static_cast<std::size_t>(mesh.V.size()), h);
  h = hash_bytes(mesh.F.data(), sizeof(int) * static_cast<std::size_t>(mesh.F.size()), h);
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

struct GeodesicOracle::Impl {
  Mesh mesh;
  GeodesicOracleOptions opt;
  GeodesicOracleStats stats;
  std::string folder;
  int n = 0;
  // Edge graph (CSR) with lengths, and for each face corner the face across the edge
  // (F(f, j), F(f, j+1)) with its corner index of F(f, j), -1 on a boundary.
  std::vector<int> adj_start, adj;
  std::vector<double> adj_len;
  std::vector<int> across;  // 3 * #F
  double longest_edge = 0;

  std::unordered_map<int, std::vector<double>> rows;  // exact (or heat) rows in memory
  std::unordered_set<int> rows_on_disk;
  std::unordered_map<std::uint64_t, double> local;  // exact local results, by pair_key
  std::unique_ptr<ExactGeodesicSolver> exact;
  std::unique_ptr<HeatGeodesicSolver> heat;

  void build_topology();
  void open_cache();
  const std::vector<double>* row(int v);  // memory or disk; null if absent
  void store_row(int v, std::vector<double> r);
  void store_local(const std::vector<std::pair<std::uint64_t, double>>& results);
  double edge_length(int a, int b) const;

  // Local route for one group: source a, targets bs. Returns false if the group should go
  // to full rows (submesh too large, or not buildable); else fills out (same order as bs).
  struct Scratch {
    std::vector<double> dist;
    std::vector<int> touched;
    std::vector<int> face_local;  // global face -> local face, -1
    std::vector<char> vflag;
  };
  void dijkstra(int a, const std::vector<int>& bs, double radius, Scratch& s, std::vector<double>& out) const;
  bool local_group(int a, const std::vector<int>& bs, const std::vector<double>& bounds, Scratch& s,
                   std::vector<double>& out, long& faces_used) const;
};

void GeodesicOracle::Impl::build_topology() {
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

double GeodesicOracle::Impl::edge_length(int a, int b) const {
  for (int k = adj_start[static_cast<std::size_t>(a)]; k < adj_start[static_cast<std::size_t>(a) + 1]; ++k)
    if (adj[static_cast<std::size_t>(k)] == b) return adj_len[static_cast<std::size_t>(k)];
  return -1;
}

void GeodesicOracle::Impl::open_cache() {
  if (opt.cache_dir.empty() || opt.method != GeodesicMethod::Exact) return;
  folder = (fs::path(opt.cache_dir) / ("geodesic-" + geodesic_cache_key(mesh))).string();
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (!fs::is_directory(folder, ec)) {
    folder.clear();  // an unusable cache only costs time
    return;
  }
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("row-", 0) == 0 && e.path().extension() == ".bin") {
      try {
        const int v = std::stoi(name.substr(4));
        if (v >= 0 && v < n) rows_on_disk.insert(v);
      } catch (...) {
      }
    } else if (name.rfind("pairs-", 0) == 0 && e.path().extension() == ".bin") {
      std::string s;
      if (!read_bytes(e.path(), s) || s.size() < 24 || std::memcmp(s.data(), kPairsMagic, 8) != 0) continue;
      std::size_t pos = 8;
      std::int64_t nv = 0, count = 0;
      get(s, pos, nv);
      get(s, pos, count);
      if (nv != n || count < 0 || s.size() != 24 + static_cast<std::size_t>(count) * 16) continue;
      for (std::int64_t i = 0; i < count; ++i) {
        std::int32_t a = 0, b = 0;
        double d = 0;
        get(s, pos, a);
        get(s, pos, b);
        get(s, pos, d);
        if (a >= 0 && a < n && b >= 0 && b < n) local[pair_key(a, b)] = d;
      }
    }
  }
}

const std::vector<double>* GeodesicOracle::Impl::row(int v) {
  auto it = rows.find(v);
  if (it != rows.end()) return &it->second;
  if (!rows_on_disk.count(v)) return nullptr;
  std::string s;
  const fs::path p = fs::path(folder) / ("row-" + std::to_string(v) + ".bin");
  std::int64_t nv = 0, src = 0;
  std::size_t pos = 8;
  if (!read_bytes(p, s) || s.size() != 24 + 8 * static_cast<std::size_t>(n) || std::memcmp(s.data(), kRowMagic, 8) != 0 ||
      !get(s, pos, nv) || !get(s, pos, src) || nv != n || src != v) {
    rows_on_disk.erase(v);
    return nullptr;
  }
  std::vector<double> r(static_cast<std::size_t>(n));
  std::memcpy(r.data(), s.data() + 24, 8 * static_cast<std::size_t>(n));
  ++stats.rows_loaded;
  return &(rows[v] = std::move(r));
}

void GeodesicOracle::Impl::store_row(int v, std::vector<double> r) {
  if (!folder.empty()) {
    std::string s;
    s.reserve(24 + 8 * r.size());
    s.append(kRowMagic, 8);
    put(s, static_cast<std::int64_t>(n));
    put(s, static_cast<std::int64_t>(v));
    s.append(reinterpret_cast<const char*>(r.data()), 8 * r.size());
    try {
      atomic_write_string((fs::path(folder) / ("row-" + std::to_string(v) + ".bin")).string(), s, Durability::cache);
      rows_on_disk.insert(v);
    } catch (const std::exception&) {
    }
  }
  rows[v] = std::move(r);
}

void GeodesicOracle::Impl::store_local(const std::vector<std::pair<std::uint64_t, double>>& results) {
  for (auto& [k, d] : results) local[k] = d;
  if (folder.empty() || results.empty()) return;
  std::string s;
  s.append(kPairsMagic, 8);
  put(s, static_cast<std::int64_t>(n));
  put(s, static_cast<std::int64_t>(results.size()));
  for (auto& [k, d] : results) {
    put(s, static_cast<std::int32_t>(k >> 32));
    put(s, static_cast<std::int32_t>(k & 0xffffffffu));
    put(s, d);
  }
  // A unique name per write: concurrent runs never overwrite each other's results.
  static std::atomic<unsigned> counter{0};
  const auto now = std::chrono::system_clock::now().time_since_epoch().count();
  char name[96];
  std::snprintf(name, sizeof name, "pairs-%lld-%d-%u.bin", static_cast<long long>(now), static_cast<int>(::getpid()),
                counter++);
  try {
    atomic_write_string((fs::path(folder) / name).string(), s, Durability::cache);
  } catch (const std::exception&) {
  }
}

void GeodesicOracle::Impl::dijkstra(int a, const std::vector<int>& bs, double radius, Scratch& s,
                                    std::vector<double>& out) const {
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

bool GeodesicOracle::Impl::local_group(int a, const std::vector<int>& bs, const std::vector<double>& bounds,
                                        Scratch& s, std::vector<double>& out, long& faces_used) const {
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
  if (static_cast<double>(faces.size()) > opt.local_max_face_fraction * nf) return false;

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

GeodesicOracle::GeodesicOracle(const Mesh& mesh, const GeodesicOracleOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& I = *impl_;
  I.mesh = mesh;
  I.opt = options;
  I.n = mesh.num_vertices();
  if (I.n == 0 || mesh.num_faces() == 0) throw std::invalid_argument("GeodesicOracle: empty mesh");
  I.build_topology();
  I.open_cache();
}
GeodesicOracle::~GeodesicOracle() = default;

const GeodesicOracleStats& GeodesicOracle::stats() const { return impl_->stats; }
void GeodesicOracle::reset_stats() { impl_->stats = {}; }
GeodesicMethod GeodesicOracle::method() const { return impl_->opt.method; }
const Mesh& GeodesicOracle::mesh() const { return impl_->mesh; }
std::string GeodesicOracle::cache_folder() const { return impl_->folder; }

Eigen::VectorXd GeodesicOracle::distances(const Eigen::VectorXi& a, const Eigen::VectorXi& b) {
  Impl& I = *impl_;
  const auto t0 = std::chrono::steady_clock::now();
  if (a.size() != b.size())
    throw std::invalid_argument("GeodesicOracle::distances: " + std::to_string(a.size()) + " sources but " +
                                std::to_string(b.size()) + " targets");
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    check_vertex(a(i), I.n, "pair");
    check_vertex(b(i), I.n, "pair");
  }
  const Eigen::Index np = a.size();
  I.stats.pairs += np;
  Eigen::VectorXd out = Eigen::VectorXd::Constant(np, std::numeric_limits<double>::quiet_NaN());

  if (I.opt.method == GeodesicMethod::Heat) {
    if (!I.heat) I.heat = std::make_unique<HeatGeodesicSolver>(I.mesh);
    for (Eigen::Index i = 0; i < np; ++i) {
      if (a(i) == b(i)) {
        out(i) = 0;
        ++I.stats.trivial;
        continue;
      }
      auto it = I.rows.find(a(i));
      if (it == I.rows.end()) {
        const Eigen::VectorXd r = I.heat->distances(a(i));
        it = I.rows.emplace(a(i), std::vector<double>(r.data(), r.data() + r.size())).first;
        ++I.stats.heat_rows;
      }
      out(i) = it->second[static_cast<std::size_t>(b(i))];
      ++I.stats.from_rows;
    }
    I.stats.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }

  // Routes 1-4; the rest become pending unordered pairs.
  std::unordered_map<std::uint64_t, std::vector<Eigen::Index>> pending;  // pair_key -> lines
  std::vector<std::pair<int, int>> pending_pairs;                         // (a, b) as first asked
  for (Eigen::Index i = 0; i < np; ++i) {
    const int x = a(i), y = b(i);
    if (x == y) {
      out(i) = 0;
      ++I.stats.trivial;
      continue;
    }
    if (const auto* r = I.row(x)) {
      out(i) = (*r)[static_cast<std::size_t>(y)];
      ++I.stats.from_rows;
      continue;
    }
    if (const auto* r = I.row(y)) {
      out(i) = (*r)[static_cast<std::size_t>(x)];
      ++I.stats.from_rows;
      continue;
    }
    const std::uint64_t k = pair_key(x, y);
    if (auto it = I.local.find(k); it != I.local.end()) {
      out(i) = it->second;
      ++I.stats.from_local_cache;
      continue;
    }
    if (const double e = I.edge_length(x, y); e >= 0) {
      out(i) = e;
      ++I.stats.trivial;
      continue;
    }
    auto [it, inserted] = pending.try_emplace(k);
    if (inserted) pending_pairs.push_back({x, y});
    it->second.push_back(i);
  }

  // Local route, grouped by the first vertex of each pair.
  std::vector<std::pair<int, int>> far;
  const auto t_local = std::chrono::steady_clock::now();
  if (!pending_pairs.empty() && I.opt.use_local) {
    std::map<int, std::vector<int>> groups_map;
    for (auto& [x, y] : pending_pairs) groups_map[x].push_back(y);
    std::vector<std::pair<int, std::vector<int>>> groups(groups_map.begin(), groups_map.end());
    const int ng = static_cast<int>(groups.size());
    std::vector<std::vector<double>> results(static_cast<std::size_t>(ng));
    std::vector<std::vector<char>> is_local(static_cast<std::size_t>(ng));
    std::vector<long> faces_used(static_cast<std::size_t>(ng), 0);
    const int nt = resolve_threads(I.opt.threads);
    std::vector<Impl::Scratch> scratch(static_cast<std::size_t>(nt));
    parallel_for(ng, nt, [&](int g) {
      Impl::Scratch& s = scratch[static_cast<std::size_t>(omp_get_thread_num())];
      const int x = groups[static_cast<std::size_t>(g)].first;
      const std::vector<int>& ys = groups[static_cast<std::size_t>(g)].second;
      std::vector<double> bound;
      I.dijkstra(x, ys, I.opt.local_radius, s, bound);
      std::vector<int> near;
      std::vector<double> near_bound;
      auto& flag = is_local[static_cast<std::size_t>(g)];
      flag.assign(ys.size(), 0);
      for (std::size_t i = 0; i < ys.size(); ++i)
        if (std::isfinite(bound[i])) {
          near.push_back(ys[i]);
          near_bound.push_back(bound[i]);
        }
      if (near.empty()) return;
      std::vector<double> d;
      if (!I.local_group(x, near, near_bound, s, d, faces_used[static_cast<std::size_t>(g)])) return;
      auto& res = results[static_cast<std::size_t>(g)];
      res.assign(ys.size(), kInf);
      for (std::size_t i = 0, k = 0; i < ys.size(); ++i)
        if (std::isfinite(bound[i])) {
          res[i] = d[k++];
          flag[i] = 1;
        }
    });
    std::vector<std::pair<std::uint64_t, double>> new_local;
    for (int g = 0; g < ng; ++g) {
      const int x = groups[static_cast<std::size_t>(g)].first;
      const auto& ys = groups[static_cast<std::size_t>(g)].second;
      bool any = false;
      for (std::size_t i = 0; i < ys.size(); ++i) {
        if (!is_local[static_cast<std::size_t>(g)][i]) {
          far.push_back({x, ys[i]});
          continue;
        }
        any = true;
        const std::uint64_t k = pair_key(x, ys[i]);
        const double d = results[static_cast<std::size_t>(g)][i];
        new_local.push_back({k, d});
        for (Eigen::Index line : pending[k]) out(line) = d;
        I.stats.local_pairs += static_cast<long>(pending[k].size());
      }
      if (any) {
        ++I.stats.local_groups;
        I.stats.local_faces += faces_used[static_cast<std::size_t>(g)];
      }
    }
    I.store_local(new_local);
  } else {
    far = pending_pairs;
  }
  const auto t_rows = std::chrono::steady_clock::now();
  I.stats.seconds_local += std::chrono::duration<double>(t_rows - t_local).count();

  // Full rows for the far pairs: greedy cover of the pairs by their endpoints, preferring
  // the first vertex of a pair on ties (in the evaluation, the ground-truth vertex, whose
  // row the next maps into the same target can reuse).
  if (!far.empty()) {
    std::unordered_map<int, std::vector<std::size_t>> incident;
    std::unordered_set<int> first_side;
    for (std::size_t p = 0; p < far.size(); ++p) {
      incident[far[p].first].push_back(p);
      incident[far[p].second].push_back(p);
      first_side.insert(far[p].first);
    }
    std::vector<char> covered(far.size(), 0);
    std::unordered_map<int, int> count;
    using Item = std::tuple<int, int, int>;  // (count, prefer first side, -vertex)
    std::priority_queue<Item> pq;
    for (auto& [v, ps] : incident) {
      count[v] = static_cast<int>(ps.size());
      pq.push({count[v], first_side.count(v) ? 1 : 0, -v});
    }
    std::vector<int> sources;
    std::size_t left = far.size();
    while (left > 0 && !pq.empty()) {
      auto [c, pref, negv] = pq.top();
      pq.pop();
      const int v = -negv;
      if (c != count[v]) {
        if (count[v] > 0) pq.push({count[v], pref, negv});
        continue;
      }
      if (c == 0) continue;
      sources.push_back(v);
      for (std::size_t p : incident[v]) {
        if (covered[p]) continue;
        covered[p] = 1;
        --left;
        --count[far[p].first];
        --count[far[p].second];
      }
    }
    if (!I.exact) I.exact = std::make_unique<ExactGeodesicSolver>(I.mesh);
    const Eigen::MatrixXd R = I.exact->rows(sources, I.opt.threads);
    for (std::size_t i = 0; i < sources.size(); ++i) {
      const Eigen::VectorXd r = R.row(static_cast<Eigen::Index>(i)).transpose();
      I.store_row(sources[i], std::vector<double>(r.data(), r.data() + r.size()));
    }
    I.stats.rows_computed += static_cast<long>(sources.size());
    for (auto& [x, y] : far) {
      const auto* r = I.row(x);
      const double d = r ? (*r)[static_cast<std::size_t>(y)] : (*I.row(y))[static_cast<std::size_t>(x)];
      const auto& lines = pending[pair_key(x, y)];
      for (Eigen::Index line : lines) out(line) = d;
      I.stats.from_rows += static_cast<long>(lines.size());
    }
  }
  I.stats.seconds_rows += std::chrono::duration<double>(std::chrono::steady_clock::now() - t_rows).count();
  I.stats.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace gfm
