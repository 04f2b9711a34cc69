// Learned diffusion, the intrinsic backbone's way of spreading information over a surface
// (DiffusionNet, Sharp, Attaiki, Crane and Ovsjanikov 2022), computed in the shape's spectral
// basis (docs/method.md, "Learned diffusion"). For each channel c of features x (V by C):
//
//   y_c = Phi diag(exp(-lambda t_c)) Phi^T M x_c,     t_c = max(theta_c, 0)
//
// with Phi the first k eigenfunctions (Phi^T M Phi = I), lambda their eigenvalues, M the
// diagonal mass and theta_c a learned parameter per channel. t = 0 projects x on the basis;
// a larger t smooths it more. Conventions of layers.h (row-major features, backward
// accumulates); several shapes stacked row after row each diffuse with their own basis.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "gfm/nn/params.h"

namespace gfm::nn {

// A shape's basis in the layer's scalar type, made once per shape: Phi (V by k) and
// Phi^T M (k by V), and the eigenvalues.
template <typename Scalar>
struct DiffusionBasis {
  Matrix<Scalar> Phi;     // V by k
  Matrix<Scalar> PhiT_M;  // k by V
  Eigen::VectorXd evals;  // k, non-negative

  // From the first k columns of evecs (V by >= k, M-orthonormal), the mass diagonal (V) and the
  // eigenvalues (>= k); eigenvalues below 0 by rounding (1e-8 of the largest) are taken as 0.
  // Throws InputError on sizes that disagree, k < 1, a negative or non-finite eigenvalue, or a
  // mass that is not positive.
  DiffusionBasis(const Eigen::MatrixXd& evecs, const Eigen::VectorXd& mass, const Eigen::VectorXd& eigenvalues, int k);
  Eigen::Index rows() const { return Phi.rows(); }
  Eigen::Index k() const { return Phi.cols(); }
};

// Where a shape's rows sit in the stacked features, and its basis (not owned; it outlives
// the backward pass).
template <typename Scalar>
struct ShapeRows {
  Eigen::Index begin = 0;
  const DiffusionBasis<Scalar>* basis = nullptr;
};

template <typename Scalar>
struct LearnedDiffusion {
  ParamRef theta;  // 1 by C, initialised to 0 (as DiffusionNet's times)

  void declare(ParamLayout& layout, const std::string& name, Eigen::Index channels) {
    theta = layout.add(name + "/time", 1, channels, Init::Zero);
  }
  Eigen::Index channels() const { return theta.cols; }

  // y (rows of x by C) = each shape's rows of x diffused by its basis. The shapes' rows must
  // tile x exactly, in order (shapes[0].begin = 0, each next begin = the previous end).
  // Throws InputError otherwise, or on a channel count that is not C. Caches the spectra
  // Phi^T M x and keeps the shapes (not x) for backward.
  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const std::vector<ShapeRows<Scalar>>& shapes,
               const Scalar* params);

  // With S = Phi^T M x, E(j, c) = exp(-lambda_j t_c) and dZ = Phi^T dy, per shape:
  //   dx += M Phi (E .* dZ)     (skipped when dx is null)
  //   dtheta_c += sum_j -lambda_j E(j, c) S(j, c) dZ(j, c)
  // The second is dL/dt_c, also where theta_c <= 0 (t_c = 0 there): a time pushed below 0
  // still feels the pull of the loss back up (a straight-through derivative, method.md),
  // where the true derivative of max(theta, 0) would hold it at 0 for good.
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params, Scalar* grads) const;

 private:
  std::vector<ShapeRows<Scalar>> shapes_;
  std::vector<Matrix<Scalar>> spectra_;  // per shape, k by C: Phi^T M x
  Eigen::Index rows_ = 0;
};

// The diffusion's times, t_c = max(theta_c, 0), from the parameters.
template <typename Scalar>
Eigen::VectorXd diffusion_times(const LearnedDiffusion<Scalar>& layer, const Scalar* params);

// Compiled for float and double once, in src/nn/diffusion.cpp; every other file links to that copy.
extern template struct DiffusionBasis<float>;
extern template struct DiffusionBasis<double>;
extern template struct LearnedDiffusion<float>;
extern template struct LearnedDiffusion<double>;

}  // namespace gfm::nn
