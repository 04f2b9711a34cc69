// A window on the network's passes, layer by layer: an object told before and after every
// layer call of KPFCNN's forward and backward (bench/network's breakdown times each one this
// way). The toolkit's own runs attach none, and then a layer costs one pointer test.
#pragma once

#include <Eigen/Core>
#include <string>

namespace gfm::nn {

// One call of one layer.
struct LayerCall {
  std::string name;       // the layer's path: "enc1/resnetb/kpconv", "dec0/unary/bn", "dec0/upsample"
  const char* kind = "";  // kpconv, linear, batchnorm, leakyrelu, maxpool, add, upsample+concat
  bool backward = false;  // the backward pass's call (false: the forward's)
  double gemm_flops = 0;  // 2 m k n summed over the call's GEMMs (0 for the layers without one)
  Eigen::Index rows = 0;  // the GEMM's rows (points) for kpconv and linear, else 0
  Eigen::Index cin = 0;   // input channels (kpconv and linear)
  Eigen::Index cout = 0;  // output channels (kpconv and linear)
};

class LayerProbe {
 public:
  virtual ~LayerProbe() = default;
  // Called just before and just after the layer runs, with the same call; a layer that
  // throws gets no after().
  virtual void before(const LayerCall& call) = 0;
  virtual void after(const LayerCall& call) = 0;
};

namespace detail {

// 2 m k n: the FLOPs of an m by k times k by n product.
inline double gemm_flops(Eigen::Index m, Eigen::Index k, Eigen::Index n) {
  return 2.0 * static_cast<double>(m) * static_cast<double>(k) * static_cast<double>(n);
}

// The layer calls of one pass of one block (or of the network's own steps), each run between
// the probe's before() and after() when there is a probe. The call's name is the block's
// followed by the layer's ("enc1/resnetb" + "kpconv"), built only when there is a probe.
class ProbedPass {
 public:
  ProbedPass(LayerProbe* probe, const std::string& block, bool backward)
      : probe_(probe), block_(block), backward_(backward) {}

  // A layer without a GEMM.
  template <typename F>
  void operator()(const char* layer, const char* kind, F&& f) const {
    gemm(layer, kind, 0, 0, 0, 0, f);
  }
  // A layer whose work is a GEMM of `flops` on rows points, cin to cout channels.
  template <typename F>
  void gemm(const char* layer, const char* kind, double flops, Eigen::Index rows, Eigen::Index cin, Eigen::Index cout,
            F&& f) const {
    if (!probe_) {
      f();
      return;
    }
    const LayerCall call{block_ + "/" + layer, kind, backward_, flops, rows, cin, cout};
    probe_->before(call);
    f();
    probe_->after(call);
  }

 private:
  LayerProbe* probe_;
  const std::string& block_;
  bool backward_;
};

}  // namespace detail

}  // namespace gfm::nn
