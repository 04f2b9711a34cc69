// Spatial gradient features, the intrinsic backbone's way of seeing directions on a surface
// (DiffusionNet, Sharp et al. 2022; docs/method.md, "Spatial gradient features"). For features
// x (V by C), each channel's gradient at every vertex is a vector in the vertex's tangent frame
// (spectral/gradient.h), written as the complex number u + i w:
//
//   u = G_x x,  w = G_y x                           (V by C each)
//   b = u A + i w A, with A = A_re + i A_im           (a learned complex C by C map of the channels)
//   y = tanh(Re(conj(u + i w) .* b)) = tanh(u .* (u A_re - w A_im) + w .* (u A_im + w A_re))
//
// Turning a vertex's frame by an angle multiplies all of its u + i w by one unit complex number,
// and b by the same one, so y does not depend on the frames (the reason A is complex-linear).
// Conventions of layers.h; several shapes stacked row after row each use their own operator.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <string>
#include <vector>

#include "gfm/nn/params.h"
#include "gfm/spectral/gradient.h"

namespace gfm::nn {

// A shape's gradient operators in the layer's scalar type, made once per shape, with their
// transposes (the backward pass's products then run row by row, like the forward's, so that
// blocks of rows can go to threads of their own).
template <typename Scalar>
struct GradientOperator {
  Eigen::SparseMatrix<Scalar, Eigen::RowMajor> x, y;    // V by V each
  Eigen::SparseMatrix<Scalar, Eigen::RowMajor> xt, yt;  // their transposes
  explicit GradientOperator(const VertexGradient& g)
      : x(g.x.cast<Scalar>()), y(g.y.cast<Scalar>()), xt(x.transpose()), yt(y.transpose()) {}
  Eigen::Index rows() const { return x.rows(); }
};

// Where a shape's rows sit in the stacked features, and its operator (not owned; it outlives
// the backward pass).
template <typename Scalar>
struct GradientRows {
  Eigen::Index begin = 0;
  const GradientOperator<Scalar>* gradient = nullptr;
};

template <typename Scalar>
struct SpatialGradientFeatures {
  ParamRef A_re, A_im;  // C by C each

  // Both initialised uniform in +-1/sqrt(C), PyTorch's default for a linear layer (DiffusionNet's).
  void declare(ParamLayout& layout, const std::string& name, Eigen::Index channels);
  Eigen::Index channels() const { return A_re.rows; }

  // y (rows of x by C); the shapes' rows must tile x exactly, in order. Throws InputError
  // otherwise or on a channel count that is not C. Caches u, w, b and y.
  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const std::vector<GradientRows<Scalar>>& shapes,
               const Scalar* params);

  // With ds = dy .* (1 - y^2), P = ds .* u, Q = ds .* w:
  //   du = ds .* b_re + P A_re^T + Q A_im^T,    dw = ds .* b_im - P A_im^T + Q A_re^T
  //   dA_re += u^T P + w^T Q,                   dA_im += u^T Q - w^T P
  //   dx += G_x^T du + G_y^T dw                 (skipped when dx is null)
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params, Scalar* grads) const;

 private:
  std::vector<GradientRows<Scalar>> shapes_;
  Matrix<Scalar> u_, w_, b_re_, b_im_, y_;
};

// Compiled for float and double once, in src/nn/gradient_features.cpp.
extern template struct SpatialGradientFeatures<float>;
extern template struct SpatialGradientFeatures<double>;

}  // namespace gfm::nn
