// Optimizers over the flat parameter buffer (see params.h), and their learning-rate schedule.
//
// An optimizer owns its state (moments, step counter) for one buffer of n scalars and
// updates the values in place from a gradient buffer of the same length:
//     opt.step(values, grads, n);
// The state can be taken out (state()) and put back (restore()) to checkpoint a run; a
// restored optimizer continues bit for bit as the original would have.
//
// Templated on the scalar: float for training, double for tests. The per-step constants
// (learning rate, bias corrections) are computed in double and rounded once to Scalar;
// the per-coordinate arithmetic is done in Scalar, in buffer order, so that a run is
// deterministic.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "gfm/nn/params.h"
#include "gfm/util/error.h"

namespace gfm::nn {

// Learning rate as a function of the number of steps already taken (0 for the first step).
// Exponential decay from `start` to `end` over `decay_steps` steps:
//     lr(t) = start * (end / start)^(t / decay_steps)   for t < decay_steps,
//     lr(t) = end                                        for t >= decay_steps.
// decay_steps = 0 means constant `start`. The default is the constant 1e-3.
// The paper's "1e-3 decaying to 1e-4" is LrSchedule::exponential(1e-3, 1e-4, steps).
struct LrSchedule {
  double start = 1e-3;
  double end = 1e-3;
  std::uint64_t decay_steps = 0;

  // Throws InputError unless lr is positive and finite.
  static LrSchedule constant(double lr);
  // Throws InputError unless both rates are positive and finite and steps > 0.
  static LrSchedule exponential(double lr_start, double lr_end, std::uint64_t steps);
  double lr(std::uint64_t step) const;
};

// What a checkpoint stores of an optimizer. Arrays are kept in the optimizer's own scalar
// type (f32 for Optimizer<float>, f64 for Optimizer<double>), so a save/restore is exact.
//  kind: "adam" or "momentum_sgd".
//  step: number of steps taken (drives the schedule and Adam's bias correction).
//  Adam arrays: "m" (first moment), "v" (second moment); momentum SGD: "velocity".
//  Each array has one entry per scalar of the parameter buffer, in buffer order.
struct OptimizerState {
  std::string kind;
  std::uint64_t step = 0;
  std::map<std::string, std::vector<float>> f32;
  std::map<std::string, std::vector<double>> f64;
};

// The array map of `state` that holds Scalar arrays (f32 for float, f64 for double).
template <typename Scalar>
std::map<std::string, std::vector<Scalar>>& state_arrays(OptimizerState& state) {
  static_assert(std::is_same_v<Scalar, float> || std::is_same_v<Scalar, double>, "float or double");
  if constexpr (std::is_same_v<Scalar, float>)
    return state.f32;
  else
    return state.f64;
}
template <typename Scalar>
const std::map<std::string, std::vector<Scalar>>& state_arrays(const OptimizerState& state) {
  static_assert(std::is_same_v<Scalar, float> || std::is_same_v<Scalar, double>, "float or double");
  if constexpr (std::is_same_v<Scalar, float>)
    return state.f32;
  else
    return state.f64;
}

// Common interface, so that a trainer can pick the optimizer from its configuration.
template <typename Scalar>
class Optimizer {
 public:
  virtual ~Optimizer() = default;
  // values -= update(grads): both buffers hold n = size() scalars (the layout size).
  // Throws InputError when n differs from size().
  virtual void step(Scalar* values, const Scalar* grads, std::size_t n) = 0;
  // Number of scalars of the buffer this optimizer was made for.
  virtual std::size_t size() const = 0;
  // Steps taken so far.
  virtual std::uint64_t steps() const = 0;
  // Learning rate the next step will use.
  virtual double current_lr() const = 0;
  // A copy of the state, and its restoration. restore() throws InputError when the state
  // belongs to another kind of optimizer, lacks an array, or has arrays of the wrong size
  // or scalar type; on error the optimizer is left unchanged.
  virtual OptimizerState state() const = 0;
  virtual void restore(const OptimizerState& state) = 0;

  // True when the update of scalar i reads only values[i], grads[i] and entry i of each state
  // array (every state array then has one entry per scalar). Such an optimizer can be split
  // over processes: each updates a slice of the buffer with step_slice(), and the slices
  // together are bit for bit one step(). Adam is; momentum SGD is not (it clips per tensor).
  virtual bool elementwise() const { return false; }
  // One step on scalars [begin, end) of the n-scalar buffers only: values and grads point at
  // the whole buffers. The step counter advances as in step(); state entries outside the slice
  // are left as they are (stale, on this process). begin and end must be multiples of
  // kSliceAlignment or equal to n; throws InputError otherwise, or when the
  // optimizer is not elementwise().
  virtual void step_slice(Scalar* values, const Scalar* grads, std::size_t n, std::size_t begin, std::size_t end) {
    (void)values, (void)grads, (void)n, (void)begin, (void)end;
    throw InputError("this optimizer updates the whole buffer at once; it cannot update a slice");
  }
  // Slice boundaries are multiples of this: an elementwise optimizer runs its arithmetic in
  // blocks of this many scalars, and a slice made of whole blocks rounds as the whole step does.
  static constexpr std::size_t kSliceAlignment = 1024;
};

// Adam (Kingma and Ba 2015) with bias correction, and optional decoupled weight decay
// (Loshchilov and Hutter 2019: values *= 1 - lr * weight_decay before the Adam update).
struct AdamOptions {
  LrSchedule schedule;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;
};

// For step t = 1, 2, ... (lr = schedule.lr(t - 1)):
//   m = beta1 m + (1 - beta1) g;   v = beta2 v + (1 - beta2) g^2
//   x -= lr * (m / (1 - beta1^t)) / (sqrt(v / (1 - beta2^t)) + eps)
// so the first step moves each coordinate by about lr * sign(g).
template <typename Scalar>
class Adam final : public Optimizer<Scalar> {
 public:
  // n: number of scalars of the parameter buffer (layout.size()). Throws InputError unless
  // beta1, beta2 lie in [0, 1), eps > 0 and weight_decay >= 0.
  explicit Adam(std::size_t n, AdamOptions options = AdamOptions());
  explicit Adam(const ParamLayout& layout, AdamOptions options = AdamOptions())
      : Adam(layout.size(), std::move(options)) {}

  void step(Scalar* values, const Scalar* grads, std::size_t n) override;
  bool elementwise() const override { return true; }
  void step_slice(Scalar* values, const Scalar* grads, std::size_t n, std::size_t begin, std::size_t end) override;
  std::size_t size() const override { return m_.size(); }
  std::uint64_t steps() const override { return step_; }
  double current_lr() const override { return opt_.schedule.lr(step_); }
  const AdamOptions& options() const { return opt_; }
  // First and second moments, one per scalar of the buffer.
  const std::vector<Scalar>& first_moment() const { return m_; }
  const std::vector<Scalar>& second_moment() const { return v_; }

  OptimizerState state() const override;
  void restore(const OptimizerState& s) override;

 private:
  // One step on scalars [begin, end), begin a multiple of the block (src/nn/optim.cpp).
  void update(Scalar* values, const Scalar* grads, std::size_t begin, std::size_t end);

  AdamOptions opt_;
  std::vector<Scalar> m_, v_;
  std::uint64_t step_ = 0;
};

// Momentum SGD as in TensorFlow's MomentumOptimizer (the authors' code, momentum 0.98),
// with each tensor's gradient clipped by its L2 norm first (tf.clip_by_norm per variable,
// at 100 in the authors' code):
//   g_T <- g_T * clip_norm / max(|g_T|_2, clip_norm)     for each tensor T of the layout
//   velocity = momentum * velocity + g;   x -= lr * velocity
struct SgdOptions {
  LrSchedule schedule;
  double momentum = 0.98;
  // Per-tensor clipping threshold on the gradient's L2 norm; 0 or infinity: no clipping.
  double clip_norm = 100.0;
};

template <typename Scalar>
class MomentumSgd final : public Optimizer<Scalar> {
 public:
  // The layout gives the tensor boundaries for the clipping.
  // Throws InputError unless momentum lies in [0, 1) and clip_norm >= 0.
  explicit MomentumSgd(const ParamLayout& layout, SgdOptions options = SgdOptions());

  void step(Scalar* values, const Scalar* grads, std::size_t n) override;
  std::size_t size() const override { return velocity_.size(); }
  std::uint64_t steps() const override { return step_; }
  double current_lr() const override { return opt_.schedule.lr(step_); }
  const SgdOptions& options() const { return opt_; }
  const std::vector<Scalar>& velocity() const { return velocity_; }

  OptimizerState state() const override;
  void restore(const OptimizerState& s) override;

 private:
  SgdOptions opt_;
  std::vector<std::pair<std::size_t, std::size_t>> tensors_;  // offset, count
  std::vector<Scalar> velocity_;
  std::uint64_t step_ = 0;
};

// The optimizers are compiled for float and double once, in src/nn/optim.cpp.
extern template class Adam<float>;
extern template class Adam<double>;
extern template class MomentumSgd<float>;
extern template class MomentumSgd<double>;

}  // namespace gfm::nn
