// The block of the intrinsic backbone (DiffusionNet, Sharp et al. 2022; docs/method.md,
// "The DiffusionNet block"), with its backward pass. On features x (V by C):
//
//   d = diffusion(x)                          learned time per channel (diffusion.h)
//   g = gradient_features(d)                  tangent gradients of d, mixed (gradient_features.h)
//   h = [x | d | g]                           V by 3C
//   y = x + W2 dropout(relu(W1 h + b1)) + b2  the per-vertex MLP 3C -> C -> C, and the residual
//
// Conventions of layers.h; several shapes stacked row after row, each with its own operators.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "gfm/nn/diffusion.h"
#include "gfm/nn/gradient_features.h"
#include "gfm/nn/layers.h"
#include "gfm/nn/params.h"

namespace gfm::nn {

// The operators of the shapes stacked in a batch, in row order: each shape's basis and
// gradient operator (not owned; they outlive the backward pass).
template <typename Scalar>
struct BatchOperators {
  std::vector<ShapeRows<Scalar>> diffusion;
  std::vector<GradientRows<Scalar>> gradient;
};

// Whether a forward call trains (dropout on) and the seed of its dropout masks.
struct DropoutDraw {
  bool training = false;
  std::uint64_t seed = 0;
};

template <typename Scalar>
struct DiffusionNetBlock {
  LearnedDiffusion<Scalar> diffusion;
  SpatialGradientFeatures<Scalar> gradient_features;
  Linear<Scalar> linear1, linear2;
  Bias<Scalar> bias1, bias2;
  LeakyReLU<Scalar> relu;  // slope 0
  Dropout<Scalar> dropout;
  Matrix<Scalar> d, g, h, a, r, z, out;  // cached activations (a: W1 h + b1, r: relu(a), z: dropout(r))
  std::string name;

  // width C; the MLP's dropout probability p (DiffusionNet's 0.5).
  void declare(ParamLayout& layout, const std::string& block, Eigen::Index width, double dropout_p = 0.5);
  Eigen::Index width() const { return diffusion.channels(); }

  const Matrix<Scalar>& forward(const Matrix<Scalar>& x, const BatchOperators<Scalar>& ops, const Scalar* params,
                                const DropoutDraw& draw);
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params, Scalar* grads) const;
};

// Compiled for float and double once, in src/nn/diffusion_net.cpp.
extern template struct DiffusionNetBlock<float>;
extern template struct DiffusionNetBlock<double>;

}  // namespace gfm::nn
