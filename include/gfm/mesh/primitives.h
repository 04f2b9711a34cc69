// Simple meshes made in code: for tests, examples and synthetic data.
#pragma once

#include "gfm/mesh/mesh.h"

namespace gfm {

// Icosahedron subdivided `levels` times (each level splits every triangle in four),
// vertices projected onto the sphere of the given radius. 10 * 4^levels + 2 vertices.
Mesh icosphere(int levels, double radius = 1.0);

// The rectangle [0, width] x [0, height] in the z = 0 plane, nx by ny cells, each cell
// split into two triangles along alternating diagonals. (nx+1)(ny+1) vertices.
Mesh grid_rectangle(int nx, int ny, double width, double height);

// The mesh with its vertices renumbered: new vertex i is old vertex perm[i]
// (perm a permutation of 0..#V-1); faces follow.
Mesh permute_vertices(const Mesh& mesh, const Eigen::VectorXi& perm);

}  // namespace gfm
