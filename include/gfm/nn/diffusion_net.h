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
#include "gfm/spectral/shape.h"

namespace gfm::nn {

// The operators of the shapes stacked in a batch, in row order: each shape's basis and
// gradient operator (not owned; they outlive the backward pass).
template <typename Scalar>
struct BatchOperators {
  std::vector<ShapeRows<Scalar>> diffusion;
  std::vector<GradientRows<Scalar>> gradient;
};

// Whether a forward call trains (dropout on) and the seed of its dropout masks. Each shape of
// the batch draws its own masks from the seed and its key (the shape's index in the stack when
// `keys` is empty, else keys[s]), so a shape gets the same masks in any batch that gives it the
// same key (a data-parallel process runs a part of the batch with the keys of the whole).
struct DropoutDraw {
  bool training = false;
  std::uint64_t seed = 0;
  std::vector<std::uint64_t> keys;  // one per shape of the batch, or empty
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

// A shape's operators for the backbone, in the layer's scalar type: its first k eigenpairs and
// its vertex gradients in tangent frames, with the faces wound outwards first (orient_faces;
// a surface that cannot be oriented keeps its winding). Made once per shape.
template <typename Scalar>
struct SurfaceOperators {
  DiffusionBasis<Scalar> basis;
  GradientOperator<Scalar> gradient;
  // From a shape (its normalized mesh, mass and basis) and k <= the basis's size. Throws
  // InputError on a k the basis does not have, or a mesh without frames (tangent_frames).
  SurfaceOperators(const Shape& shape, int k);
  // Same, with the gradients of the mesh moved to vertices V (#V by 3; training's scaling and
  // noise), the basis kept.
  SurfaceOperators(const Shape& shape, const Eigen::MatrixXd& V, int k);
  Eigen::Index rows() const { return basis.rows(); }
};

// The operators of the shapes of a batch, stacked in the given order.
template <typename Scalar>
BatchOperators<Scalar> stack(const std::vector<const SurfaceOperators<Scalar>*>& shapes);

// The backbone (DiffusionNet's defaults): a linear layer from the input features to the width,
// `blocks` DiffusionNet blocks, and a linear layer to the output features.
struct DiffusionNetConfig {
  int in_features = 128;  // e.g. WKS energies
  int width = 128;        // C
  int blocks = 4;
  int out_features = 128;
  double dropout = 0.5;
};

template <typename Scalar>
class DiffusionNet {
 public:
  DiffusionNet(const DiffusionNetConfig& config, ParamLayout& layout);
  const DiffusionNetConfig& config() const { return config_; }

  // x0: one row per vertex of the stacked shapes, in_features channels. Block b's dropout seed
  // is draw.seed mixed with b. Returns out_features per vertex.
  const Matrix<Scalar>& forward(const Matrix<Scalar>& x0, const BatchOperators<Scalar>& ops, const Scalar* params,
                                const DropoutDraw& draw);
  // Accumulates parameter gradients; dx0 (optional) receives d/d input features.
  void backward(Matrix<Scalar>* dx0, const Matrix<Scalar>& dout, const Scalar* params, Scalar* grads) const;

 private:
  DiffusionNetConfig config_;
  Linear<Scalar> first_, last_;
  Bias<Scalar> first_bias_, last_bias_;
  std::vector<DiffusionNetBlock<Scalar>> blocks_;
  Matrix<Scalar> x_, out_;
};

// Compiled for float and double once, in src/nn/diffusion_net.cpp.
extern template struct DiffusionNetBlock<float>;
extern template struct DiffusionNetBlock<double>;
extern template struct SurfaceOperators<float>;
extern template struct SurfaceOperators<double>;
extern template class DiffusionNet<float>;
extern template class DiffusionNet<double>;

}  // namespace gfm::nn
