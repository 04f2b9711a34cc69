// Benchmark of the feature extractor (KPFCNN<float>) and of one training step
// (GeomFmaps<float>::loss with its gradient on one pair, plus an Adam step), with the inputs
// exported so that the PyTorch peer (bench/torch_kpfcnn.py) computes the same function with the
// same weights.
//
//   bench_network gemm [--reps R]
//       Plain Eigen float GEMM (row-major, as the network's features) on 1 thread and on 2
//       threads (the library's own row-block split, detail::parallel_gemm), GFLOP/s.
//   bench_network time SOURCE TARGET [common options]
//       Median of R runs of: network forward, network forward + backward (output gradient R
//       random), training step (zeroed gradients, loss + gradient, Adam step). Peak memory.
//   bench_network shapes SOURCE TARGET [common options]
//       Median of R network calls (forward, backward) over 1, 2, 4 and 8 shapes (SOURCE and
//       TARGET in turn): the intercept of time against shapes is a cost per call.
//   bench_network breakdown SOURCE TARGET [common options]
//       The same network driven layer by layer from its public blocks (same layout, same
//       weights, same kernels, same order of operations; checked against KPFCNN), each layer
//       timed, per layer kind and per layer, GEMM FLOPs and GFLOP/s; every KPConv's GEMMs are
//       also timed alone on its cached G so that the gather / scatter part shows.
//   bench_network export SOURCE TARGET --out DIR [common options]
//       Writes the stacked pyramid of the pair, the kernels, the weights, the input features
//       and an output gradient R (raw little-endian arrays + manifest.json) and gfm's float
//       output and weight gradient on them.
//   bench_network double DIR
//       Reads DIR back, runs KPFCNN<double> on those inputs (float weights widened) and writes
//       out64.f64 and grads64.f64 (d sum(R * out) / d weights) for the autograd cross-check.
//
// Common options: --widths 32,64,128,256,512  --reps R (5)  --k K (30)  --cache DIR
//   --calib A.off,B.off,...  shapes whose uncropped pyramids calibrate the neighbour limits
//                            (fraction 0.8, as training does); default SOURCE and TARGET
//   --threads T              OpenMP threads (default: the OpenMP default)
//   --keep-freed-memory      the allocator keeps freed blocks, as the tools have it
//                            (gfm/util/memory.h); default: glibc's own behaviour
// Output: one JSON line on stdout per mode; breakdown also writes a markdown table (--md FILE).
//
// Memory: malloc/free are interposed in this executable and count the live heap bytes
// (malloc_usable_size), so a step's own allocations are measured exactly: the peak of live
// bytes during the step minus the live bytes before it. The process's peak RSS and the rise of
// RSS over the run (the measure the PyTorch peer can use) are reported too.
#include <malloc.h>
#include <sys/resource.h>
#include <time.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "gfm/data/correspondence.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/nn/blocks.h"
#include "gfm/nn/geomfmaps.h"
#include "gfm/nn/kpfcnn.h"
#include "gfm/nn/optim.h"
#include "gfm/nn/params.h"
#include "gfm/pointcloud/pyramid.h"
#include "gfm/spectral/shape.h"
#include "gfm/util/memory.h"

// ---------------------------------------------------------------------------------------------
// Heap accounting.
extern "C" {
void* __libc_malloc(std::size_t size);
void __libc_free(void* p);
void* __libc_calloc(std::size_t n, std::size_t size);
void* __libc_realloc(void* p, std::size_t size);
void* __libc_memalign(std::size_t alignment, std::size_t size);
}

namespace {

std::atomic<long long> g_live{0};
std::atomic<long long> g_peak{0};

inline void note_alloc(void* p) {
  if (!p) return;
  const long long n = static_cast<long long>(malloc_usable_size(p));
  const long long v = g_live.fetch_add(n, std::memory_order_relaxed) + n;
  long long pk = g_peak.load(std::memory_order_relaxed);
  while (v > pk && !g_peak.compare_exchange_weak(pk, v, std::memory_order_relaxed)) {
  }
}
inline void note_free(void* p) {
  if (p) g_live.fetch_sub(static_cast<long long>(malloc_usable_size(p)), std::memory_order_relaxed);
}

}  // namespace

extern "C" {
void* malloc(std::size_t size) noexcept {
  void* p = __libc_malloc(size);
  note_alloc(p);
  return p;
}
void free(void* p) noexcept {
  note_free(p);
  __libc_free(p);
}
void* calloc(std::size_t n, std::size_t size) noexcept {
  void* p = __libc_calloc(n, size);
  note_alloc(p);
  return p;
}
void* realloc(void* p, std::size_t size) noexcept {
  const long long old = p ? static_cast<long long>(malloc_usable_size(p)) : 0;
  void* q = __libc_realloc(p, size);
  if (q) {
    g_live.fetch_sub(old, std::memory_order_relaxed);
    note_alloc(q);
  } else if (size == 0) {
    g_live.fetch_sub(old, std::memory_order_relaxed);
  }
  return q;
}
void* memalign(std::size_t alignment, std::size_t size) noexcept {
  void* p = __libc_memalign(alignment, size);
  note_alloc(p);
  return p;
}
void* aligned_alloc(std::size_t alignment, std::size_t size) noexcept {
  void* p = __libc_memalign(alignment, size);
  note_alloc(p);
  return p;
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) noexcept {
  if (alignment < sizeof(void*) || (alignment & (alignment - 1)) != 0) return 22;  // EINVAL
  void* p = __libc_memalign(alignment, size);
  if (!p) return 12;  // ENOMEM
  note_alloc(p);
  *out = p;
  return 0;
}
}

namespace {

using gfm::nn::Matrix;
using Clock = std::chrono::steady_clock;

double now() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }
// CPU time of the process (all threads), seconds.
double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double mb(long long bytes) { return static_cast<double>(bytes) / (1024.0 * 1024.0); }

// Heap bytes live now; starts a peak measurement from here.
long long heap_mark() {
  const long long live = g_live.load();
  g_peak.store(live);
  return live;
}
long long heap_peak_since(long long mark) { return g_peak.load() - mark; }

double max_rss_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;
}
double current_rss_mb() {
  std::ifstream f("/proc/self/statm");
  long long pages_total = 0, pages_rss = 0;
  f >> pages_total >> pages_rss;
  return static_cast<double>(pages_rss) * 4096.0 / (1024.0 * 1024.0);
}

double load_average() {
  std::ifstream f("/proc/loadavg");
  double l = 0;
  f >> l;
  return l;
}

int threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

std::vector<int> parse_ints(const std::string& s) {
  std::vector<int> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) v.push_back(std::stoi(item));
  return v;
}
std::vector<std::string> parse_list(const std::string& s) {
  std::vector<std::string> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) v.push_back(item);
  return v;
}
std::string join(const std::vector<int>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + std::to_string(v[i]);
  return s;
}

template <typename T>
void write_raw(const std::string& path, const T* data, std::size_t n) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(n * sizeof(T)));
  if (!f) throw std::runtime_error("cannot write " + path);
}
template <typename T>
std::vector<T> read_raw(const std::string& path, std::size_t n) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) throw std::runtime_error("cannot read " + path);
  if (static_cast<std::size_t>(f.tellg()) != n * sizeof(T))
    throw std::runtime_error(path + ": expected " + std::to_string(n * sizeof(T)) + " bytes");
  f.seekg(0);
  std::vector<T> v(n);
  f.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(n * sizeof(T)));
  return v;
}

struct Options {
  std::string mode, source, target, out, cache, md;
  std::vector<std::string> calib;
  std::vector<int> widths = {32, 64, 128, 256, 512};
  int reps = 5;
  int k = 30;
  int nthreads = 0;
  bool keep_freed = false;
};

// Weights of the benchmark: the layout's initialisation (seed 1), with the batch-norm scales
// and shifts moved off 1 and 0 so that their gradients are not special in the cross-check.
template <typename Scalar>
std::vector<Scalar> bench_weights(const gfm::nn::ParamLayout& layout) {
  std::vector<Scalar> p(layout.size());
  std::mt19937_64 rng(1);
  gfm::nn::init_params(layout, p.data(), rng);
  for (const auto& s : layout.specs()) {
    if (s.init == gfm::nn::Init::KaimingUniform) continue;
    auto v = gfm::nn::view(p.data(), s.ref);
    for (Eigen::Index i = 0; i < v.size(); ++i)
      v.data()[i] += static_cast<Scalar>(0.2 * std::sin(3.1 * static_cast<double>(s.ref.offset + i)));
  }
  return p;
}

// Uniform in [-1, 1), from raw 64-bit draws.
Matrix<float> random_matrix(Eigen::Index rows, Eigen::Index cols, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  Matrix<float> m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i)
    m.data()[i] = static_cast<float>(2.0 * static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0) - 1.0);
  return m;
}

// ---------------------------------------------------------------------------------------------
// The pair, prepared as training prepares it.
struct Setup {
  gfm::nn::GeomFmapsConfig config;
  gfm::Shape s1, s2;
  gfm::nn::PreparedShape p1, p2;
  Eigen::MatrixXd C_gt;
  gfm::Pyramid batch;  // the two pyramids stacked (what loss() feeds the network)
  std::vector<int> points() const {
    std::vector<int> n;
    for (const auto& l : batch.levels) n.push_back(l.size());
    return n;
  }
};

std::string vts_of(const std::string& off) {
  const std::filesystem::path p(off);
  return (p.parent_path().parent_path() / "corres" / (p.stem().string() + ".vts")).string();
}

void setup(Setup& s, const Options& o) {
  gfm::ShapeOptions so;
  so.k = std::max(o.k, 30);
  so.cache_dir = o.cache;
  s.config.network.widths = o.widths;
  s.config.k = o.k;
  std::vector<std::string> calib = o.calib;
  if (calib.empty()) calib = {o.source, o.target};
  std::vector<gfm::Pyramid> pyrs;
  for (const auto& path : calib) pyrs.push_back(gfm::nn::uncropped_pyramid(gfm::load_shape(path, so), s.config));
  s.config.limits = gfm::calibrate_neighbor_limits(pyrs, 0.8);
  s.s1 = gfm::load_shape(o.source, so);
  s.s2 = gfm::load_shape(o.target, so);
  s.p1 = gfm::nn::prepare_shape(s.s1, s.config);
  s.p2 = gfm::nn::prepare_shape(s.s2, s.config);
  const Eigen::VectorXi v1 = gfm::read_vts(vts_of(o.source), s.s1.num_vertices());
  const Eigen::VectorXi v2 = gfm::read_vts(vts_of(o.target), s.s2.num_vertices());
  s.C_gt = gfm::fmap_from_correspondences(v1, v2, s.s1.basis.evecs, s.s2.basis.evecs, o.k, o.k);
  s.batch = gfm::stack_pyramids({&s.p1.pyramid, &s.p2.pyramid});
}

nlohmann::json limits_json(const gfm::NeighborLimits& l) { return {{"conv", l.conv}, {"pool", l.pool}}; }

nlohmann::json widths_of(const gfm::Pyramid& p) {
  nlohmann::json conv = nlohmann::json::array(), pool = nlohmann::json::array();
  for (const auto& l : p.levels) {
    conv.push_back(l.conv.cols());
    pool.push_back(l.pool.cols());
  }
  return {{"conv", conv}, {"pool", pool}};
}

// ---------------------------------------------------------------------------------------------
// gemm: the machine's GEMM rate.
void run_gemm(const Options& o) {
  nlohmann::json res = {{"bench", "gemm"}, {"impl", "eigen"}, {"threads", threads()}};
  for (const int n : {512, 1024, 2048}) {
    const Matrix<float> A = random_matrix(n, n, 1), B = random_matrix(n, n, 2);
    Matrix<float> C(n, n);
    const double flops = 2.0 * n * static_cast<double>(n) * n;
    std::vector<double> one, two;
    for (int r = 0; r < o.reps + 1; ++r) {
      double t0 = now();
      C.noalias() = A * B;
      if (r) one.push_back(now() - t0);
      t0 = now();
      gfm::nn::detail::parallel_gemm(C, A, B, false);
      if (r) two.push_back(now() - t0);
    }
    res["gflops_1t_" + std::to_string(n)] = flops / median(one) / 1e9;
    res["gflops_2t_" + std::to_string(n)] = flops / median(two) / 1e9;
  }
  std::printf("%s\n", res.dump().c_str());
}

// ---------------------------------------------------------------------------------------------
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

// ---------------------------------------------------------------------------------------------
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

// ---------------------------------------------------------------------------------------------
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

// ---------------------------------------------------------------------------------------------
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

}  // namespace

int main(int argc, char** argv) {
  try {
    Options o;
    std::vector<std::string> pos;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto next = [&]() -> std::string {
        if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
        return argv[++i];
      };
      if (a == "--widths")
        o.widths = parse_ints(next());
      else if (a == "--reps")
        o.reps = std::max(1, std::stoi(next()));
      else if (a == "--k")
        o.k = std::stoi(next());
      else if (a == "--cache")
        o.cache = next();
      else if (a == "--calib")
        o.calib = parse_list(next());
      else if (a == "--out")
        o.out = next();
      else if (a == "--md")
        o.md = next();
      else if (a == "--threads")
        o.nthreads = std::stoi(next());
      else if (a == "--keep-freed-memory")
        o.keep_freed = true;
      else if (!a.empty() && a[0] == '-')
        throw std::invalid_argument("unknown option " + a);
      else
        pos.push_back(a);
    }
    if (pos.empty()) throw std::invalid_argument("usage: bench_network gemm|time|shapes|breakdown|export|double ...");
    o.mode = pos[0];
    if (o.keep_freed && !gfm::keep_freed_memory())
      throw std::runtime_error("the allocator refused to keep freed memory");
#ifdef _OPENMP
    if (o.nthreads > 0) omp_set_num_threads(o.nthreads);
#endif
    if (o.mode == "gemm") {
      run_gemm(o);
    } else if (o.mode == "double") {
      if (pos.size() != 2) throw std::invalid_argument("usage: bench_network double DIR");
      run_double(pos[1]);
    } else {
      if (pos.size() != 3) throw std::invalid_argument("usage: bench_network " + o.mode + " SOURCE TARGET [options]");
      o.source = pos[1];
      o.target = pos[2];
      if (o.mode == "time")
        run_time(o);
      else if (o.mode == "shapes")
        run_shapes(o);
      else if (o.mode == "breakdown")
        run_breakdown(o);
      else if (o.mode == "export")
        run_export(o);
      else
        throw std::invalid_argument("unknown mode " + o.mode);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_network: %s\n", e.what());
    return 1;
  }
}
