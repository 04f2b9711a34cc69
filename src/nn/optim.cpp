// The learning-rate schedule and the optimizers' updates, compiled for float (training) and
// double (tests). include/gfm/nn/optim.h states each update rule.
#include "gfm/nn/optim.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <type_traits>
#include <utility>

#include <Eigen/Core>

#include "gfm/util/error.h"

namespace gfm::nn {

LrSchedule LrSchedule::constant(double lr) {
  if (!(lr > 0) || !std::isfinite(lr)) throw InputError("LrSchedule: learning rate must be positive");
  LrSchedule s;
  s.start = lr;
  s.end = lr;
  s.decay_steps = 0;
  return s;
}

LrSchedule LrSchedule::exponential(double lr_start, double lr_end, std::uint64_t steps) {
  if (!(lr_start > 0) || !(lr_end > 0) || !std::isfinite(lr_start) || !std::isfinite(lr_end))
    throw InputError("LrSchedule: learning rates must be positive");
  if (steps == 0) throw InputError("LrSchedule: decay_steps must be positive for a decaying schedule");
  LrSchedule s;
  s.start = lr_start;
  s.end = lr_end;
  s.decay_steps = steps;
  return s;
}

double LrSchedule::lr(std::uint64_t step) const {
  if (decay_steps == 0) return start;
  if (step >= decay_steps) return end;
  return start * std::pow(end / start, static_cast<double>(step) / static_cast<double>(decay_steps));
}

namespace {

void check_step_size(std::size_t n, std::size_t expected, const char* who) {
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

void check_kind(const OptimizerState& state, const char* kind) {
  if (state.kind != kind)
    throw InputError("optimizer state is for '" + state.kind + "', cannot restore it into '" + kind + "'");
}

}  // namespace

template <typename Scalar>
Adam<Scalar>::Adam(std::size_t n, AdamOptions options) : opt_(std::move(options)), m_(n, 0), v_(n, 0) {
  if (!(opt_.beta1 >= 0 && opt_.beta1 < 1) || !(opt_.beta2 >= 0 && opt_.beta2 < 1))
    throw InputError("Adam: beta1 and beta2 must lie in [0, 1)");
  if (!(opt_.eps > 0)) throw InputError("Adam: eps must be positive");
  if (!(opt_.weight_decay >= 0)) throw InputError("Adam: weight_decay must be non-negative");
}

template <typename Scalar>
void Adam<Scalar>::step(Scalar* values, const Scalar* grads, std::size_t n) {
  check_step_size(n, m_.size(), "Adam::step");
  update(values, grads, 0, n);
}

template <typename Scalar>
void Adam<Scalar>::step_slice(Scalar* values, const Scalar* grads, std::size_t n, std::size_t begin, std::size_t end) {
  check_step_size(n, m_.size(), "Adam::step_slice");
  constexpr std::size_t a = Optimizer<Scalar>::kSliceAlignment;
  if (begin > end || end > n || (begin % a != 0 && begin != n) || (end % a != 0 && end != n))
    throw InputError("Adam::step_slice: slice [" + std::to_string(begin) + ", " + std::to_string(end) + ") of " +
                     std::to_string(n) + " scalars is not made of whole blocks of " + std::to_string(a));
  update(values, grads, begin, end);
}

template <typename Scalar>
OptimizerState Adam<Scalar>::state() const {
  OptimizerState s;
  s.kind = "adam";
  s.step = step_;
  state_arrays<Scalar>(s)["m"] = m_;
  state_arrays<Scalar>(s)["v"] = v_;
  return s;
}

template <typename Scalar>
void Adam<Scalar>::restore(const OptimizerState& s) {
  check_kind(s, "adam");
  const auto& m = state_array<Scalar>(s, "m", m_.size());
  const auto& v = state_array<Scalar>(s, "v", v_.size());
  m_ = m;
  v_ = v;
  step_ = s.step;
}

// One step on scalars [begin, end), begin a multiple of the block: the per-step constants,
// then blocks of array expressions, spread over threads for large buffers. The blocks
// start where a whole step's do, so a slice rounds as the whole step does. The square
// root is the correctly rounded std::sqrt: Eigen's vectorized one may be an approximation
// whose use depends on the buffer's alignment, which would make a resumed run (new buffers)
// differ from an uninterrupted one in the last bits.
template <typename Scalar>
void Adam<Scalar>::update(Scalar* values, const Scalar* grads, std::size_t begin, std::size_t end) {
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

template <typename Scalar>
MomentumSgd<Scalar>::MomentumSgd(const ParamLayout& layout, SgdOptions options)
    : opt_(std::move(options)), velocity_(layout.size(), 0) {
  if (!(opt_.momentum >= 0 && opt_.momentum < 1)) throw InputError("MomentumSgd: momentum must lie in [0, 1)");
  if (!(opt_.clip_norm >= 0)) throw InputError("MomentumSgd: clip_norm must be non-negative");
  for (const auto& s : layout.specs()) tensors_.emplace_back(s.ref.offset, s.ref.size());
}

template <typename Scalar>
void MomentumSgd<Scalar>::step(Scalar* values, const Scalar* grads, std::size_t n) {
  check_step_size(n, velocity_.size(), "MomentumSgd::step");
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

template <typename Scalar>
OptimizerState MomentumSgd<Scalar>::state() const {
  OptimizerState s;
  s.kind = "momentum_sgd";
  s.step = step_;
  state_arrays<Scalar>(s)["velocity"] = velocity_;
  return s;
}

template <typename Scalar>
void MomentumSgd<Scalar>::restore(const OptimizerState& s) {
  check_kind(s, "momentum_sgd");
  velocity_ = state_array<Scalar>(s, "velocity", velocity_.size());
  step_ = s.step;
}

template class Adam<float>;
template class Adam<double>;
template class MomentumSgd<float>;
template class MomentumSgd<double>;

}  // namespace gfm::nn
