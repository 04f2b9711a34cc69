// Elementary layers of the feature extractor, each with its backward pass beside it.
//
// Conventions shared by every layer in gfm::nn (see also params.h):
//  - Features are row-major N by C matrices (Matrix<Scalar>): N points, C channels.
//  - forward(out, in..., params) writes out. A layer caches what its backward needs; where
//    that is an input it keeps a pointer, so the input must stay alive and unchanged until
//    backward has run (the blocks that own the activations guarantee it).
//  - backward(d_in..., d_out, params, grads) ACCUMULATES: parameter gradients are added to
//    grads (zeroed by the caller once per step), input gradients are added to *d_in. A null
//    d_in skips that input; an empty one is sized and zero-filled first.
//  - Templated on the scalar: float for training, double for the gradient checks.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "gfm/nn/params.h"
#include "gfm/pointcloud/neighbors.h"
#include "gfm/util/error.h"

namespace gfm::nn {

namespace detail {

// C = A B, or C += A B when accumulate, split over the threads of an OpenMP team into
// blocks of rows of C (blocks of columns when C is wider than tall); each block is one
// single-threaded Eigen GEMM, so no two threads write the same entry. Small products run
// on the calling thread. C: an lvalue (a matrix or a Map).
template <typename CD, typename AD, typename BD>
void parallel_gemm(Eigen::MatrixBase<CD>& C, const Eigen::MatrixBase<AD>& A, const Eigen::MatrixBase<BD>& B,
                   bool accumulate) {
  const Eigen::Index m = C.rows(), n = C.cols();
  const bool by_rows = m >= n;
  const double flops = 2.0 * static_cast<double>(m) * static_cast<double>(n) * static_cast<double>(A.cols());
#pragma omp parallel if (flops > 4e6)
  {
    int nt = 1, t = 0;
#ifdef _OPENMP
    nt = omp_get_num_threads();
    t = omp_get_thread_num();
#endif
    const Eigen::Index len = by_rows ? m : n;
    // Block edges on multiples of 16 keep the GEMM micro-kernels on full panels.
    const Eigen::Index chunk = ((len + nt - 1) / nt + 15) / 16 * 16;
    const Eigen::Index b0 = std::min<Eigen::Index>(len, chunk * t);
    const Eigen::Index b1 = std::min<Eigen::Index>(len, b0 + chunk);
    if (b1 > b0) {
      if (by_rows) {
        auto c = C.middleRows(b0, b1 - b0);
        if (accumulate)
          c.noalias() += A.middleRows(b0, b1 - b0) * B;
        else
          c.noalias() = A.middleRows(b0, b1 - b0) * B;
      } else {
        auto c = C.middleCols(b0, b1 - b0);
        if (accumulate)
          c.noalias() += A * B.middleCols(b0, b1 - b0);
        else
          c.noalias() = A * B.middleCols(b0, b1 - b0);
      }
    }
  }
}

// Index of the lowest set bit of a non-zero mask.
inline int lowest_set_bit(std::uint32_t mask) {
#if defined(__GNUC__) || defined(__clang__)
  return __builtin_ctz(mask);
#else
  int b = 0;
  while (!(mask & 1u)) {
    mask >>= 1;
    ++b;
  }
  return b;
#endif
}

}  // namespace detail

// Makes an empty gradient buffer rows by cols of zeros; checks the shape of a given one.
template <typename Scalar>
void prepare_grad(Matrix<Scalar>& d, Eigen::Index rows, Eigen::Index cols, const char* who) {
  if (d.size() == 0) {
    d = Matrix<Scalar>::Zero(rows, cols);
  } else if (d.rows() != rows || d.cols() != cols) {
    throw InputError(std::string(who) + ": input gradient has the wrong shape");
  }
}

// y = x W  (x: N by cin, W: cin by cout, no bias; a batch norm follows it in every block).
template <typename Scalar>
struct Linear {
  ParamRef W;
  const Matrix<Scalar>* x = nullptr;

  void declare(ParamLayout& layout, const std::string& name, Eigen::Index cin, Eigen::Index cout) {
    W = layout.add(name + "/W", cin, cout, Init::KaimingUniform, cin);
  }
  Eigen::Index in_channels() const { return W.rows; }
  Eigen::Index out_channels() const { return W.cols; }

  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x_in, const Scalar* params);
  // dW += x^T dy;  dx += dy W^T.
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params, Scalar* grads) const;
};

// Sums a vector over the processes of a data-parallel step, in place: every process gets
// the totals (nn/geomfmaps.h; MPI in the trainer).
using AcrossProcesses = std::function<void(std::vector<double>&)>;

// Population statistics of one batch norm's input, gathered over forward calls
// (BatchNorm::observe), in double: the point count and, per channel, the mean and the sum of
// squared deviations M2. Each call's own two-pass mean and M2 are merged in (Chan, Golub and
// LeVeque's pairwise update), so no sum of squares is ever differenced.
struct BatchNormSums {
  double count = 0;
  Eigen::VectorXd mean, m2;
  // Merges n points whose per-channel mean and M2 are call_mean and call_m2.
  void add(double n, const Eigen::VectorXd& call_mean, const Eigen::VectorXd& call_m2);
  // 2 by C: the mean (row 0) and the biased variance (row 1) of every point observed.
  Eigen::MatrixXd mean_var() const;
};

// Batch normalization over the N points of one forward call, per channel:
//   y = gamma * (x - mean) / sqrt(var + eps) + beta, with the biased batch variance.
// By default gfm uses the statistics of the current call (the authors' code did so at test
// time too); at inference each shape is its own call, so a shape's features do not depend
// on which other shapes are processed with it. `fixed` replaces them, at inference only, by
// the population statistics that training stored (docs/method.md, "Batch norm at matching
// time"); `observe` gathers those.
//
// In a data-parallel step each process holds some of the batch's points; `across` then sums
// the statistics (in double) over the processes, so that mean, variance and the backward
// sums are those of the whole batch. nullptr (or empty): the points of this call alone.
template <typename Scalar>
struct BatchNorm {
  ParamRef gamma, beta;  // 1 by C each
  Scalar eps = Scalar(1e-5);
  const AcrossProcesses* across = nullptr;
  const Eigen::MatrixXd* fixed = nullptr;  // 2 by C: mean, biased variance (inference only)
  BatchNormSums* observe = nullptr;        // forward adds its input's sums (per-call statistics)
  Matrix<Scalar> xhat;                     // cached normalized input
  Vector<Scalar> inv_std;                  // cached 1 / sqrt(var + eps)
  double count = 0;                        // points behind the statistics (all processes')

  void declare(ParamLayout& layout, const std::string& name, Eigen::Index channels) {
    gamma = layout.add(name + "/gamma", 1, channels, Init::One);
    beta = layout.add(name + "/beta", 1, channels, Init::Zero);
  }

  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const Scalar* params);
  // dgamma += sum_n dy * xhat;  dbeta += sum_n dy;
  // dx += gamma * inv_std * (dy - mean_n(dy) - xhat * mean_n(dy * xhat)).
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy, const Scalar* params, Scalar* grads) const;

 private:
  // Per channel, in double: the sum of x's column and its two-pass sum of squared deviations
  // from the column's mean (x has at least one row). x is row-major, so both passes go row by
  // row, in memory order, with one accumulator per channel; a column at a time would read x
  // with a stride of C and copy every column (bench/README.md, "Batch norm's sums in memory
  // order"). The rows are summed 128 at a time, each block's sum then added to the total, so
  // that rounding grows with 128 + n / 128 terms, not with n.
  static void column_sums_m2(const Matrix<Scalar>& x, Eigen::VectorXd& sum, Eigen::VectorXd& m2) {
    const Eigen::Index n = x.rows();
    const Eigen::RowVectorXd s = sum_rows(x, [&](Eigen::Index i) { return x.row(i).template cast<double>(); });
    const Eigen::RowVectorXd mean = s / static_cast<double>(n);
    const Eigen::RowVectorXd q = sum_rows(
        x, [&](Eigen::Index i) { return (x.row(i).template cast<double>() - mean).array().square().matrix(); });
    sum = s.transpose();
    m2 = q.transpose();
  }
  template <typename RowTerm>
  static Eigen::RowVectorXd sum_rows(const Matrix<Scalar>& x, RowTerm term) {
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
  // Both set count and xhat = x - mean and return the biased variance per channel.
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> centre_local(const Matrix<Scalar>& x) {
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
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> centre_across(const Matrix<Scalar>& x) {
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
};

// y = x for x > 0, slope * x otherwise (slope 0.1 in KPConv's blocks).
template <typename Scalar>
struct LeakyReLU {
  Scalar slope = Scalar(0.1);
  const Matrix<Scalar>* x = nullptr;

  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x_in) {
    x = &x_in;
    y = x_in.array().max(x_in.array() * slope);  // valid because 0 < slope < 1
  }
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const {
    if (!dx) return;
    if (dx->size() == 0) {
      *dx = (x->array() > Scalar(0)).select(dy.array(), dy.array() * slope);
      return;
    }
    prepare_grad(*dx, x->rows(), x->cols(), "LeakyReLU");
    dx->array() += (x->array() > Scalar(0)).select(dy.array(), dy.array() * slope);
  }
};

// Max over neighbours: y_i[c] = max_j x_{nbr(i,j)}[c] over the real neighbours of row i
// (shadow entries, index >= N, are skipped; a row with none gives 0). Used by the strided
// blocks' shortcut (level l features pooled onto level l+1 points).
template <typename Scalar>
struct MaxPool {
  NeighborMatrix argmax;  // cached: for each output entry, the input row it came from (-1: none)
  Eigen::Index input_rows = 0;

  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const NeighborMatrix& nbr) {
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
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const {
    if (!dx) return;
    prepare_grad(*dx, input_rows, dy.cols(), "MaxPool");
    // Scatter: serial over rows (several outputs may pick the same input row).
    for (Eigen::Index i = 0; i < argmax.rows(); ++i)
      for (Eigen::Index ch = 0; ch < argmax.cols(); ++ch)
        if (argmax(i, ch) >= 0) (*dx)(argmax(i, ch), ch) += dy(i, ch);
  }
};

// Nearest upsampling: y_i = x_{up(i)} (up: for each fine point, its nearest coarse point).
template <typename Scalar>
struct NearestUpsample {
  const Eigen::VectorXi* up = nullptr;
  Eigen::Index input_rows = 0;

  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const Eigen::VectorXi& up_in) {
    up = &up_in;
    input_rows = x.rows();
    y.resize(up_in.size(), x.cols());
    for (Eigen::Index i = 0; i < up_in.size(); ++i) {
      if (up_in(i) < 0 || up_in(i) >= x.rows()) throw InputError("NearestUpsample: index out of range");
      y.row(i) = x.row(up_in(i));
    }
  }
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const {
    if (!dx) return;
    prepare_grad(*dx, input_rows, dy.cols(), "NearestUpsample");
    for (Eigen::Index i = 0; i < up->size(); ++i) dx->row((*up)(i)) += dy.row(i);
  }
};

// [a | b] side by side (same rows); backward splits the gradient.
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

// The members below are compiled for float and double once, in src/nn/layers.cpp; every other
// file links to that copy (explicit instantiation) instead of compiling its own.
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

extern template struct Linear<float>;
extern template struct Linear<double>;
extern template struct BatchNorm<float>;
extern template struct BatchNorm<double>;

}  // namespace gfm::nn
