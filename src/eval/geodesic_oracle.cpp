#include "gfm/eval/geodesic.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <queue>
#include <stdexcept>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "eval/geodesic_cache.h"
#include "eval/geodesic_local.h"
#include "gfm/util/error.h"
#include "util/threads.h"

namespace gfm {
namespace {

// The progress of one stage of GeodesicOracle::distances (options.progress): tick() after
// each item, from any thread; reports at most once per options.progress_seconds.
class StageProgress {
 public:
  StageProgress(const GeodesicOracleOptions& o, const char* stage, long total)
      : o_(o), stage_(stage), total_(total), start_(std::chrono::steady_clock::now()), last_(start_) {}
  void tick() {
    if (!o_.progress) return;
    std::lock_guard<std::mutex> lock(mu_);
    ++done_;
    const auto now = std::chrono::steady_clock::now();
    if (std::chrono::duration<double>(now - last_).count() < o_.progress_seconds) return;
    last_ = now;
    o_.progress(stage_, done_, total_, std::chrono::duration<double>(now - start_).count());
  }

 private:
  const GeodesicOracleOptions& o_;
  const char* stage_;
  long total_, done_ = 0;
  std::chrono::steady_clock::time_point start_, last_;
  std::mutex mu_;
};

}  // namespace

namespace {

constexpr double kInf = kGeodesicInf;

}  // namespace

// ----------------------------------------------------------------------------- oracle

GeodesicMethod geodesic_method_from_string(const std::string& s) { return enum_parse<GeodesicMethod>(s); }
const char* to_string(GeodesicMethod m) { return enum_name(m); }

struct GeodesicOracle::Impl {
  Mesh mesh;
  GeodesicOracleOptions opt;
  GeodesicOracleStats stats;
  int n = 0;
  std::unique_ptr<EdgeGraph> graph;

  std::unordered_map<int, std::vector<double>> rows;  // exact (or heat) rows in memory
  std::unordered_map<std::uint64_t, double> local;    // exact local results, by pair_key
  GeodesicCache cache;
  std::unique_ptr<ExactGeodesicSolver> exact;
  std::unique_ptr<HeatGeodesicSolver> heat;

  const std::vector<double>* row(int v);  // memory or disk; null if absent
  void store_row(int v, std::vector<double> r);
  void store_local(const std::vector<std::pair<std::uint64_t, double>>& results);

  // The unordered pairs no cheap route answers: the lines of `out` that ask for each (by
  // pair_key), and the pairs as first asked.
  struct Pending {
    std::unordered_map<std::uint64_t, std::vector<Eigen::Index>> lines;
    std::vector<std::pair<int, int>> pairs;
  };
  // The routes of distances() (geodesic.h), each filling its lines of `out`.
  void heat_route(const Eigen::VectorXi& a, const Eigen::VectorXi& b, Eigen::VectorXd& out);
  Pending cheap_routes(const Eigen::VectorXi& a, const Eigen::VectorXi& b, Eigen::VectorXd& out);  // routes 1-4
  std::vector<std::pair<int, int>> local_route(Pending& pending, Eigen::VectorXd& out);  // 5; returns the rest
  void row_route(const std::vector<std::pair<int, int>>& far, Pending& pending, Eigen::VectorXd& out);  // 6
};

namespace {

// Sources whose full rows answer every pair of `far`: a greedy cover of the pairs by their
// endpoints, preferring the first vertex of a pair on ties (in the evaluation, the
// ground-truth vertex, whose row the next maps into the same target can reuse).
std::vector<int> cover_by_rows(const std::vector<std::pair<int, int>>& far) {
  std::unordered_map<int, std::vector<std::size_t>> incident;
  std::unordered_set<int> first_side;
  for (std::size_t p = 0; p < far.size(); ++p) {
    incident[far[p].first].push_back(p);
    incident[far[p].second].push_back(p);
    first_side.insert(far[p].first);
  }
  std::vector<char> covered(far.size(), 0);
  std::unordered_map<int, int> count;
  using Item = std::tuple<int, int, int>;  // (count, prefer first side, -vertex)
  std::priority_queue<Item> pq;
  for (auto& [v, ps] : incident) {
    count[v] = static_cast<int>(ps.size());
    pq.push({count[v], first_side.count(v) ? 1 : 0, -v});
  }
  std::vector<int> sources;
  std::size_t left = far.size();
  while (left > 0 && !pq.empty()) {
    auto [c, pref, negv] = pq.top();
    pq.pop();
    const int v = -negv;
    if (c != count[v]) {
      if (count[v] > 0) pq.push({count[v], pref, negv});
      continue;
    }
    if (c == 0) continue;
    sources.push_back(v);
    for (std::size_t p : incident[v]) {
      if (covered[p]) continue;
      covered[p] = 1;
      --left;
      --count[far[p].first];
      --count[far[p].second];
    }
  }
  return sources;
}

}  // namespace

const std::vector<double>* GeodesicOracle::Impl::row(int v) {
  auto it = rows.find(v);
  if (it != rows.end()) return &it->second;
  std::vector<double> r;
  if (!cache.read_row(v, r)) return nullptr;
  ++stats.rows_loaded;
  return &(rows[v] = std::move(r));
}

void GeodesicOracle::Impl::store_row(int v, std::vector<double> r) {
  cache.write_row(v, r);
  rows[v] = std::move(r);
}

void GeodesicOracle::Impl::store_local(const std::vector<std::pair<std::uint64_t, double>>& results) {
  for (auto& [k, d] : results) local[k] = d;
  cache.write_pairs(results);
}

GeodesicOracle::GeodesicOracle(const Mesh& mesh, const GeodesicOracleOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& I = *impl_;
  I.mesh = mesh;
  I.opt = options;
  I.n = mesh.num_vertices();
  if (I.n == 0 || mesh.num_faces() == 0) throw InputError("GeodesicOracle: empty mesh");
  I.graph = std::make_unique<EdgeGraph>(mesh);
  if (I.opt.method == GeodesicMethod::Exact) I.cache.open(I.opt.cache_dir, I.mesh, I.local);
}
GeodesicOracle::~GeodesicOracle() = default;

const GeodesicOracleStats& GeodesicOracle::stats() const { return impl_->stats; }
void GeodesicOracle::reset_stats() { impl_->stats = {}; }
GeodesicMethod GeodesicOracle::method() const { return impl_->opt.method; }
const Mesh& GeodesicOracle::mesh() const { return impl_->mesh; }
std::string GeodesicOracle::cache_folder() const { return impl_->cache.folder(); }
const std::vector<std::string>& GeodesicOracle::cache_warnings() const { return impl_->cache.warnings(); }

void GeodesicOracle::Impl::heat_route(const Eigen::VectorXi& a, const Eigen::VectorXi& b, Eigen::VectorXd& out) {
  if (!heat) heat = std::make_unique<HeatGeodesicSolver>(mesh);
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    if (a(i) == b(i)) {
      out(i) = 0;
      ++stats.trivial;
      continue;
    }
    auto it = rows.find(a(i));
    if (it == rows.end()) {
      const Eigen::VectorXd r = heat->distances(a(i));
      it = rows.emplace(a(i), std::vector<double>(r.data(), r.data() + r.size())).first;
      ++stats.heat_rows;
    }
    out(i) = it->second[static_cast<std::size_t>(b(i))];
    ++stats.from_rows;
  }
}

GeodesicOracle::Impl::Pending GeodesicOracle::Impl::cheap_routes(const Eigen::VectorXi& a, const Eigen::VectorXi& b,
                                                                 Eigen::VectorXd& out) {
  Pending pending;
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    const int x = a(i), y = b(i);
    if (x == y) {
      out(i) = 0;
      ++stats.trivial;
      continue;
    }
    if (const auto* r = row(x)) {
      out(i) = (*r)[static_cast<std::size_t>(y)];
      ++stats.from_rows;
      continue;
    }
    if (const auto* r = row(y)) {
      out(i) = (*r)[static_cast<std::size_t>(x)];
      ++stats.from_rows;
      continue;
    }
    const std::uint64_t k = pair_key(x, y);
    if (auto it = local.find(k); it != local.end()) {
      out(i) = it->second;
      ++stats.from_local_cache;
      continue;
    }
    if (const double e = graph->edge_length(x, y); e >= 0) {
      out(i) = e;
      ++stats.trivial;
      continue;
    }
    auto [it, inserted] = pending.lines.try_emplace(k);
    if (inserted) pending.pairs.push_back({x, y});
    it->second.push_back(i);
  }
  return pending;
}

std::vector<std::pair<int, int>> GeodesicOracle::Impl::local_route(Pending& pending, Eigen::VectorXd& out) {
  if (pending.pairs.empty() || !opt.use_local) return pending.pairs;
  std::vector<std::pair<int, int>> far;
  std::map<int, std::vector<int>> groups_map;
  for (auto& [x, y] : pending.pairs) groups_map[x].push_back(y);
  std::vector<std::pair<int, std::vector<int>>> groups(groups_map.begin(), groups_map.end());
  const int ng = static_cast<int>(groups.size());
  std::vector<std::vector<double>> results(static_cast<std::size_t>(ng));
  std::vector<std::vector<char>> is_local(static_cast<std::size_t>(ng));
  std::vector<long> faces_used(static_cast<std::size_t>(ng), 0);
  const int nt = resolve_threads(opt.threads);
  std::vector<LocalScratch> scratch(static_cast<std::size_t>(nt));
  StageProgress local_progress(opt, "local groups", ng);
  parallel_for(ng, nt, [&](int g) {
    struct Tick {  // after the group, whichever way it ends
      StageProgress& p;
      ~Tick() { p.tick(); }
    } tick{local_progress};
    LocalScratch& s = scratch[static_cast<std::size_t>(omp_get_thread_num())];
    const int x = groups[static_cast<std::size_t>(g)].first;
    const std::vector<int>& ys = groups[static_cast<std::size_t>(g)].second;
    std::vector<double> bound;
    dijkstra_bounds(*graph, x, ys, opt.local_radius, s, bound);
    std::vector<int> near;
    std::vector<double> near_bound;
    auto& flag = is_local[static_cast<std::size_t>(g)];
    flag.assign(ys.size(), 0);
    for (std::size_t i = 0; i < ys.size(); ++i)
      if (std::isfinite(bound[i])) {
        near.push_back(ys[i]);
        near_bound.push_back(bound[i]);
      }
    if (near.empty()) return;
    std::vector<double> d;
    if (!local_exact_group(mesh, *graph, x, near, near_bound, opt.local_max_face_fraction, s, d,
                           faces_used[static_cast<std::size_t>(g)]))
      return;
    auto& res = results[static_cast<std::size_t>(g)];
    res.assign(ys.size(), kInf);
    for (std::size_t i = 0, k = 0; i < ys.size(); ++i)
      if (std::isfinite(bound[i])) {
        res[i] = d[k++];
        flag[i] = 1;
      }
  });
  std::vector<std::pair<std::uint64_t, double>> new_local;
  for (int g = 0; g < ng; ++g) {
    const int x = groups[static_cast<std::size_t>(g)].first;
    const auto& ys = groups[static_cast<std::size_t>(g)].second;
    bool any = false;
    for (std::size_t i = 0; i < ys.size(); ++i) {
      if (!is_local[static_cast<std::size_t>(g)][i]) {
        far.push_back({x, ys[i]});
        continue;
      }
      any = true;
      const std::uint64_t k = pair_key(x, ys[i]);
      const double d = results[static_cast<std::size_t>(g)][i];
      new_local.push_back({k, d});
      for (Eigen::Index line : pending.lines[k]) out(line) = d;
      stats.local_pairs += static_cast<long>(pending.lines[k].size());
    }
    if (any) {
      ++stats.local_groups;
      stats.local_faces += faces_used[static_cast<std::size_t>(g)];
    }
  }
  store_local(new_local);
  return far;
}

void GeodesicOracle::Impl::row_route(const std::vector<std::pair<int, int>>& far, Pending& pending,
                                     Eigen::VectorXd& out) {
  const std::vector<int> sources = cover_by_rows(far);
  if (!exact) exact = std::make_unique<ExactGeodesicSolver>(mesh);
  StageProgress row_progress(opt, "geodesic rows", static_cast<long>(sources.size()));
  const Eigen::MatrixXd R = exact->rows(sources, opt.threads, [&](int) { row_progress.tick(); });
  for (std::size_t i = 0; i < sources.size(); ++i) {
    const Eigen::VectorXd r = R.row(static_cast<Eigen::Index>(i)).transpose();
    store_row(sources[i], std::vector<double>(r.data(), r.data() + r.size()));
  }
  stats.rows_computed += static_cast<long>(sources.size());
  for (auto& [x, y] : far) {
    const auto* r = row(x);
    const double d = r ? (*r)[static_cast<std::size_t>(y)] : (*row(y))[static_cast<std::size_t>(x)];
    const auto& lines = pending.lines[pair_key(x, y)];
    for (Eigen::Index line : lines) out(line) = d;
    stats.from_rows += static_cast<long>(lines.size());
  }
}

Eigen::VectorXd GeodesicOracle::distances(const Eigen::VectorXi& a, const Eigen::VectorXi& b) {
  Impl& I = *impl_;
  const auto t0 = std::chrono::steady_clock::now();
  if (a.size() != b.size())
    throw InputError("GeodesicOracle::distances: " + std::to_string(a.size()) + " sources but " +
                     std::to_string(b.size()) + " targets");
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    check_geodesic_vertex(a(i), I.n, "pair");
    check_geodesic_vertex(b(i), I.n, "pair");
  }
  I.stats.pairs += a.size();
  Eigen::VectorXd out = Eigen::VectorXd::Constant(a.size(), std::numeric_limits<double>::quiet_NaN());
  if (I.opt.method == GeodesicMethod::Heat) {
    I.heat_route(a, b, out);
  } else {
    Impl::Pending pending = I.cheap_routes(a, b, out);
    const auto t_local = std::chrono::steady_clock::now();
    const std::vector<std::pair<int, int>> far = I.local_route(pending, out);
    const auto t_rows = std::chrono::steady_clock::now();
    I.stats.seconds_local += std::chrono::duration<double>(t_rows - t_local).count();
    if (!far.empty()) I.row_route(far, pending, out);
    I.stats.seconds_rows += std::chrono::duration<double>(std::chrono::steady_clock::now() - t_rows).count();
  }
  I.stats.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace gfm
