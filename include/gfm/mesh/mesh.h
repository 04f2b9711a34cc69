// Triangle meshes: reading (OFF, OBJ, PLY, STL), validation, writing (OFF, PLY with
// per-vertex colours), and the unit-area normalization every shape goes through.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace gfm {

// V: #V by 3 vertex positions (double). F: #F by 3 triangles, 0-based indices into V,
// counter-clockwise seen from outside.
struct Mesh {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  int num_vertices() const { return static_cast<int>(V.rows()); }
  int num_faces() const { return static_cast<int>(F.rows()); }
};

// What to do with a mesh that is not a clean single-component manifold triangle mesh.
// A check that is not allowed throws InputError naming the file, the element and the
// problem; an allowed one adds a line to MeshReport::warnings.
struct MeshCheckPolicy {
  bool triangulate = true;          // fan-triangulate polygons (false: refuse them)
  bool allow_degenerate = false;    // zero-area triangles (they break cotangent weights)
  bool allow_unreferenced = false;  // vertices used by no face (they get zero mass)
  bool allow_non_manifold = false;  // edges shared by more than two faces
  bool allow_components = false;    // more than one connected component
  bool weld = true;                 // weld seams (weld_seams below; false: keep them apart, with a warning)
};

struct MeshReport {
  int polygons_triangulated = 0;  // faces with more than 3 corners that were split
  int components = 0;             // connected components (through shared edges)
  int input_vertices = 0;         // vertices the file lists
  int seam_vertices_welded = 0;   // of them, merged into another (weld_seams)
  // The vertex of the returned mesh that each of the file's vertices became (#input_vertices);
  // empty when no vertex was welded (the ids are the file's).
  Eigen::VectorXi input_to_vertex;
  std::vector<std::string> warnings;
};

// Reads a mesh by extension (.off, .obj, .ply, .stl; case-insensitive) and validates it.
// Throws InputError for a missing, empty or unparsable file, NaN/Inf coordinates,
// out-of-range face indices, faces with repeated corners, and every check the policy
// does not allow. Coordinates are returned as stored (no normalization). Seams are welded
// (policy.weld; a warning names the file and the count): the report then maps the file's
// vertex ids to the mesh's (input_to_vertex).
Mesh read_mesh(const std::string& path, const MeshCheckPolicy& policy = {}, MeshReport* report = nullptr);

// Validates an in-memory mesh with the same checks as read_mesh; `name` is used in
// messages. Throws InputError; returns the report.
MeshReport check_mesh(const Mesh& mesh, const MeshCheckPolicy& policy = {}, const std::string& name = "mesh");

// A seam is a slit in the surface: boundary vertices lying at exactly the position of another
// boundary vertex, as texture (UV) and material seams leave them in OBJ and PLY files. The cut
// splits the Laplacian there, so that the two sides of the slit do not see each other. Welding
// merges each such group into its lowest-numbered vertex and renumbers the remaining vertices
// in order. Coincident vertices inside the surface (each with its full fan of triangles, as
// some re-meshed FAUST shapes have) are left alone: merging them would pinch the surface. A
// group two of whose vertices share a triangle is left alone too (it would degenerate).
struct SeamWeld {
  int merged = 0;  // vertices removed
  // #V of the mesh before: the vertex each one became; empty when nothing was merged.
  Eigen::VectorXi input_to_vertex;
};
SeamWeld weld_seams(Mesh& mesh);

// The ids of a welded mesh and its file's (SeamWeld::input_to_vertex; an empty one is the
// identity). to_mesh_ids maps file ids (a .vts, a map's entries) to the mesh's;
// map_to_input_ids rewrites a point map between two welded meshes (source vertex -> target
// vertex) as one between the files: a row per source file vertex, and for each target vertex
// its lowest file id. Throws InputError for an id out of range (`what` names the ids).
Eigen::VectorXi to_mesh_ids(const Eigen::VectorXi& input_ids, const Eigen::VectorXi& input_to_vertex,
                            const std::string& what = "vertex ids");
Eigen::VectorXi map_to_input_ids(const Eigen::VectorXi& T12, const Eigen::VectorXi& source_input_to_vertex,
                                 const Eigen::VectorXi& target_input_to_vertex);

// The boundary of an open surface (a partial scan, a hole): its closed curves, their total
// length, and the fraction of the surface's area (each vertex a third of its triangles')
// within `radius` of them along the edges. A closed surface has 0, 0, 0.
struct BoundaryReport {
  int loops = 0;
  double length = 0;
  double near_area = 0;
};
BoundaryReport boundary_report(const Mesh& mesh, double radius);

// Writes OFF or PLY (by extension). colors: empty, or #V by 3 in [0,1] (per-vertex
// colours). The file is written to a temporary name and renamed into place.
void write_mesh(const std::string& path, const Mesh& mesh, const Eigen::MatrixXd& colors = Eigen::MatrixXd());

// Per-face areas (#F), and their sum.
Eigen::VectorXd face_areas(const Mesh& mesh);
double surface_area(const Mesh& mesh);

// The normalization of method.md: translate the vertex mean to the origin and scale so
// that the total surface area is 1. Returns the normalized mesh; if given, `scale`
// receives the factor s with V_normalized = (V - mean) * s, i.e. s = 1 / sqrt(area).
Mesh normalize_unit_area(const Mesh& mesh, double* scale = nullptr);

}  // namespace gfm
