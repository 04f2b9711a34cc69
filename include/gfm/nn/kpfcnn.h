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
#include <string>
#include <vector>

#include "gfm/nn/blocks.h"
#include "gfm/nn/kernel_points.h"
#include "gfm/nn/params.h"
#include "gfm/nn/probe.h"
#include "gfm/pointcloud/pyramid.h"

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

  // Tells `probe` of every layer call of the passes that follow (probe.h); nullptr: none.
  // Changes no result.
  void set_probe(LayerProbe* probe);

  // x0: level-0 input features (N_0 by in_features). Returns N_0 by out_features.
  const Matrix<Scalar>& forward(const Pyramid& pyr, const Matrix<Scalar>& x0, const Scalar* params);

  // Accumulates parameter gradients; dx0 (optional) receives d/d input features.
  void backward(Matrix<Scalar>* dx0, const Matrix<Scalar>& dout, const Scalar* params, Scalar* grads) const;

 private:
  struct Upsample {
    NearestUpsample<Scalar> up;
    Matrix<Scalar> out;
  };

  // Sets conv's kernel: the next kernel points of the seed, at the sigma of support_level.
  void set_kernel(KPConv<Scalar>& conv, int support_level, const std::string& name);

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
  std::vector<std::string> enc_names_, dec_names_;  // "enc0", "dec0", ... (the probe's block names)
  LayerProbe* probe_ = nullptr;
};

// The members above are compiled for float and double once, in src/nn/kpfcnn.cpp; every other
// file links to that copy.
extern template class KPFCNN<float>;
extern template class KPFCNN<double>;

}  // namespace gfm::nn
