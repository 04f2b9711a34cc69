// Isotropic re-meshing (CGAL's Polygon_mesh_processing::isotropic_remeshing: edge splits,
// collapses, flips and tangential smoothing towards one target edge length, the new
// vertices projected back onto the input surface). The toolkit uses it to make shape
// families whose members share no connectivity (gfm-synth) and re-meshed copies of
// training shapes (gfm-train --remesh-copies; method.md, "Augmentation").
#pragma once

#include <string>

#include "gfm/mesh/mesh.h"

namespace gfm {

// The mean length of the mesh's edges (each edge once).
double mean_edge_length(const Mesh& mesh);

// Re-meshes `mesh` towards edges of length `edge_length` in `iterations` rounds. Boundaries
// are re-meshed like the rest. Deterministic: the same input gives the same output. Throws
// InputError naming `name` when the mesh is not an oriented 2-manifold (CGAL's surface mesh
// refuses the face), or when edge_length is not positive.
Mesh remesh_isotropic(const Mesh& mesh, double edge_length, int iterations, const std::string& name = "mesh");

// The CGAL version the re-meshing comes from ("5.5.1"): part of every cache key of a
// re-meshed mesh, since another version may place the vertices differently.
std::string remesh_library_version();

}  // namespace gfm
