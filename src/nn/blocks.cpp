// The blocks' forward and backward passes, compiled for float (training and matching) and
// double (gradient tests). include/gfm/nn/blocks.h states each block's layers.
#include "gfm/nn/blocks.h"

namespace gfm::nn {

template <typename Scalar>
const Matrix<Scalar>& UnaryBlock<Scalar>::forward(const Matrix<Scalar>& x, const Scalar* params) {
  linear.forward(h, x, params);
  bn.forward(activate ? hn : out, h, params);
  if (activate) act.forward(out, hn);
  return out;
}

template <typename Scalar>
void UnaryBlock<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params,
                                  Scalar* grads) const {
  Matrix<Scalar> dh, dhn;
  const Matrix<Scalar>* dbn = &dout;
  if (activate) {
    act.backward(&dhn, dout);
    dbn = &dhn;
  }
  bn.backward(&dh, *dbn, params, grads);
  linear.backward(dx, dh, params, grads);
}

template <typename Scalar>
const Matrix<Scalar>& SimpleBlock<Scalar>::forward(const Matrix<Scalar>& x, const ConvGeometry& g,
                                                   const Scalar* params) {
  conv.forward(h, *g.queries, *g.support, *g.neighbors, x, params);
  bn.forward(hn, h, params);
  act.forward(out, hn);
  return out;
}

template <typename Scalar>
void SimpleBlock<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params,
                                   Scalar* grads) const {
  Matrix<Scalar> dhn, dh;
  act.backward(&dhn, dout);
  bn.backward(&dh, dhn, params, grads);
  conv.backward(dx, dh, params, grads);
}

template <typename Scalar>
const Matrix<Scalar>& ResnetBBlock<Scalar>::forward(const Matrix<Scalar>& x, const ConvGeometry& g,
                                                    const Scalar* params) {
  in_rows = x.rows();
  in_cols = x.cols();
  const Matrix<Scalar>& u1 = unary1.forward(x, params);
  conv.forward(c, *g.queries, *g.support, *g.neighbors, u1, params);
  conv_bn.forward(cn, c, params);
  conv_act.forward(ca, cn);
  const Matrix<Scalar>& main = unary2.forward(ca, params);
  const Matrix<Scalar>* s = &x;
  if (strided) {
    pool.forward(pooled, x, *g.neighbors);
    s = &pooled;
  }
  if (project_shortcut) s = &shortcut.forward(*s, params);
  sum = main + *s;
  act.forward(out, sum);
  return out;
}

template <typename Scalar>
void ResnetBBlock<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dout, const Scalar* params,
                                    Scalar* grads) const {
  Matrix<Scalar> dsum, dca, dcn, dc, du1;
  act.backward(&dsum, dout);
  // Main branch.
  unary2.backward(&dca, dsum, params, grads);
  conv_act.backward(&dcn, dca);
  conv_bn.backward(&dc, dcn, params, grads);
  conv.backward(&du1, dc, params, grads);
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
    pool.backward(dx, *ds);
  } else {
    *dx += *ds;
  }
}

template struct UnaryBlock<float>;
template struct UnaryBlock<double>;
template struct SimpleBlock<float>;
template struct SimpleBlock<double>;
template struct ResnetBBlock<float>;
template struct ResnetBBlock<double>;

}  // namespace gfm::nn
