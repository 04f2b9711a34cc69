// The elementary layers' loops, compiled for the two scalar types the toolkit uses: float
// (training and matching) and double (gradient tests). include/gfm/nn/layers.h states them.
#include "gfm/nn/layers.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "gfm/nn/parallel_gemm.h"
#include "gfm/util/error.h"

namespace gfm::nn {

template <typename Scalar>
void prepare_grad(Matrix<Scalar>& d, Eigen::Index rows, Eigen::Index cols, const char* who) {
  if (d.size() == 0) {
    d = Matrix<Scalar>::Zero(rows, cols);
  } else if (d.rows() != rows || d.cols() != cols) {
    throw InputError(std::string(who) + ": input gradient has the wrong shape");
  }
}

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

namespace {

// The sum over x's rows of term(i), 128 rows at a time, each block's sum then added to the total.
template <typename Scalar, typename RowTerm>
Eigen::RowVectorXd sum_rows(const Matrix<Scalar>& x, RowTerm term) {
  constexpr Eigen::Index kBlock = 128;
  const Eigen::Index n = x.rows();
  Eigen::RowVectorXd total = Eigen::RowVectorXd::Zero(x.cols()), block(x.cols());
  for (Eigen::Index b = 0; b < n; b += kBlock) {
    block.setZero();
    for (Eigen::Index i = b; i < std::min(n, b + kBlock); ++i) block += term(i);
    total += block;
  }
  return total;
}

}  // namespace

// Per channel, in double: the sum of x's column and its two-pass sum of squared deviations
// from the column's mean (x has at least one row). x is row-major, so both passes go row by
// row, in memory order, with one accumulator per channel; a column at a time would read x
// with a stride of C and copy every column (bench/README.md, "Batch norm's sums in memory
// order"). The rows are summed 128 at a time, each block's sum then added to the total, so
// that rounding grows with 128 + n / 128 terms, not with n.
template <typename Scalar>
void BatchNorm<Scalar>::column_sums_m2(const Matrix<Scalar>& x, Eigen::VectorXd& sum, Eigen::VectorXd& m2) {
  const Eigen::Index n = x.rows();
  const Eigen::RowVectorXd s = sum_rows<Scalar>(x, [&](Eigen::Index i) { return x.row(i).template cast<double>(); });
  const Eigen::RowVectorXd mean = s / static_cast<double>(n);
  const Eigen::RowVectorXd q = sum_rows<Scalar>(
      x, [&](Eigen::Index i) { return (x.row(i).template cast<double>() - mean).array().square().matrix(); });
  sum = s.transpose();
  m2 = q.transpose();
}

// Both set count and xhat = x - mean and return the biased variance per channel.
template <typename Scalar>
Eigen::Matrix<Scalar, 1, Eigen::Dynamic> BatchNorm<Scalar>::centre_local(const Matrix<Scalar>& x) {
  const Eigen::Index n = x.rows();
  if (n < 1) throw InputError("BatchNorm: no points");
  count = static_cast<double>(n);
  const Eigen::Matrix<Scalar, 1, Eigen::Dynamic> mean = x.colwise().mean();
  xhat = x.rowwise() - mean;
  return xhat.colwise().squaredNorm() / Scalar(n);
}

// The batch's mean and variance over every process, in one sum (a step's batch norms wait
// for the other processes once each, not twice). Each process adds its count, its sum and
// M2_p + n_p m_p^2 (m_p its own mean, M2_p its sum of squared deviations, both in double):
// summed, that is the sum of x^2, and var = E[x^2] - mean^2. Built from the two-pass M2_p, it
// loses about (processes) u mean^2 to cancellation (u = 1.1e-16), where a plain sum of x^2
// over n points would lose about sqrt(n) u mean^2: for a channel at 100 whose variance is
// below eps, inv_std stays within 1e-6 of the two-pass value (tests/nn/test_nn_layers.cpp);
// at 1000, within about 1e-5.
template <typename Scalar>
Eigen::Matrix<Scalar, 1, Eigen::Dynamic> BatchNorm<Scalar>::centre_across(const Matrix<Scalar>& x) {
  const Eigen::Index n = x.rows(), c = x.cols();
  std::vector<double> sums(2 * static_cast<size_t>(c) + 1, 0.0);
  if (n > 0) {
    Eigen::VectorXd sum, m2;
    column_sums_m2(x, sum, m2);
    for (Eigen::Index j = 0; j < c; ++j) {
      sums[static_cast<size_t>(j)] = sum(j);
      sums[static_cast<size_t>(c + j)] = m2(j) + sum(j) * (sum(j) / static_cast<double>(n));
    }
  }
  sums[2 * static_cast<size_t>(c)] = static_cast<double>(n);
  (*across)(sums);
  count = sums[2 * static_cast<size_t>(c)];
  if (count < 1) throw InputError("BatchNorm: no points");
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> mean(c), var(c);
  for (Eigen::Index j = 0; j < c; ++j) {
    const double m = sums[static_cast<size_t>(j)] / count, v = sums[static_cast<size_t>(c + j)] / count - m * m;
    mean(j) = static_cast<Scalar>(m);
    var(j) = static_cast<Scalar>(v < 0 ? 0.0 : v);  // rounding below 0 is 0; a NaN stays a NaN
  }
  xhat = x.rowwise() - mean;
  return var;
}

template <typename Scalar>
void Linear<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x_in, const Scalar* params) {
  if (x_in.cols() != W.rows) throw InputError("Linear: input has the wrong number of channels");
  x = &x_in;
  y.resize(x_in.rows(), W.cols);
  detail::parallel_gemm(y, x_in, view(params, W), false);
}

template <typename Scalar>
void Linear<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params, Scalar* grads) const {
  auto gW = view(grads, W);
  detail::parallel_gemm(gW, x->transpose(), dy, true);
  if (dx) {
    prepare_grad(*dx, x->rows(), x->cols(), "Linear");
    detail::parallel_gemm(*dx, dy, view(params, W).transpose(), true);
  }
}

template <typename Scalar>
void BatchNorm<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const Scalar* params) {
  const Eigen::Index n = x.rows(), c = x.cols();
  if (c != gamma.cols) throw InputError("BatchNorm: input has the wrong number of channels");
  if (observe && n > 0) {
    Eigen::VectorXd sum, m2;
    column_sums_m2(x, sum, m2);
    observe->add(static_cast<double>(n), sum / static_cast<double>(n), m2);
  }
  // xhat = x - mean, then var: the population's, over this call's points, or over every
  // process's.
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> var;
  if (fixed) {
    if (fixed->rows() != 2 || fixed->cols() != c)
      throw InputError("BatchNorm: population statistics of the wrong shape");
    count = static_cast<double>(n);
    xhat = x.rowwise() - fixed->row(0).template cast<Scalar>();
    var = fixed->row(1).template cast<Scalar>();
  } else {
    var = across && *across ? centre_across(x) : centre_local(x);
  }
  inv_std = (var.array() + eps).rsqrt().transpose();
  xhat.array().rowwise() *= inv_std.transpose().array();
  const auto g = view(params, gamma);
  const auto b = view(params, beta);
  y.resize(n, c);
  y.array() = (xhat.array().rowwise() * g.array().row(0)).rowwise() + b.array().row(0);
}

template <typename Scalar>
void BatchNorm<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params,
                                 Scalar* grads) const {
  GFM_ASSERT(!fixed, "BatchNorm: no backward with population statistics (inference only)");
  const Eigen::Index n = xhat.rows(), c = xhat.cols();
  const Eigen::Matrix<Scalar, 1, Eigen::Dynamic> sum_dy = dy.colwise().sum();
  const Eigen::Matrix<Scalar, 1, Eigen::Dynamic> sum_dy_xhat = (dy.array() * xhat.array()).colwise().sum();
  view(grads, gamma) += sum_dy_xhat;
  view(grads, beta) += sum_dy;
  if (!dx) return;
  prepare_grad(*dx, n, c, "BatchNorm");
  const auto g = view(params, gamma);
  const Eigen::Array<Scalar, 1, Eigen::Dynamic> scale = g.array().row(0) * inv_std.transpose().array();
  Eigen::Array<Scalar, 1, Eigen::Dynamic> m_dy = sum_dy.array() / Scalar(n);
  Eigen::Array<Scalar, 1, Eigen::Dynamic> m_dyx = sum_dy_xhat.array() / Scalar(n);
  if (across && *across) {  // the means over the whole batch (the parameter gradients stay local)
    std::vector<double> sums(2 * static_cast<size_t>(c));
    for (Eigen::Index j = 0; j < c; ++j) {
      sums[static_cast<size_t>(j)] = static_cast<double>(sum_dy(j));
      sums[static_cast<size_t>(c + j)] = static_cast<double>(sum_dy_xhat(j));
    }
    (*across)(sums);
    for (Eigen::Index j = 0; j < c; ++j) {
      m_dy(j) = static_cast<Scalar>(sums[static_cast<size_t>(j)] / count);
      m_dyx(j) = static_cast<Scalar>(sums[static_cast<size_t>(c + j)] / count);
    }
  }
  dx->array() += ((dy.array().rowwise() - m_dy) - xhat.array().rowwise() * m_dyx).rowwise() * scale;
}

template <typename Scalar>
void LeakyReLU<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x_in) {
  x = &x_in;
  y = x_in.array().max(x_in.array() * slope);  // valid because 0 < slope < 1
}

template <typename Scalar>
void LeakyReLU<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const {
  if (!dx) return;
  if (dx->size() == 0) {
    *dx = (x->array() > Scalar(0)).select(dy.array(), dy.array() * slope);
    return;
  }
  prepare_grad(*dx, x->rows(), x->cols(), "LeakyReLU");
  dx->array() += (x->array() > Scalar(0)).select(dy.array(), dy.array() * slope);
}

template <typename Scalar>
void MaxPool<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const NeighborMatrix& nbr) {
  const Eigen::Index nq = nbr.rows(), c = x.cols(), n = x.rows();
  input_rows = n;
  y.setZero(nq, c);
  argmax.setConstant(nq, c, -1);
#pragma omp parallel for schedule(static) if (nq * c > 16384)
  for (Eigen::Index i = 0; i < nq; ++i) {
    for (Eigen::Index j = 0; j < nbr.cols(); ++j) {
      const int s = nbr(i, j);
      if (s < 0 || s >= n) continue;
      for (Eigen::Index ch = 0; ch < c; ++ch) {
        if (argmax(i, ch) < 0 || x(s, ch) > y(i, ch)) {
          y(i, ch) = x(s, ch);
          argmax(i, ch) = s;
        }
      }
    }
  }
}

template <typename Scalar>
void MaxPool<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const {
  if (!dx) return;
  prepare_grad(*dx, input_rows, dy.cols(), "MaxPool");
  // Scatter: serial over rows (several outputs may pick the same input row).
  for (Eigen::Index i = 0; i < argmax.rows(); ++i)
    for (Eigen::Index ch = 0; ch < argmax.cols(); ++ch)
      if (argmax(i, ch) >= 0) (*dx)(argmax(i, ch), ch) += dy(i, ch);
}

template <typename Scalar>
void NearestUpsample<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const Eigen::VectorXi& up_in) {
  up = &up_in;
  input_rows = x.rows();
  y.resize(up_in.size(), x.cols());
  for (Eigen::Index i = 0; i < up_in.size(); ++i) {
    if (up_in(i) < 0 || up_in(i) >= x.rows()) throw InputError("NearestUpsample: index out of range");
    y.row(i) = x.row(up_in(i));
  }
}

template <typename Scalar>
void NearestUpsample<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const {
  if (!dx) return;
  prepare_grad(*dx, input_rows, dy.cols(), "NearestUpsample");
  for (Eigen::Index i = 0; i < up->size(); ++i) dx->row((*up)(i)) += dy.row(i);
}

template <typename Scalar>
void concat_forward(Matrix<Scalar>& y, const Matrix<Scalar>& a, const Matrix<Scalar>& b) {
  if (a.rows() != b.rows()) throw InputError("concat: inputs have different numbers of rows");
  y.resize(a.rows(), a.cols() + b.cols());
  y.leftCols(a.cols()) = a;
  y.rightCols(b.cols()) = b;
}

template <typename Scalar>
void concat_backward(Matrix<Scalar>* da, Matrix<Scalar>* db, const Matrix<Scalar>& dy, Eigen::Index a_cols) {
  if (da) {
    prepare_grad(*da, dy.rows(), a_cols, "concat");
    *da += dy.leftCols(a_cols);
  }
  if (db) {
    prepare_grad(*db, dy.rows(), dy.cols() - a_cols, "concat");
    *db += dy.rightCols(dy.cols() - a_cols);
  }
}

template <typename Scalar>
void Bias<Scalar>::forward(Matrix<Scalar>& x, const Scalar* params) const {
  if (x.cols() != b.cols) throw InputError("Bias: input has the wrong number of channels");
  x.rowwise() += view(params, b).row(0);
}

template <typename Scalar>
void Bias<Scalar>::backward(const Matrix<Scalar>& dy, Scalar* grads) const {
  // Summed into a vector of its own first: summed straight into grads, Eigen would sum the
  // entries before the first aligned address of grads one way and the rest another, and the
  // bits would depend on where the buffer lies.
  const Matrix<Scalar> sums = dy.colwise().sum();
  view(grads, b) += sums;
}

namespace {

// splitmix64's finalizer: a well-mixed 64-bit function of a counter.
std::uint64_t mix(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

}  // namespace

template <typename Scalar>
void Dropout<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, bool training, std::uint64_t seed) {
  forward(y, x, training, std::vector<MaskRows>{{0, seed}});
}

template <typename Scalar>
void Dropout<Scalar>::forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, bool training,
                              const std::vector<MaskRows>& runs) {
  if (!(p >= 0 && p < 1)) throw InputError("Dropout: p must lie in [0, 1)");
  if (runs.empty() || runs[0].begin != 0) throw InputError("Dropout: the runs of rows must start at row 0");
  for (size_t j = 1; j < runs.size(); ++j)
    if (runs[j].begin < runs[j - 1].begin || runs[j].begin > x.rows())
      throw InputError("Dropout: the runs of rows must be in order and within the rows");
  active = training && p > 0;
  if (!active) {
    y = x;
    return;
  }
  const Scalar keep = static_cast<Scalar>(1.0 / (1.0 - p));
  scale.resize(x.rows(), x.cols());
  for (size_t j = 0; j < runs.size(); ++j) {
    const std::uint64_t key = mix(runs[j].seed);
    const Eigen::Index first = runs[j].begin * x.cols();
    const Eigen::Index last = (j + 1 < runs.size() ? runs[j + 1].begin : x.rows()) * x.cols();
    for (Eigen::Index i = first; i < last; ++i) {
      const std::uint64_t counter = static_cast<std::uint64_t>(i - first);
      const double u = static_cast<double>(mix(key ^ counter) >> 11) * (1.0 / 9007199254740992.0);
      scale.data()[i] = u < p ? Scalar(0) : keep;
    }
  }
  y = (x.array() * scale.array()).matrix();
}

template <typename Scalar>
void Dropout<Scalar>::backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const {
  if (!dx) return;
  prepare_grad(*dx, dy.rows(), dy.cols(), "Dropout");
  if (active)
    dx->array() += dy.array() * scale.array();
  else
    *dx += dy;
}

#define GFM_NN_INSTANTIATE(Scalar)                                                             \
  template void prepare_grad(Matrix<Scalar>&, Eigen::Index, Eigen::Index, const char*);        \
  template struct Linear<Scalar>;                                                              \
  template struct BatchNorm<Scalar>;                                                           \
  template struct LeakyReLU<Scalar>;                                                           \
  template struct MaxPool<Scalar>;                                                             \
  template struct NearestUpsample<Scalar>;                                                     \
  template struct Bias<Scalar>;                                                                \
  template struct Dropout<Scalar>;                                                             \
  template void concat_forward(Matrix<Scalar>&, const Matrix<Scalar>&, const Matrix<Scalar>&); \
  template void concat_backward(Matrix<Scalar>*, Matrix<Scalar>*, const Matrix<Scalar>&, Eigen::Index);
GFM_NN_INSTANTIATE(float)
GFM_NN_INSTANTIATE(double)
#undef GFM_NN_INSTANTIATE

}  // namespace gfm::nn
