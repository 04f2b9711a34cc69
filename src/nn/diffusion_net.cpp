// The DiffusionNet block's passes, compiled for float (training and matching) and double
// (gradient tests). include/gfm/nn/diffusion_net.h states the block.
#include "gfm/nn/diffusion_net.h"

#include <string>

#include "gfm/util/error.h"

namespace gfm::nn {

template <typename Scalar>
void DiffusionNetBlock<Scalar>::declare(ParamLayout& layout, const std::string& block, Eigen::Index width,
                                        double dropout_p) {
  if (width < 1) throw InputError("DiffusionNetBlock '" + block + "': needs at least one channel");
  name = block;
  diffusion.declare(layout, name + "/diffusion", width);
  gradient_features.declare(layout, name + "/gradient_features", width);
  // PyTorch's default for a linear layer is uniform in +-1/sqrt(fan_in), Kaiming's bound for a
  // fan-in 6 times larger.
  linear1.W = layout.add(name + "/mlp1/W", 3 * width, width, Init::KaimingUniform, 6 * 3 * width);
  bias1.declare(layout, name + "/mlp1", width, 3 * width);
  linear2.W = layout.add(name + "/mlp2/W", width, width, Init::KaimingUniform, 6 * width);
  bias2.declare(layout, name + "/mlp2", width, width);
  relu.slope = Scalar(0);
  dropout.p = dropout_p;
}

template <typename Scalar>
const Matrix<Scalar>& DiffusionNetBlock<Scalar>::forward(const Matrix<Scalar>& x, const BatchOperators<Scalar>& ops,
                                                         const Scalar* params, const DropoutDraw& draw) {
  if (x.cols() != width())
    throw InputError("DiffusionNetBlock '" + name + "': features have " + std::to_string(x.cols()) +
                     " channels, the block " + std::to_string(width()));
  diffusion.forward(d, x, ops.diffusion, params);
  gradient_features.forward(g, d, ops.gradient, params);
  h.resize(x.rows(), 3 * width());
  h << x, d, g;
  linear1.forward(a, h, params);
  bias1.forward(a, params);
  relu.forward(r, a);
  dropout.forward(z, r, draw.training, draw.seed);
  linear2.forward(out, z, params);
  bias2.forward(out, params);
  out += x;
  return out;
}

template <typename Scalar>
void DiffusionNetBlock<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params,
                                         Scalar* grads) const {
  const Eigen::Index n = dout.rows(), C = width();
  bias2.backward(dout, grads);
  Matrix<Scalar> dz, dr, da, dh;
  linear2.backward(&dz, dout, params, grads);
  dropout.backward(&dr, dz);
  relu.backward(&da, dr);
  bias1.backward(da, grads);
  linear1.backward(&dh, da, params, grads);
  // h = [x | d | g]: g came from d, and d from x.
  Matrix<Scalar> dd = dh.middleCols(C, C);
  const Matrix<Scalar> dg = dh.rightCols(C);
  gradient_features.backward(&dd, dg, params, grads);
  Matrix<Scalar> dx_local = dh.leftCols(C);
  dx_local += dout;  // the residual
  diffusion.backward(&dx_local, dd, params, grads);
  if (!dx) return;
  prepare_grad(*dx, n, C, "DiffusionNetBlock");
  *dx += dx_local;
}

template struct DiffusionNetBlock<float>;
template struct DiffusionNetBlock<double>;

}  // namespace gfm::nn
