// The mesh file formats' own readers and pre-checks (private to src/mesh/).
//
// OFF is read here entirely, ASCII and binary: OpenMesh's OFF reader trusts header counts
// for allocation, stops at comments it does not expect, reads coordinates as float and
// takes per-face colours for corners; OBJ is read here too (OpenMesh's reader stops the
// program on some malformed faces). PLY and STL are parsed by OpenMesh, after the counts
// their headers declare have been checked against the file's size here, so that a corrupt
// header cannot allocate without bound.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace gfm {

// Vertices and faces as the file lists them: faces are raw corner lists (any length, any
// index), so that validation can name the face at fault.
struct MeshSoup {
  Eigen::MatrixXd V;                    // #V by 3, in double precision
  std::vector<std::vector<int>> faces;  // corner indices, 0-based, as stored
};

// Reads an OFF file's bytes (`path` names it in errors). Accepts the keyword variants
// [C][N][4]OFF and nOFF of dimension 3 (with 4OFF, x y z w is divided by w), counts on
// the keyword's line or the next, '#' comments anywhere, per-vertex normals, colours or
// texture coordinates and per-face colours after the values used (ignored), and binary
// OFF ("OFF BINARY": big-endian 32-bit integers and floats). Throws InputError naming the
// file, the element and the problem; no count is trusted before the file's size is.
MeshSoup read_off(const std::string& path, const std::string& bytes);

// Reads an OBJ file's bytes: "v x y z" vertices (anything after z ignored) and "f" faces of
// any length whose corners are v, v/vt, v/vt/vn or v//vn, 1-based or negative (counted back
// from the last vertex read); '#' comments; every other statement is ignored. OpenMesh's
// OBJ reader aborts on a face without a readable corner. Throws InputError naming the line.
MeshSoup read_obj(const std::string& path, const std::string& bytes);

// The element counts of a PLY header against the bytes after it (ASCII: one line per
// element at least; binary: each element's fixed part). Throws InputError on a header
// that the file cannot hold, or that OpenMesh would misread.
void check_ply_counts(const std::string& path, const std::string& bytes);

// A binary STL holds exactly 84 + 50 n bytes for the n triangles its header declares.
void check_stl_counts(const std::string& path, const std::string& bytes);

}  // namespace gfm
