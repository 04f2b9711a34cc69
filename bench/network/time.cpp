// bench_network time: forward, forward + backward and a training step (bench/network/main.cpp).
#include "common.h"

namespace bench {

// time: network forward, forward + backward, training step.
void run_time(const Options& o) {
  Setup s;
  setup(s, o);
  gfm::nn::GeomFmaps<float> model(s.config);
  std::vector<float> params = bench_weights<float>(model.layout());
  std::vector<float> grads(params.size(), 0.0f);
  const Matrix<float> x0 = gfm::nn::input_features<float>(s.batch.levels[0].points);
  const Matrix<float> R = random_matrix(x0.rows(), s.config.network.out_features, 7);

  // Network forward + backward; the first call allocates every activation (its heap peak is
  // the network's own memory); it is not timed.
  gfm::nn::KPFCNN<float>& net = model.network();
  const double rss0 = current_rss_mb();
  const long long mark = heap_mark();
  net.forward(s.batch, x0, params.data());
  net.backward(nullptr, R, params.data(), grads.data());
  const long long net_peak = heap_peak_since(mark);
  std::vector<double> fwd, fwdbwd, fwdbwd_cpu;
  for (int r = 0; r < o.reps; ++r) {
    std::fill(grads.begin(), grads.end(), 0.0f);
    const double c0 = cpu_now();
    const double t0 = now();
    net.forward(s.batch, x0, params.data());
    const double t1 = now();
    net.backward(nullptr, R, params.data(), grads.data());
    const double t2 = now();
    fwdbwd_cpu.push_back(cpu_now() - c0);
    fwd.push_back(t1 - t0);
    fwdbwd.push_back(t2 - t0);
  }
  const double rss_net = max_rss_mb() - rss0;

  // Training step on a fresh model (so that its first step allocates everything again).
  gfm::nn::GeomFmaps<float> fresh(s.config);
  gfm::nn::Adam<float> adam(fresh.layout());
  std::vector<float> p2 = params;
  const std::vector<const gfm::nn::PreparedShape*> shapes = {&s.p1, &s.p2};
  const std::vector<gfm::nn::GeomFmaps<float>::Pair> pairs = {{0, 1, &s.C_gt}};
  const long long mark2 = heap_mark();
  std::fill(grads.begin(), grads.end(), 0.0f);
  double loss = fresh.loss(shapes, pairs, p2.data(), grads.data());
  adam.step(p2.data(), grads.data(), p2.size());
  const long long step_peak = heap_peak_since(mark2);
  std::vector<double> step, step_cpu, step_zero, step_loss, step_adam;
  for (int r = 0; r < o.reps; ++r) {
    const double c0 = cpu_now();
    const double t0 = now();
    std::fill(grads.begin(), grads.end(), 0.0f);
    const double t1 = now();
    loss = fresh.loss(shapes, pairs, p2.data(), grads.data());
    const double t2 = now();
    adam.step(p2.data(), grads.data(), p2.size());
    const double t3 = now();
    step.push_back(t3 - t0);
    step_cpu.push_back(cpu_now() - c0);
    step_zero.push_back(t1 - t0);
    step_loss.push_back(t2 - t1);
    step_adam.push_back(t3 - t2);
  }

  const double state_mb = mb(static_cast<long long>(params.size() * sizeof(float)));
  nlohmann::json res = {{"bench", "network"},
                        {"impl", "gfm"},
                        {"widths", join(o.widths)},
                        {"points", s.points()},
                        {"neighbors", widths_of(s.batch)},
                        {"limits", limits_json(s.config.limits)},
                        {"params", params.size()},
                        {"threads", threads()},
                        {"reps", o.reps},
                        {"fwd_s", median(fwd)},
                        {"fwdbwd_s", median(fwdbwd)},
                        {"step_s", median(step)},
                        {"fwdbwd_cpu_s", median(fwdbwd_cpu)},
                        {"step_cpu_s", median(step_cpu)},
                        {"step_zero_grads_s", median(step_zero)},
                        {"step_loss_s", median(step_loss)},
                        {"step_adam_s", median(step_adam)},
                        {"omp_wait_policy", std::getenv("OMP_WAIT_POLICY") ? std::getenv("OMP_WAIT_POLICY") : ""},
                        {"load", load_average()},
                        {"fwdbwd_runs", fwdbwd},
                        {"step_runs", step},
                        {"loss", loss},
                        {"heap_peak_fwdbwd_mb", mb(net_peak)},
                        {"heap_peak_step_mb", mb(step_peak)},
                        {"weights_mb", state_mb},
                        {"rss_rise_fwdbwd_mb", rss_net},
                        {"max_rss_mb", max_rss_mb()}};
  std::printf("%s\n", res.dump().c_str());
}

}  // namespace bench
