// bench_network export and double: the inputs for the PyTorch peer and the double cross-check (bench/network/main.cpp).
#include "common.h"

namespace bench {

// export / double.
nlohmann::json layout_json(const gfm::nn::ParamLayout& layout) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& s : layout.specs())
    a.push_back({{"name", s.name}, {"offset", s.ref.offset}, {"rows", s.ref.rows}, {"cols", s.ref.cols}});
  return a;
}

void run_export(const Options& o) {
  if (o.out.empty()) throw std::invalid_argument("export needs --out DIR");
  std::filesystem::create_directories(o.out);
  Setup s;
  setup(s, o);
  gfm::nn::GeomFmaps<float> model(s.config);
  gfm::nn::KPFCNN<float>& net = model.network();
  const std::vector<float> params = bench_weights<float>(model.layout());
  const Matrix<float> x0 = gfm::nn::input_features<float>(s.batch.levels[0].points);
  const Matrix<float> R = random_matrix(x0.rows(), s.config.network.out_features, 7);
  const std::string d = o.out + "/";

  nlohmann::json levels = nlohmann::json::array();
  for (int l = 0; l < s.batch.num_levels(); ++l) {
    const auto& lv = s.batch.levels[static_cast<size_t>(l)];
    const std::string p = d + "level" + std::to_string(l) + "_";
    write_raw(p + "points.f64", lv.points.data(), static_cast<size_t>(lv.points.size()));  // column-major N by 3
    write_raw(p + "conv.i32", lv.conv.data(), static_cast<size_t>(lv.conv.size()));        // row-major
    write_raw(p + "pool.i32", lv.pool.data(), static_cast<size_t>(lv.pool.size()));
    write_raw(p + "up.i32", lv.upsample.data(), static_cast<size_t>(lv.upsample.size()));
    levels.push_back({{"n", lv.size()},
                      {"sigma", lv.sigma},
                      {"conv", {lv.conv.rows(), lv.conv.cols()}},
                      {"pool", {lv.pool.rows(), lv.pool.cols()}},
                      {"up", lv.upsample.size()},
                      {"lengths", lv.lengths},
                      {"offsets", lv.offsets}});
  }
  nlohmann::json convs = nlohmann::json::array();
  const auto cv = net.convolutions();
  for (size_t i = 0; i < cv.size(); ++i) {
    const Eigen::MatrixXd kernel = cv[i]->kernel;  // K by 3, absolute units, column-major
    write_raw(d + "kernel" + std::to_string(i) + ".f64", kernel.data(), static_cast<size_t>(kernel.size()));
    convs.push_back({{"name", net.convolution_names()[i]}, {"sigma", cv[i]->sigma}, {"K", cv[i]->K}});
  }
  write_raw(d + "params.f32", params.data(), params.size());
  write_raw(d + "x0.f32", x0.data(), static_cast<size_t>(x0.size()));  // row-major N0 by 4
  write_raw(d + "R.f32", R.data(), static_cast<size_t>(R.size()));     // row-major N0 by out
  // gfm's float output and gradient on these inputs.
  std::vector<float> grads(params.size(), 0.0f);
  const Matrix<float> out = net.forward(s.batch, x0, params.data());
  net.backward(nullptr, R, params.data(), grads.data());
  write_raw(d + "out32.f32", out.data(), static_cast<size_t>(out.size()));
  write_raw(d + "grads32.f32", grads.data(), grads.size());

  const auto& nc = s.config.network;
  nlohmann::json man = {{"widths", nc.widths},
                        {"in_features", nc.in_features},
                        {"out_features", nc.out_features},
                        {"kernel_size", nc.kernel_size},
                        {"kernel_seed", nc.kernel_seed},
                        {"dl", nc.dl},
                        {"limits", limits_json(s.config.limits)},
                        {"shapes", {s.p1.name, s.p2.name}},
                        {"levels", levels},
                        {"convs", convs},
                        {"params", layout_json(model.layout())},
                        {"num_params", params.size()}};
  std::ofstream(d + "manifest.json") << man.dump(1) << "\n";
  std::printf("%s\n", nlohmann::json({{"bench", "export"},
                                      {"dir", o.out},
                                      {"widths", join(o.widths)},
                                      {"points", s.points()},
                                      {"params", params.size()}})
                          .dump()
                          .c_str());
}

void run_double(const std::string& dir) {
  std::ifstream mf(dir + "/manifest.json");
  if (!mf) throw std::runtime_error("cannot read " + dir + "/manifest.json");
  const nlohmann::json man = nlohmann::json::parse(mf);
  gfm::nn::NetworkConfig cfg;
  cfg.widths = man["widths"].get<std::vector<int>>();
  cfg.in_features = man["in_features"];
  cfg.out_features = man["out_features"];
  cfg.kernel_size = man["kernel_size"];
  cfg.kernel_seed = man["kernel_seed"];
  cfg.dl = man["dl"];
  gfm::nn::ParamLayout layout;
  gfm::nn::KPFCNN<double> net(cfg, layout);
  const auto& specs = layout.specs();
  if (specs.size() != man["params"].size()) throw std::runtime_error("manifest: the layout differs from KPFCNN's");
  for (size_t i = 0; i < specs.size(); ++i) {
    const auto& m = man["params"][i];
    if (m["name"] != specs[i].name || m["offset"] != specs[i].ref.offset || m["rows"] != specs[i].ref.rows ||
        m["cols"] != specs[i].ref.cols)
      throw std::runtime_error("manifest: the layout differs from KPFCNN's at " + specs[i].name);
  }
  const std::string d = dir + "/";
  gfm::Pyramid pyr;
  for (size_t l = 0; l < man["levels"].size(); ++l) {
    const auto& m = man["levels"][l];
    const std::string p = d + "level" + std::to_string(l) + "_";
    gfm::PyramidLevel lv;
    const Eigen::Index n = m["n"];
    lv.sigma = m["sigma"];
    lv.cell = lv.sigma;
    const std::vector<double> pts = read_raw<double>(p + "points.f64", static_cast<size_t>(3 * n));
    lv.points = Eigen::Map<const Eigen::MatrixXd>(pts.data(), n, 3);
    const Eigen::Index cr = m["conv"][0], cc = m["conv"][1], pr = m["pool"][0], pc = m["pool"][1], un = m["up"];
    const std::vector<int> conv = read_raw<int>(p + "conv.i32", static_cast<size_t>(cr * cc));
    lv.conv = Eigen::Map<const gfm::NeighborMatrix>(conv.data(), cr, cc);
    const std::vector<int> pool = read_raw<int>(p + "pool.i32", static_cast<size_t>(pr * pc));
    lv.pool = Eigen::Map<const gfm::NeighborMatrix>(pool.data(), pr, pc);
    const std::vector<int> up = read_raw<int>(p + "up.i32", static_cast<size_t>(un));
    lv.upsample = Eigen::Map<const Eigen::VectorXi>(up.data(), un);
    lv.lengths = m["lengths"].get<std::vector<int>>();
    lv.offsets = m["offsets"].get<std::vector<int>>();
    pyr.levels.push_back(std::move(lv));
  }
  auto convs = net.convolutions();
  for (size_t i = 0; i < convs.size(); ++i) {
    const int K = man["convs"][i]["K"];
    const std::vector<double> k =
        read_raw<double>(d + "kernel" + std::to_string(i) + ".f64", static_cast<size_t>(3 * K));
    convs[i]->kernel = Eigen::Map<const Eigen::MatrixXd>(k.data(), K, 3);
    convs[i]->sigma = man["convs"][i]["sigma"];
  }
  const size_t np = man["num_params"];
  const std::vector<float> pf = read_raw<float>(d + "params.f32", np);
  const std::vector<double> params(pf.begin(), pf.end());
  const Eigen::Index n0 = pyr.levels[0].size();
  const std::vector<float> xf = read_raw<float>(d + "x0.f32", static_cast<size_t>(n0 * cfg.in_features));
  const std::vector<float> rf = read_raw<float>(d + "R.f32", static_cast<size_t>(n0 * cfg.out_features));
  const Matrix<double> x0 = Eigen::Map<const Matrix<float>>(xf.data(), n0, cfg.in_features).cast<double>();
  const Matrix<double> R = Eigen::Map<const Matrix<float>>(rf.data(), n0, cfg.out_features).cast<double>();
  std::vector<double> grads(np, 0.0);
  const double t0 = now();
  const Matrix<double> out = net.forward(pyr, x0, params.data());
  net.backward(nullptr, R, params.data(), grads.data());
  const double secs = now() - t0;
  write_raw(d + "out64.f64", out.data(), static_cast<size_t>(out.size()));
  write_raw(d + "grads64.f64", grads.data(), grads.size());
  std::printf(
      "%s\n",
      nlohmann::json({{"bench", "double"}, {"dir", dir}, {"fwdbwd_s", secs}, {"loss", (out.array() * R.array()).sum()}})
          .dump()
          .c_str());
}

}  // namespace bench
