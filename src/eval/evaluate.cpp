#include "gfm/eval/evaluate.h"

#include <memory>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>

#include "gfm/data/correspondence.h"
#include "gfm/data/dataset.h"
#include "gfm/mesh/mesh.h"
#include "gfm/util/binary.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "gfm/util/mpi.h"
#include "util/finite.h"
#include "util/text.h"

namespace gfm {
namespace {

namespace fs = std::filesystem;

void check_indices(const Eigen::VectorXi& v, int n, const char* what) {
  for (Eigen::Index i = 0; i < v.size(); ++i)
    if (v(i) < 0 || v(i) >= n)
      throw InputError(std::string("evaluate: ") + what + "[" + std::to_string(i) + "] = " + std::to_string(v(i)) +
                       " out of range [0, " + std::to_string(n) + ")");
}

double mean_of(const Eigen::VectorXd& e) { return e.size() ? e.mean() : 0.0; }

void put_vector(BinaryWriter& w, const Eigen::VectorXd& v) {
  w.u64(static_cast<std::uint64_t>(v.size()));
  w.f64s(v.data(), static_cast<std::size_t>(v.size()));
}
Eigen::VectorXd get_vector(BinaryReader& r) {
  const std::uint64_t n = r.u64("vector length");
  GFM_ASSERT(n <= r.remaining() / sizeof(double), r.name() + ": vector longer than the message");
  Eigen::VectorXd v(static_cast<Eigen::Index>(n));
  r.f64s(v.data(), static_cast<std::size_t>(n), "vector");
  return v;
}

// Every rank's pairs (mine[i] != 0) and oracle counts, on every rank: afterwards `errors`
// holds every pair's and `stats` the sums over the ranks (every rank must call it).
void exchange_errors(std::vector<PairErrors>& errors, const std::vector<char>& mine, GeodesicOracleStats& stats) {
  BinaryWriter w;
  for (auto f : GeodesicOracleStats::count_fields()) w.i64(stats.*f);
  for (auto f : GeodesicOracleStats::time_fields()) w.f64(stats.*f);
  for (std::size_t i = 0; i < errors.size(); ++i) {
    if (!mine[i]) continue;
    w.u64(i);
    put_vector(w, errors[i].errors);
    put_vector(w, errors[i].errors_sym);
    w.f64(errors[i].mean);
    w.f64(errors[i].mean_sym);
  }
  const std::vector<std::string> all = mpi::all_gather(w.str());
  GeodesicOracleStats sum;
  for (int rank = 0; rank < static_cast<int>(all.size()); ++rank) {
    BinaryReader r(all[static_cast<std::size_t>(rank)], "rank " + std::to_string(rank) + "'s evaluation");
    GeodesicOracleStats o;
    for (auto f : GeodesicOracleStats::count_fields()) o.*f = static_cast<long>(r.i64("oracle count"));
    for (auto f : GeodesicOracleStats::time_fields()) o.*f = r.f64("oracle time");
    sum += o;
    while (r.remaining() > 0) {
      const std::uint64_t i = r.u64("pair index");
      GFM_ASSERT(i < errors.size(), r.name() + ": pair index out of range");
      PairErrors& e = errors[static_cast<std::size_t>(i)];
      e.errors = get_vector(r);
      e.errors_sym = get_vector(r);
      e.mean = r.f64("mean");
      e.mean_sym = r.f64("symmetric mean");
    }
  }
  stats = sum;
}

}  // namespace

std::vector<PairErrors> evaluate_maps(const std::vector<MapToEvaluate>& maps, GeodesicOracle& target) {
  const int n2 = target.mesh().num_vertices();
  Eigen::Index total = 0;
  for (const auto& m : maps) {
    if (!m.T12 || !m.vts1 || !m.vts2) throw InputError("evaluate: map, vts1 and vts2 are required");
    if (m.vts1->size() != m.vts2->size())
      throw InputError("evaluate: vts1 has " + std::to_string(m.vts1->size()) + " lines, vts2 " +
                       std::to_string(m.vts2->size()));
    if (m.sym1 && m.sym1->size() > 0 && m.sym1->size() != m.vts1->size())
      throw InputError("evaluate: sym1 has " + std::to_string(m.sym1->size()) + " lines, vts1 " +
                       std::to_string(m.vts1->size()));
    const int n1 = static_cast<int>(m.T12->size());
    check_indices(*m.T12, n2, "T12");
    check_indices(*m.vts1, n1, "vts1");
    check_indices(*m.vts2, n2, "vts2");
    if (m.sym1) check_indices(*m.sym1, n1, "sym1");
    total += m.vts1->size();
  }
  // Direct errors: one oracle call for every line of every map (ground-truth vertex first).
  Eigen::VectorXi a(total), b(total);
  Eigen::Index k = 0;
  for (const auto& m : maps)
    for (Eigen::Index l = 0; l < m.vts1->size(); ++l, ++k) {
      a(k) = (*m.vts2)(l);
      b(k) = (*m.T12)((*m.vts1)(l));
    }
  const Eigen::VectorXd d = target.distances(a, b);
  require_finite(d, "geodesic distances on the target");
  std::vector<PairErrors> out(maps.size());
  k = 0;
  for (std::size_t i = 0; i < maps.size(); ++i) {
    const Eigen::Index nl = maps[i].vts1->size();
    out[i].errors = d.segment(k, nl);
    out[i].mean = mean_of(out[i].errors);
    k += nl;
  }
  // Mirrored errors, only where they can win: the geodesic distance is at least the
  // Euclidean one, so a line whose mirrored Euclidean distance is >= its direct error
  // keeps the direct error exactly, without a geodesic computation.
  const Eigen::MatrixXd& V2 = target.mesh().V;
  std::vector<Eigen::Index> line_of;
  std::vector<std::size_t> map_of;
  std::vector<int> qa, qb;
  for (std::size_t i = 0; i < maps.size(); ++i) {
    const auto& m = maps[i];
    if (!m.sym1 || m.sym1->size() == 0) continue;
    out[i].errors_sym = out[i].errors;
    for (Eigen::Index l = 0; l < m.vts1->size(); ++l) {
      const int y = (*m.vts2)(l), t = (*m.T12)((*m.sym1)(l));
      if ((V2.row(y) - V2.row(t)).norm() >= out[i].errors(l)) continue;
      qa.push_back(y);
      qb.push_back(t);
      line_of.push_back(l);
      map_of.push_back(i);
    }
  }
  if (!qa.empty()) {
    const Eigen::VectorXd ds =
        target.distances(Eigen::Map<const Eigen::VectorXi>(qa.data(), static_cast<Eigen::Index>(qa.size())),
                         Eigen::Map<const Eigen::VectorXi>(qb.data(), static_cast<Eigen::Index>(qb.size())));
    for (std::size_t q = 0; q < qa.size(); ++q) {
      double& e = out[map_of[q]].errors_sym(line_of[q]);
      e = std::min(e, ds(static_cast<Eigen::Index>(q)));
    }
  }
  for (auto& r : out)
    if (r.has_sym()) r.mean_sym = mean_of(r.errors_sym);
  return out;
}

PairErrors evaluate_map(const Eigen::VectorXi& T12, const Eigen::VectorXi& vts1, const Eigen::VectorXi& vts2,
                        GeodesicOracle& target, const Eigen::VectorXi& sym1) {
  MapToEvaluate m{&T12, &vts1, &vts2, sym1.size() > 0 ? &sym1 : nullptr};
  return evaluate_maps({m}, target).front();
}

void summarize(Evaluation& ev, const std::vector<PairErrors>& errors) {
  Eigen::Index n = 0, ns = 0;
  bool all_sym = !errors.empty();
  double sum = 0, sum_sym = 0;
  for (const auto& e : errors) {
    n += e.errors.size();
    ns += e.errors_sym.size();
    all_sym = all_sym && e.has_sym();
    sum += e.mean;
    sum_sym += e.mean_sym;
  }
  ev.has_sym = all_sym;
  ev.mean = errors.empty() ? 0 : sum / static_cast<double>(errors.size());
  ev.mean_sym = all_sym ? sum_sym / static_cast<double>(errors.size()) : 0;
  Eigen::VectorXd all(n), all_sym_e(ns);
  Eigen::Index k = 0, ks = 0;
  for (const auto& e : errors) {
    all.segment(k, e.errors.size()) = e.errors;
    k += e.errors.size();
    all_sym_e.segment(ks, e.errors_sym.size()) = e.errors_sym;
    ks += e.errors_sym.size();
  }
  ev.curve = cumulative_curve(all, ev.label);
  ev.curve_sym = all_sym ? cumulative_curve(all_sym_e, ev.label + " (sym)") : Curve{};
}

std::vector<Curve> evaluation_curves(const Evaluation& ev) {
  std::vector<Curve> c = {ev.curve};
  if (ev.has_sym) c.push_back(ev.curve_sym);
  return c;
}

std::vector<EvaluatedPair> find_dataset_maps(const DatasetEvalOptions& options, std::vector<std::string>* missing) {
  const Dataset ds = open_dataset(options.root);
  if (!fs::is_directory(options.maps_dir)) throw InputError(options.maps_dir + ": maps folder does not exist");
  const std::set<std::string> names(ds.shapes.begin(), ds.shapes.end());
  std::vector<EvaluatedPair> out;
  if (options.split.empty()) {
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(options.maps_dir))
      // Hidden names are skipped: a writer's temporary files (.NAME.tmpPID-N.map) among them.
      if (e.is_regular_file() && e.path().extension() == ".map" && e.path().filename().string()[0] != '.')
        files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& p : files) {
      const std::string stem = p.stem().string();
      std::vector<std::pair<std::string, std::string>> splits;
      for (std::size_t i = stem.find('_'); i != std::string::npos; i = stem.find('_', i + 1))
        if (names.count(stem.substr(0, i)) && names.count(stem.substr(i + 1)))
          splits.push_back({stem.substr(0, i), stem.substr(i + 1)});
      if (splits.size() != 1)
        throw InputError(p.string() + ": " +
                         (splits.empty() ? "name is not SOURCE_TARGET.map with two shapes of " + options.root
                                         : std::string("name splits into SOURCE_TARGET in more than one way")));
      EvaluatedPair e;
      e.source = splits[0].first;
      e.target = splits[0].second;
      e.map_path = p.string();
      out.push_back(e);
    }
    if (out.empty()) throw InputError(options.maps_dir + ": no .map files");
    return out;
  }
  std::vector<std::string> miss;
  for (const auto& [a, b] : unordered_pairs(ds.split(options.split))) {
    const fs::path ab = fs::path(options.maps_dir) / (a + "_" + b + ".map"),
                   ba = fs::path(options.maps_dir) / (b + "_" + a + ".map");
    EvaluatedPair e;
    if (fs::exists(ab)) {
      e.source = a, e.target = b, e.map_path = ab.string();
    } else if (fs::exists(ba)) {
      e.source = b, e.target = a, e.map_path = ba.string();
    } else {
      miss.push_back(ab.string());
      continue;
    }
    out.push_back(e);
  }
  if (missing) *missing = miss;
  if (!miss.empty() && !options.allow_missing) {
    std::string msg = options.maps_dir + ": " + std::to_string(miss.size()) + " of the " +
                      std::to_string(miss.size() + out.size()) + " pairs of split '" + options.split +
                      "' have no map (neither A_B.map nor B_A.map), e.g.";
    for (std::size_t i = 0; i < miss.size() && i < 3; ++i) msg += " " + miss[i];
    throw InputError(msg);
  }
  if (out.empty()) throw InputError(options.maps_dir + ": no maps for split '" + options.split + "'");
  return out;
}

Evaluation evaluate_dataset(const DatasetEvalOptions& options, const EvalProgress& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  const Dataset ds = open_dataset(options.root);
  Evaluation ev;
  ev.label = options.label;
  ev.geodesic = to_string(options.geodesic.method);
  ev.root = options.root;
  ev.maps_dir = options.maps_dir;
  ev.split = options.split;
  ev.pairs = find_dataset_maps(options);

  std::map<std::string, std::vector<std::size_t>> by_target;
  for (std::size_t i = 0; i < ev.pairs.size(); ++i) by_target[ev.pairs[i].target].push_back(i);
  std::map<std::string, int> num_vertices;
  auto vertex_count = [&](const std::string& name) {
    auto it = num_vertices.find(name);
    if (it != num_vertices.end()) return it->second;
    MeshReport report;
    (void)read_mesh(ds.mesh_path(name), MeshCheckPolicy(), &report);
    return num_vertices[name] = report.input_vertices;
  };
  auto read_gt = [&](const std::string& name, bool sym, int nv) {
    const std::string p = ds.vts_path(name, sym);
    if (p.empty())
      throw InputError(options.root + ": no ground truth for '" + name + "' (" +
                       (fs::path(options.root) / "corres" / (name + (sym ? ".sym.vts" : ".vts"))).string() +
                       " is missing)");
    return read_vts(p, nv);
  };

  // Over MPI ranks, the targets are shared out (target group g on rank g % R, whose oracle,
  // and so whose geodesic cache entries, no other rank touches); the ranks then exchange
  // their pairs' errors.
  std::vector<PairErrors> errors(ev.pairs.size());
  std::vector<char> mine(ev.pairs.size(), 0);
  int done = 0, mine_total = 0;  // progress counts this rank's pairs
  long group = -1;
  for (const auto& entry : by_target)
    if (mpi::owns(++group)) mine_total += static_cast<int>(entry.second.size());
  group = -1;
  for (const auto& [target, idx] : by_target) {
    if (!mpi::owns(++group)) continue;
    for (std::size_t i : idx) mine[i] = 1;
    // Maps and ground truth hold the files' vertex ids; the target's are turned into its
    // mesh's (a welded seam), where the geodesics are.
    MeshReport report2;
    const Mesh m2 = normalize_unit_area(read_mesh(ds.mesh_path(target), MeshCheckPolicy(), &report2));
    const int n2 = num_vertices[target] = report2.input_vertices;
    const Eigen::VectorXi vts2 = to_mesh_ids(read_gt(target, false, n2), report2.input_to_vertex);
    std::vector<Eigen::VectorXi> maps(idx.size()), vts1(idx.size()), sym1(idx.size());
    std::vector<MapToEvaluate> batch(idx.size());
    for (std::size_t j = 0; j < idx.size(); ++j) {
      const EvaluatedPair& p = ev.pairs[idx[j]];
      const int n1 = vertex_count(p.source);
      maps[j] = to_mesh_ids(read_map(p.map_path, n1, n2), report2.input_to_vertex);
      vts1[j] = read_gt(p.source, false, n1);
      if (vts1[j].size() != vts2.size())
        throw InputError(ds.vts_path(p.source) + ": has " + std::to_string(vts1[j].size()) + " lines but " +
                         ds.vts_path(target) + " has " + std::to_string(vts2.size()));
      if (!ds.vts_path(p.source, true).empty()) {
        sym1[j] = read_gt(p.source, true, n1);
        if (sym1[j].size() != vts1[j].size())
          throw InputError(ds.vts_path(p.source, true) + ": has " + std::to_string(sym1[j].size()) + " lines but " +
                           ds.vts_path(p.source) + " has " + std::to_string(vts1[j].size()));
      }
      batch[j] = {&maps[j], &vts1[j], &vts2, sym1[j].size() ? &sym1[j] : nullptr};
    }
    std::unique_ptr<GeodesicOracle> oracle_ptr;
    try {
      oracle_ptr = std::make_unique<GeodesicOracle>(m2, options.geodesic);
    } catch (const InputError& e) {
      throw InputError(ds.mesh_path(target) + ": " + e.what());
    }
    GeodesicOracle& oracle = *oracle_ptr;
    const std::vector<PairErrors> r = evaluate_maps(batch, oracle);
    for (std::size_t j = 0; j < idx.size(); ++j) errors[idx[j]] = r[j];
    const GeodesicOracleStats& s = oracle.stats();
    ev.oracle += s;
    done += static_cast<int>(idx.size());
    if (progress)
      progress(done, mine_total,
               mpi::where() + (mpi::size() > 1 ? ": " : "") + target + ": " + std::to_string(idx.size()) + " maps, " +
                   std::to_string(s.rows_computed) + " rows computed, " + std::to_string(s.rows_loaded) + " loaded, " +
                   std::to_string(s.local_groups) + " local groups, " + format_number(s.seconds, "%.2f") + " s");
  }
  if (mpi::size() > 1) exchange_errors(errors, mine, ev.oracle);
  for (std::size_t i = 0; i < ev.pairs.size(); ++i) {
    EvaluatedPair& p = ev.pairs[i];
    p.lines = static_cast<int>(errors[i].errors.size());
    p.mean = errors[i].mean;
    p.has_sym = errors[i].has_sym();
    p.mean_sym = errors[i].mean_sym;
  }
  summarize(ev, errors);
  ev.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return ev;
}

void write_evaluation_json(const std::string& path, const Evaluation& ev) {
  nlohmann::json j;
  j["label"] = ev.label;
  j["geodesic"] = ev.geodesic;
  j["protocol"] =
      "mean over ground-truth lines of d_S2(T12(vts1[l]), vts2[l]) on the unit-area target (= / sqrt(area)); x100; "
      "symmetric: per line min with d_S2(T12(sym1[l]), vts2[l])";
  if (!ev.root.empty()) j["root"] = ev.root;
  if (!ev.maps_dir.empty()) j["maps"] = ev.maps_dir;
  if (!ev.split.empty()) j["split"] = ev.split;
  j["num_pairs"] = ev.pairs.size();
  j["mean_x100"] = 100 * ev.mean;
  j["mean_sym_x100"] = ev.has_sym ? nlohmann::json(100 * ev.mean_sym) : nlohmann::json(nullptr);
  nlohmann::json pairs = nlohmann::json::array();
  for (const auto& p : ev.pairs)
    pairs.push_back({{"source", p.source},
                     {"target", p.target},
                     {"map", p.map_path},
                     {"lines", p.lines},
                     {"mean_x100", 100 * p.mean},
                     {"mean_sym_x100", p.has_sym ? nlohmann::json(100 * p.mean_sym) : nlohmann::json(nullptr)}});
  j["pairs"] = pairs;
  j["curve"] = {{"thresholds", ev.curve.thresholds}, {"fraction", ev.curve.fraction}};
  if (ev.has_sym) j["curve"]["fraction_sym"] = ev.curve_sym.fraction;
  const auto& s = ev.oracle;
  j["oracle"] = {{"pairs", s.pairs},
                 {"trivial", s.trivial},
                 {"from_rows", s.from_rows},
                 {"from_local_cache", s.from_local_cache},
                 {"local_pairs", s.local_pairs},
                 {"local_groups", s.local_groups},
                 {"local_faces", s.local_faces},
                 {"rows_computed", s.rows_computed},
                 {"rows_loaded", s.rows_loaded},
                 {"heat_rows", s.heat_rows},
                 {"seconds", s.seconds},
                 {"seconds_local", s.seconds_local},
                 {"seconds_rows", s.seconds_rows}};
  j["seconds"] = ev.seconds;
  atomic_write_string(path, j.dump(2) + "\n");
}

void write_pairs_csv(const std::string& path, const Evaluation& ev) {
  std::ostringstream o;
  o << "source,target,lines,mean_x100,mean_sym_x100,map\n";
  for (const auto& p : ev.pairs)
    o << csv_field(p.source) << "," << csv_field(p.target) << "," << p.lines << ","
      << format_number(100 * p.mean, "%.10g") << ","
      << (p.has_sym ? format_number(100 * p.mean_sym, "%.10g") : std::string()) << "," << csv_field(p.map_path) << "\n";
  atomic_write_string(path, o.str());
}

}  // namespace gfm
