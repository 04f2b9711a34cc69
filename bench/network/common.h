// bench_network's shared parts: timing, memory and text helpers, the options, the pair as
// training prepares it, the subcommands' entry points (bench/network/main.cpp lists them).
#pragma once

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
#include "gfm/nn/parallel_gemm.h"
#include "gfm/nn/params.h"
#include "gfm/pointcloud/pyramid.h"
#include "gfm/spectral/shape.h"
#include "gfm/util/memory.h"

namespace bench {

using gfm::nn::Matrix;
using Clock = std::chrono::steady_clock;

inline double now() { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); }
// CPU time of the process (all threads), seconds.
inline double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

inline double mb(long long bytes) { return static_cast<double>(bytes) / (1024.0 * 1024.0); }

// Heap bytes live now; starts a peak measurement from here (heap.cpp).
long long heap_mark();
// The peak of live heap bytes since `mark`, above it.
long long heap_peak_since(long long mark);

inline double max_rss_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;
}
inline double current_rss_mb() {
  std::ifstream f("/proc/self/statm");
  long long pages_total = 0, pages_rss = 0;
  f >> pages_total >> pages_rss;
  return static_cast<double>(pages_rss) * 4096.0 / (1024.0 * 1024.0);
}

inline double load_average() {
  std::ifstream f("/proc/loadavg");
  double l = 0;
  f >> l;
  return l;
}

inline int threads() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

inline std::vector<int> parse_ints(const std::string& s) {
  std::vector<int> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) v.push_back(std::stoi(item));
  return v;
}
inline std::vector<std::string> parse_list(const std::string& s) {
  std::vector<std::string> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) v.push_back(item);
  return v;
}
inline std::string join(const std::vector<int>& v) {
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
inline Matrix<float> random_matrix(Eigen::Index rows, Eigen::Index cols, std::uint64_t seed) {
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

inline std::string vts_of(const std::string& off) {
  const std::filesystem::path p(off);
  return (p.parent_path().parent_path() / "corres" / (p.stem().string() + ".vts")).string();
}

inline void setup(Setup& s, const Options& o) {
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

inline nlohmann::json limits_json(const gfm::NeighborLimits& l) { return {{"conv", l.conv}, {"pool", l.pool}}; }

inline nlohmann::json widths_of(const gfm::Pyramid& p) {
  nlohmann::json conv = nlohmann::json::array(), pool = nlohmann::json::array();
  for (const auto& l : p.levels) {
    conv.push_back(l.conv.cols());
    pool.push_back(l.pool.cols());
  }
  return {{"conv", conv}, {"pool", pool}};
}

// The subcommands (each in a file of its own).
void run_gemm(const Options& o);       // gemm.cpp
void run_shapes(const Options& o);     // shapes.cpp
void run_time(const Options& o);       // time.cpp
void run_breakdown(const Options& o);  // breakdown.cpp
void run_export(const Options& o);     // export.cpp
void run_double(const std::string& dir);

}  // namespace bench
