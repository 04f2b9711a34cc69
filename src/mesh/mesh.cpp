#include "gfm/mesh/mesh.h"

#include <Eigen/Geometry>

#include <OpenMesh/Core/IO/IOManager.hh>
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/IO/importer/ImporterT.hh>
#include <OpenMesh/Core/Mesh/PolyMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numeric>
#include <queue>

#include <sstream>
#include <unordered_map>

#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "mesh/formats.h"
#include "util/union_find.h"

namespace gfm {

namespace {

struct DoubleTraits : public OpenMesh::DefaultTraits {
  typedef OpenMesh::Vec3d Point;
  typedef OpenMesh::Vec3d Normal;
  VertexAttributes(OpenMesh::Attributes::Color);
};
using PolyMesh = OpenMesh::PolyMesh_ArrayKernelT<DoubleTraits>;
using TriMeshOut = OpenMesh::TriMesh_ArrayKernelT<DoubleTraits>;

// Receives what OpenMesh's readers parse. Vertices go into an OpenMesh mesh as usual;
// faces are recorded as raw index lists (including invalid ones), so that validation
// can name the offending face instead of OpenMesh dropping it silently.
class SoupImporter : public OpenMesh::IO::ImporterT<PolyMesh> {
 public:
  explicit SoupImporter(PolyMesh& m) : OpenMesh::IO::ImporterT<PolyMesh>(m) {}
  OpenMesh::FaceHandle add_face(const VHandles& idx) override {
    std::vector<int> f(idx.size());
    for (size_t i = 0; i < idx.size(); ++i) f[i] = idx[i].idx();
    faces.push_back(std::move(f));
    return OpenMesh::FaceHandle();
  }
  // Header counts are not trusted for allocation (a corrupt header must not exhaust memory).
  void reserve(unsigned int, unsigned int, unsigned int) override {}
  std::vector<std::vector<int>> faces;
};

void silence_openmesh() {
  static bool done = false;
  if (!done) {
    ::omerr().disable();
    ::omlog().disable();
    ::omout().disable();
    done = true;
  }
}

// Text formats: a NaN or Inf coordinate makes OpenMesh's parsers lose their place (the
// error then surfaces as a misleading bad face index), so look for one first.
void check_nonfinite_tokens(const std::string& path, const std::string& bytes, const std::string& ext) {
  if (ext == ".ply" && bytes.find("format ascii") == std::string::npos) return;
  if (ext == ".stl" && bytes.compare(0, 5, "solid") != 0) return;
  std::istringstream in(bytes);
  std::string line;
  int lineno = 0;
  bool body = (ext != ".ply");
  while (std::getline(in, line)) {
    ++lineno;
    if (!body) {
      body = line.rfind("end_header", 0) == 0;
      continue;
    }
    std::istringstream ls(line);
    std::string tok;
    while (ls >> tok) {
      if (tok[0] == '#') break;
      std::string t = tok;
      if (t[0] == '+' || t[0] == '-') t = t.substr(1);
      for (auto& ch : t) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      if (t == "nan" || t == "inf" || t == "infinity" || t.rfind("nan(", 0) == 0)
        throw InputError(path + ":" + std::to_string(lineno) + ": non-finite coordinate '" + tok + "' (NaN or Inf)");
    }
  }
}

// Each undirected edge, keyed lower vertex * #V + higher vertex, with the number of
// triangles that use it.
std::unordered_map<long long, int> edge_uses(const Mesh& mesh) {
  const long long nv = mesh.num_vertices();
  std::unordered_map<long long, int> uses;
  uses.reserve(static_cast<std::size_t>(mesh.num_faces()) * 3);
  for (int f = 0; f < mesh.num_faces(); ++f)
    for (int c = 0; c < 3; ++c)
      ++uses[std::min(mesh.F(f, c), mesh.F(f, (c + 1) % 3)) * nv + std::max(mesh.F(f, c), mesh.F(f, (c + 1) % 3))];
  return uses;
}

// For each vertex, the vertex it is welded into (itself when none), as weld_seams describes;
// returns how many are welded into another.
int seam_roots(const Mesh& mesh, std::vector<int>& root) {
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  root.resize(static_cast<std::size_t>(nv));
  std::iota(root.begin(), root.end(), 0);
  std::vector<char> boundary(static_cast<std::size_t>(nv), 0);
  for (const auto& [key, count] : edge_uses(mesh))
    if (count == 1) boundary[static_cast<std::size_t>(key / nv)] = boundary[static_cast<std::size_t>(key % nv)] = 1;
  std::vector<int> b;
  for (int i = 0; i < nv; ++i)
    if (boundary[static_cast<std::size_t>(i)] && mesh.V.row(i).allFinite()) b.push_back(i);
  auto less = [&](int i, int j) {
    for (int c = 0; c < 3; ++c)
      if (mesh.V(i, c) != mesh.V(j, c)) return mesh.V(i, c) < mesh.V(j, c);
    return i < j;
  };
  std::sort(b.begin(), b.end(), less);
  // Groups of equal positions; a group two of whose members share a triangle is dropped.
  std::vector<int> group(static_cast<std::size_t>(nv), -1), first;
  for (std::size_t s = 0; s < b.size();) {
    std::size_t e = s + 1;
    while (e < b.size() && mesh.V.row(b[e]) == mesh.V.row(b[s])) ++e;
    if (e - s > 1) {
      for (std::size_t t = s; t < e; ++t) group[static_cast<std::size_t>(b[t])] = static_cast<int>(first.size());
      first.push_back(b[s]);  // the lowest-numbered member
    }
    s = e;
  }
  std::vector<char> dropped(first.size(), 0);
  for (int f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c) {
      const int g = group[static_cast<std::size_t>(mesh.F(f, c))];
      if (g >= 0 && g == group[static_cast<std::size_t>(mesh.F(f, (c + 1) % 3))])
        dropped[static_cast<std::size_t>(g)] = 1;
    }
  int merged = 0;
  for (int i = 0; i < nv; ++i) {
    const int g = group[static_cast<std::size_t>(i)];
    if (g < 0 || dropped[static_cast<std::size_t>(g)] || first[static_cast<std::size_t>(g)] == i) continue;
    root[static_cast<std::size_t>(i)] = first[static_cast<std::size_t>(g)];
    ++merged;
  }
  return merged;
}

}  // namespace

SeamWeld weld_seams(Mesh& mesh) {
  SeamWeld w;
  std::vector<int> root;
  w.merged = seam_roots(mesh, root);
  if (w.merged == 0) return w;
  const int nv = mesh.num_vertices();
  std::vector<int> kept(static_cast<std::size_t>(nv), -1);
  int next = 0;
  for (int i = 0; i < nv; ++i)
    if (root[static_cast<std::size_t>(i)] == i) kept[static_cast<std::size_t>(i)] = next++;
  w.input_to_vertex.resize(nv);
  Eigen::MatrixXd V(next, 3);
  for (int i = 0; i < nv; ++i) {
    w.input_to_vertex(i) = kept[static_cast<std::size_t>(root[static_cast<std::size_t>(i)])];  // a root is lower
    if (root[static_cast<std::size_t>(i)] == i) V.row(w.input_to_vertex(i)) = mesh.V.row(i);
  }
  for (int f = 0; f < mesh.num_faces(); ++f)
    for (int c = 0; c < 3; ++c) mesh.F(f, c) = w.input_to_vertex(mesh.F(f, c));
  mesh.V = std::move(V);
  return w;
}

BoundaryReport boundary_report(const Mesh& mesh, double radius) {
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  BoundaryReport r;
  UnionFind curves(nv);
  std::vector<char> on_boundary(static_cast<std::size_t>(nv), 0);
  const std::unordered_map<long long, int> uses = edge_uses(mesh);
  for (const auto& [key, count] : uses) {
    if (count != 1) continue;
    const int a = static_cast<int>(key / nv), b = static_cast<int>(key % nv);
    r.length += (mesh.V.row(a) - mesh.V.row(b)).norm();
    curves.unite(a, b);
    on_boundary[static_cast<std::size_t>(a)] = on_boundary[static_cast<std::size_t>(b)] = 1;
  }
  if (r.length == 0) return r;  // closed: no distances needed
  std::vector<std::vector<std::pair<int, double>>> adjacent(static_cast<std::size_t>(nv));
  for (const auto& entry : uses) {
    const int a = static_cast<int>(entry.first / nv), b = static_cast<int>(entry.first % nv);
    const double len = (mesh.V.row(a) - mesh.V.row(b)).norm();
    adjacent[static_cast<std::size_t>(a)].push_back({b, len});
    adjacent[static_cast<std::size_t>(b)].push_back({a, len});
  }
  for (int i = 0; i < nv; ++i)
    if (on_boundary[static_cast<std::size_t>(i)] && curves.find(i) == i) ++r.loops;
  // Edge-path distance from the boundary (Dijkstra from every boundary vertex at once).
  std::vector<double> dist(static_cast<std::size_t>(nv), std::numeric_limits<double>::infinity());
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  for (int i = 0; i < nv; ++i)
    if (on_boundary[static_cast<std::size_t>(i)]) queue.push({dist[static_cast<std::size_t>(i)] = 0, i});
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > dist[static_cast<std::size_t>(v)] || d > radius) continue;
    for (const auto& [w, len] : adjacent[static_cast<std::size_t>(v)])
      if (d + len < dist[static_cast<std::size_t>(w)]) queue.push({dist[static_cast<std::size_t>(w)] = d + len, w});
  }
  const Eigen::VectorXd areas = face_areas(mesh);
  double near = 0, total = 0;
  for (int f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c) {
      total += areas(f) / 3;
      if (dist[static_cast<std::size_t>(mesh.F(f, c))] <= radius) near += areas(f) / 3;
    }
  r.near_area = total > 0 ? near / total : 0;
  return r;
}

Eigen::VectorXi to_mesh_ids(const Eigen::VectorXi& input_ids, const Eigen::VectorXi& input_to_vertex,
                            const std::string& what) {
  if (input_to_vertex.size() == 0) return input_ids;
  Eigen::VectorXi out(input_ids.size());
  for (Eigen::Index i = 0; i < input_ids.size(); ++i) {
    if (input_ids(i) < 0 || input_ids(i) >= input_to_vertex.size())
      throw InputError(what + ": entry " + std::to_string(i) + " is vertex " + std::to_string(input_ids(i)) +
                       ", out of range [0, " + std::to_string(input_to_vertex.size()) + ")");
    out(i) = input_to_vertex(input_ids(i));
  }
  return out;
}

Eigen::VectorXi map_to_input_ids(const Eigen::VectorXi& T12, const Eigen::VectorXi& source_input_to_vertex,
                                 const Eigen::VectorXi& target_input_to_vertex) {
  Eigen::VectorXi lowest;  // target vertex -> its lowest file id
  if (target_input_to_vertex.size()) {
    lowest = Eigen::VectorXi::Constant(target_input_to_vertex.maxCoeff() + 1, -1);
    for (Eigen::Index i = target_input_to_vertex.size() - 1; i >= 0; --i)
      lowest(target_input_to_vertex(i)) = static_cast<int>(i);
  }
  const Eigen::VectorXi rows = source_input_to_vertex.size()
                                   ? source_input_to_vertex
                                   : Eigen::VectorXi::LinSpaced(T12.size(), 0, static_cast<int>(T12.size()) - 1);
  Eigen::VectorXi out(rows.size());
  for (Eigen::Index i = 0; i < rows.size(); ++i) {
    const int t = T12(rows(i));
    out(i) = lowest.size() ? lowest(t) : t;
  }
  return out;
}

Mesh read_mesh(const std::string& path, const MeshCheckPolicy& policy, MeshReport* report_out) {
  silence_openmesh();
  const std::string ext = file_extension(path);
  if (ext != ".off" && ext != ".obj" && ext != ".ply" && ext != ".stl")
    throw InputError(path + ": unsupported mesh format '" + ext + "' (expected .off, .obj, .ply or .stl)");
  const std::string bytes = read_file_bytes(path);
  if (bytes.find_first_not_of(" \t\r\n") == std::string::npos) throw InputError(path + ": empty file");
  MeshSoup soup;
  if (ext == ".off") {
    soup = read_off(path, bytes);
  } else if (ext == ".obj") {
    soup = read_obj(path, bytes);
  } else {
    check_nonfinite_tokens(path, bytes, ext);
    if (ext == ".ply") check_ply_counts(path, bytes);
    if (ext == ".stl") check_stl_counts(path, bytes);
    PolyMesh om;
    SoupImporter importer(om);
    OpenMesh::IO::Options opt;
    if (!OpenMesh::IO::IOManager().read(path, importer, opt))
      throw InputError(path + ": cannot parse as " + ext.substr(1) + " (malformed or truncated file)");
    const int nv = static_cast<int>(om.n_vertices());
    soup.V.resize(nv, 3);
    for (int i = 0; i < nv; ++i) {
      const auto& p = om.point(OpenMesh::VertexHandle(i));
      for (int c = 0; c < 3; ++c) {
        if (!std::isfinite(p[c]))
          throw InputError(path + ": vertex " + std::to_string(i) + " has a non-finite coordinate (NaN or Inf)");
        soup.V(i, c) = p[c];
      }
    }
    soup.faces = std::move(importer.faces);
  }
  const int nv = static_cast<int>(soup.V.rows());
  if (nv == 0) throw InputError(path + ": mesh has no vertices");
  if (soup.faces.empty()) throw InputError(path + ": mesh has no faces");

  Mesh mesh;
  mesh.V = std::move(soup.V);

  MeshReport report;
  std::vector<std::array<int, 3>> tris;
  tris.reserve(soup.faces.size());
  for (size_t fi = 0; fi < soup.faces.size(); ++fi) {
    const auto& f = soup.faces[fi];
    const std::string where = path + ": face " + std::to_string(fi);
    if (f.size() < 3) throw InputError(where + " has " + std::to_string(f.size()) + " corners (at least 3 needed)");
    for (size_t a = 0; a < f.size(); ++a) {
      if (f[a] < 0 || f[a] >= nv)
        throw InputError(where + " refers to vertex " + std::to_string(f[a]) + ", out of range [0, " +
                         std::to_string(nv) + ")");
      for (size_t b = a + 1; b < f.size(); ++b)
        if (f[a] == f[b]) throw InputError(where + " repeats vertex " + std::to_string(f[a]));
    }
    if (f.size() > 3) {
      if (!policy.triangulate)
        throw InputError(where + " has " + std::to_string(f.size()) +
                         " corners; only triangle meshes are accepted (enable triangulation to split polygons)");
      ++report.polygons_triangulated;
    }
    for (size_t a = 1; a + 1 < f.size(); ++a) tris.push_back({f[0], f[a], f[a + 1]});
  }
  mesh.F.resize(static_cast<int>(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i)
    for (int c = 0; c < 3; ++c) mesh.F(static_cast<int>(i), c) = tris[i][c];
  if (report.polygons_triangulated > 0)
    report.warnings.push_back(path + ": " + std::to_string(report.polygons_triangulated) +
                              " polygon(s) with more than 3 corners were fan-triangulated");

  report.input_vertices = mesh.num_vertices();
  Mesh probe;  // without welding, only to count the seams
  SeamWeld weld = policy.weld ? weld_seams(mesh) : weld_seams(probe = mesh);
  if (weld.merged > 0 && policy.weld) {
    report.seam_vertices_welded = weld.merged;
    report.input_to_vertex = std::move(weld.input_to_vertex);
    report.warnings.push_back(path + ": " + std::to_string(weld.merged) +
                              " seam vertex(es) welded (boundary vertices at exactly the position of another); "
                              "maps and .vts files keep the file's vertex ids (--no-weld keeps the seams apart)");
  } else if (weld.merged > 0) {
    report.warnings.push_back(path + ": " + std::to_string(weld.merged) +
                              " boundary vertex(es) lie at exactly the position of another (a seam): the surface "
                              "stays cut there, which splits its Laplacian (welding is the default without --no-weld)");
  }

  MeshReport checks;
  try {
    checks = check_mesh(mesh, policy, path);
  } catch (const InputError& e) {
    if (report.seam_vertices_welded == 0) throw;
    throw InputError(std::string(e.what()) + " (after welding " + std::to_string(report.seam_vertices_welded) +
                     " seam vertices; --no-weld keeps them apart)");
  }
  report.components = checks.components;
  report.warnings.insert(report.warnings.end(), checks.warnings.begin(), checks.warnings.end());
  if (report_out) *report_out = report;
  return mesh;
}

Eigen::VectorXd face_areas(const Mesh& mesh) {
  // Edge vectors are scaled by the largest coordinate first, so that a tiny (1e-150) or
  // huge mesh does not underflow or overflow in the cross product.
  const double s = mesh.V.size() ? mesh.V.cwiseAbs().maxCoeff() : 0.0;
  Eigen::VectorXd a = Eigen::VectorXd::Zero(mesh.num_faces());
  if (!(s > 0) || !std::isfinite(s)) return a;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const Eigen::Vector3d p0 = mesh.V.row(mesh.F(f, 0)) / s;
    const Eigen::Vector3d p1 = mesh.V.row(mesh.F(f, 1)) / s;
    const Eigen::Vector3d p2 = mesh.V.row(mesh.F(f, 2)) / s;
    a(f) = 0.5 * (p1 - p0).cross(p2 - p0).norm() * s * s;
  }
  return a;
}

double surface_area(const Mesh& mesh) { return face_areas(mesh).sum(); }

MeshReport check_mesh(const Mesh& mesh, const MeshCheckPolicy& policy, const std::string& name) {
  MeshReport report;
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  if (nv == 0) throw InputError(name + ": mesh has no vertices");
  if (nf == 0) throw InputError(name + ": mesh has no faces");
  if (mesh.V.cols() != 3 || mesh.F.cols() != 3) throw InputError(name + ": V must be #V by 3 and F #F by 3");
  for (int i = 0; i < nv; ++i)
    if (!mesh.V.row(i).allFinite())
      throw InputError(name + ": vertex " + std::to_string(i) + " has a non-finite coordinate (NaN or Inf)");
  for (int f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c) {
      const int v = mesh.F(f, c);
      if (v < 0 || v >= nv)
        throw InputError(name + ": face " + std::to_string(f) + " refers to vertex " + std::to_string(v) +
                         ", out of range [0, " + std::to_string(nv) + ")");
      if (mesh.F(f, (c + 1) % 3) == v)
        throw InputError(name + ": face " + std::to_string(f) + " repeats vertex " + std::to_string(v));
    }

  // Zero-area triangles, relative to the mean triangle area.
  const Eigen::VectorXd areas = face_areas(mesh);
  const double mean_area = areas.sum() / nf;
  if (!(mean_area > 0)) throw InputError(name + ": every triangle has zero area");
  int degenerate = 0, first_degenerate = -1;
  for (int f = 0; f < nf; ++f)
    if (areas(f) <= 1e-12 * mean_area) {
      if (degenerate++ == 0) first_degenerate = f;
    }
  if (degenerate > 0) {
    const std::string msg = name + ": " + std::to_string(degenerate) + " triangle(s) have zero area (first: face " +
                            std::to_string(first_degenerate) + ")";
    if (!policy.allow_degenerate) throw InputError(msg);
    report.warnings.push_back(msg);
  }

  // Unreferenced vertices.
  std::vector<char> used(nv, 0);
  for (int f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c) used[mesh.F(f, c)] = 1;
  const int unused = static_cast<int>(std::count(used.begin(), used.end(), 0));
  if (unused > 0) {
    const int first = static_cast<int>(std::find(used.begin(), used.end(), 0) - used.begin());
    const std::string msg = name + ": " + std::to_string(unused) +
                            " vertex(es) are not used by any face (first: vertex " + std::to_string(first) + ")";
    if (!policy.allow_unreferenced) throw InputError(msg);
    report.warnings.push_back(msg);
  }

  // Non-manifold edges: an undirected edge in more than two triangles.
  std::unordered_map<long long, int> edge_count;
  edge_count.reserve(static_cast<size_t>(nf) * 3);
  int nonmanifold = 0;
  long long first_edge = -1;
  for (int f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c) {
      const long long a = std::min(mesh.F(f, c), mesh.F(f, (c + 1) % 3));
      const long long b = std::max(mesh.F(f, c), mesh.F(f, (c + 1) % 3));
      const long long key = a * nv + b;
      if (++edge_count[key] == 3) {
        if (nonmanifold++ == 0) first_edge = key;
      }
    }
  if (nonmanifold > 0) {
    const std::string msg = name + ": " + std::to_string(nonmanifold) +
                            " non-manifold edge(s) shared by more than two triangles (first: vertices " +
                            std::to_string(first_edge / nv) + "-" + std::to_string(first_edge % nv) + ")";
    if (!policy.allow_non_manifold) throw InputError(msg);
    report.warnings.push_back(msg);
  }

  // Connected components through shared vertices of triangles (union-find).
  UnionFind sets(nv);
  for (int f = 0; f < nf; ++f)
    for (int c = 1; c < 3; ++c) sets.unite(mesh.F(f, 0), mesh.F(f, c));
  int components = 0;
  for (int i = 0; i < nv; ++i)
    if (used[i] && sets.find(i) == i) ++components;
  report.components = components;
  if (components > 1) {
    const std::string msg =
        name + ": mesh has " + std::to_string(components) + " connected components (the spectral pipeline expects one)";
    if (!policy.allow_components) throw InputError(msg);
    report.warnings.push_back(msg);
  }
  return report;
}

void write_mesh(const std::string& path, const Mesh& mesh, const Eigen::MatrixXd& colors) {
  silence_openmesh();
  const std::string ext = file_extension(path);
  if (ext != ".off" && ext != ".ply")
    throw InputError(path + ": unsupported output format '" + ext + "' (expected .off or .ply)");
  if (colors.size() != 0 && (colors.rows() != mesh.V.rows() || colors.cols() != 3))
    throw InputError(path + ": colours must be #V by 3");
  TriMeshOut om;
  std::vector<TriMeshOut::VertexHandle> vh(mesh.num_vertices());
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    vh[i] = om.add_vertex(TriMeshOut::Point(mesh.V(i, 0), mesh.V(i, 1), mesh.V(i, 2)));
    if (colors.size() != 0) {
      auto to8 = [](double x) { return static_cast<unsigned char>(std::lround(std::clamp(x, 0.0, 1.0) * 255.0)); };
      om.set_color(vh[i], TriMeshOut::Color(to8(colors(i, 0)), to8(colors(i, 1)), to8(colors(i, 2))));
    }
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const auto fh = om.add_face(vh[mesh.F(f, 0)], vh[mesh.F(f, 1)], vh[mesh.F(f, 2)]);
    if (!fh.is_valid())
      throw InputError(path + ": cannot write face " + std::to_string(f) + " (non-manifold connectivity)");
  }
  OpenMesh::IO::Options opt;
  if (colors.size() != 0) opt += OpenMesh::IO::Options::VertexColor;
  // Into memory first: OpenMesh's file writer reports success on a full disk, the toolkit's
  // own write checks every byte (atomic_write_string).
  std::ostringstream os;
  if (!OpenMesh::IO::write_mesh(om, os, ext, opt, 10)) throw InputError(path + ": writing the mesh failed");
  atomic_write_string(path, os.str());
}

Mesh normalize_unit_area(const Mesh& mesh, double* scale) {
  Mesh out = mesh;
  const Eigen::RowVector3d mean = mesh.V.colwise().mean();
  const double area = surface_area(mesh);
  if (!(area > 0)) throw InputError("cannot normalize a mesh of zero area");
  const double s = 1.0 / std::sqrt(area);
  out.V = (mesh.V.rowwise() - mean) * s;
  if (scale) *scale = s;
  return out;
}

}  // namespace gfm
