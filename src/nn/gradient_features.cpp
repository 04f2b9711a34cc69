// Spatial gradient features' products, compiled for float (training and matching) and double
// (gradient tests). include/gfm/nn/gradient_features.h states the block and its derivatives.
// The dense products are split over the threads (parallel_gemm), the sparse ones by blocks of
// rows (sparse_rows_product).
#include "gfm/nn/gradient_features.h"

#include <string>
#include <vector>

#include "gfm/nn/layers.h"
#include "gfm/nn/parallel_gemm.h"
#include "gfm/util/error.h"
#include "nn/stacked_rows.h"

namespace gfm::nn {

template <typename Scalar>
void SpatialGradientFeatures<Scalar>::declare(ParamLayout& layout, const std::string& name, Eigen::Index channels) {
  if (channels < 1) throw InputError("SpatialGradientFeatures '" + name + "': needs at least one channel");
  // Kaiming's bound is sqrt(6 / fan_in): a fan_in of 6 C makes it 1 / sqrt(C).
  A_re = layout.add(name + "/A_re", channels, channels, Init::KaimingUniform, 6 * channels);
  A_im = layout.add(name + "/A_im", channels, channels, Init::KaimingUniform, 6 * channels);
}

template <typename Scalar>
void SpatialGradientFeatures<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x,
                                              const std::vector<GradientRows<Scalar>>& shapes, const Scalar* params) {
  const Eigen::Index C = channels();
  if (x.cols() != C)
    throw InputError("SpatialGradientFeatures: features have " + std::to_string(x.cols()) + " channels, the block " +
                     std::to_string(C));
  detail::check_rows_tile("SpatialGradientFeatures", shapes, x.rows(),
                          [](const GradientRows<Scalar>& s) { return s.gradient; });
  shapes_ = shapes;
  u_.resize(x.rows(), C);
  w_.resize(x.rows(), C);
  for (const GradientRows<Scalar>& s : shapes) {
    const Eigen::Index n = s.gradient->rows();
    auto us = u_.middleRows(s.begin, n);
    auto ws = w_.middleRows(s.begin, n);
    detail::sparse_rows_product(us, s.gradient->x, x.middleRows(s.begin, n), false);
    detail::sparse_rows_product(ws, s.gradient->y, x.middleRows(s.begin, n), false);
  }
  const auto Ar = view(params, A_re), Ai = view(params, A_im);
  b_re_.resize(x.rows(), C);
  b_im_.resize(x.rows(), C);
  detail::parallel_gemm(b_re_, u_, Ar, false);
  detail::parallel_gemm(b_re_, w_, -Ai, true);
  detail::parallel_gemm(b_im_, u_, Ai, false);
  detail::parallel_gemm(b_im_, w_, Ar, true);
  y_ = (u_.array() * b_re_.array() + w_.array() * b_im_.array()).tanh().matrix();
  y = y_;
}

template <typename Scalar>
void SpatialGradientFeatures<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params,
                                               Scalar* grads) const {
  const Eigen::Index C = channels();
  if (dy.rows() != y_.rows() || dy.cols() != C)
    throw InputError("SpatialGradientFeatures: output gradient has the wrong shape (or backward before forward)");
  const Matrix<Scalar> ds = (dy.array() * (Scalar(1) - y_.array().square())).matrix();
  const Matrix<Scalar> P = (ds.array() * u_.array()).matrix(), Q = (ds.array() * w_.array()).matrix();
  const auto Ar = view(params, A_re), Ai = view(params, A_im);
  if (grads) {
    auto gAr = view(grads, A_re), gAi = view(grads, A_im);
    detail::parallel_gemm(gAr, u_.transpose(), P, true);
    detail::parallel_gemm(gAr, w_.transpose(), Q, true);
    detail::parallel_gemm(gAi, u_.transpose(), Q, true);
    detail::parallel_gemm(gAi, w_.transpose(), -P, true);
  }
  if (!dx) return;
  prepare_grad(*dx, y_.rows(), C, "SpatialGradientFeatures");
  Matrix<Scalar> du = (ds.array() * b_re_.array()).matrix(), dw = (ds.array() * b_im_.array()).matrix();
  detail::parallel_gemm(du, P, Ar.transpose(), true);
  detail::parallel_gemm(du, Q, Ai.transpose(), true);
  detail::parallel_gemm(dw, P, -Ai.transpose(), true);
  detail::parallel_gemm(dw, Q, Ar.transpose(), true);
  for (const GradientRows<Scalar>& s : shapes_) {
    const Eigen::Index n = s.gradient->rows();
    auto dxs = dx->middleRows(s.begin, n);
    detail::sparse_rows_product(dxs, s.gradient->xt, du.middleRows(s.begin, n), true);
    detail::sparse_rows_product(dxs, s.gradient->yt, dw.middleRows(s.begin, n), true);
  }
}

template struct SpatialGradientFeatures<float>;
template struct SpatialGradientFeatures<double>;

}  // namespace gfm::nn
