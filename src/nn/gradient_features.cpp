// Spatial gradient features' products, compiled for float (training and matching) and double
// (gradient tests). include/gfm/nn/gradient_features.h states the block and its derivatives.
// The products run on the calling thread.
#include "gfm/nn/gradient_features.h"

#include <string>
#include <vector>

#include "gfm/nn/layers.h"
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
    u_.middleRows(s.begin, n).noalias() = s.gradient->x * x.middleRows(s.begin, n);
    w_.middleRows(s.begin, n).noalias() = s.gradient->y * x.middleRows(s.begin, n);
  }
  const auto Ar = view(params, A_re), Ai = view(params, A_im);
  b_re_.resize(x.rows(), C);
  b_im_.resize(x.rows(), C);
  b_re_.noalias() = u_ * Ar;
  b_re_.noalias() -= w_ * Ai;
  b_im_.noalias() = u_ * Ai;
  b_im_.noalias() += w_ * Ar;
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
    gAr.noalias() += u_.transpose() * P;
    gAr.noalias() += w_.transpose() * Q;
    gAi.noalias() += u_.transpose() * Q;
    gAi.noalias() -= w_.transpose() * P;
  }
  if (!dx) return;
  prepare_grad(*dx, y_.rows(), C, "SpatialGradientFeatures");
  Matrix<Scalar> du = (ds.array() * b_re_.array()).matrix(), dw = (ds.array() * b_im_.array()).matrix();
  du.noalias() += P * Ar.transpose();
  du.noalias() += Q * Ai.transpose();
  dw.noalias() -= P * Ai.transpose();
  dw.noalias() += Q * Ar.transpose();
  for (const GradientRows<Scalar>& s : shapes_) {
    const Eigen::Index n = s.gradient->rows();
    dx->middleRows(s.begin, n).noalias() += s.gradient->x.transpose() * du.middleRows(s.begin, n);
    dx->middleRows(s.begin, n).noalias() += s.gradient->y.transpose() * dw.middleRows(s.begin, n);
  }
}

template struct SpatialGradientFeatures<float>;
template struct SpatialGradientFeatures<double>;

}  // namespace gfm::nn
