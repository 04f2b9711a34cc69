// Linear and BatchNorm's members for the two scalar types the toolkit uses: float (training and
// matching) and double (gradient tests). include/gfm/nn/layers.h declares them extern.
#include "gfm/nn/layers.h"
#include "gfm/util/error.h"

namespace gfm::nn {

void BatchNormSums::add(double n, const Eigen::VectorXd& call_mean, const Eigen::VectorXd& call_m2) {
  if (n <= 0) return;
  if (count == 0) {
    count = n, mean = call_mean, m2 = call_m2;
    return;
  }
  if (call_mean.size() != mean.size() || call_m2.size() != mean.size())
    throw InputError("BatchNormSums: a call with another number of channels");
  const double total = count + n;
  const Eigen::VectorXd delta = call_mean - mean;
  mean += delta * (n / total);
  m2 += call_m2 + delta.cwiseAbs2() * (count * n / total);
  count = total;
}

Eigen::MatrixXd BatchNormSums::mean_var() const {
  if (count < 1) throw InputError("BatchNormSums: no points observed");
  Eigen::MatrixXd mv(2, mean.size());
  mv.row(0) = mean.transpose();
  mv.row(1) = (m2 / count).transpose();
  return mv;
}

template struct Linear<float>;
template struct Linear<double>;
template struct BatchNorm<float>;
template struct BatchNorm<double>;

}  // namespace gfm::nn
