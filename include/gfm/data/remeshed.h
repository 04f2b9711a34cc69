// Re-meshed copies of training shapes, the augmentation of gfm-train --remesh-copies
// (method.md, "Augmentation"): the same surface with other vertices and other connectivity,
// so that a network does not learn the sampling of one mesh. A copy carries the ground truth
// over by nearest vertex, the way FAUST_r's own .vts files were made.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "gfm/mesh/mesh.h"

namespace gfm {

struct RemeshedCopy {
  Mesh mesh;            // in the coordinates of the mesh it was made from
  Eigen::VectorXi vts;  // entry l: the copy's vertex nearest to the original's vertex vts(l) (0-based)
  bool from_cache = false;
  std::vector<std::string> warnings;  // e.g. a damaged cache entry that was ignored and recomputed
};

// The cache key of a re-meshing: the mesh's content, the edge length's exact bits, the
// rounds and the CGAL version (remesh_library_version()).
std::string remesh_cache_key(const Mesh& mesh, double edge_length, int iterations);

// Re-meshes `mesh` (remesh_isotropic) and carries `vts` (0-based vertices of `mesh`) over.
// With a cache_dir, the re-meshed mesh is read from or written to remesh-<key>.bin there
// (a sealed entry, util/binary.h, written atomically); an entry that fails its checks is
// recomputed, with a warning that names the entry's file. `name` leads every error.
RemeshedCopy remeshed_copy(const Mesh& mesh, const Eigen::VectorXi& vts, double edge_length, int iterations,
                           const std::string& cache_dir, const std::string& name);

}  // namespace gfm
