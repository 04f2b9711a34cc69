// The blocks of KPConv's segmentation network (KPFCNN), forward and backward side by side.
//
//   Unary(cin, cout)        linear cin -> cout, batch norm, LeakyReLU(0.1) (the last two optional)
//   Simple(cin, cout)       KPConv cin -> cout, batch norm, LeakyReLU
//   ResnetB(cin, cout)      bottleneck with mid = cout / 4:
//                             main     = Unary(cin, mid) -> KPConv(mid, mid) + BN + LeakyReLU
//                                        -> Linear(mid, cout) + BN
//                             shortcut = x, or Linear(cin, cout) + BN when the widths differ
//                             out      = LeakyReLU(main + shortcut)
//   ResnetB strided         the same, with the KPConv querying the next (coarser) level's points
//                           in the current level's support, and the shortcut max-pooled onto
//                           those points first.
//
// Each block owns its activations (they live until backward); conventions of layers.h.
#pragma once

#include <Eigen/Core>
#include <string>

#include "gfm/nn/kpconv.h"
#include "gfm/nn/layers.h"
#include "gfm/nn/params.h"
#include "gfm/nn/probe.h"
#include "gfm/pointcloud/neighbors.h"
#include "gfm/util/error.h"

namespace gfm::nn {

// Where a KPConv looks: query points, support points and the query -> support neighbour
// lists (padded with the shadow index = #support), plus the kernel extent of that level.
struct ConvGeometry {
  const Eigen::MatrixXd* queries = nullptr;
  const Eigen::MatrixXd* support = nullptr;
  const NeighborMatrix* neighbors = nullptr;
};

template <typename Scalar>
struct UnaryBlock {
  Linear<Scalar> linear;
  BatchNorm<Scalar> bn;
  LeakyReLU<Scalar> act;
  bool activate = true;  // false: linear + BN only (the bottleneck's second unary, shortcuts)
  Matrix<Scalar> h, hn, out;
  std::string name;             // its tensors' prefix: "dec0/unary"
  LayerProbe* probe = nullptr;  // told of every layer call (probe.h), or none

  void declare(ParamLayout& layout, const std::string& block, Eigen::Index cin, Eigen::Index cout, bool with_act) {
    name = block;
    linear.declare(layout, name + "/linear", cin, cout);
    bn.declare(layout, name + "/bn", cout);
    activate = with_act;
  }
  Eigen::Index out_channels() const { return linear.out_channels(); }

  const Matrix<Scalar>& forward(const Matrix<Scalar>& x, const Scalar* params);
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params, Scalar* grads) const;
};

template <typename Scalar>
struct SimpleBlock {
  KPConv<Scalar> conv;
  BatchNorm<Scalar> bn;
  LeakyReLU<Scalar> act;
  Matrix<Scalar> h, hn, out;
  std::string name;             // its tensors' prefix: "enc0/simple"
  LayerProbe* probe = nullptr;  // told of every layer call (probe.h), or none

  void declare(ParamLayout& layout, const std::string& block, int K, Eigen::Index cin, Eigen::Index cout) {
    name = block;
    conv.declare(layout, name + "/kpconv", K, cin, cout);
    bn.declare(layout, name + "/bn", cout);
  }
  Eigen::Index out_channels() const { return bn.gamma.cols; }

  const Matrix<Scalar>& forward(const Matrix<Scalar>& x, const ConvGeometry& g, const Scalar* params);
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params, Scalar* grads) const;
};

template <typename Scalar>
struct ResnetBBlock {
  bool strided = false;
  bool project_shortcut = false;  // cin != cout
  UnaryBlock<Scalar> unary1;
  KPConv<Scalar> conv;
  BatchNorm<Scalar> conv_bn;
  LeakyReLU<Scalar> conv_act;
  UnaryBlock<Scalar> unary2;    // no activation
  MaxPool<Scalar> pool;         // strided only
  UnaryBlock<Scalar> shortcut;  // no activation; only when project_shortcut
  LeakyReLU<Scalar> act;
  Matrix<Scalar> c, cn, ca, pooled, sum, out;
  Eigen::Index in_rows = 0, in_cols = 0;
  std::string name;             // its tensors' prefix: "enc1/strided"
  LayerProbe* probe = nullptr;  // told of every layer call (probe.h), or none; see set_probe

  void declare(ParamLayout& layout, const std::string& block, int K, Eigen::Index cin, Eigen::Index cout,
               bool is_strided) {
    name = block;
    if (cout < 4) throw InputError("ResnetBBlock '" + name + "': needs at least 4 output channels");
    const Eigen::Index mid = cout / 4;
    strided = is_strided;
    project_shortcut = cin != cout;
    unary1.declare(layout, name + "/unary1", cin, mid, true);
    conv.declare(layout, name + "/kpconv", K, mid, mid);
    conv_bn.declare(layout, name + "/kpconv_bn", mid);
    unary2.declare(layout, name + "/unary2", mid, cout, false);
    if (project_shortcut) shortcut.declare(layout, name + "/shortcut", cin, cout, false);
  }
  Eigen::Index out_channels() const { return unary2.out_channels(); }
  // The probe of this block and of its unaries.
  void set_probe(LayerProbe* p) { probe = unary1.probe = unary2.probe = shortcut.probe = p; }

  // g: the level's own points and neighbours (not strided), or next-level queries in this
  // level's support with the pooling neighbours (strided); the same lists drive the pool.
  const Matrix<Scalar>& forward(const Matrix<Scalar>& x, const ConvGeometry& g, const Scalar* params);
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params, Scalar* grads) const;
};

// The blocks' forward and backward passes are compiled for float and double once, in
// src/nn/blocks.cpp; every other file links to that copy.
extern template struct UnaryBlock<float>;
extern template struct UnaryBlock<double>;
extern template struct SimpleBlock<float>;
extern template struct SimpleBlock<double>;
extern template struct ResnetBBlock<float>;
extern template struct ResnetBBlock<double>;

}  // namespace gfm::nn
