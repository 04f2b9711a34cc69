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
};

struct MeshReport {
  int polygons_triangulated = 0;  // faces with more than 3 corners that were split
  int components = 0;             // connected components (through shared edges)
  std::vector<std::string> warnings;
};

// Reads a mesh by extension (.off, .obj, .ply, .stl; case-insensitive) and validates it.
// Throws InputError for a missing, empty or unparsable file, NaN/Inf coordinates,
// out-of-range face indices, faces with repeated corners, and every check the policy
// does not allow. Coordinates are returned as stored (no normalization).
Mesh read_mesh(const std::string& path, const MeshCheckPolicy& policy = {}, MeshReport* report = nullptr);

// Validates an in-memory mesh with the same checks as read_mesh; `name` is used in
// messages. Throws InputError; returns the report.
MeshReport check_mesh(const Mesh& mesh, const MeshCheckPolicy& policy = {}, const std::string& name = "mesh");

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
