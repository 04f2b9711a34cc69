// The small model and the three synthetic shapes that the GeomFmaps tests share
// (test_geomfmaps.cpp, test_geomfmaps_data_parallel.cpp, test_geomfmaps_diffusion.cpp,
// test_geomfmaps_unsupervised.cpp), and the small DiffusionNet model of the last two.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include "gfm/data/synth.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/nn/geomfmaps.h"
#include "single_thread.h"

namespace gfm::nn::geomfmaps_test {

inline GeomFmapsConfig tiny_config() {
  GeomFmapsConfig c;
  c.network.widths = {8, 16, 32};
  c.network.out_features = 16;
  c.network.dl = 0.08;
  c.k = 8;
  return c;
}

struct Family {
  std::vector<Shape> shapes;
  std::vector<PreparedShape> prepared;
  std::vector<std::vector<int>> vts;
};

// Three shapes of the synthetic family (independent meshes, ground truth by construction).
inline const Family& family() {
  static const Family f = [] {
    SynthOptions so;
    so.num_shapes = 3;
    so.num_test = 1;
    so.base_levels = 3;
    so.edge_length = 0.08;
    so.num_samples = 200;
    Family fam;
    ShapeOptions opt;
    opt.k = 20;
    for (const SynthShape& s : make_synth_family(so)) {
      fam.shapes.push_back(make_shape(s.mesh, opt, s.name));
      fam.vts.push_back(s.vts);
    }
    for (const Shape& s : fam.shapes) fam.prepared.push_back(prepare_shape(s, tiny_config()));
    return fam;
  }();
  return f;
}

inline Eigen::MatrixXd ground_truth(int a, int b, int k) {
  const Family& f = family();
  const auto to_vec = [](const std::vector<int>& v) {
    return Eigen::Map<const Eigen::VectorXi>(v.data(), static_cast<Eigen::Index>(v.size())).eval();
  };
  return fmap_from_correspondences(to_vec(f.vts[static_cast<size_t>(a)]), to_vec(f.vts[static_cast<size_t>(b)]),
                                   f.shapes[static_cast<size_t>(a)].basis.evecs,
                                   f.shapes[static_cast<size_t>(b)].basis.evecs, k, k);
}

template <typename Scalar>
std::vector<Scalar> initial_params(const GeomFmaps<Scalar>& model, std::uint64_t seed) {
  std::vector<Scalar> p(model.num_params());
  std::mt19937_64 rng(seed);
  init_params(model.layout(), p.data(), rng);
  return p;
}

using test::SingleThread;

// The relative gap between the gradient g of the batch loss along a random direction of all
// weights and the central difference of the loss along it, on one thread.
inline double directional_gradient_gap(GeomFmaps<double>& model, const std::vector<const PreparedShape*>& shapes,
                                       const std::vector<GeomFmaps<double>::Pair>& pairs, const std::vector<double>& p,
                                       const std::vector<double>& g, std::uint64_t seed,
                                       const std::vector<Eigen::Matrix3d>* rot = nullptr,
                                       std::optional<std::uint64_t> dropout = std::nullopt) {
  const SingleThread one;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd;
  std::vector<double> v(p.size());
  double gv = 0;
  for (size_t i = 0; i < p.size(); ++i) gv += g[i] * (v[i] = nd(rng));
  // The network is piecewise smooth (LeakyReLU, max-pool, KPConv's hat influences): a step
  // that moves one of its many activations across a kink spoils the difference quotient.
  // With h = 1e-6 that happened in a GCC x86-64-v2 build; h = 1e-8 makes it a hundred times
  // less likely, and double's rounding still leaves the quotient good to about 1e-8.
  const double h = 1e-8;
  std::vector<double> pp = p, pm = p;
  for (size_t i = 0; i < p.size(); ++i) {
    pp[i] += h * v[i];
    pm[i] -= h * v[i];
  }
  const double lp = model.loss(shapes, pairs, pp.data(), nullptr, rot, nullptr, dropout);
  const double lm = model.loss(shapes, pairs, pm.data(), nullptr, rot, nullptr, dropout);
  const double num = (lp - lm) / (2 * h);
  // The quotient's rounding: the two losses are good to some ulps of their size, divided by
  // 2h. Where the directional derivative is small next to the loss, that floor is the gap a
  // correct gradient leaves (a coupling-and-structure loss of 20 along a direction of slope
  // 0.06 left 5e-7). The gap is relative to |gv| plus 1e6 times that floor, so that "< 1e-6"
  // reads |num - gv| < 1e-6 |gv| + rounding.
  const double rounding = 10 * std::numeric_limits<double>::epsilon() * std::max(std::abs(lp), std::abs(lm)) / h;
  return std::abs(num - gv) / (std::abs(gv) + 1e6 * rounding);
}

// The DiffusionNet model of the tests: small, WKS input unless another is given.
inline GeomFmapsConfig diffusion_config(InputType input = InputType::Wks) {
  GeomFmapsConfig c;
  c.backbone = BackboneType::DiffusionNet;
  c.diffusion.input = input;
  c.diffusion.input_features = 8;
  c.diffusion.eigs = 16;
  c.diffusion.width = 8;
  c.diffusion.blocks = 2;
  c.network.out_features = 12;
  c.k = 8;
  return c;
}

// The family's shapes prepared for a configuration, in double.
inline std::vector<PreparedShape> prepared(const GeomFmapsConfig& c) {
  std::vector<PreparedShape> out;
  for (const Shape& s : family().shapes) out.push_back(prepare_shape<double>(s, c));
  return out;
}

// Diffusion times away from 0, where t = max(theta, 0) has its kink.
inline void lift_times(const GeomFmaps<double>& model, std::vector<double>& p) {
  for (const auto& spec : model.layout().specs())
    if (spec.name.size() > 5 && spec.name.compare(spec.name.size() - 5, 5, "/time") == 0)
      for (size_t i = 0; i < spec.ref.size(); ++i) p[spec.ref.offset + i] = 0.01 * static_cast<double>(i + 1);
}

// The relative gap between the sum of two processes' gradients and the whole batch's
// (infinite when the whole batch's is zero: the test would prove nothing).
inline double summed_gap(const std::vector<double>& g0, const std::vector<double>& g1,
                         const std::vector<double>& whole) {
  double gap = 0, norm = 0;
  for (size_t i = 0; i < whole.size(); ++i) {
    gap += (g0[i] + g1[i] - whole[i]) * (g0[i] + g1[i] - whole[i]);
    norm += whole[i] * whole[i];
  }
  return norm > 0 ? std::sqrt(gap / norm) : std::numeric_limits<double>::infinity();
}

}  // namespace gfm::nn::geomfmaps_test
