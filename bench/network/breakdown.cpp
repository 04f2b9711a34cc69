// bench_network breakdown: the network's time layer by layer (bench/network/main.cpp). The
// network itself is timed, through the layer probe it offers (include/gfm/nn/probe.h).
#include "common.h"

namespace bench {

namespace {

// Time and GEMM work of one layer, summed over the timed passes.
struct Cost {
  double fwd = 0, bwd = 0;  // seconds
  double ffl = 0, bfl = 0;  // GEMM FLOPs
  std::string kind;
  Eigen::Index rows = 0, cin = 0, cout = 0;
};

// A probe that times every layer call and keeps the layers in the order of their first call.
class LayerTimer final : public gfm::nn::LayerProbe {
 public:
  void before(const gfm::nn::LayerCall&) override { start_ = now(); }
  void after(const gfm::nn::LayerCall& call) override {
    const double dt = now() - start_;
    auto it = costs_.find(call.name);
    if (it == costs_.end()) {
      it = costs_.emplace(call.name, Cost{}).first;
      it->second.kind = call.kind;
      order_.push_back(call.name);
    }
    Cost& c = it->second;
    (call.backward ? c.bwd : c.fwd) += dt;
    (call.backward ? c.bfl : c.ffl) += call.gemm_flops;
    if (!call.backward && call.rows > 0) c.rows = call.rows, c.cin = call.cin, c.cout = call.cout;
  }
  const std::map<std::string, Cost>& costs() const { return costs_; }
  const std::vector<std::string>& order() const { return order_; }

 private:
  double start_ = 0;
  std::map<std::string, Cost> costs_;
  std::vector<std::string> order_;
};

// Each KPConv's GEMMs alone, on its cached G: forward out = G W, backward dW += G^T dout and
// dG = dout W^T (what KPConv::forward / backward run after the gather / before the scatter;
// the first one computes no dG). Median seconds of forward and backward, by name.
std::map<std::string, std::pair<double, double>> time_kpconv_gemms(const gfm::nn::KPFCNN<float>& net,
                                                                   const std::vector<float>& params, int reps) {
  std::map<std::string, std::pair<double, double>> alone;
  const auto convs = net.convolutions();
  const auto& names = net.convolution_names();
  std::vector<float> scratch(params.size(), 0.0f);
  for (size_t i = 0; i < convs.size(); ++i) {
    const auto& c = *convs[i];
    const auto w = gfm::nn::view(params.data(), c.W);
    Matrix<float> out(c.G.rows(), c.W.cols), dG(c.G.rows(), c.W.rows);
    const Matrix<float> dout = random_matrix(c.G.rows(), c.W.cols, 11);
    auto dw = gfm::nn::view(scratch.data(), c.W);
    std::vector<double> tf, tb;
    for (int r = 0; r < std::max(3, reps); ++r) {
      double t0 = now();
      gfm::nn::detail::parallel_gemm(out, c.G, w, false);
      tf.push_back(now() - t0);
      t0 = now();
      gfm::nn::detail::parallel_gemm(dw, c.G.transpose(), dout, true);
      if (i > 0) gfm::nn::detail::parallel_gemm(dG, dout, w.transpose(), false);
      tb.push_back(now() - t0);
    }
    alone[names[i]] = {median(tf), median(tb)};
  }
  return alone;
}

struct Kind {
  double fwd = 0, bwd = 0, fl = 0, gemm_alone = 0;
};

// The per-layer and per-kind tables of one run.
struct Breakdown {
  nlohmann::json layers = nlohmann::json::array();
  std::map<std::string, Kind> kinds;
  double total = 0;  // sum of the layers' mean times
};

Breakdown summarize(const LayerTimer& timer, const std::map<std::string, std::pair<double, double>>& gemm_alone,
                    double reps) {
  Breakdown b;
  for (const auto& name : timer.order()) {
    const Cost& c = timer.costs().at(name);
    auto& k = b.kinds[c.kind];
    k.fwd += c.fwd / reps;
    k.bwd += c.bwd / reps;
    k.fl += (c.ffl + c.bfl) / reps;
    b.total += (c.fwd + c.bwd) / reps;
    nlohmann::json l = {{"name", name},
                        {"kind", c.kind},
                        {"fwd_s", c.fwd / reps},
                        {"bwd_s", c.bwd / reps},
                        {"gflop", (c.ffl + c.bfl) / reps / 1e9},
                        {"rows", c.rows},
                        {"cin", c.cin},
                        {"cout", c.cout}};
    const auto it = gemm_alone.find(name);  // KPConvs: "enc1/strided/kpconv"
    if (c.kind == "kpconv" && it != gemm_alone.end()) {
      l["gemm_alone_fwd_s"] = it->second.first;
      l["gemm_alone_bwd_s"] = it->second.second;
      k.gemm_alone += it->second.first + it->second.second;
    }
    b.layers.push_back(l);
  }
  return b;
}

void write_markdown(const std::string& path, const Options& o, const Setup& s, const Breakdown& b, double whole) {
  std::ofstream md(path);
  const double total = b.total;
  const auto& kinds = b.kinds;
  const auto& layers = b.layers;
  md << "Per-layer time, widths " << join(o.widths) << ", points per level";
  for (int n : s.points()) md << " " << n;
  md << ", " << threads() << " threads, mean of " << o.reps << " passes (forward + backward)\n\n";
  md << "whole KPFCNN fwd+bwd (median) " << whole << " s; sum of the timed layers " << total << " s\n\n";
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

}  // namespace

void run_breakdown(const Options& o) {
  Setup s;
  setup(s, o);
  gfm::nn::GeomFmaps<float> model(s.config);
  gfm::nn::KPFCNN<float>& net = model.network();
  const std::vector<float> params = bench_weights<float>(model.layout());
  const Matrix<float> x0 = gfm::nn::input_features<float>(s.batch.levels[0].points);
  const Matrix<float> R = random_matrix(x0.rows(), s.config.network.out_features, 7);
  std::vector<float> g_plain(params.size(), 0.0f), g_probed(params.size(), 0.0f);

  // A warm-up pass of each kind, not counted; the probe must change no bit.
  const Matrix<float> out_plain = net.forward(s.batch, x0, params.data());
  net.backward(nullptr, R, params.data(), g_plain.data());
  LayerTimer warm_up, timer;
  net.set_probe(&warm_up);
  const Matrix<float> out_probed = net.forward(s.batch, x0, params.data());
  net.backward(nullptr, R, params.data(), g_probed.data());
  const bool probe_changes_nothing = out_plain == out_probed && g_plain == g_probed;

  // Timed passes, interleaved: with the probe (the layers' times) and without (the whole pass,
  // to compare the sum of the layers with).
  std::vector<double> whole, probed;
  for (int r = 0; r < o.reps; ++r) {
    net.set_probe(&timer);
    double t0 = now();
    net.forward(s.batch, x0, params.data());
    net.backward(nullptr, R, params.data(), g_probed.data());
    probed.push_back(now() - t0);
    net.set_probe(nullptr);
    t0 = now();
    net.forward(s.batch, x0, params.data());
    net.backward(nullptr, R, params.data(), g_plain.data());
    whole.push_back(now() - t0);
  }

  const Breakdown b = summarize(timer, time_kpconv_gemms(net, params, o.reps), o.reps);
  nlohmann::json kj = nlohmann::json::object();
  for (const auto& [name, k] : b.kinds) {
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
                        {"probed_fwdbwd_s", median(probed)},
                        {"sum_of_layers_s", b.total},
                        {"probe_changes_nothing", probe_changes_nothing},
                        {"kinds", kj},
                        {"layers", b.layers}};
  std::printf("%s\n", res.dump().c_str());
  if (!o.md.empty()) write_markdown(o.md, o, s, b, median(whole));
}

}  // namespace bench
