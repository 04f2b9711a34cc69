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

  static LrSchedule constant(double lr) {
    if (!(lr > 0) || !std::isfinite(lr)) throw InputError("LrSchedule: learning rate must be positive");
    LrSchedule s;
    s.start = lr;
    s.end = lr;
    s.decay_steps = 0;
    return s;
  }
  static LrSchedule exponential(double lr_start, double lr_end, std::uint64_t steps) {
    if (!(lr_start > 0) || !(lr_end > 0) || !std::isfinite(lr_start) || !std::isfinite(lr_end))
      throw InputError("LrSchedule: learning rates must be positive");
    if (steps == 0) throw InputError("LrSchedule: decay_steps must be positive for a decaying schedule");
    LrSchedule s;
    s.start = lr_start;
    s.end = lr_end;
    s.decay_steps = steps;
    return s;
  }
  double lr(std::uint64_t step) const {
    if (decay_steps == 0) return start;
    if (step >= decay_steps) return end;
    return start * std::pow(end / start, static_cast<double>(step) / static_cast<double>(decay_steps));
  }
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

namespace detail {
inline void check_step_size(std::size_t n, std::size_t expected, const char* who) {
  if (n != expected)
    throw InputError(std::string(who) + ": buffer has " + std::to_string(n) + " scalars, optimizer was made for " +
                     std::to_string(expected));
}

// Looks up array `name` of `state` in the Scalar map and checks its length.
template <typename Scalar>
const std::vector<Scalar>& state_array(const OptimizerState& state, const std::string& name, std::size_t n) {
  const auto& arrays = state_arrays<Scalar>(state);
  const auto it = arrays.find(name);
  if (it == arrays.end()) {
    const char* want = std::is_same_v<Scalar, float> ? "float32" : "float64";
    throw InputError("optimizer state '" + state.kind + "': no " + want + " array '" + name + "'");
  }
  if (it->second.size() != n)
    throw InputError("optimizer state '" + state.kind + "': array '" + name + "' has " +
                     std::to_string(it->second.size()) + " entries, the parameter buffer has " + std::to_string(n));
  return it->second;
}

inline void check_kind(const OptimizerState& state, const char* kind) {
  if (state.kind != kind)
    throw InputError("optimizer state is for '" + state.kind + "', cannot restore it into '" + kind + "'");
}
}  // namespace detail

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
  // n: number of scalars of the parameter buffer (layout.size()).
  explicit Adam(std::size_t n, AdamOptions options = AdamOptions()) : opt_(std::move(options)), m_(n, 0), v_(n, 0) {
    if (!(opt_.beta1 >= 0 && opt_.beta1 < 1) || !(opt_.beta2 >= 0 && opt_.beta2 < 1))
      throw InputError("Adam: beta1 and beta2 must lie in [0, 1)");
    if (!(opt_.eps > 0)) throw InputError("Adam: eps must be positive");
    if (!(opt_.weight_decay >= 0)) throw InputError("Adam: weight_decay must be non-negative");
  }
  explicit Adam(const ParamLayout& layout, AdamOptions options = AdamOptions())
      : Adam(layout.size(), std::move(options)) {}

  void step(Scalar* values, const Scalar* grads, std::size_t n) override {
    detail::check_step_size(n, m_.size(), "Adam::step");
    update(values, grads, 0, n);
  }
  bool elementwise() const override { return true; }
  void step_slice(Scalar* values, const Scalar* grads, std::size_t n, std::size_t begin, std::size_t end) override {
    detail::check_step_size(n, m_.size(), "Adam::step_slice");
    constexpr std::size_t a = Optimizer<Scalar>::kSliceAlignment;
    if (begin > end || end > n || (begin % a != 0 && begin != n) || (end % a != 0 && end != n))
      throw InputError("Adam::step_slice: slice [" + std::to_string(begin) + ", " + std::to_string(end) + ") of " +
                       std::to_string(n) + " scalars is not made of whole blocks of " + std::to_string(a));
    update(values, grads, begin, end);
  }
  std::size_t size() const override { return m_.size(); }
  std::uint64_t steps() const override { return step_; }
  double current_lr() const override { return opt_.schedule.lr(step_); }
  const AdamOptions& options() const { return opt_; }
  // First and second moments, one per scalar of the buffer.
  const std::vector<Scalar>& first_moment() const { return m_; }
  const std::vector<Scalar>& second_moment() const { return v_; }

  OptimizerState state() const override {
    OptimizerState s;
    s.kind = "adam";
    s.step = step_;
    state_arrays<Scalar>(s)["m"] = m_;
    state_arrays<Scalar>(s)["v"] = v_;
    return s;
  }
  void restore(const OptimizerState& s) override {
    detail::check_kind(s, "adam");
    const auto& m = detail::state_array<Scalar>(s, "m", m_.size());
    const auto& v = detail::state_array<Scalar>(s, "v", v_.size());
    m_ = m;
    v_ = v;
    step_ = s.step;
  }

 private:
  // One step on scalars [begin, end), begin a multiple of the block: the per-step constants,
  // then blocks of array expressions, spread over threads for large buffers. The blocks
  // start where a whole step's do, so a slice rounds as the whole step does. The square
  // root is the correctly rounded std::sqrt: Eigen's vectorized one may be an approximation
  // whose use depends on the buffer's alignment, which would make a resumed run (new buffers)
  // differ from an uninterrupted one in the last bits.
  void update(Scalar* values, const Scalar* grads, std::size_t begin, std::size_t end) {
    const double lr = opt_.schedule.lr(step_);
    const double t = static_cast<double>(step_ + 1);
    const Scalar b1 = static_cast<Scalar>(opt_.beta1);
    const Scalar b2 = static_cast<Scalar>(opt_.beta2);
    const Scalar c1 = static_cast<Scalar>(1.0 - opt_.beta1);
    const Scalar c2 = static_cast<Scalar>(1.0 - opt_.beta2);
    const Scalar step_size = static_cast<Scalar>(lr / (1.0 - std::pow(opt_.beta1, t)));
    const Scalar inv_sqrt_bc2 = static_cast<Scalar>(1.0 / std::sqrt(1.0 - std::pow(opt_.beta2, t)));
    const Scalar eps = static_cast<Scalar>(opt_.eps);
    const Scalar decay = static_cast<Scalar>(1.0 - lr * opt_.weight_decay);
    const bool decoupled = opt_.weight_decay > 0;
    using Arr = Eigen::Array<Scalar, Eigen::Dynamic, 1>;
    constexpr std::ptrdiff_t block = static_cast<std::ptrdiff_t>(Optimizer<Scalar>::kSliceAlignment);
    const std::ptrdiff_t first = static_cast<std::ptrdiff_t>(begin), last = static_cast<std::ptrdiff_t>(end);
    const std::ptrdiff_t blocks = (last - first + block - 1) / block;
#pragma omp parallel for schedule(static) if (blocks > 8)
    for (std::ptrdiff_t b = 0; b < blocks; ++b) {
      const std::ptrdiff_t i0 = first + b * block, len = std::min(block, last - i0);
      Eigen::Map<Arr> m(m_.data() + i0, len), v(v_.data() + i0, len), x(values + i0, len);
      const Eigen::Map<const Arr> g(grads + i0, len);
      m = b1 * m + c1 * g;
      v = b2 * v + c2 * g * g;
      if (decoupled) x *= decay;
      x -= step_size * m / (v.unaryExpr([](Scalar a) { return std::sqrt(a); }) * inv_sqrt_bc2 + eps);
    }
    ++step_;
  }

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
  explicit MomentumSgd(const ParamLayout& layout, SgdOptions options = SgdOptions())
      : opt_(std::move(options)), velocity_(layout.size(), 0) {
    if (!(opt_.momentum >= 0 && opt_.momentum < 1)) throw InputError("MomentumSgd: momentum must lie in [0, 1)");
    if (!(opt_.clip_norm >= 0)) throw InputError("MomentumSgd: clip_norm must be non-negative");
    for (const auto& s : layout.specs()) tensors_.emplace_back(s.ref.offset, s.ref.size());
  }

  void step(Scalar* values, const Scalar* grads, std::size_t n) override {
    detail::check_step_size(n, velocity_.size(), "MomentumSgd::step");
    const Scalar lr = static_cast<Scalar>(opt_.schedule.lr(step_));
    const Scalar mu = static_cast<Scalar>(opt_.momentum);
    const bool clip = opt_.clip_norm > 0 && std::isfinite(opt_.clip_norm);
    for (const auto& [offset, count] : tensors_) {
      Scalar scale = 1;
      if (clip) {
        double sq = 0;
        for (std::size_t i = offset; i < offset + count; ++i) sq += static_cast<double>(grads[i]) * grads[i];
        const double norm = std::sqrt(sq);
        if (norm > opt_.clip_norm) scale = static_cast<Scalar>(opt_.clip_norm / norm);
      }
      for (std::size_t i = offset; i < offset + count; ++i) {
        velocity_[i] = mu * velocity_[i] + scale * grads[i];
        values[i] -= lr * velocity_[i];
      }
    }
    ++step_;
  }
  std::size_t size() const override { return velocity_.size(); }
  std::uint64_t steps() const override { return step_; }
  double current_lr() const override { return opt_.schedule.lr(step_); }
  const SgdOptions& options() const { return opt_; }
  const std::vector<Scalar>& velocity() const { return velocity_; }

  OptimizerState state() const override {
    OptimizerState s;
    s.kind = "momentum_sgd";
    s.step = step_;
    state_arrays<Scalar>(s)["velocity"] = velocity_;
    return s;
  }
  void restore(const OptimizerState& s) override {
    detail::check_kind(s, "momentum_sgd");
    velocity_ = detail::state_array<Scalar>(s, "velocity", velocity_.size());
    step_ = s.step;
  }

 private:
  SgdOptions opt_;
  std::vector<std::pair<std::size_t, std::size_t>> tensors_;  // offset, count
  std::vector<Scalar> velocity_;
  std::uint64_t step_ = 0;
};

}  // namespace gfm::nn
