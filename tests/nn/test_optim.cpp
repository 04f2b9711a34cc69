#include "gfm/nn/optim.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <vector>

#include "gfm/util/error.h"
#include "gfm/util/mpi.h"

namespace {

using gfm::nn::Adam;
using gfm::nn::AdamOptions;
using gfm::nn::LrSchedule;
using gfm::nn::MomentumSgd;
using gfm::nn::Optimizer;
using gfm::nn::OptimizerState;
using gfm::nn::ParamLayout;
using gfm::nn::SgdOptions;

// f(x) = 0.5 x^T Q x - b^T x with Q symmetric positive definite; minimum at Q^{-1} b.
struct Quadratic {
  Eigen::MatrixXd Q;
  Eigen::VectorXd b;
  explicit Quadratic(int n, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> N(0.0, 1.0);
    Eigen::MatrixXd A(n, n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) A(i, j) = N(rng);
    Q = A * A.transpose() / n + Eigen::MatrixXd::Identity(n, n);
    b.resize(n);
    for (int i = 0; i < n; ++i) b(i) = N(rng);
  }
  Eigen::VectorXd solution() const { return Q.ldlt().solve(b); }
  template <typename Scalar>
  void gradient(const std::vector<Scalar>& x, std::vector<Scalar>& g) const {
    Eigen::VectorXd xd(static_cast<Eigen::Index>(x.size()));
    for (std::size_t i = 0; i < x.size(); ++i) xd(static_cast<Eigen::Index>(i)) = x[i];
    const Eigen::VectorXd gd = Q * xd - b;
    g.resize(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) g[i] = static_cast<Scalar>(gd(static_cast<Eigen::Index>(i)));
  }
};

// A layout of two tensors covering n = 6 + 3 scalars.
ParamLayout two_tensor_layout() {
  ParamLayout layout;
  layout.add("a", 3, 2, gfm::nn::Init::Zero);
  layout.add("b", 3, 1, gfm::nn::Init::Zero);
  return layout;
}

TEST(LrSchedule, ExponentialDecayValuesAtStartHalfAndEnd) {
  const LrSchedule s = LrSchedule::exponential(1e-3, 1e-4, 1000);
  EXPECT_DOUBLE_EQ(s.lr(0), 1e-3);
  EXPECT_NEAR(s.lr(500), std::sqrt(1e-3 * 1e-4), 1e-15);  // geometric mean halfway
  EXPECT_NEAR(s.lr(999), 1e-4 * std::pow(10.0, 1.0 / 1000), 1e-15);
  EXPECT_DOUBLE_EQ(s.lr(1000), 1e-4);
  EXPECT_DOUBLE_EQ(s.lr(100000), 1e-4);
  for (std::uint64_t t = 1; t <= 1000; ++t) EXPECT_LT(s.lr(t), s.lr(t - 1));
}

TEST(LrSchedule, ConstantAndDefault) {
  const LrSchedule c = LrSchedule::constant(0.05);
  EXPECT_DOUBLE_EQ(c.lr(0), 0.05);
  EXPECT_DOUBLE_EQ(c.lr(123456), 0.05);
  const LrSchedule d;
  EXPECT_DOUBLE_EQ(d.lr(0), 1e-3);
  EXPECT_DOUBLE_EQ(d.lr(1000000), 1e-3);
  EXPECT_THROW(LrSchedule::constant(0.0), gfm::InputError);
  EXPECT_THROW(LrSchedule::exponential(1e-3, -1.0, 10), gfm::InputError);
  EXPECT_THROW(LrSchedule::exponential(1e-3, 1e-4, 0), gfm::InputError);
}

TEST(Adam, FirstStepMovesEachCoordinateByLrTimesSignOfGradient) {
  const double lr = 1e-3;
  AdamOptions o;
  o.schedule = LrSchedule::constant(lr);
  Adam<double> adam(5, o);
  std::vector<double> x = {1.0, -2.0, 0.5, 3.0, 0.0};
  const std::vector<double> x0 = x;
  const std::vector<double> g = {0.3, -7.0, 1e-3, 250.0, -0.02};
  adam.step(x.data(), g.data(), x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double expected = -lr * (g[i] > 0 ? 1.0 : -1.0) * std::abs(g[i]) / (std::abs(g[i]) + 1e-8);
    EXPECT_NEAR(x[i] - x0[i], expected, 1e-15) << i;
    EXPECT_NEAR(std::abs(x[i] - x0[i]), lr, lr * 1e-5) << i;
  }
  EXPECT_EQ(adam.steps(), 1u);
  // Moments after one step: m = 0.1 g, v = 0.001 g^2.
  for (std::size_t i = 0; i < x.size(); ++i) {
    EXPECT_NEAR(adam.first_moment()[i], 0.1 * g[i], 1e-14 * std::abs(g[i]));
    EXPECT_NEAR(adam.second_moment()[i], 0.001 * g[i] * g[i], 1e-14 * g[i] * g[i]);
  }
}

TEST(Adam, ZeroGradientLeavesValuesUnchanged) {
  Adam<double> adam(3);
  std::vector<double> x = {1.0, 2.0, 3.0};
  const std::vector<double> g(3, 0.0);
  adam.step(x.data(), g.data(), 3);
  EXPECT_EQ(x, (std::vector<double>{1.0, 2.0, 3.0}));
}

TEST(Adam, DecoupledWeightDecayShrinksValues) {
  AdamOptions o;
  o.schedule = LrSchedule::constant(0.1);
  o.weight_decay = 0.5;
  Adam<double> adam(2, o);
  std::vector<double> x = {2.0, -4.0};
  const std::vector<double> g(2, 0.0);
  adam.step(x.data(), g.data(), 2);
  EXPECT_DOUBLE_EQ(x[0], 2.0 * (1 - 0.1 * 0.5));
  EXPECT_DOUBLE_EQ(x[1], -4.0 * (1 - 0.1 * 0.5));
}

TEST(Adam, MinimisesAConvexQuadratic) {
  const Quadratic f(6, 11);
  AdamOptions o;
  o.schedule = LrSchedule::exponential(5e-2, 1e-5, 4000);
  Adam<double> adam(6, o);
  std::vector<double> x(6, 0.0), g;
  for (int it = 0; it < 5000; ++it) {
    f.gradient(x, g);
    adam.step(x.data(), g.data(), x.size());
  }
  const Eigen::VectorXd xs = f.solution();
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(x[static_cast<std::size_t>(i)], xs(i), 1e-4) << i;
}

TEST(MomentumSgd, MinimisesAConvexQuadratic) {
  const Quadratic f(6, 12);
  ParamLayout layout;
  layout.add("x", 6, 1, gfm::nn::Init::Zero);
  SgdOptions o;
  o.schedule = LrSchedule::constant(1e-2);
  MomentumSgd<double> sgd(layout, o);
  EXPECT_DOUBLE_EQ(sgd.options().momentum, 0.98);
  EXPECT_DOUBLE_EQ(sgd.options().clip_norm, 100.0);
  std::vector<double> x(6, 0.0), g;
  for (int it = 0; it < 4000; ++it) {
    f.gradient(x, g);
    sgd.step(x.data(), g.data(), x.size());
  }
  const Eigen::VectorXd xs = f.solution();
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(x[static_cast<std::size_t>(i)], xs(i), 1e-8) << i;
}

TEST(MomentumSgd, FollowsTheTensorFlowMomentumRule) {
  ParamLayout layout;
  layout.add("x", 1, 1, gfm::nn::Init::Zero);
  SgdOptions o;
  o.schedule = LrSchedule::constant(0.5);
  o.momentum = 0.9;
  MomentumSgd<double> sgd(layout, o);
  std::vector<double> x = {0.0};
  const std::vector<double> g1 = {1.0}, g2 = {2.0};
  sgd.step(x.data(), g1.data(), 1);  // v = 1, x = -0.5
  EXPECT_DOUBLE_EQ(x[0], -0.5);
  sgd.step(x.data(), g2.data(), 1);  // v = 0.9 + 2 = 2.9, x = -0.5 - 1.45
  EXPECT_DOUBLE_EQ(sgd.velocity()[0], 2.9);
  EXPECT_DOUBLE_EQ(x[0], -1.95);
}

TEST(MomentumSgd, ClipsEachTensorByItsL2Norm) {
  const ParamLayout layout = two_tensor_layout();
  const double lr = 0.01;
  SgdOptions o;
  o.schedule = LrSchedule::constant(lr);
  MomentumSgd<double> clipped(layout, o);
  SgdOptions no_clip = o;
  no_clip.clip_norm = 0;
  MomentumSgd<double> reference(layout, no_clip);

  // Tensor a: gradient of norm 1000 (clipped to 100); tensor b: norm 5 (untouched).
  std::vector<double> g = {600, 0, 0, -800, 0, 0, 3, 4, 0};
  std::vector<double> g_ref = g;
  for (int i = 0; i < 6; ++i) g_ref[static_cast<std::size_t>(i)] *= 0.1;  // what a norm-100 gradient would be
  std::vector<double> x(9, 1.0), x_ref(9, 1.0);
  for (int it = 0; it < 3; ++it) {
    clipped.step(x.data(), g.data(), 9);
    reference.step(x_ref.data(), g_ref.data(), 9);
  }
  for (int i = 0; i < 6; ++i)
    EXPECT_NEAR(x[static_cast<std::size_t>(i)], x_ref[static_cast<std::size_t>(i)], 1e-14) << i;
  for (int i = 6; i < 9; ++i)
    EXPECT_EQ(x[static_cast<std::size_t>(i)], x_ref[static_cast<std::size_t>(i)]) << i;  // bit-exact
  // After one step from zero velocity, tensor a moved by lr * 100 in norm.
  MomentumSgd<double> once(layout, o);
  std::vector<double> y(9, 0.0);
  once.step(y.data(), g.data(), 9);
  EXPECT_NEAR(std::hypot(y[0], y[3]), lr * 100, 1e-12);
  EXPECT_NEAR(std::hypot(y[6], y[7]), lr * 5, 1e-15);
}

TEST(Optimizers, RejectWrongBufferSize) {
  const ParamLayout layout = two_tensor_layout();
  Adam<float> adam(layout);
  MomentumSgd<float> sgd(layout);
  std::vector<float> x(8, 0.f), g(8, 0.f);
  EXPECT_THROW(adam.step(x.data(), g.data(), 8), gfm::InputError);
  EXPECT_THROW(sgd.step(x.data(), g.data(), 8), gfm::InputError);
  EXPECT_EQ(adam.size(), 9u);
  EXPECT_EQ(sgd.size(), 9u);
}

// N steps straight, against k steps, state out, restore into a fresh optimizer, N - k steps.
template <typename Scalar, typename Make>
void check_bit_identical_continuation(Make make, int N, int k) {
  const Quadratic f(9, 5);
  std::vector<Scalar> x0(9);
  for (std::size_t i = 0; i < 9; ++i) x0[i] = static_cast<Scalar>(0.3 * static_cast<double>(i) - 1.0);

  std::unique_ptr<Optimizer<Scalar>> straight = make();
  std::vector<Scalar> xa = x0, g;
  for (int it = 0; it < N; ++it) {
    f.gradient(xa, g);
    straight->step(xa.data(), g.data(), xa.size());
  }

  std::vector<Scalar> xb = x0;
  OptimizerState saved;
  {
    std::unique_ptr<Optimizer<Scalar>> first = make();
    for (int it = 0; it < k; ++it) {
      f.gradient(xb, g);
      first->step(xb.data(), g.data(), xb.size());
    }
    saved = first->state();
  }
  std::unique_ptr<Optimizer<Scalar>> second = make();
  second->restore(saved);
  EXPECT_EQ(second->steps(), static_cast<std::uint64_t>(k));
  for (int it = k; it < N; ++it) {
    f.gradient(xb, g);
    second->step(xb.data(), g.data(), xb.size());
  }
  EXPECT_EQ(0, std::memcmp(xa.data(), xb.data(), xa.size() * sizeof(Scalar)));
  const OptimizerState sa = straight->state(), sb = second->state();
  EXPECT_EQ(sa.step, sb.step);
  EXPECT_EQ(sa.f32, sb.f32);
  EXPECT_EQ(sa.f64, sb.f64);
}

TEST(Optimizers, RestoredStateContinuesBitIdentically) {
  const ParamLayout layout = [] {
    ParamLayout l;
    l.add("p", 2, 3, gfm::nn::Init::Zero);
    l.add("q", 3, 1, gfm::nn::Init::Zero);
    return l;
  }();
  AdamOptions ao;
  ao.schedule = LrSchedule::exponential(1e-2, 1e-3, 40);
  ao.weight_decay = 1e-2;
  SgdOptions so;
  so.schedule = LrSchedule::exponential(1e-2, 1e-3, 40);
  so.clip_norm = 1.0;  // engages on the first steps
  check_bit_identical_continuation<float>([&] { return std::make_unique<Adam<float>>(layout, ao); }, 60, 23);
  check_bit_identical_continuation<double>([&] { return std::make_unique<Adam<double>>(layout, ao); }, 60, 23);
  check_bit_identical_continuation<float>([&] { return std::make_unique<MomentumSgd<float>>(layout, so); }, 60, 17);
  check_bit_identical_continuation<double>([&] { return std::make_unique<MomentumSgd<double>>(layout, so); }, 60, 17);
}

TEST(Optimizers, StateExposesMomentsAndStep) {
  Adam<float> adam(4);
  std::vector<float> x(4, 0.f), g = {1.f, 2.f, 3.f, 4.f};
  adam.step(x.data(), g.data(), 4);
  adam.step(x.data(), g.data(), 4);
  const OptimizerState s = adam.state();
  EXPECT_EQ(s.kind, "adam");
  EXPECT_EQ(s.step, 2u);
  ASSERT_EQ(s.f32.count("m"), 1u);
  ASSERT_EQ(s.f32.count("v"), 1u);
  EXPECT_TRUE(s.f64.empty());
  EXPECT_EQ(s.f32.at("m"), adam.first_moment());
  EXPECT_EQ(s.f32.at("v"), adam.second_moment());
}

TEST(Optimizers, RestoreRejectsForeignState) {
  const ParamLayout layout = two_tensor_layout();
  Adam<float> adam(layout);
  MomentumSgd<float> sgd(layout);
  EXPECT_THROW(adam.restore(sgd.state()), gfm::InputError);  // wrong kind
  EXPECT_THROW(sgd.restore(adam.state()), gfm::InputError);
  Adam<double> adam_d(layout);
  EXPECT_THROW(adam.restore(adam_d.state()), gfm::InputError);  // float64 arrays into a float optimizer
  Adam<float> small(3);
  try {
    adam.restore(small.state());
    FAIL() << "expected InputError";
  } catch (const gfm::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'m' has 3 entries"), std::string::npos) << e.what();
  }
  // A failed restore leaves the optimizer as it was.
  EXPECT_EQ(adam.steps(), 0u);
  EXPECT_EQ(adam.first_moment().size(), 9u);
}

// The slices of a buffer over R ranks: contiguous, in rank order, covering it, each boundary
// a multiple of the alignment, no two slices more than one block apart in size.
TEST(Optimizers, SliceBoundsCoverTheBufferInWholeBlocks) {
  const std::size_t a = Optimizer<float>::kSliceAlignment;
  for (const std::size_t n : {std::size_t(0), std::size_t(5), a, 3 * a, 3 * a + 7, 64 * a + 1000})
    for (int R = 1; R <= 5; ++R) {
      EXPECT_EQ(gfm::mpi::slice_begin(n, a, 0, R), 0u);
      EXPECT_EQ(gfm::mpi::slice_begin(n, a, R, R), n);
      std::size_t smallest = n, largest = 0;
      for (int r = 0; r < R; ++r) {
        const std::size_t b = gfm::mpi::slice_begin(n, a, r, R), e = gfm::mpi::slice_begin(n, a, r + 1, R);
        EXPECT_LE(b, e) << "n " << n << " R " << R << " r " << r;
        EXPECT_TRUE(b % a == 0 || b == n);
        EXPECT_TRUE(e % a == 0 || e == n);
        smallest = std::min(smallest, e - b), largest = std::max(largest, e - b);
      }
      EXPECT_LE(largest - smallest, a) << "n " << n << " R " << R;
    }
  // One process holds the whole buffer.
  EXPECT_EQ(gfm::mpi::slice_begin(3 * a + 7, a, 1), 3 * a + 7);
}

// Adam against its formula (the comment above class Adam), written out per coordinate in
// double: 40 steps of a decaying learning rate with decoupled weight decay (x scaled by
// 1 - lr * decay first) on a buffer of several blocks, so that the blocked, threaded update
// and the slices below (the same update) follow it.
TEST(Adam, FollowsItsFormulaOverManySteps) {
  const std::size_t n = 9 * Optimizer<double>::kSliceAlignment + 77;  // 10 blocks: threaded above 8
  AdamOptions o;
  o.schedule = LrSchedule::exponential(1e-2, 1e-3, 40);
  o.weight_decay = 1e-2;
  o.beta1 = 0.8;
  o.beta2 = 0.99;
  o.eps = 1e-6;
  std::mt19937 rng(11);
  std::normal_distribution<double> N(0.0, 1.0);
  std::vector<double> x(n), ref(n), m(n, 0.0), v(n, 0.0), g(n);
  for (std::size_t i = 0; i < n; ++i) x[i] = ref[i] = N(rng);
  Adam<double> adam(n, o);
  for (int t = 1; t <= 40; ++t) {
    for (std::size_t i = 0; i < n; ++i) g[i] = (i % 7 == 0 ? 0.0 : x[i] + 0.3 * N(rng));
    adam.step(x.data(), g.data(), n);
    const double lr = o.schedule.lr(static_cast<std::uint64_t>(t - 1));
    for (std::size_t i = 0; i < n; ++i) {
      m[i] = o.beta1 * m[i] + (1 - o.beta1) * g[i];
      v[i] = o.beta2 * v[i] + (1 - o.beta2) * g[i] * g[i];
      const double m_hat = m[i] / (1 - std::pow(o.beta1, t)), v_hat = v[i] / (1 - std::pow(o.beta2, t));
      ref[i] = ref[i] * (1 - lr * o.weight_decay) - lr * m_hat / (std::sqrt(v_hat) + o.eps);
    }
  }
  double worst = 0;
  for (std::size_t i = 0; i < n; ++i) worst = std::max(worst, std::abs(x[i] - ref[i]) / (1 + std::abs(ref[i])));
  EXPECT_LT(worst, 1e-12);
  EXPECT_EQ(adam.steps(), 40u);
}

// Adam split over R "ranks" as the trainer splits it: each rank updates its slice of its own
// copy of the weights with step_slice, then every rank gets every slice (the all-gather).
// After many steps the weights and the gathered moments are the whole step's, bit for bit.
template <typename Scalar>
void check_sliced_adam(int R) {
  const std::size_t a = Optimizer<Scalar>::kSliceAlignment, n = 3 * a + 1234;
  AdamOptions o;
  o.schedule = LrSchedule::exponential(1e-2, 1e-3, 30);
  o.weight_decay = 1e-2;
  std::mt19937 rng(7);
  std::normal_distribution<double> N(0.0, 1.0);
  std::vector<Scalar> x0(n);
  for (Scalar& v : x0) v = static_cast<Scalar>(N(rng));
  Adam<Scalar> whole(n, o);
  std::vector<Adam<Scalar>> ranks(static_cast<std::size_t>(R), Adam<Scalar>(n, o));
  std::vector<Scalar> xw = x0;
  std::vector<std::vector<Scalar>> xr(static_cast<std::size_t>(R), x0);
  std::vector<Scalar> g(n);
  for (int it = 0; it < 40; ++it) {
    // The gradient of 0.5 |x - c|^2 with a noisy c, the same on every rank.
    for (std::size_t i = 0; i < n; ++i) g[i] = xw[i] - static_cast<Scalar>(0.1 * N(rng));
    whole.step(xw.data(), g.data(), n);
    for (int r = 0; r < R; ++r)
      ranks[static_cast<std::size_t>(r)].step_slice(xr[static_cast<std::size_t>(r)].data(), g.data(), n,
                                                    gfm::mpi::slice_begin(n, a, r, R),
                                                    gfm::mpi::slice_begin(n, a, r + 1, R));
    for (int r = 0; r < R; ++r)
      for (int q = 0; q < R; ++q)
        std::copy(xr[static_cast<std::size_t>(q)].begin() + static_cast<long>(gfm::mpi::slice_begin(n, a, q, R)),
                  xr[static_cast<std::size_t>(q)].begin() + static_cast<long>(gfm::mpi::slice_begin(n, a, q + 1, R)),
                  xr[static_cast<std::size_t>(r)].begin() + static_cast<long>(gfm::mpi::slice_begin(n, a, q, R)));
  }
  for (int r = 0; r < R; ++r) {
    EXPECT_EQ(0, std::memcmp(xw.data(), xr[static_cast<std::size_t>(r)].data(), n * sizeof(Scalar))) << "rank " << r;
    EXPECT_EQ(ranks[static_cast<std::size_t>(r)].steps(), whole.steps());
  }
  // The moments, each slice from the rank that owns it.
  for (int q = 0; q < R; ++q) {
    const std::size_t b = gfm::mpi::slice_begin(n, a, q, R), e = gfm::mpi::slice_begin(n, a, q + 1, R);
    const Adam<Scalar>& owner = ranks[static_cast<std::size_t>(q)];
    EXPECT_EQ(0,
              std::memcmp(whole.first_moment().data() + b, owner.first_moment().data() + b, (e - b) * sizeof(Scalar)));
    EXPECT_EQ(
        0, std::memcmp(whole.second_moment().data() + b, owner.second_moment().data() + b, (e - b) * sizeof(Scalar)));
  }
}

TEST(Adam, SlicesGiveTheBitsOfTheWholeStep) {
  EXPECT_TRUE(Adam<float>(4).elementwise());
  for (int R : {1, 2, 3}) {
    check_sliced_adam<float>(R);
    check_sliced_adam<double>(R);
  }
  // Slices must be whole blocks.
  const std::size_t a = Optimizer<float>::kSliceAlignment, n = 2 * a + 5;
  Adam<float> adam(n);
  std::vector<float> x(n, 0.f), g(n, 1.f);
  EXPECT_THROW(adam.step_slice(x.data(), g.data(), n, 1, a), gfm::InputError);
  EXPECT_THROW(adam.step_slice(x.data(), g.data(), n, 0, a + 1), gfm::InputError);
  EXPECT_THROW(adam.step_slice(x.data(), g.data(), n, a, n + 1), gfm::InputError);
  EXPECT_THROW(adam.step_slice(x.data(), g.data(), n - 1, 0, a), gfm::InputError);
  EXPECT_EQ(adam.steps(), 0u);
  adam.step_slice(x.data(), g.data(), n, a, n);
  EXPECT_EQ(adam.steps(), 1u);
  EXPECT_EQ(x[0], 0.f);  // outside the slice: untouched
  EXPECT_LT(x[a], 0.f);
}

// Momentum SGD clips each tensor by its norm, which needs the whole tensor: it is not split.
TEST(MomentumSgd, IsNotSplitOverProcesses) {
  const ParamLayout layout = two_tensor_layout();
  MomentumSgd<float> sgd(layout);
  EXPECT_FALSE(sgd.elementwise());
  std::vector<float> x(9, 0.f), g(9, 1.f);
  EXPECT_THROW(sgd.step_slice(x.data(), g.data(), 9, 0, 9), gfm::InputError);
}

}  // namespace
