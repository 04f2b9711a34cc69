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
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "gfm/mesh/mesh.h"

namespace gfm {
namespace {

namespace fs = std::filesystem;

void check_indices(const Eigen::VectorXi& v, int n, const char* what) {
  for (Eigen::Index i = 0; i < v.size(); ++i)
    if (v(i) < 0 || v(i) >= n)
      throw std::invalid_argument(std::string("evaluate: ") + what + "[" + std::to_string(i) + "] = " +
                                  std::to_string(v(i)) + " out of range [0, " + std::to_string(n) + ")");
}

double mean_of(const Eigen::VectorXd& e) { return e.size() ? e.mean() : 0.0; }

std::string fmt(double x, const char* f = "%.6g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, x);
  return buf;
}

std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '&': o += "&amp;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string o = "\"";
  for (char c : s) o += c == '"' ? std::string("\"\"") : std::string(1, c);
  return o + "\"";
}

}  // namespace

std::vector<PairErrors> evaluate_maps(const std::vector<MapToEvaluate>& maps, GeodesicOracle& target) {
  const int n2 = target.mesh().num_vertices();
  Eigen::Index total = 0;
  for (const auto& m : maps) {
    if (!m.T12 || !m.vts1 || !m.vts2) throw std::invalid_argument("evaluate: map, vts1 and vts2 are required");
    if (m.vts1->size() != m.vts2->size())
      throw std::invalid_argument("evaluate: vts1 has " + std::to_string(m.vts1->size()) + " lines, vts2 " +
                                  std::to_string(m.vts2->size()));
    if (m.sym1 && m.sym1->size() > 0 && m.sym1->size() != m.vts1->size())
      throw std::invalid_argument("evaluate: sym1 has " + std::to_string(m.sym1->size()) + " lines, vts1 " +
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
    const Eigen::VectorXd ds = target.distances(Eigen::Map<const Eigen::VectorXi>(qa.data(), static_cast<Eigen::Index>(qa.size())),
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

Curve cumulative_curve(const Eigen::VectorXd& errors, const std::string& label, double max_threshold, int count) {
  if (count < 2) throw std::invalid_argument("cumulative_curve: count must be >= 2");
  if (!(max_threshold > 0)) throw std::invalid_argument("cumulative_curve: max_threshold must be > 0");
  std::vector<double> e(errors.data(), errors.data() + errors.size());
  std::sort(e.begin(), e.end());
  Curve c;
  c.label = label;
  for (int i = 0; i < count; ++i) {
    const double t = max_threshold * i / (count - 1);
    c.thresholds.push_back(t);
    const auto n_le = std::upper_bound(e.begin(), e.end(), t) - e.begin();
    c.fraction.push_back(e.empty() ? 0.0 : static_cast<double>(n_le) / static_cast<double>(e.size()));
  }
  return c;
}

void write_curves_csv(const std::string& path, const std::vector<Curve>& curves) {
  if (curves.empty()) throw std::invalid_argument("write_curves_csv: no curves");
  for (const auto& c : curves)
    if (c.thresholds != curves[0].thresholds || c.fraction.size() != c.thresholds.size())
      throw std::invalid_argument("write_curves_csv: curves do not share their thresholds");
  std::ostringstream o;
  o << "threshold";
  for (const auto& c : curves) o << "," << csv_field(c.label);
  o << "\n";
  for (std::size_t i = 0; i < curves[0].thresholds.size(); ++i) {
    o << fmt(curves[0].thresholds[i], "%.10g");
    for (const auto& c : curves) o << "," << fmt(c.fraction[i], "%.10g");
    o << "\n";
  }
  atomic_write_string(path, o.str());
}

std::vector<Curve> read_curves_csv(const std::string& path) {
  std::istringstream in(read_file_bytes(path));
  std::string line;
  if (!std::getline(in, line)) throw InputError(path + ": empty file (expected a curve CSV)");
  auto split = [](const std::string& s) {
    std::vector<std::string> f;
    std::string cur;
    bool quoted = false;
    for (std::size_t i = 0; i < s.size(); ++i) {
      const char c = s[i];
      if (quoted) {
        if (c == '"' && i + 1 < s.size() && s[i + 1] == '"') cur += '"', ++i;
        else if (c == '"') quoted = false;
        else cur += c;
      } else if (c == '"') quoted = true;
      else if (c == ',') f.push_back(cur), cur.clear();
      else if (c != '\r') cur += c;
    }
    f.push_back(cur);
    return f;
  };
  const auto header = split(line);
  if (header.size() < 2 || header[0] != "threshold")
    throw InputError(path + ":1: expected a header 'threshold,LABEL,...'");
  std::vector<Curve> curves(header.size() - 1);
  for (std::size_t j = 1; j < header.size(); ++j) curves[j - 1].label = header[j];
  int lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line == "\r") continue;
    const auto f = split(line);
    if (f.size() != header.size())
      throw InputError(path + ":" + std::to_string(lineno) + ": has " + std::to_string(f.size()) + " fields, expected " +
                       std::to_string(header.size()));
    std::vector<double> v;
    for (const auto& s : f) {
      char* end = nullptr;
      const double x = std::strtod(s.c_str(), &end);
      if (s.empty() || *end != '\0') throw InputError(path + ":" + std::to_string(lineno) + ": '" + s + "' is not a number");
      v.push_back(x);
    }
    for (std::size_t j = 1; j < v.size(); ++j) {
      curves[j - 1].thresholds.push_back(v[0]);
      curves[j - 1].fraction.push_back(v[j]);
    }
  }
  if (curves[0].thresholds.empty()) throw InputError(path + ": no rows");
  return curves;
}

void write_curves_svg(const std::string& path, const std::vector<Curve>& curves, const std::string& title) {
  if (curves.empty()) throw std::invalid_argument("write_curves_svg: no curves");
  const double W = 640, H = 480, left = 70, right = 20, top = 40, bottom = 60;
  const double pw = W - left - right, ph = H - top - bottom;
  double xmax = 0;
  for (const auto& c : curves)
    for (double t : c.thresholds) xmax = std::max(xmax, t);
  if (!(xmax > 0)) xmax = 0.25;
  auto X = [&](double t) { return left + pw * t / xmax; };
  auto Y = [&](double f) { return top + ph * (1 - f); };
  static const char* colors[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"};
  std::ostringstream o;
  o << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W
    << " " << H << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << W / 2 << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">" << xml_escape(title) << "</text>\n";
  // Grid and ticks.
  const int nx = 5, ny = 5;
  for (int i = 0; i <= nx; ++i) {
    const double t = xmax * i / nx, x = X(t);
    o << "<line x1=\"" << fmt(x) << "\" y1=\"" << top << "\" x2=\"" << fmt(x) << "\" y2=\"" << top + ph
      << "\" stroke=\"#e0e0e0\"/>\n"
      << "<text x=\"" << fmt(x) << "\" y=\"" << top + ph + 18 << "\" text-anchor=\"middle\">" << fmt(t, "%.3g")
      << "</text>\n";
  }
  for (int i = 0; i <= ny; ++i) {
    const double f = 1.0 * i / ny, y = Y(f);
    o << "<line x1=\"" << left << "\" y1=\"" << fmt(y) << "\" x2=\"" << left + pw << "\" y2=\"" << fmt(y)
      << "\" stroke=\"#e0e0e0\"/>\n"
      << "<text x=\"" << left - 8 << "\" y=\"" << fmt(y + 4) << "\" text-anchor=\"end\">" << fmt(f, "%.1f")
      << "</text>\n";
  }
  o << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << pw << "\" height=\"" << ph
    << "\" fill=\"none\" stroke=\"black\"/>\n"
    << "<text x=\"" << left + pw / 2 << "\" y=\"" << H - 18
    << "\" text-anchor=\"middle\">geodesic error (fraction of sqrt(area))</text>\n"
    << "<text x=\"18\" y=\"" << top + ph / 2 << "\" text-anchor=\"middle\" transform=\"rotate(-90 18 " << top + ph / 2
    << ")\">fraction of correspondences</text>\n";
  for (std::size_t c = 0; c < curves.size(); ++c) {
    o << "<polyline fill=\"none\" stroke-width=\"2\" stroke=\"" << colors[c % 8] << "\" points=\"";
    for (std::size_t i = 0; i < curves[c].thresholds.size() && i < curves[c].fraction.size(); ++i)
      o << (i ? " " : "") << fmt(X(curves[c].thresholds[i])) << "," << fmt(Y(curves[c].fraction[i]));
    o << "\"><title>" << xml_escape(curves[c].label) << "</title></polyline>\n";
  }
  // Legend, bottom right (the curves rise from the bottom left).
  const double lx = left + pw - 200, ly0 = top + ph - 14 - 20.0 * static_cast<double>(curves.size());
  o << "<rect x=\"" << lx - 8 << "\" y=\"" << ly0 - 6 << "\" width=\"200\" height=\"" << 20 * curves.size() + 8
    << "\" fill=\"white\" stroke=\"#999\"/>\n";
  for (std::size_t c = 0; c < curves.size(); ++c) {
    const double ly = ly0 + 20.0 * static_cast<double>(c) + 8;
    o << "<line x1=\"" << lx << "\" y1=\"" << ly << "\" x2=\"" << lx + 24 << "\" y2=\"" << ly << "\" stroke=\""
      << colors[c % 8] << "\" stroke-width=\"2\"/>\n"
      << "<text x=\"" << lx + 30 << "\" y=\"" << ly + 4 << "\">" << xml_escape(curves[c].label) << "</text>\n";
  }
  o << "</svg>\n";
  atomic_write_string(path, o.str());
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
      if (e.is_regular_file() && e.path().extension() == ".map") files.push_back(e.path());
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
    const fs::path ab = fs::path(options.maps_dir) / (a + "_" + b + ".map"), ba = fs::path(options.maps_dir) / (b + "_" + a + ".map");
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
    return num_vertices[name] = read_mesh(ds.mesh_path(name)).num_vertices();
  };
  auto read_gt = [&](const std::string& name, bool sym, int nv) {
    const std::string p = ds.vts_path(name, sym);
    if (p.empty())
      throw InputError(options.root + ": no ground truth for '" + name + "' (" +
                       (fs::path(options.root) / "corres" / (name + (sym ? ".sym.vts" : ".vts"))).string() + " is missing)");
    return read_vts(p, nv);
  };

  std::vector<PairErrors> errors(ev.pairs.size());
  int done = 0;
  for (const auto& [target, idx] : by_target) {
    const Mesh m2 = normalize_unit_area(read_mesh(ds.mesh_path(target)));
    num_vertices[target] = m2.num_vertices();
    const Eigen::VectorXi vts2 = read_gt(target, false, m2.num_vertices());
    std::vector<Eigen::VectorXi> maps(idx.size()), vts1(idx.size()), sym1(idx.size());
    std::vector<MapToEvaluate> batch(idx.size());
    for (std::size_t j = 0; j < idx.size(); ++j) {
      const EvaluatedPair& p = ev.pairs[idx[j]];
      const int n1 = vertex_count(p.source);
      maps[j] = read_map(p.map_path, n1, m2.num_vertices());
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
    for (std::size_t j = 0; j < idx.size(); ++j) {
      EvaluatedPair& p = ev.pairs[idx[j]];
      errors[idx[j]] = r[j];
      p.lines = static_cast<int>(r[j].errors.size());
      p.mean = r[j].mean;
      p.has_sym = r[j].has_sym();
      p.mean_sym = r[j].mean_sym;
    }
    const GeodesicOracleStats& s = oracle.stats();
    ev.oracle += s;
    done += static_cast<int>(idx.size());
    if (progress)
      progress(done, static_cast<int>(ev.pairs.size()),
               target + ": " + std::to_string(idx.size()) + " maps, " + std::to_string(s.rows_computed) + " rows computed, " +
                   std::to_string(s.rows_loaded) + " loaded, " + std::to_string(s.local_groups) + " local groups, " +
                   fmt(s.seconds, "%.2f") + " s");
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
    o << csv_field(p.source) << "," << csv_field(p.target) << "," << p.lines << "," << fmt(100 * p.mean, "%.10g") << ","
      << (p.has_sym ? fmt(100 * p.mean_sym, "%.10g") : std::string()) << "," << csv_field(p.map_path) << "\n";
  atomic_write_string(path, o.str());
}

}  // namespace gfm
