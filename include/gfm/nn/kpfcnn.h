// The feature extractor: KPConv's segmentation network (KPFCNN) over a point pyramid.
//
// With widths w_0 .. w_{L-1} (one per pyramid level, L = levels):
//   encoder  level 0:   Simple(in -> w_0 / 2), ResnetB(w_0 / 2 -> w_0)
//            level l>0: ResnetB strided (w_{l-1} -> w_{l-1}, level l-1 -> level l),
//                       ResnetB(w_{l-1} -> w_l)
//   decoder  level l = L-2 .. 0: nearest upsample from level l+1, concatenate the encoder's
//                       level-l output (the skip), Unary(d_{l+1} + w_l -> d_l)
//            with d_{L-1} = w_{L-1}, d_l = w_l, except d_0 = out_features.
// The paper's widths are 128, 256, 512, 1024, 2048 (out_features 128). Input: one row per
// level-0 point, 4 channels [1, x, y, z] (method.md). Output: out_features per level-0 point.
//
// Every KPConv has its own kernel points: kernel_points(K, kernel_seed + its index), scaled
// by 1.5 sigma of the level it reads from (its support level). They are constants of the model
// (model files store them), not parameters.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "gfm/nn/blocks.h"
#include "gfm/nn/kernel_points.h"
#include "gfm/nn/params.h"
#include "gfm/pointcloud/pyramid.h"
#include "gfm/util/error.h"

namespace gfm::nn {

struct NetworkConfig {
  std::vector<int> widths = {32, 64, 128, 256, 512};  // one per pyramid level
  int in_features = 4;
  int out_features = 128;
  int kernel_size = 15;           // K, centre included
  std::uint64_t kernel_seed = 1;  // kernel points and their per-layer rotations
  double dl = 0.03;               // level-0 cell; sigma_l = dl * 2^l
  int levels() const { return static_cast<int>(widths.size()); }
};

template <typename Scalar>
class KPFCNN {
 public:
  // Declares every tensor of the network in `layout` and sets the kernel points.
  KPFCNN(const NetworkConfig& config, ParamLayout& layout);

  const NetworkConfig& config() const { return config_; }
  Eigen::Index out_channels() const { return out_channels_; }

  // Every KPConv of the network, in declaration order (the model file stores their kernels).
  std::vector<const KPConv<Scalar>*> convolutions() const {
    std::vector<const KPConv<Scalar>*> c = {&simple_.conv};
    for (const auto& b : enc_) c.push_back(&b.conv);
    return c;
  }
  // Their names (the prefix of each one's weight tensor, "enc1/strided/kpconv").
  const std::vector<std::string>& convolution_names() const { return conv_names_; }
  std::vector<KPConv<Scalar>*> convolutions() {
    std::vector<KPConv<Scalar>*> c = {&simple_.conv};
    for (auto& b : enc_) c.push_back(&b.conv);
    return c;
  }

  // Every batch norm of the network that has parameters, in declaration order (a block
  // without a projected shortcut has no shortcut batch norm).
  std::vector<BatchNorm<Scalar>*> batch_norms() {
    std::vector<BatchNorm<Scalar>*> all = {&simple_.bn};
    for (auto& b : enc_) {
      for (BatchNorm<Scalar>* bn : {&b.unary1.bn, &b.conv_bn, &b.unary2.bn}) all.push_back(bn);
      if (b.project_shortcut) all.push_back(&b.shortcut.bn);
    }
    for (auto& d : dec_) all.push_back(&d.bn);
    return all;
  }
  std::vector<const BatchNorm<Scalar>*> batch_norms() const {
    const std::vector<BatchNorm<Scalar>*> all = const_cast<KPFCNN*>(this)->batch_norms();
    return {all.begin(), all.end()};
  }

  // Every batch norm's statistics summed over the processes of a data-parallel step
  // (layers.h), or the call's own (nullptr).
  void set_across(const AcrossProcesses* across) {
    for (BatchNorm<Scalar>* bn : batch_norms()) bn->across = across;
  }

  // x0: level-0 input features (N_0 by in_features). Returns N_0 by out_features.
  const Matrix<Scalar>& forward(const Pyramid& pyr, const Matrix<Scalar>& x0, const Scalar* params);

  // Accumulates parameter gradients; dx0 (optional) receives d/d input features.
  void backward(Matrix<Scalar>* dx0, const Matrix<Scalar>& dout, const Scalar* params, Scalar* grads) const;

 private:
  struct Upsample {
    NearestUpsample<Scalar> up;
    Matrix<Scalar> out;
  };

  void set_kernel(KPConv<Scalar>& conv, int support_level, const std::string& name) {
    conv_names_.push_back(name);
    const double sigma = config_.dl * static_cast<double>(1 << support_level);
    conv.set_kernel(kernel_points(config_.kernel_size, config_.kernel_seed + kernel_count_++), sigma);
  }
  static ConvGeometry same_level(const Pyramid& pyr, int l) {
    const auto& lv = pyr.levels[static_cast<size_t>(l)];
    ConvGeometry g;
    g.queries = &lv.points;
    g.support = &lv.points;
    g.neighbors = &lv.conv;
    return g;
  }
  static ConvGeometry strided(const Pyramid& pyr, int l) {  // level l+1 queries in level l
    ConvGeometry g;
    g.queries = &pyr.levels[static_cast<size_t>(l + 1)].points;
    g.support = &pyr.levels[static_cast<size_t>(l)].points;
    g.neighbors = &pyr.levels[static_cast<size_t>(l)].pool;
    return g;
  }

  NetworkConfig config_;
  std::vector<std::string> conv_names_;
  std::uint64_t kernel_count_ = 0;
  Eigen::Index out_channels_ = 0;
  SimpleBlock<Scalar> simple_;
  std::vector<ResnetBBlock<Scalar>> enc_;  // [resnetb_0, strided_1, resnetb_1, strided_2, ...]
  std::vector<UnaryBlock<Scalar>> dec_;    // dec_[l]: the unary at level l
  std::vector<Upsample> up_;
  std::vector<Matrix<Scalar>> cat_;
  std::vector<const Matrix<Scalar>*> skips_;
};

// The members below are compiled for float and double once, in src/nn/kpfcnn.cpp; every
// other file links to that copy (explicit instantiation) instead of compiling its own.
template <typename Scalar>
KPFCNN<Scalar>::KPFCNN(const NetworkConfig& config, ParamLayout& layout) : config_(config) {
  const int L = config.levels();
  if (L < 1) throw InputError("KPFCNN: at least one level is needed");
  for (int w : config.widths)
    if (w < 8 || w % 4 != 0) throw InputError("KPFCNN: widths must be multiples of 4, at least 8");
  if (config.out_features < 1 || config.in_features < 1)
    throw InputError("KPFCNN: in_features and out_features must be positive");
  const int K = config.kernel_size;
  simple_.declare(layout, "enc0/simple", K, config.in_features, config.widths[0] / 2);
  set_kernel(simple_.conv, 0, "enc0/simple/kpconv");
  enc_.resize(static_cast<size_t>(2 * L - 1));
  int in = config.widths[0] / 2;
  for (int l = 0; l < L; ++l) {
    if (l > 0) {
      auto& s = enc_[static_cast<size_t>(2 * l - 1)];
      s.declare(layout, "enc" + std::to_string(l) + "/strided", K, in, in, true);
      set_kernel(s.conv, l - 1, "enc" + std::to_string(l) + "/strided/kpconv");
    }
    auto& r = enc_[static_cast<size_t>(2 * l)];
    r.declare(layout, "enc" + std::to_string(l) + "/resnetb", K, in, config.widths[static_cast<size_t>(l)], false);
    set_kernel(r.conv, l, "enc" + std::to_string(l) + "/resnetb/kpconv");
    in = config.widths[static_cast<size_t>(l)];
  }
  dec_.resize(static_cast<size_t>(L - 1));
  up_.resize(static_cast<size_t>(L - 1));
  cat_.resize(static_cast<size_t>(L - 1));
  for (int l = L - 2; l >= 0; --l) {
    const int skip = config.widths[static_cast<size_t>(l)];
    const int out = l == 0 ? config.out_features : skip;
    dec_[static_cast<size_t>(l)].declare(layout, "dec" + std::to_string(l) + "/unary", in + skip, out, true);
    in = out;
  }
  out_channels_ = in;
  if (L == 1) {  // no decoder: a final unary maps w_0 to out_features
    dec_.resize(1);
    dec_[0].declare(layout, "dec0/unary", in, config.out_features, true);
    out_channels_ = config.out_features;
  }
}

template <typename Scalar>
const Matrix<Scalar>& KPFCNN<Scalar>::forward(const Pyramid& pyr, const Matrix<Scalar>& x0, const Scalar* params) {
  const int L = config_.levels();
  if (pyr.num_levels() != L) throw InputError("KPFCNN: the pyramid has the wrong number of levels");
  if (x0.rows() != pyr.levels[0].size() || x0.cols() != config_.in_features)
    throw InputError("KPFCNN: input features do not match the level-0 points");
  skips_.assign(static_cast<size_t>(L), nullptr);
  const Matrix<Scalar>* x = &simple_.forward(x0, same_level(pyr, 0), params);
  for (int l = 0; l < L; ++l) {
    if (l > 0) x = &enc_[static_cast<size_t>(2 * l - 1)].forward(*x, strided(pyr, l - 1), params);
    x = &enc_[static_cast<size_t>(2 * l)].forward(*x, same_level(pyr, l), params);
    skips_[static_cast<size_t>(l)] = x;
  }
  if (L == 1) return dec_[0].forward(*x, params);
  for (int l = L - 2; l >= 0; --l) {
    auto& up = up_[static_cast<size_t>(l)];
    up.up.forward(up.out, *x, pyr.levels[static_cast<size_t>(l)].upsample);
    concat_forward(cat_[static_cast<size_t>(l)], up.out, *skips_[static_cast<size_t>(l)]);
    x = &dec_[static_cast<size_t>(l)].forward(cat_[static_cast<size_t>(l)], params);
  }
  return *x;
}

template <typename Scalar>
void KPFCNN<Scalar>::backward(Matrix<Scalar>* dx0, const Matrix<Scalar>& dout, const Scalar* params,
                              Scalar* grads) const {
  const int L = config_.levels();
  std::vector<Matrix<Scalar>> dskip(static_cast<size_t>(L));  // d/d encoder output of each level
  if (L == 1) {
    dec_[0].backward(&dskip[0], dout, params, grads);
  } else {
    Matrix<Scalar> dcur = dout;
    for (int l = 0; l <= L - 2; ++l) {
      Matrix<Scalar> dcat, dup, dcoarse;
      dec_[static_cast<size_t>(l)].backward(&dcat, dcur, params, grads);
      concat_backward(&dup, &dskip[static_cast<size_t>(l)], dcat, up_[static_cast<size_t>(l)].out.cols());
      up_[static_cast<size_t>(l)].up.backward(&dcoarse, dup);
      // The upsample of level l read the bottleneck (l = L-2) or dec_[l+1]'s output.
      if (l == L - 2) {
        dskip[static_cast<size_t>(L - 1)] = std::move(dcoarse);
      } else {
        dcur = std::move(dcoarse);
      }
    }
  }
  // Encoder, from the coarsest level back; each level's output gradient is its skip
  // gradient plus what flows back from the next level's strided block.
  Matrix<Scalar> dnext;  // d/d level-l output coming from level l+1's strided block
  for (int l = L - 1; l >= 0; --l) {
    Matrix<Scalar> dlevel = std::move(dskip[static_cast<size_t>(l)]);
    if (dnext.size()) dlevel += dnext;
    Matrix<Scalar> din;
    enc_[static_cast<size_t>(2 * l)].backward(&din, dlevel, params, grads);
    if (l > 0) {
      dnext.resize(0, 0);
      enc_[static_cast<size_t>(2 * l - 1)].backward(&dnext, din, params, grads);
    } else {
      simple_.backward(dx0, din, params, grads);
    }
  }
}

extern template class KPFCNN<float>;
extern template class KPFCNN<double>;

}  // namespace gfm::nn
