// bench_network shapes: the network's time against the shapes of a call (bench/network/main.cpp).
#include "common.h"

namespace bench {

// shapes: one network call (forward + backward) over 1, 2, 4 and 8 shapes (SOURCE and TARGET
// in turn), so that a cost per call, which a data-parallel rank pays in full on half the
// shapes, shows as the intercept of time against shapes.
void run_shapes(const Options& o) {
  Setup s;
  setup(s, o);
  gfm::nn::GeomFmaps<float> model(s.config);
  std::vector<float> params = bench_weights<float>(model.layout());
  std::vector<float> grads(params.size(), 0.0f);
  gfm::nn::KPFCNN<float>& net = model.network();
  nlohmann::json rows = nlohmann::json::array();
  for (const int n : {1, 2, 4, 8}) {
    std::vector<const gfm::Pyramid*> pyrs;
    for (int q = 0; q < n; ++q) pyrs.push_back(q % 2 == 0 ? &s.p1.pyramid : &s.p2.pyramid);
    const gfm::Pyramid batch = gfm::stack_pyramids(pyrs);
    const Matrix<float> x0 = gfm::nn::input_features<float>(batch.levels[0].points);
    const Matrix<float> R = random_matrix(x0.rows(), s.config.network.out_features, 7);
    net.forward(batch, x0, params.data());  // the first call allocates; not timed
    net.backward(nullptr, R, params.data(), grads.data());
    std::vector<double> fwd, bwd;
    for (int r = 0; r < o.reps; ++r) {
      const double t0 = now();
      net.forward(batch, x0, params.data());
      const double t1 = now();
      net.backward(nullptr, R, params.data(), grads.data());
      fwd.push_back(t1 - t0);
      bwd.push_back(now() - t1);
    }
    rows.push_back({{"shapes", n},
                    {"points_level0", batch.levels[0].size()},
                    {"forward_ms", 1e3 * median(fwd)},
                    {"backward_ms", 1e3 * median(bwd)},
                    {"per_shape_ms", 1e3 * (median(fwd) + median(bwd)) / n}});
  }
  nlohmann::json res = {{"bench", "network_shapes"},
                        {"widths", join(o.widths)},
                        {"threads", threads()},
                        {"reps", o.reps},
                        {"calls", rows}};
  std::printf("%s\n", res.dump().c_str());
}

}  // namespace bench
