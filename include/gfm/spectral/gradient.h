// Gradients of vertex functions on a triangle mesh, in a tangent frame at every vertex: the
// operator the intrinsic backbone's spatial gradient features read (docs/method.md, "Tangent
// frames and vertex gradients").
//
// At vertex i, with unit normal n_i, the frame is (e1_i, e2_i, n_i), right-handed. The gradient
// of f at i is the least-squares fit g in R^2 to the differences along the edges ij, each edge
// projected onto the tangent plane and written in the frame:
//   a_ij = ((p_j - p_i) . e1_i, (p_j - p_i) . e2_i),   g_i = argmin_g sum_j (a_ij . g - (f_j - f_i))^2
// So g_i = (sum_j a_ij a_ij^T)^-1 sum_j a_ij (f_j - f_i), exact for every function that is
// linear on a flat neighbourhood. The two components are two sparse operators, x and y.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "gfm/mesh/mesh.h"

namespace gfm {

struct TangentFrames {
  Eigen::MatrixXd normal;  // V by 3, unit
  Eigen::MatrixXd e1;      // V by 3, unit, orthogonal to the normal
  Eigen::MatrixXd e2;      // V by 3, normal x e1
};

// Normals: the area-weighted mean of the normals of the faces around the vertex (the faces'
// winding gives their sign); where they cancel (their sum shorter than 1e-6 of their lengths'
// sum: faces folded back onto each other), the mean over the vertex's faces and its
// neighbours' faces. e1: the edge to the vertex's lowest-numbered neighbour, projected onto the
// tangent plane and normalized, so that the frame moves with the surface under a rigid motion.
// Throws InputError on a vertex with no face, or whose normals cancel even with its
// neighbours'.
TangentFrames tangent_frames(const Mesh& mesh);

struct VertexGradient {
  Eigen::SparseMatrix<double> x;  // V by V: (x f)_i = g_i . (1, 0), the component along e1_i
  Eigen::SparseMatrix<double> y;  // V by V: along e2_i
};

// The least-squares gradient above, for every vertex. The 2 by 2 system of a vertex whose
// edges all lie on one line (or project onto one) is singular; a ridge of 1e-10 of its trace
// makes it solvable and gives the fit's minimum-norm answer there.
VertexGradient vertex_gradient(const Mesh& mesh, const TangentFrames& frames);

}  // namespace gfm
