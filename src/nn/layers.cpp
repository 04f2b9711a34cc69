// Linear and BatchNorm's members for the two scalar types the toolkit uses: float (training and
// matching) and double (gradient tests). include/gfm/nn/layers.h declares them extern.
#include "gfm/nn/layers.h"

namespace gfm::nn {

Eigen::MatrixXd BatchNormSums::mean_var() const {
  if (count < 1) throw std::invalid_argument("BatchNormSums: no points observed");
  Eigen::MatrixXd mv(2, sum.size());
  mv.row(0) = (sum / count).transpose();
  // E[x^2] - mean^2, rounding below 0 taken as 0 (a constant channel).
  mv.row(1) = (sum_sq / count - (sum / count).cwiseAbs2()).cwiseMax(0.0).transpose();
  return mv;
}

template struct Linear<float>;
template struct Linear<double>;
template struct BatchNorm<float>;
template struct BatchNorm<double>;

}  // namespace gfm::nn
