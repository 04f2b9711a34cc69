// Blocks, the KPFCNN feature extractor and the whole chain (network -> projection -> fmap
// layer -> spectral loss) on a small real pair: central-difference gradients in double.
#include <gtest/gtest.h>

#include <map>
#include <random>
#include <string>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "fmap_head.h"
#include "gfm/data/synth.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/nn/blocks.h"
#include "gfm/nn/kpfcnn.h"
#include "gfm/nn/probe.h"
#include "gfm/nn/spectral.h"
#include "gfm/pointcloud/pyramid.h"
#include "gfm/pointcloud/subsample.h"
#include "gfm/spectral/shape.h"
#include "gradcheck.h"
#include "single_thread.h"

namespace gfm::nn {
namespace {

using Mat = Matrix<double>;
using test::numerical_gradient;
using test::random_matrix;
using test::relative_error;

using test::dot;

// Gradient checks run on one thread (test::SingleThread); ThreadCount below checks the threaded path.
using test::SingleThread;

std::vector<double> init(const ParamLayout& layout, std::uint64_t seed) {
  std::vector<double> p(layout.size());
  std::mt19937_64 rng(seed);
  init_params(layout, p.data(), rng);
  // Move batch-norm scales and shifts off 1 and 0 so that their gradients mix in.
  for (const auto& s : layout.specs()) {
    if (s.init == Init::KaimingUniform) continue;
    auto v = view(p.data(), s.ref);
    for (Eigen::Index i = 0; i < v.size(); ++i)
      v.data()[i] += 0.2 * std::sin(3.1 * static_cast<double>(s.ref.offset + i));
  }
  return p;
}

// Random points in a box, and their pyramid (two levels, coarse cells so it stays small).
Pyramid small_pyramid(int n, int levels, double dl, std::uint64_t seed) {
  const Eigen::MatrixXd pts = (random_matrix<Eigen::MatrixXd>(n, 3, seed).array() + 1.0) * 0.5;
  const GridSubsample sub = grid_subsample(pts, dl);
  PyramidOptions opt;
  opt.dl = dl;
  opt.levels = levels;
  return build_pyramid(sub.points, opt);
}

// d(sum(R .* block(x)))/dx and /dparams by central differences, all coordinates.
template <typename Block, typename Fwd>
void check_block(Block& block, const ParamLayout& layout, Mat x, Eigen::Index out_rows, Fwd fwd) {
  SingleThread one;
  std::vector<double> p = init(layout, 5);
  const Mat& y = fwd(block, x, p.data());
  ASSERT_EQ(y.rows(), out_rows);
  const Mat R = random_matrix<Mat>(y.rows(), y.cols(), 77);
  Mat dx;
  std::vector<double> g(layout.size(), 0.0);
  block.backward(&dx, R, p.data(), g.data());
  auto loss = [&] { return dot(R, fwd(block, x, p.data())); };
  const Eigen::VectorXd nx = numerical_gradient(loss, x.data(), x.size());
  EXPECT_LT(relative_error(nx, Eigen::Map<const Eigen::VectorXd>(dx.data(), dx.size())), 1e-6);
  const Eigen::VectorXd np = numerical_gradient(loss, p.data(), static_cast<Eigen::Index>(p.size()));
  EXPECT_LT(relative_error(np, Eigen::Map<const Eigen::VectorXd>(g.data(), g.size())), 1e-6);
}

ConvGeometry level_geometry(const Pyramid& pyr, int l) {
  ConvGeometry g;
  g.queries = &pyr.levels[static_cast<size_t>(l)].points;
  g.support = &pyr.levels[static_cast<size_t>(l)].points;
  g.neighbors = &pyr.levels[static_cast<size_t>(l)].conv;
  return g;
}

ConvGeometry strided_geometry(const Pyramid& pyr, int l) {
  ConvGeometry g;
  g.queries = &pyr.levels[static_cast<size_t>(l + 1)].points;
  g.support = &pyr.levels[static_cast<size_t>(l)].points;
  g.neighbors = &pyr.levels[static_cast<size_t>(l)].pool;
  return g;
}

// The unary block with and without its activation, each a case of its own.
class UnaryBlockActivation : public ::testing::TestWithParam<bool> {};

TEST_P(UnaryBlockActivation, Gradients) {
  const bool act = GetParam();
  ParamLayout layout;
  UnaryBlock<double> b;
  b.declare(layout, "u", 5, 6, act);
  check_block(b, layout, random_matrix<Mat>(13, 5, 1), 13,
              [](UnaryBlock<double>& bb, const Mat& x, const double* p) -> const Mat& { return bb.forward(x, p); });
}

INSTANTIATE_TEST_SUITE_P(Blocks, UnaryBlockActivation, ::testing::Bool(), [](const ::testing::TestParamInfo<bool>& c) {
  return std::string(c.param ? "activation" : "no_activation");
});

TEST(Blocks, SimpleGradients) {
  const Pyramid pyr = small_pyramid(120, 1, 0.2, 2);
  const int n = pyr.levels[0].size();
  ASSERT_GT(n, 20);
  ParamLayout layout;
  SimpleBlock<double> b;
  b.declare(layout, "s", 15, 4, 6);
  b.conv.set_kernel(kernel_points(15, 3), 0.2);
  const ConvGeometry g = level_geometry(pyr, 0);
  check_block(
      b, layout, random_matrix<Mat>(n, 4, 4), n,
      [&](SimpleBlock<double>& bb, const Mat& x, const double* p) -> const Mat& { return bb.forward(x, g, p); });
}

TEST(Blocks, ResnetBGradients) {
  const Pyramid pyr = small_pyramid(120, 2, 0.2, 5);
  const int n0 = pyr.levels[0].size(), n1 = pyr.levels[1].size();
  ASSERT_GT(n0, n1);
  for (int cin : {8, 12}) {  // identity shortcut, projected shortcut
    ParamLayout layout;
    ResnetBBlock<double> b;
    b.declare(layout, "r", 15, cin, 8, false);
    b.conv.set_kernel(kernel_points(15, 6), 0.2);
    EXPECT_EQ(b.project_shortcut, cin != 8);
    const ConvGeometry g = level_geometry(pyr, 0);
    check_block(
        b, layout, random_matrix<Mat>(n0, cin, 7), n0,
        [&](ResnetBBlock<double>& bb, const Mat& x, const double* p) -> const Mat& { return bb.forward(x, g, p); });
  }
  for (int cin : {8, 12}) {  // strided: level 0 -> level 1
    ParamLayout layout;
    ResnetBBlock<double> b;
    b.declare(layout, "rs", 15, cin, 8, true);
    b.conv.set_kernel(kernel_points(15, 8), 0.2);
    const ConvGeometry g = strided_geometry(pyr, 0);
    check_block(
        b, layout, random_matrix<Mat>(n0, cin, 9), n1,
        [&](ResnetBBlock<double>& bb, const Mat& x, const double* p) -> const Mat& { return bb.forward(x, g, p); });
  }
}

NetworkConfig tiny_config() {
  NetworkConfig c;
  c.widths = {8, 16, 32};
  c.out_features = 12;
  c.dl = 0.1;
  return c;
}

TEST(KPFCNN, OutputShapeAndDistinctKernels) {
  const NetworkConfig cfg = tiny_config();
  ParamLayout layout;
  KPFCNN<double> net(cfg, layout);
  EXPECT_EQ(net.out_channels(), 12);
  const auto convs = net.convolutions();
  ASSERT_EQ(convs.size(), 6u);  // simple, resnetb0, strided1, resnetb1, strided2, resnetb2
  EXPECT_NEAR(convs[0]->sigma, 0.1, 1e-15);
  EXPECT_NEAR(convs[3]->sigma, 0.2, 1e-15);  // resnetb at level 1
  EXPECT_NEAR(convs[4]->sigma, 0.2, 1e-15);  // strided 1 -> 2 reads level 1
  EXPECT_GT((convs[0]->kernel / convs[0]->sigma - convs[1]->kernel / convs[1]->sigma).norm(), 0.1);
  const Pyramid pyr = small_pyramid(400, 3, 0.1, 11);
  Mat x0 = Mat::Ones(pyr.levels[0].size(), 4);
  x0.rightCols(3) = pyr.levels[0].points;
  const std::vector<double> p = init(layout, 1);
  const Mat& y = net.forward(pyr, x0, p.data());
  EXPECT_EQ(y.rows(), pyr.levels[0].size());
  EXPECT_EQ(y.cols(), 12);
  EXPECT_TRUE(y.allFinite());
  EXPECT_THROW(net.forward(small_pyramid(400, 2, 0.1, 11), x0, p.data()), gfm::InputError);
}

// Directional derivative along a random direction of all parameters, and per-coordinate
// differences on a sample of coordinates from every tensor.
template <typename LossFn>
void check_all_parameters(const ParamLayout& layout, std::vector<double>& p, const std::vector<double>& g,
                          LossFn loss) {
  SingleThread one;
  std::mt19937_64 rng(123);
  std::normal_distribution<double> nd;
  std::vector<double> v(p.size());
  double gv = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    v[i] = nd(rng);
    gv += g[i] * v[i];
  }
  const double h = 1e-6;
  std::vector<double> saved = p;
  for (size_t i = 0; i < p.size(); ++i) p[i] = saved[i] + h * v[i];
  const double lp = loss();
  for (size_t i = 0; i < p.size(); ++i) p[i] = saved[i] - h * v[i];
  const double lm = loss();
  p = saved;
  const double num = (lp - lm) / (2 * h);
  EXPECT_LT(std::abs(num - gv) / std::max(std::abs(num), std::abs(gv)), 1e-6) << "directional " << num << " vs " << gv;

  std::vector<size_t> idx;
  for (const auto& s : layout.specs()) {
    std::uniform_int_distribution<size_t> pick(0, s.ref.size() - 1);
    for (int t = 0; t < 3; ++t) idx.push_back(s.ref.offset + pick(rng));
  }
  Eigen::VectorXd nums(static_cast<Eigen::Index>(idx.size())), anas(static_cast<Eigen::Index>(idx.size()));
  for (size_t t = 0; t < idx.size(); ++t) {
    nums(static_cast<Eigen::Index>(t)) = numerical_gradient(loss, p.data() + idx[t], 1)(0);
    anas(static_cast<Eigen::Index>(t)) = g[idx[t]];
  }
  EXPECT_LT(relative_error(nums, anas), 1e-6);
}

TEST(KPFCNN, GradientsOfTheWholeNetwork) {
  const NetworkConfig cfg = tiny_config();
  ParamLayout layout;
  KPFCNN<double> net(cfg, layout);
  const Pyramid pyr = small_pyramid(400, 3, 0.1, 12);
  Mat x0 = Mat::Ones(pyr.levels[0].size(), 4);
  x0.rightCols(3) = pyr.levels[0].points;
  std::vector<double> p = init(layout, 2);
  const Mat R = random_matrix<Mat>(x0.rows(), 12, 13);
  net.forward(pyr, x0, p.data());
  std::vector<double> g(layout.size(), 0.0);
  Mat dx0;
  net.backward(&dx0, R, p.data(), g.data());
  auto loss = [&] { return dot(R, net.forward(pyr, x0, p.data())); };
  check_all_parameters(layout, p, g, loss);
  // Input features: a sample of 60 coordinates.
  SingleThread one;
  std::mt19937_64 rng(5);
  std::uniform_int_distribution<Eigen::Index> pick(0, x0.size() - 1);
  Eigen::VectorXd nx(60), ax(60);
  for (int t = 0; t < 60; ++t) {
    const Eigen::Index i = pick(rng);
    nx(t) = numerical_gradient(loss, x0.data() + i, 1)(0);
    ax(t) = dx0.data()[i];
  }
  EXPECT_LT(relative_error(nx, ax), 1e-6);
}

TEST(KPFCNN, ThreadCountDoesNotChangeResults) {
#ifdef _OPENMP
  const NetworkConfig cfg = tiny_config();
  ParamLayout layout;
  KPFCNN<double> net(cfg, layout);
  const Pyramid pyr = small_pyramid(3000, 3, 0.05, 21);  // large enough for the threaded paths
  Mat x0 = Mat::Ones(pyr.levels[0].size(), 4);
  x0.rightCols(3) = pyr.levels[0].points;
  const std::vector<double> p = init(layout, 6);
  const Mat R = random_matrix<Mat>(x0.rows(), 12, 22);
  auto run = [&](int threads, std::vector<double>& g) {
    const int saved = omp_get_max_threads();
    omp_set_num_threads(threads);
    Mat y = net.forward(pyr, x0, p.data());
    g.assign(layout.size(), 0.0);
    net.backward(nullptr, R, p.data(), g.data());
    omp_set_num_threads(saved);
    return y;
  };
  std::vector<double> g1, g2;
  const Mat y1 = run(1, g1), y2 = run(3, g2);
  EXPECT_LT((y1 - y2).norm() / y1.norm(), 1e-12);
  const Eigen::Map<const Eigen::VectorXd> a(g1.data(), static_cast<Eigen::Index>(g1.size())),
      b(g2.data(), static_cast<Eigen::Index>(g2.size()));
  EXPECT_LT((a - b).norm() / a.norm(), 1e-12);
#else
  GTEST_SKIP() << "built without OpenMP";
#endif
}

TEST(KPFCNN, FloatAndDoubleAgree) {
  const NetworkConfig cfg = tiny_config();
  ParamLayout layout, layout_f;
  KPFCNN<double> net(cfg, layout);
  KPFCNN<float> net_f(cfg, layout_f);
  const Pyramid pyr = small_pyramid(400, 3, 0.1, 14);
  Mat x0 = Mat::Ones(pyr.levels[0].size(), 4);
  x0.rightCols(3) = pyr.levels[0].points;
  const std::vector<double> p = init(layout, 3);
  const std::vector<float> pf(p.begin(), p.end());
  const Mat y = net.forward(pyr, x0, p.data());
  const Matrix<float> yf = net_f.forward(pyr, x0.cast<float>(), pf.data());
  EXPECT_LT((yf.cast<double>() - y).norm() / y.norm(), 1e-4);
  // Gradients too.
  const Mat R = random_matrix<Mat>(y.rows(), y.cols(), 15);
  std::vector<double> g(layout.size(), 0.0);
  std::vector<float> gf(layout.size(), 0.0f);
  net.backward(nullptr, R, p.data(), g.data());
  net_f.backward(nullptr, R.cast<float>(), pf.data(), gf.data());
  const Eigen::VectorXd gd = Eigen::Map<const Eigen::VectorXd>(g.data(), static_cast<Eigen::Index>(g.size()));
  const Eigen::VectorXd gfd =
      Eigen::Map<const Eigen::VectorXf>(gf.data(), static_cast<Eigen::Index>(gf.size())).cast<double>();
  EXPECT_LT((gfd - gd).norm() / gd.norm(), 1e-4);
}

// A small real pair: two shapes of the synthetic family (independent meshes, ground truth
// by construction), their bases, subsampling, pyramids stacked into one batch.
// A probe that records every call, checking that before() and after() pair up.
class RecordingProbe final : public LayerProbe {
 public:
  void before(const LayerCall& call) override {
    EXPECT_TRUE(open_.empty()) << call.name << " began inside " << open_;
    open_ = call.name;
  }
  void after(const LayerCall& call) override {
    EXPECT_EQ(open_, call.name);
    open_.clear();
    calls.push_back(call);
  }
  std::vector<LayerCall> calls;

 private:
  std::string open_;
};

TEST(KPFCNN, AProbeSeesEveryLayerAndChangesNothing) {
  const NetworkConfig cfg = tiny_config();
  ParamLayout layout;
  KPFCNN<double> net(cfg, layout);
  const Pyramid pyr = small_pyramid(400, 3, 0.1, 16);
  Mat x0 = Mat::Ones(pyr.levels[0].size(), 4);
  x0.rightCols(3) = pyr.levels[0].points;
  const std::vector<double> p = init(layout, 4);
  const Mat R = random_matrix<Mat>(x0.rows(), 12, 17);
  auto pass = [&](std::vector<double>& g) {
    Mat y = net.forward(pyr, x0, p.data());
    g.assign(layout.size(), 0.0);
    net.backward(nullptr, R, p.data(), g.data());
    return y;
  };
  std::vector<double> g_plain, g_probed;
  const Mat y_plain = pass(g_plain);
  RecordingProbe probe;
  net.set_probe(&probe);
  const Mat y_probed = pass(g_probed);
  net.set_probe(nullptr);
  EXPECT_TRUE(y_plain == y_probed);  // bit for bit
  EXPECT_TRUE(g_plain == g_probed);

  // Every tensor "X/linear/W", "X/kpconv/W" and "X/bn/gamma" of the layout belongs to a layer
  // X/linear, X/kpconv or X/bn called once forward and once backward, with GEMM work for the
  // first two; and no call names a layer without tensors except the activations, pools, adds
  // and upsamplings.
  std::map<std::string, int> forward, backward;
  for (const LayerCall& c : probe.calls) {
    ++(c.backward ? backward : forward)[c.name];
    const std::string kind = c.kind;
    if (kind == "linear" || kind == "kpconv") {
      EXPECT_GT(c.gemm_flops, 0) << c.name;
      EXPECT_GT(c.rows, 0) << c.name;
      EXPECT_GT(c.cin, 0) << c.name;
    } else {
      EXPECT_EQ(c.gemm_flops, 0) << c.name;
    }
  }
  int tensors_seen = 0;
  for (const auto& s : layout.specs()) {
    const std::string layer = s.name.substr(0, s.name.rfind('/'));
    if (s.name.size() > 5 && s.name.compare(s.name.size() - 5, 5, "/beta") == 0) continue;
    EXPECT_EQ(forward[layer], 1) << layer;
    EXPECT_EQ(backward[layer], 1) << layer;
    ++tensors_seen;
  }
  EXPECT_EQ(tensors_seen, static_cast<int>(layout.specs().size()) - static_cast<int>(net.batch_norms().size()));
  EXPECT_EQ(forward["dec0/upsample"], 1);
  EXPECT_EQ(backward["dec0/upsample"], 1);
  EXPECT_EQ(backward["enc1/skip_add"], 1);  // level 1's output gradient: its skip plus level 2's
  EXPECT_EQ(forward["enc1/strided/maxpool"], 1);
  // The forward calls come first, from the simple block's convolution to the last decoder
  // unary's activation; the backward calls then go back to that convolution.
  ASSERT_FALSE(probe.calls.empty());
  size_t first_backward = 0;
  while (first_backward < probe.calls.size() && !probe.calls[first_backward].backward) ++first_backward;
  ASSERT_GT(first_backward, 0u);
  ASSERT_LT(first_backward, probe.calls.size());
  for (size_t i = first_backward; i < probe.calls.size(); ++i) EXPECT_TRUE(probe.calls[i].backward);
  EXPECT_EQ(probe.calls.front().name, "enc0/simple/kpconv");
  EXPECT_EQ(probe.calls[first_backward - 1].name, "dec0/unary/act");
  EXPECT_EQ(probe.calls[first_backward].name, "dec0/unary/act");
  EXPECT_EQ(probe.calls.back().name, "enc0/simple/kpconv");
}

struct SmallPair {
  Shape s1, s2;
  SubsampledShape sub1, sub2;
  Pyramid pyr;
  Eigen::MatrixXd P1, P2, Cgt;
  Eigen::VectorXd mu1, mu2;
  Mat x0;
};

SmallPair make_small_pair(double dl, int levels, int k) {
  SynthOptions so;
  so.num_shapes = 2;
  so.num_test = 1;
  so.base_levels = 3;
  so.edge_length = 0.08;
  so.num_samples = 200;
  const std::vector<SynthShape> fam = make_synth_family(so);
  SmallPair sp;
  ShapeOptions opt;
  opt.k = 20;
  sp.s1 = make_shape(fam[0].mesh, opt, "a");
  sp.s2 = make_shape(fam[1].mesh, opt, "b");
  const Eigen::MatrixXd Phi1 = sp.s1.basis.evecs.leftCols(k), Phi2 = sp.s2.basis.evecs.leftCols(k);
  sp.sub1 = subsample_shape(sp.s1.mesh.V, Phi1, sp.s1.mass, dl);
  sp.sub2 = subsample_shape(sp.s2.mesh.V, Phi2, sp.s2.mass, dl);
  PyramidOptions po;
  po.dl = dl;
  po.levels = levels;
  const Pyramid pyr1 = build_pyramid(sp.sub1.points, po), pyr2 = build_pyramid(sp.sub2.points, po);
  sp.pyr = stack_pyramids({&pyr1, &pyr2});
  sp.P1 = sp.sub1.MPhi_sub;
  sp.P2 = sp.sub2.MPhi_sub;
  sp.mu1 = sp.s1.basis.evals.head(k);
  sp.mu2 = sp.s2.basis.evals.head(k);
  Eigen::VectorXi v1(static_cast<Eigen::Index>(fam[0].vts.size())), v2(static_cast<Eigen::Index>(fam[1].vts.size()));
  for (size_t i = 0; i < fam[0].vts.size(); ++i) {
    v1(static_cast<Eigen::Index>(i)) = fam[0].vts[i];
    v2(static_cast<Eigen::Index>(i)) = fam[1].vts[i];
  }
  sp.Cgt = fmap_from_correspondences(v1, v2, sp.s1.basis.evecs, sp.s2.basis.evecs, k, k);
  sp.x0 = Mat::Ones(sp.pyr.levels[0].size(), 4);
  sp.x0.rightCols(3) = sp.pyr.levels[0].points;
  return sp;
}

PairSpectra pair_of(const SmallPair& sp) {
  PairSpectra pair;
  pair.source_begin = sp.pyr.levels[0].offsets[0];
  pair.target_begin = sp.pyr.levels[0].offsets[1];
  pair.source_proj = &sp.P1;
  pair.target_proj = &sp.P2;
  pair.source_evals = &sp.mu1;
  pair.target_evals = &sp.mu2;
  pair.C_gt = &sp.Cgt;
  return pair;
}

TEST(WholeChain, GradientOnASmallRealPair) {
  const SmallPair sp = make_small_pair(0.08, 3, 8);
  ASSERT_EQ(sp.pyr.num_shapes(), 2);
  ASSERT_EQ(sp.P1.rows(), sp.pyr.levels[0].lengths[0]);
  NetworkConfig cfg;
  cfg.widths = {8, 16, 32};
  cfg.out_features = 16;
  cfg.dl = 0.08;
  ParamLayout layout;
  KPFCNN<double> net(cfg, layout);
  std::vector<double> p = init(layout, 4);
  const PairSpectra pair = pair_of(sp);
  for (double lambda : {1e-3, 0.0}) {
    auto loss = [&] {
      FmapHead<double> head(lambda);
      return spectral_loss<double>(head.forward(net.forward(sp.pyr, sp.x0, p.data()), pair), sp.Cgt);
    };
    FmapHead<double> head(lambda);
    const Mat& F = net.forward(sp.pyr, sp.x0, p.data());
    ColMatrix<double> dC;
    const double l = spectral_loss<double>(head.forward(F, pair), sp.Cgt, &dC);
    EXPECT_GT(l, 0.0);
    EXPECT_EQ(head.fmap.ridged_rows, 0);
    Mat dF = Mat::Zero(F.rows(), F.cols());
    head.backward(&dF, dC);
    std::vector<double> g(layout.size(), 0.0);
    net.backward(nullptr, dF, p.data(), g.data());
    check_all_parameters(layout, p, g, loss);
  }
}

}  // namespace
}  // namespace gfm::nn
