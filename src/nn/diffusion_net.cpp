// The DiffusionNet block's passes, compiled for float (training and matching) and double
// (gradient tests). include/gfm/nn/diffusion_net.h states the block.
#include "gfm/nn/diffusion_net.h"

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "gfm/mesh/orientation.h"
#include "gfm/util/error.h"

namespace gfm::nn {

namespace {

// splitmix64's increment keeps the streams of different keys (shapes, blocks) apart.
constexpr std::uint64_t kGolden = 0x9e3779b97f4a7c15ULL;

// splitmix64's finalizer.
std::uint64_t scramble(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// The seed of shape s's masks.
std::uint64_t mask_seed(const DropoutDraw& draw, size_t s) {
  const std::uint64_t key = draw.keys.empty() ? s : draw.keys.at(s);
  return scramble(draw.seed + kGolden * (key + 1));
}

}  // namespace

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
  std::vector<MaskRows> runs;
  for (size_t s = 0; s < ops.diffusion.size(); ++s) runs.push_back({ops.diffusion[s].begin, mask_seed(draw, s)});
  if (runs.empty()) runs.push_back({0, draw.seed});
  dropout.forward(z, r, draw.training, runs);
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

template <typename Scalar>
SurfaceOperators<Scalar>::SurfaceOperators(const Shape& shape, int k) : SurfaceOperators(shape, shape.mesh.V, k) {}

namespace {

// The mesh with vertices V and its faces wound outwards (orient_faces), whatever the file's
// winding: the frames' normals, hence the sign of e2 and of the gradient features, are then
// the same on every shape. A surface that cannot be oriented keeps the file's winding.
Mesh outward_mesh(const Shape& shape, const Eigen::MatrixXd& V) {
  if (V.rows() != shape.mesh.V.rows() || V.cols() != 3)
    throw InputError(shape.label() + ": moved vertices of the wrong size");
  Mesh mesh{V, shape.mesh.F};
  try {
    const FaceOrientation o = orient_faces(mesh, shape.label());
    for (int f = 0; f < mesh.num_faces(); ++f)
      if (o.sign(f) < 0) std::swap(mesh.F(f, 1), mesh.F(f, 2));
  } catch (const InputError&) {
  }
  return mesh;
}

}  // namespace

template <typename Scalar>
SurfaceOperators<Scalar>::SurfaceOperators(const Shape& shape, const Eigen::MatrixXd& V, int k)
    : basis(shape.basis.evecs, shape.mass, shape.basis.evals, k), gradient([&] {
        const Mesh mesh = outward_mesh(shape, V);
        return vertex_gradient(mesh, tangent_frames(mesh));
      }()) {}

template <typename Scalar>
BatchOperators<Scalar> stack(const std::vector<const SurfaceOperators<Scalar>*>& shapes) {
  BatchOperators<Scalar> ops;
  Eigen::Index begin = 0;
  for (const SurfaceOperators<Scalar>* s : shapes) {
    ops.diffusion.push_back({begin, &s->basis});
    ops.gradient.push_back({begin, &s->gradient});
    begin += s->rows();
  }
  return ops;
}

namespace {

// A linear layer with PyTorch's default start: W and b uniform in +-1/sqrt(fan_in).
template <typename Scalar>
void declare_linear(ParamLayout& layout, const std::string& name, Linear<Scalar>& linear, Bias<Scalar>& bias,
                    Eigen::Index cin, Eigen::Index cout) {
  linear.W = layout.add(name + "/W", cin, cout, Init::KaimingUniform, 6 * cin);
  bias.declare(layout, name, cout, cin);
}

// Block b's dropout seed.
std::uint64_t block_seed(std::uint64_t seed, size_t b) { return scramble(seed + kGolden * (b + 1)); }

}  // namespace

template <typename Scalar>
DiffusionNet<Scalar>::DiffusionNet(const DiffusionNetConfig& config, ParamLayout& layout) : config_(config) {
  if (config.in_features < 1 || config.width < 1 || config.out_features < 1 || config.blocks < 1)
    throw InputError("DiffusionNet: in_features, width, out_features and blocks must be positive");
  declare_linear(layout, "first", first_, first_bias_, config.in_features, config.width);
  blocks_.resize(static_cast<size_t>(config.blocks));
  for (size_t b = 0; b < blocks_.size(); ++b)
    blocks_[b].declare(layout, "block" + std::to_string(b), config.width, config.dropout);
  declare_linear(layout, "last", last_, last_bias_, config.width, config.out_features);
}

template <typename Scalar>
const Matrix<Scalar>& DiffusionNet<Scalar>::forward(const Matrix<Scalar>& x0, const BatchOperators<Scalar>& ops,
                                                    const Scalar* params, const DropoutDraw& draw) {
  if (x0.cols() != config_.in_features)
    throw InputError("DiffusionNet: input has " + std::to_string(x0.cols()) + " features, the network expects " +
                     std::to_string(config_.in_features));
  first_.forward(x_, x0, params);
  first_bias_.forward(x_, params);
  const Matrix<Scalar>* x = &x_;
  for (size_t b = 0; b < blocks_.size(); ++b)
    x = &blocks_[b].forward(*x, ops, params, {draw.training, block_seed(draw.seed, b), draw.keys});
  last_.forward(out_, *x, params);
  last_bias_.forward(out_, params);
  return out_;
}

template <typename Scalar>
void DiffusionNet<Scalar>::backward(Matrix<Scalar>* dx0, const Matrix<Scalar>& dout, const Scalar* params,
                                    Scalar* grads) const {
  last_bias_.backward(dout, grads);
  Matrix<Scalar> d;
  last_.backward(&d, dout, params, grads);
  for (size_t b = blocks_.size(); b-- > 0;) {
    Matrix<Scalar> d_in;
    blocks_[b].backward(&d_in, d, params, grads);
    d = std::move(d_in);
  }
  first_bias_.backward(d, grads);
  first_.backward(dx0, d, params, grads);
}

template struct DiffusionNetBlock<float>;
template struct DiffusionNetBlock<double>;
template struct SurfaceOperators<float>;
template struct SurfaceOperators<double>;
template BatchOperators<float> stack(const std::vector<const SurfaceOperators<float>*>&);
template BatchOperators<double> stack(const std::vector<const SurfaceOperators<double>*>&);
template class DiffusionNet<float>;
template class DiffusionNet<double>;

}  // namespace gfm::nn
