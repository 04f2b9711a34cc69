// The blocks' forward and backward passes, compiled for float (training and matching) and
// double (gradient tests). include/gfm/nn/blocks.h states each block's layers. Every layer
// call runs through the block's ProbedPass (probe.h), which only calls it when no probe is
// attached.
#include "gfm/nn/blocks.h"

namespace gfm::nn {

using detail::gemm_flops;
using detail::ProbedPass;

template <typename Scalar>
const Matrix<Scalar>& UnaryBlock<Scalar>::forward(const Matrix<Scalar>& x, const Scalar* params) {
  const ProbedPass pass(probe, name, false);
  const Eigen::Index cin = linear.in_channels(), cout = linear.out_channels();
  pass.gemm("linear", "linear", gemm_flops(x.rows(), cin, cout), x.rows(), cin, cout,
            [&] { linear.forward(h, x, params); });
  pass("bn", "batchnorm", [&] { bn.forward(activate ? hn : out, h, params); });
  if (activate) pass("act", "leakyrelu", [&] { act.forward(out, hn); });
  return out;
}

template <typename Scalar>
void UnaryBlock<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params,
                                  Scalar* grads) const {
  const ProbedPass pass(probe, name, true);
  Matrix<Scalar> dh, dhn;
  const Matrix<Scalar>* dbn = &dout;
  if (activate) {
    pass("act", "leakyrelu", [&] { act.backward(&dhn, dout); });
    dbn = &dhn;
  }
  pass("bn", "batchnorm", [&] { bn.backward(&dh, *dbn, params, grads); });
  const Eigen::Index cin = linear.in_channels(), cout = linear.out_channels();
  const double flops = gemm_flops(dout.rows(), cin, cout) * (dx ? 2 : 1);  // dW, and dx when asked
  pass.gemm("linear", "linear", flops, dout.rows(), cin, cout, [&] { linear.backward(dx, dh, params, grads); });
}

template <typename Scalar>
const Matrix<Scalar>& SimpleBlock<Scalar>::forward(const Matrix<Scalar>& x, const ConvGeometry& g,
                                                   const Scalar* params) {
  const ProbedPass pass(probe, name, false);
  const Eigen::Index nq = g.queries->rows();
  pass.gemm("kpconv", "kpconv", gemm_flops(nq, conv.W.rows, conv.W.cols), nq, conv.in_channels(), conv.out_channels(),
            [&] { conv.forward(h, *g.queries, *g.support, *g.neighbors, x, params); });
  pass("bn", "batchnorm", [&] { bn.forward(hn, h, params); });
  pass("act", "leakyrelu", [&] { act.forward(out, hn); });
  return out;
}

template <typename Scalar>
void SimpleBlock<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params,
                                   Scalar* grads) const {
  const ProbedPass pass(probe, name, true);
  Matrix<Scalar> dhn, dh;
  pass("act", "leakyrelu", [&] { act.backward(&dhn, dout); });
  pass("bn", "batchnorm", [&] { bn.backward(&dh, dhn, params, grads); });
  const double flops = gemm_flops(dout.rows(), conv.W.rows, conv.W.cols) * (dx ? 2 : 1);
  pass.gemm("kpconv", "kpconv", flops, dout.rows(), conv.in_channels(), conv.out_channels(),
            [&] { conv.backward(dx, dh, params, grads); });
}

template <typename Scalar>
const Matrix<Scalar>& ResnetBBlock<Scalar>::forward(const Matrix<Scalar>& x, const ConvGeometry& g,
                                                    const Scalar* params) {
  const ProbedPass pass(probe, name, false);
  in_rows = x.rows();
  in_cols = x.cols();
  const Matrix<Scalar>& u1 = unary1.forward(x, params);
  const Eigen::Index nq = g.queries->rows();
  pass.gemm("kpconv", "kpconv", gemm_flops(nq, conv.W.rows, conv.W.cols), nq, conv.in_channels(), conv.out_channels(),
            [&] { conv.forward(c, *g.queries, *g.support, *g.neighbors, u1, params); });
  pass("kpconv_bn", "batchnorm", [&] { conv_bn.forward(cn, c, params); });
  pass("kpconv_act", "leakyrelu", [&] { conv_act.forward(ca, cn); });
  const Matrix<Scalar>& main = unary2.forward(ca, params);
  const Matrix<Scalar>* s = &x;
  if (strided) {
    pass("maxpool", "maxpool", [&] { pool.forward(pooled, x, *g.neighbors); });
    s = &pooled;
  }
  if (project_shortcut) s = &shortcut.forward(*s, params);
  pass("add", "add", [&] { sum = main + *s; });
  pass("act", "leakyrelu", [&] { act.forward(out, sum); });
  return out;
}

template <typename Scalar>
void ResnetBBlock<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params,
                                    Scalar* grads) const {
  const ProbedPass pass(probe, name, true);
  Matrix<Scalar> dsum, dca, dcn, dc, du1;
  pass("act", "leakyrelu", [&] { act.backward(&dsum, dout); });
  // Main branch.
  unary2.backward(&dca, dsum, params, grads);
  pass("kpconv_act", "leakyrelu", [&] { conv_act.backward(&dcn, dca); });
  pass("kpconv_bn", "batchnorm", [&] { conv_bn.backward(&dc, dcn, params, grads); });
  pass.gemm("kpconv", "kpconv", 2 * gemm_flops(dc.rows(), conv.W.rows, conv.W.cols), dc.rows(), conv.in_channels(),
            conv.out_channels(), [&] { conv.backward(&du1, dc, params, grads); });
  if (dx) prepare_grad(*dx, in_rows, in_cols, "ResnetBBlock");
  unary1.backward(dx, du1, params, grads);
  // Shortcut branch.
  Matrix<Scalar> ds_proj;
  const Matrix<Scalar>* ds = &dsum;
  if (project_shortcut) {
    shortcut.backward(&ds_proj, dsum, params, grads);
    ds = &ds_proj;
  }
  if (!dx) return;
  if (strided) {
    pass("maxpool", "maxpool", [&] { pool.backward(dx, *ds); });
  } else {
    pass("add", "add", [&] { *dx += *ds; });
  }
}

template struct UnaryBlock<float>;
template struct UnaryBlock<double>;
template struct SimpleBlock<float>;
template struct SimpleBlock<double>;
template struct ResnetBBlock<float>;
template struct ResnetBBlock<double>;

}  // namespace gfm::nn
