// The orientation operators of Ren et al. 2018 ("Continuous and orientation-preserving
// correspondences via functional maps") in a reduced basis (docs/method.md, "Orientation").
//
// For a function f on a surface with outward normal n, the operator g -> <n x grad f, grad g>
// is a derivative of g along the level lines of f, turned by a quarter turn about n; a
// reflection reverses it. Its matrix in a basis Phi (#V by k) is
//
//   X_f(i, j) = integral over the surface of phi_i <n x grad f, grad phi_j> dA   (k by k).
//
// With piecewise-linear functions the gradients are constant on a triangle T = (p0, p1, p2)
// (wound outwards), and |T| <n x grad f, grad g> = det_T(f, g) / 2 with
// det_T(f, g) = (f1 - f0)(g2 - g0) - (f2 - f0)(g1 - g0); the integral of phi_i over T is |T|/3
// times the sum of phi_i at the corners. So
//
//   X_f(i, j) = sum_T (phi_i(p0) + phi_i(p1) + phi_i(p2)) det_T(f, phi_j) / 6,
//
// in which the geometry enters only through the basis and the winding of the faces.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "gfm/mesh/mesh.h"

namespace gfm {

class OrientationOperators {
 public:
  // mesh: the shape's triangles; Phi: #V by k basis; face_sign: +1 or -1 per face, the
  // winding that makes the faces consistent and outward (orient_faces in mesh/orientation.h).
  OrientationOperators(const Mesh& mesh, const Eigen::MatrixXd& Phi, const Eigen::VectorXi& face_sign);

  int k() const { return static_cast<int>(corner_sums_.cols()); }

  // X_f (k by k) for a function f given at the vertices.
  Eigen::MatrixXd of(const Eigen::VectorXd& f) const;

  // X_f for every column f of F (#V by d).
  std::vector<Eigen::MatrixXd> of_columns(const Eigen::MatrixXd& F) const;

 private:
  Eigen::MatrixXi faces_;        // #F by 3, each face wound outwards
  Eigen::MatrixXd corner_sums_;  // #F by k: (phi_j(p0) + phi_j(p1) + phi_j(p2)) / 6
  Eigen::MatrixXd d1_, d2_;      // #F by k: phi_j(p1) - phi_j(p0), phi_j(p2) - phi_j(p0)
};

// Orientation operators of functions given by their spectral coefficients (f = Phi a, the
// first k eigenfunctions): X_f = sum_m a_m X_{phi_m}. This is what the learned layer uses,
// which sees its features only through their coefficients A = (M Phi)^T F.
class SpectralOrientation {
 public:
  SpectralOrientation() = default;
  // The operators X_{phi_m} of the basis functions themselves, m < k = Phi.cols().
  SpectralOrientation(const Mesh& mesh, const Eigen::MatrixXd& Phi, const Eigen::VectorXi& face_sign);

  bool empty() const { return k_ == 0; }
  int k() const { return k_; }
  // X (k by k) of the function with coefficients a (k).
  Eigen::MatrixXd of(const Eigen::VectorXd& a) const;
  // The adjoint: given dL/dX, returns dL/da (dL/da_m = <X_{phi_m}, dL/dX>).
  Eigen::VectorXd backward(const Eigen::MatrixXd& dX) const;

 private:
  int k_ = 0;
  Eigen::MatrixXd stacked_;  // k^2 by k: column m is vec(X_{phi_m})
};

// The columns of a d-column matrix that `count` operators use: evenly spaced from the first
// to the last, the rounded c (d - 1) / (count - 1); all d when count >= d.
std::vector<int> orientation_columns(int d, int count);

}  // namespace gfm
