// bench_network breakdown: the network driven layer by layer (bench/network/main.cpp).
#include "common.h"

namespace bench {

// breakdown: the network driven layer by layer.
struct Cost {
  double fwd = 0, bwd = 0;  // seconds (summed over reps)
  double ffl = 0, bfl = 0;  // GEMM FLOPs (summed over reps)
  std::string kind;
  Eigen::Index rows = 0, cin = 0, cout = 0;
};

template <typename S>
class Instrumented {
 public:
  using M = Matrix<S>;
  Instrumented(const gfm::nn::NetworkConfig& cfg, const gfm::nn::KPFCNN<S>& reference,
               const gfm::nn::ParamLayout& reference_layout)
      : cfg_(cfg) {
    const int L = cfg.levels(), K = cfg.kernel_size;
    if (L < 2) throw std::invalid_argument("breakdown needs at least 2 levels");
    simple_.declare(layout_, "enc0/simple", K, cfg.in_features, cfg.widths[0] / 2);
    enc_.resize(static_cast<size_t>(2 * L - 1));
    Eigen::Index in = cfg.widths[0] / 2;
    for (int l = 0; l < L; ++l) {
      if (l > 0)
        enc_[static_cast<size_t>(2 * l - 1)].declare(layout_, "enc" + std::to_string(l) + "/strided", K, in, in, true);
      enc_[static_cast<size_t>(2 * l)].declare(layout_, "enc" + std::to_string(l) + "/resnetb", K, in,
                                               cfg.widths[static_cast<size_t>(l)], false);
      in = cfg.widths[static_cast<size_t>(l)];
    }
    dec_.resize(static_cast<size_t>(L - 1));
    up_.resize(static_cast<size_t>(L - 1));
    upo_.resize(static_cast<size_t>(L - 1));
    cat_.resize(static_cast<size_t>(L - 1));
    for (int l = L - 2; l >= 0; --l) {
      const int skip = cfg.widths[static_cast<size_t>(l)];
      const int out = l == 0 ? cfg.out_features : skip;
      dec_[static_cast<size_t>(l)].declare(layout_, "dec" + std::to_string(l) + "/unary", in + skip, out, true);
      in = out;
    }
    const auto& a = layout_.specs();
    const auto& b = reference_layout.specs();
    if (a.size() != b.size()) throw std::runtime_error("breakdown: the replica's layout differs from KPFCNN's");
    for (size_t i = 0; i < a.size(); ++i)
      if (a[i].name != b[i].name || a[i].ref.offset != b[i].ref.offset || a[i].ref.rows != b[i].ref.rows ||
          a[i].ref.cols != b[i].ref.cols)
        throw std::runtime_error("breakdown: the replica's layout differs from KPFCNN's at " + b[i].name);
    const auto ref = reference.convolutions();
    const auto mine = convolutions();
    for (size_t i = 0; i < ref.size(); ++i) {
      mine[i]->kernel = ref[i]->kernel;
      mine[i]->sigma = ref[i]->sigma;
    }
    names_ = reference.convolution_names();
  }

  std::vector<gfm::nn::KPConv<S>*> convolutions() {
    std::vector<gfm::nn::KPConv<S>*> c = {&simple_.conv};
    for (auto& b : enc_) c.push_back(&b.conv);
    return c;
  }
  const std::vector<std::string>& convolution_names() const { return names_; }
  std::map<std::string, Cost>& costs() { return costs_; }
  std::vector<std::string>& order() { return order_; }

  const M& forward(const gfm::Pyramid& pyr, const M& x0, const S* p) {
    p_ = p;
    const int L = cfg_.levels();
    skips_.assign(static_cast<size_t>(L), nullptr);
    const M* x = &simple_fwd(x0, same_level(pyr, 0));
    for (int l = 0; l < L; ++l) {
      if (l > 0)
        x = &resnet_fwd("enc" + std::to_string(l) + "/strided", enc_[static_cast<size_t>(2 * l - 1)], *x,
                        strided(pyr, l - 1));
      x = &resnet_fwd("enc" + std::to_string(l) + "/resnetb", enc_[static_cast<size_t>(2 * l)], *x, same_level(pyr, l));
      skips_[static_cast<size_t>(l)] = x;
    }
    for (int l = L - 2; l >= 0; --l) {
      const size_t u = static_cast<size_t>(l);
      const std::string n = "dec" + std::to_string(l);
      tick(n + "/upsample", "upsample+concat", false, 0, [&] {
        up_[u].forward(upo_[u], *x, pyr.levels[u].upsample);
        gfm::nn::concat_forward(cat_[u], upo_[u], *skips_[u]);
      });
      x = &unary_fwd(n + "/unary", dec_[u], cat_[u]);
    }
    return *x;
  }

  void backward(const M& dout, S* g) {
    g_ = g;
    const int L = cfg_.levels();
    std::vector<M> dskip(static_cast<size_t>(L));
    M dcur = dout;
    for (int l = 0; l <= L - 2; ++l) {
      const size_t u = static_cast<size_t>(l);
      const std::string n = "dec" + std::to_string(l);
      M dcat, dup, dcoarse;
      unary_bwd(n + "/unary", dec_[u], &dcat, dcur);
      tick(n + "/upsample", "upsample+concat", true, 0, [&] {
        gfm::nn::concat_backward(&dup, &dskip[u], dcat, upo_[u].cols());
        up_[u].backward(&dcoarse, dup);
      });
      if (l == L - 2)
        dskip[static_cast<size_t>(L - 1)] = std::move(dcoarse);
      else
        dcur = std::move(dcoarse);
    }
    M dnext;
    for (int l = L - 1; l >= 0; --l) {
      M dlevel = std::move(dskip[static_cast<size_t>(l)]);
      if (dnext.size()) tick("enc" + std::to_string(l) + "/skip_add", "add", true, 0, [&] { dlevel += dnext; });
      M din;
      resnet_bwd("enc" + std::to_string(l) + "/resnetb", enc_[static_cast<size_t>(2 * l)], &din, dlevel);
      if (l > 0) {
        dnext.resize(0, 0);
        resnet_bwd("enc" + std::to_string(l) + "/strided", enc_[static_cast<size_t>(2 * l - 1)], &dnext, din);
      } else {
        simple_bwd(din);
      }
    }
  }

 private:
  template <typename F>
  void tick(const std::string& name, const char* kind, bool bwd, double flops, F&& f) {
    const double t0 = now();
    f();
    const double dt = now() - t0;
    auto it = costs_.find(name);
    if (it == costs_.end()) {
      it = costs_.emplace(name, Cost{}).first;
      it->second.kind = kind;
      order_.push_back(name);
    }
    (bwd ? it->second.bwd : it->second.fwd) += dt;
    (bwd ? it->second.bfl : it->second.ffl) += flops;
  }
  void shape(const std::string& name, Eigen::Index rows, Eigen::Index cin, Eigen::Index cout) {
    auto& c = costs_[name];
    c.rows = rows;
    c.cin = cin;
    c.cout = cout;
  }
  static double gemm(Eigen::Index m, Eigen::Index k, Eigen::Index n) {
    return 2.0 * static_cast<double>(m) * static_cast<double>(k) * static_cast<double>(n);
  }

  const M& unary_fwd(const std::string& n, gfm::nn::UnaryBlock<S>& u, const M& x) {
    const Eigen::Index cin = u.linear.in_channels(), cout = u.linear.out_channels();
    tick(n + "/linear", "linear", false, gemm(x.rows(), cin, cout), [&] { u.linear.forward(u.h, x, p_); });
    shape(n + "/linear", x.rows(), cin, cout);
    tick(n + "/bn", "batchnorm", false, 0, [&] { u.bn.forward(u.activate ? u.hn : u.out, u.h, p_); });
    if (u.activate) tick(n + "/act", "leakyrelu", false, 0, [&] { u.act.forward(u.out, u.hn); });
    return u.out;
  }
  void unary_bwd(const std::string& n, const gfm::nn::UnaryBlock<S>& u, M* dx, const M& dout) {
    M dh, dhn;
    const M* dbn = &dout;
    if (u.activate) {
      tick(n + "/act", "leakyrelu", true, 0, [&] { u.act.backward(&dhn, dout); });
      dbn = &dhn;
    }
    tick(n + "/bn", "batchnorm", true, 0, [&] { u.bn.backward(&dh, *dbn, p_, g_); });
    const double f = gemm(dout.rows(), u.linear.in_channels(), u.linear.out_channels());
    tick(n + "/linear", "linear", true, dx ? 2 * f : f, [&] { u.linear.backward(dx, dh, p_, g_); });
  }

  const M& simple_fwd(const M& x, const gfm::nn::ConvGeometry& g) {
    auto& b = simple_;
    const std::string n = "enc0/simple";
    const Eigen::Index nq = g.queries->rows();
    tick(n + "/kpconv", "kpconv", false, gemm(nq, b.conv.W.rows, b.conv.W.cols),
         [&] { b.conv.forward(b.h, *g.queries, *g.support, *g.neighbors, x, p_); });
    shape(n + "/kpconv", nq, b.conv.in_channels(), b.conv.out_channels());
    tick(n + "/bn", "batchnorm", false, 0, [&] { b.bn.forward(b.hn, b.h, p_); });
    tick(n + "/act", "leakyrelu", false, 0, [&] { b.act.forward(b.out, b.hn); });
    return b.out;
  }
  void simple_bwd(const M& dout) {
    auto& b = simple_;
    const std::string n = "enc0/simple";
    M dhn, dh;
    tick(n + "/act", "leakyrelu", true, 0, [&] { b.act.backward(&dhn, dout); });
    tick(n + "/bn", "batchnorm", true, 0, [&] { b.bn.backward(&dh, dhn, p_, g_); });
    tick(n + "/kpconv", "kpconv", true, gemm(dout.rows(), b.conv.W.rows, b.conv.W.cols),
         [&] { b.conv.backward(nullptr, dh, p_, g_); });
  }

  const M& resnet_fwd(const std::string& n, gfm::nn::ResnetBBlock<S>& b, const M& x, const gfm::nn::ConvGeometry& g) {
    b.in_rows = x.rows();
    b.in_cols = x.cols();
    const M& u1 = unary_fwd(n + "/unary1", b.unary1, x);
    const Eigen::Index nq = g.queries->rows();
    tick(n + "/kpconv", "kpconv", false, gemm(nq, b.conv.W.rows, b.conv.W.cols),
         [&] { b.conv.forward(b.c, *g.queries, *g.support, *g.neighbors, u1, p_); });
    shape(n + "/kpconv", nq, b.conv.in_channels(), b.conv.out_channels());
    tick(n + "/kpconv_bn", "batchnorm", false, 0, [&] { b.conv_bn.forward(b.cn, b.c, p_); });
    tick(n + "/kpconv_act", "leakyrelu", false, 0, [&] { b.conv_act.forward(b.ca, b.cn); });
    const M& main = unary_fwd(n + "/unary2", b.unary2, b.ca);
    const M* s = &x;
    if (b.strided) {
      tick(n + "/maxpool", "maxpool", false, 0, [&] { b.pool.forward(b.pooled, x, *g.neighbors); });
      s = &b.pooled;
    }
    if (b.project_shortcut) s = &unary_fwd(n + "/shortcut", b.shortcut, *s);
    tick(n + "/add", "add", false, 0, [&] { b.sum = main + *s; });
    tick(n + "/act", "leakyrelu", false, 0, [&] { b.act.forward(b.out, b.sum); });
    return b.out;
  }
  void resnet_bwd(const std::string& n, const gfm::nn::ResnetBBlock<S>& b, M* dx, const M& dout) {
    M dsum, dca, dcn, dc, du1;
    tick(n + "/act", "leakyrelu", true, 0, [&] { b.act.backward(&dsum, dout); });
    unary_bwd(n + "/unary2", b.unary2, &dca, dsum);
    tick(n + "/kpconv_act", "leakyrelu", true, 0, [&] { b.conv_act.backward(&dcn, dca); });
    tick(n + "/kpconv_bn", "batchnorm", true, 0, [&] { b.conv_bn.backward(&dc, dcn, p_, g_); });
    tick(n + "/kpconv", "kpconv", true, 2 * gemm(dc.rows(), b.conv.W.rows, b.conv.W.cols),
         [&] { b.conv.backward(&du1, dc, p_, g_); });
    if (dx) gfm::nn::prepare_grad(*dx, b.in_rows, b.in_cols, "ResnetBBlock");
    unary_bwd(n + "/unary1", b.unary1, dx, du1);
    M ds_proj;
    const M* ds = &dsum;
    if (b.project_shortcut) {
      unary_bwd(n + "/shortcut", b.shortcut, &ds_proj, dsum);
      ds = &ds_proj;
    }
    if (!dx) return;
    if (b.strided)
      tick(n + "/maxpool", "maxpool", true, 0, [&] { b.pool.backward(dx, *ds); });
    else
      tick(n + "/add", "add", true, 0, [&] { *dx += *ds; });
  }

  static gfm::nn::ConvGeometry same_level(const gfm::Pyramid& pyr, int l) {
    const auto& lv = pyr.levels[static_cast<size_t>(l)];
    gfm::nn::ConvGeometry g;
    g.queries = &lv.points;
    g.support = &lv.points;
    g.neighbors = &lv.conv;
    return g;
  }
  static gfm::nn::ConvGeometry strided(const gfm::Pyramid& pyr, int l) {
    gfm::nn::ConvGeometry g;
    g.queries = &pyr.levels[static_cast<size_t>(l + 1)].points;
    g.support = &pyr.levels[static_cast<size_t>(l)].points;
    g.neighbors = &pyr.levels[static_cast<size_t>(l)].pool;
    return g;
  }

  gfm::nn::NetworkConfig cfg_;
  gfm::nn::ParamLayout layout_;
  gfm::nn::SimpleBlock<S> simple_;
  std::vector<gfm::nn::ResnetBBlock<S>> enc_;
  std::vector<gfm::nn::UnaryBlock<S>> dec_;
  std::vector<gfm::nn::NearestUpsample<S>> up_;
  std::vector<M> upo_, cat_;
  std::vector<const M*> skips_;
  std::vector<std::string> names_;
  std::map<std::string, Cost> costs_;
  std::vector<std::string> order_;
  const S* p_ = nullptr;
  S* g_ = nullptr;
};

void run_breakdown(const Options& o) {
  Setup s;
  setup(s, o);
  gfm::nn::GeomFmaps<float> model(s.config);
  gfm::nn::KPFCNN<float>& net = model.network();
  const std::vector<float> params = bench_weights<float>(model.layout());
  const Matrix<float> x0 = gfm::nn::input_features<float>(s.batch.levels[0].points);
  const Matrix<float> R = random_matrix(x0.rows(), s.config.network.out_features, 7);

  // The replica must compute what KPFCNN computes.
  std::vector<float> g_ref(params.size(), 0.0f), g_rep(params.size(), 0.0f);
  const Matrix<float> out_ref = net.forward(s.batch, x0, params.data());
  net.backward(nullptr, R, params.data(), g_ref.data());
  Instrumented<float> rep(s.config.network, net, model.layout());
  const Matrix<float> out_rep = rep.forward(s.batch, x0, params.data());
  rep.backward(R, g_rep.data());
  const double out_diff = (out_ref - out_rep).cwiseAbs().maxCoeff() / out_ref.cwiseAbs().maxCoeff();
  double grad_diff = 0, grad_max = 0;
  for (size_t i = 0; i < params.size(); ++i) {
    grad_diff = std::max(grad_diff, static_cast<double>(std::abs(g_ref[i] - g_rep[i])));
    grad_max = std::max(grad_max, static_cast<double>(std::abs(g_ref[i])));
  }
  grad_diff /= grad_max;
  rep.costs().clear();
  rep.order().clear();

  // Timed passes (the warm-up above is not counted). Whole-pass times from KPFCNN itself,
  // interleaved, so that the sum of the layers can be compared with it.
  std::vector<double> whole, replica;
  for (int r = 0; r < o.reps; ++r) {
    std::fill(g_rep.begin(), g_rep.end(), 0.0f);
    double t0 = now();
    rep.forward(s.batch, x0, params.data());
    rep.backward(R, g_rep.data());
    replica.push_back(now() - t0);
    std::fill(g_ref.begin(), g_ref.end(), 0.0f);
    t0 = now();
    net.forward(s.batch, x0, params.data());
    net.backward(nullptr, R, params.data(), g_ref.data());
    whole.push_back(now() - t0);
  }

  // Each KPConv's GEMMs alone, on its cached G: forward out = G W, backward dW += G^T dout and
  // dG = dout W^T (what KPConv::forward / backward run after the gather / before the scatter).
  std::map<std::string, std::pair<double, double>> gemm_alone;
  {
    const auto convs = rep.convolutions();
    const auto& names = rep.convolution_names();
    std::vector<float> scratch(params.size(), 0.0f);
    for (size_t i = 0; i < convs.size(); ++i) {
      const auto& c = *convs[i];
      const auto w = gfm::nn::view(params.data(), c.W);
      Matrix<float> out(c.G.rows(), c.W.cols), dG(c.G.rows(), c.W.rows);
      const Matrix<float> dout = random_matrix(c.G.rows(), c.W.cols, 11);
      auto dw = gfm::nn::view(scratch.data(), c.W);
      std::vector<double> tf, tb;
      for (int r = 0; r < std::max(3, o.reps); ++r) {
        double t0 = now();
        gfm::nn::detail::parallel_gemm(out, c.G, w, false);
        tf.push_back(now() - t0);
        t0 = now();
        gfm::nn::detail::parallel_gemm(dw, c.G.transpose(), dout, true);
        if (i > 0) gfm::nn::detail::parallel_gemm(dG, dout, w.transpose(), false);
        tb.push_back(now() - t0);
      }
      gemm_alone[names[i]] = {median(tf), median(tb)};
    }
  }

  const double reps = o.reps;
  struct Kind {
    double fwd = 0, bwd = 0, fl = 0, gemm_alone = 0;
  };
  std::map<std::string, Kind> kinds;
  nlohmann::json layers = nlohmann::json::array();
  double total = 0;
  for (const auto& name : rep.order()) {
    const Cost& c = rep.costs()[name];
    auto& k = kinds[c.kind];
    k.fwd += c.fwd / reps;
    k.bwd += c.bwd / reps;
    k.fl += (c.ffl + c.bfl) / reps;
    total += (c.fwd + c.bwd) / reps;
    nlohmann::json l = {{"name", name},
                        {"kind", c.kind},
                        {"fwd_s", c.fwd / reps},
                        {"bwd_s", c.bwd / reps},
                        {"gflop", (c.ffl + c.bfl) / reps / 1e9},
                        {"rows", c.rows},
                        {"cin", c.cin},
                        {"cout", c.cout}};
    if (c.kind == "kpconv") {
      const std::string cname = name;  // "enc1/strided/kpconv"
      const auto it = gemm_alone.find(cname);
      if (it != gemm_alone.end()) {
        l["gemm_alone_fwd_s"] = it->second.first;
        l["gemm_alone_bwd_s"] = it->second.second;
        k.gemm_alone += it->second.first + it->second.second;
      }
    }
    layers.push_back(l);
  }
  nlohmann::json kj = nlohmann::json::object();
  for (const auto& [name, k] : kinds) {
    kj[name] = {{"fwd_s", k.fwd},
                {"bwd_s", k.bwd},
                {"gflop", k.fl / 1e9},
                {"gflops", k.fl > 0 ? k.fl / (k.fwd + k.bwd) / 1e9 : 0.0}};
    if (name == "kpconv") kj[name]["gemm_alone_s"] = k.gemm_alone;
  }
  nlohmann::json res = {{"bench", "breakdown"},
                        {"impl", "gfm"},
                        {"widths", join(o.widths)},
                        {"points", s.points()},
                        {"threads", threads()},
                        {"reps", o.reps},
                        {"omp_wait_policy", std::getenv("OMP_WAIT_POLICY") ? std::getenv("OMP_WAIT_POLICY") : ""},
                        {"load", load_average()},
                        {"whole_fwdbwd_s", median(whole)},
                        {"replica_fwdbwd_s", median(replica)},
                        {"sum_of_layers_s", total},
                        {"replica_out_rel_diff", out_diff},
                        {"replica_grad_rel_diff", grad_diff},
                        {"kinds", kj},
                        {"layers", layers}};
  std::printf("%s\n", res.dump().c_str());

  if (!o.md.empty()) {
    std::ofstream md(o.md);
    md << "Per-layer time, widths " << join(o.widths) << ", points per level";
    for (int n : s.points()) md << " " << n;
    md << ", " << threads() << " threads, mean of " << o.reps << " passes (forward + backward)\n\n";
    md << "whole KPFCNN fwd+bwd (median) " << median(whole) << " s; sum of the timed layers " << total << " s\n\n";
    md << "| kind | fwd s | bwd s | share | GEMM GFLOP | GFLOP/s |\n| --- | ---: | ---: | ---: | ---: | ---: |\n";
    char buf[256];
    for (const auto& [name, k] : kinds) {
      std::snprintf(buf, sizeof buf, "| %s | %.4f | %.4f | %.1f%% | %.2f | %.1f |\n", name.c_str(), k.fwd, k.bwd,
                    100.0 * (k.fwd + k.bwd) / total, k.fl / 1e9, k.fl > 0 ? k.fl / (k.fwd + k.bwd) / 1e9 : 0.0);
      md << buf;
    }
    md << "\nLayers with GEMM work (GFLOP/s = GEMM FLOPs / whole layer time; KPConv: GEMMs alone on the cached "
          "G in brackets)\n\n";
    md << "| layer | rows | cin | cout | fwd s | bwd s | GFLOP | GFLOP/s | GEMM-alone s (GFLOP/s) |\n"
          "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |\n";
    for (const auto& l : layers) {
      if (l["gflop"].get<double>() <= 0) continue;
      const double t = l["fwd_s"].get<double>() + l["bwd_s"].get<double>();
      std::string alone;
      if (l.contains("gemm_alone_fwd_s")) {
        const double ta = l["gemm_alone_fwd_s"].get<double>() + l["gemm_alone_bwd_s"].get<double>();
        std::snprintf(buf, sizeof buf, "%.4f (%.1f)", ta, l["gflop"].get<double>() / ta);
        alone = buf;
      }
      std::snprintf(buf, sizeof buf, "| %s | %lld | %lld | %lld | %.4f | %.4f | %.3f | %.1f | %s |\n",
                    l["name"].get<std::string>().c_str(), l["rows"].get<long long>(), l["cin"].get<long long>(),
                    l["cout"].get<long long>(), l["fwd_s"].get<double>(), l["bwd_s"].get<double>(),
                    l["gflop"].get<double>(), l["gflop"].get<double>() / t, alone.c_str());
      md << buf;
    }
  }
}

}  // namespace bench
