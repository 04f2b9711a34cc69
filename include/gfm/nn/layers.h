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
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "gfm/nn/params.h"
#include "gfm/pointcloud/neighbors.h"

namespace gfm::nn {

// Makes an empty gradient buffer rows by cols of zeros; checks the shape of a given one.
template <typename Scalar>
void prepare_grad(Matrix<Scalar>& d, Eigen::Index rows, Eigen::Index cols, const char* who);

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
  // from the column's mean (x has at least one row), summed in memory order in blocks of rows
  // (src/nn/layers.cpp).
  static void column_sums_m2(const Matrix<Scalar>& x, Eigen::VectorXd& sum, Eigen::VectorXd& m2);
  // Both set count and xhat = x - mean and return the biased variance per channel: over this
  // call's points, or over every process's in one sum (var = E[x^2] - mean^2 from each
  // process's two-pass M2; src/nn/layers.cpp bounds its cancellation).
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> centre_local(const Matrix<Scalar>& x);
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> centre_across(const Matrix<Scalar>& x);
};

// y = x for x > 0, slope * x otherwise (slope 0.1 in KPConv's blocks).
template <typename Scalar>
struct LeakyReLU {
  Scalar slope = Scalar(0.1);
  const Matrix<Scalar>* x = nullptr;

  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x_in);
  // dx += dy where x > 0, slope * dy elsewhere.
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const;
};

// Max over neighbours: y_i[c] = max_j x_{nbr(i,j)}[c] over the real neighbours of row i
// (shadow entries, index >= N, are skipped; a row with none gives 0). Used by the strided
// blocks' shortcut (level l features pooled onto level l+1 points).
template <typename Scalar>
struct MaxPool {
  NeighborMatrix argmax;  // cached: for each output entry, the input row it came from (-1: none)
  Eigen::Index input_rows = 0;

  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const NeighborMatrix& nbr);
  // dx[argmax(i, c), c] += dy(i, c): each output's gradient goes to the row it came from.
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const;
};

// y = x + b, b one learned shift per channel (1 by C). Starts uniform in +-1/sqrt(fan_in), as
// PyTorch's linear layers start their bias (the DiffusionNet backbone's linear layers have one).
template <typename Scalar>
struct Bias {
  ParamRef b;

  void declare(ParamLayout& layout, const std::string& name, Eigen::Index channels, Eigen::Index fan_in) {
    b = layout.add(name + "/b", 1, channels, Init::KaimingUniform, 6 * fan_in);  // sqrt(6 / 6n) = 1/sqrt(n)
  }
  // In place: x += b. Throws InputError on a channel count that is not C.
  void forward(Matrix<Scalar>& x, const Scalar* params) const;
  // db += the column sums of dy (the input gradient is dy itself).
  void backward(const Matrix<Scalar>& dy, Scalar* grads) const;
};

// A run of rows with a dropout mask of its own (Dropout): the run starting at row `begin`
// (and ending where the next starts) draws its mask from `seed`.
struct MaskRows {
  Eigen::Index begin = 0;
  std::uint64_t seed = 0;
};

// Inverted dropout: while training, y = x .* m / (1 - p), each m_ij 0 with probability p and 1
// otherwise; at inference y = x. m is a function of the call's seed and the entry's index alone
// (a counter-based generator), so a step is reproducible whatever the threads.
template <typename Scalar>
struct Dropout {
  double p = 0.5;
  bool active = false;   // the last forward was a training call
  Matrix<Scalar> scale;  // cached: m / (1 - p) per entry

  // Throws InputError unless 0 <= p < 1.
  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, bool training, std::uint64_t seed);
  // Rows in runs, each with a mask of its own: entry (begin + r, c) of a run is drawn from its
  // seed and r * cols + c, so a shape's mask is the same wherever the shape sits in a batch. The
  // runs must tile the rows in order (runs[0].begin = 0); throws InputError otherwise. One run
  // {0, seed} is the call above.
  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, bool training, const std::vector<MaskRows>& runs);
  // dx += dy .* m / (1 - p) (dy at inference).
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const;
};

// Nearest upsampling: y_i = x_{up(i)} (up: for each fine point, its nearest coarse point).
template <typename Scalar>
struct NearestUpsample {
  const Eigen::VectorXi* up = nullptr;
  Eigen::Index input_rows = 0;

  // Throws InputError on an index outside x's rows.
  void forward(Matrix<Scalar>& y, const Matrix<Scalar>& x, const Eigen::VectorXi& up_in);
  // dx[up(i)] += dy[i].
  void backward(Matrix<Scalar>* dx, const Matrix<Scalar>& dy) const;
};

// [a | b] side by side (same rows); backward splits the gradient.
template <typename Scalar>
void concat_forward(Matrix<Scalar>& y, const Matrix<Scalar>& a, const Matrix<Scalar>& b);
template <typename Scalar>
void concat_backward(Matrix<Scalar>* da, Matrix<Scalar>* db, const Matrix<Scalar>& dy, Eigen::Index a_cols);

// Every member and function above is compiled for float and double once, in src/nn/layers.cpp;
// every other file links to that copy.
extern template struct Linear<float>;
extern template struct BatchNorm<float>;
extern template struct LeakyReLU<float>;
extern template struct MaxPool<float>;
extern template struct NearestUpsample<float>;
extern template struct Bias<float>;
extern template struct Dropout<float>;
extern template struct Linear<double>;
extern template struct BatchNorm<double>;
extern template struct LeakyReLU<double>;
extern template struct MaxPool<double>;
extern template struct NearestUpsample<double>;
extern template struct Bias<double>;
extern template struct Dropout<double>;

}  // namespace gfm::nn
