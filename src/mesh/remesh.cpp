#include "gfm/mesh/remesh.h"

#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/version.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "gfm/util/error.h"
#include "util/text.h"

namespace gfm {

namespace {
using Kernel = CGAL::Simple_cartesian<double>;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;
namespace PMP = CGAL::Polygon_mesh_processing;
}  // namespace

double mean_edge_length(const Mesh& mesh) {
  // Each face's three sides as (lower, higher) vertex pairs, sorted, so that an edge two faces
  // share is one run of equal pairs, counted once.
  double sum = 0;
  long count = 0;
  std::vector<std::pair<int, int>> edges;
  edges.reserve(static_cast<size_t>(mesh.num_faces()) * 3);
  for (int f = 0; f < mesh.num_faces(); ++f)
    for (int c = 0; c < 3; ++c) {
      const int a = mesh.F(f, c), b = mesh.F(f, (c + 1) % 3);
      edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(edges.begin(), edges.end());
  for (size_t e = 0; e < edges.size(); ++e) {
    if (e > 0 && edges[e] == edges[e - 1]) continue;
    sum += (mesh.V.row(edges[e].first) - mesh.V.row(edges[e].second)).norm();
    ++count;
  }
  return count > 0 ? sum / static_cast<double>(count) : 0.0;
}

Mesh remesh_isotropic(const Mesh& in, double edge_length, int iterations, const std::string& name) {
  if (!(edge_length > 0) || !std::isfinite(edge_length))
    throw InputError(name + ": re-meshing needs a positive edge length (got " + format_number(edge_length) + ")");
  SurfaceMesh sm;
  std::vector<SurfaceMesh::Vertex_index> vh(static_cast<size_t>(in.num_vertices()));
  for (int i = 0; i < in.num_vertices(); ++i)
    vh[static_cast<size_t>(i)] = sm.add_vertex(Kernel::Point_3(in.V(i, 0), in.V(i, 1), in.V(i, 2)));
  for (int f = 0; f < in.num_faces(); ++f)
    if (sm.add_face(vh[static_cast<size_t>(in.F(f, 0))], vh[static_cast<size_t>(in.F(f, 1))],
                    vh[static_cast<size_t>(in.F(f, 2))]) == SurfaceMesh::null_face())
      throw InputError(name + ": face " + std::to_string(f) +
                       " cannot join the others as an oriented 2-manifold, so the mesh cannot be re-meshed");
  PMP::isotropic_remeshing(faces(sm), edge_length, sm, CGAL::parameters::number_of_iterations(iterations));
  sm.collect_garbage();
  Mesh out;
  out.V.resize(static_cast<int>(sm.number_of_vertices()), 3);
  for (auto v : sm.vertices()) {
    const auto& p = sm.point(v);
    out.V.row(static_cast<int>(v.idx())) << p.x(), p.y(), p.z();
  }
  out.F.resize(static_cast<int>(sm.number_of_faces()), 3);
  int f = 0;
  for (auto fh : sm.faces()) {
    int c = 0;
    for (auto v : vertices_around_face(sm.halfedge(fh), sm)) out.F(f, c++) = static_cast<int>(v.idx());
    ++f;
  }
  return out;
}

std::string remesh_library_version() { return CGAL_VERSION_STR; }

}  // namespace gfm
