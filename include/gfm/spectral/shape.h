// A shape ready for spectral work: the unit-area mesh, its mass and its Laplacian basis,
// with an on-disk cache of bases so that a dataset is decomposed once. Every cache entry
// carries checksums of its header and payload (util/binary.h); a damaged entry is never
// used: the basis is recomputed, with a warning.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "gfm/mesh/mesh.h"
#include "gfm/spectral/eigs.h"
#include "gfm/spectral/laplacian.h"

namespace gfm {

// Shape::boundary's radius, in unit-area units (about 7 cm on an adult's body).
constexpr double kNearBoundary = 0.05;

struct ShapeOptions {
  int k = 100;                       // eigenpairs to compute and store (k_store of method.md)
  MassType mass = MassType::Lumped;  // mass matrix
  std::string cache_dir;             // "" = no cache; else bases are read from / written to this folder
  MeshCheckPolicy policy;            // validation of the input mesh
  EigsOptions eigs;
};

struct Shape {
  std::string name;  // file stem ("tr_reg_080")
  // The file it was read from, or for a shape made in memory what it was made from, as
  // messages name it ("tr_reg_000~1 (a re-meshed copy of .../tr_reg_000.off)"); "" otherwise.
  std::string path;
  Mesh mesh;         // normalized: vertex mean at 0, total area 1
  double scale = 1;  // mesh.V = (original V - mean) * scale
  double original_area = 0;
  Eigen::VectorXd mass;  // diagonal of M (#V), sums to 1
  Basis basis;           // W Phi = M Phi Lambda, Phi^T M Phi = I
  bool basis_from_cache = false;
  // For a shape read from a file whose seams were welded (read_mesh): the vertex each of the
  // file's vertices became. Empty when the ids are the file's.
  Eigen::VectorXi input_to_vertex;
  // The boundary of the normalized mesh, with the area within kNearBoundary of it.
  BoundaryReport boundary;

  // Problems met on the way, e.g. a damaged cache entry that was ignored and recomputed
  // (each is also printed to stderr as "warning: ...").
  std::vector<std::string> warnings;
  int num_vertices() const { return mesh.num_vertices(); }
  // Vertices its file lists (num_vertices() unless seams were welded).
  int input_vertices() const {
    return input_to_vertex.size() ? static_cast<int>(input_to_vertex.size()) : num_vertices();
  }

  // How error messages name the shape: its path, else its name.
  const std::string& label() const { return path.empty() ? name : path; }
};

// Builds a shape from a mesh (normalizes it, computes M and the basis, or loads the basis
// from the cache). `name` is used in messages.
Shape make_shape(const Mesh& mesh, const ShapeOptions& options, const std::string& name = "mesh");

// read_mesh + make_shape; the mesh's warnings (a welded seam, an allowed check) are printed
// to stderr and kept in Shape::warnings.
Shape load_shape(const std::string& path, const ShapeOptions& options = {});

// The rotation R (a signed permutation, det +1) that takes the direction `axis` ("x", "y",
// "z", "-x", "-y" or "-z") to +y, the toolkit's up axis (the one a model's rotation
// augmentation turns about): V_up = V R^T. Throws InputError for another string.
Eigen::Matrix3d rotation_to_y_up(const std::string& axis);

// Turns a shape whose up direction is `axis` so that it points along +y (mesh.V = V R^T).
// Its mass and basis do not change: they do not depend on the orientation.
void turn_up(Shape& shape, const std::string& axis);

// Cache key of a basis: the normalized mesh's content and every parameter that changes
// the result.
std::string basis_cache_key(const Mesh& normalized_mesh, const ShapeOptions& options);

// Default cache folder: $GFM_CACHE_DIR, else $XDG_CACHE_HOME/gfm, else ~/.cache/gfm.
std::string default_cache_dir();

}  // namespace gfm
