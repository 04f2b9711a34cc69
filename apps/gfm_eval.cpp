// gfm-eval: geodesic error of point maps (method.md, "Evaluation").
//   gfm-eval pair    --map M --source S --target T --source-vts A.vts --target-vts B.vts [...]
//   gfm-eval dataset --root FAUST_r --maps DIR [--split test] [...]
// Errors are measured on the unit-area target: e_l = d(T12(vts1[l]), vts2[l]) / sqrt(area);
// reported as mean x100, plus the symmetry-tolerant variant when .sym.vts is available.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <memory>

#include "app_common.h"
#include "gfm/data/correspondence.h"
#include "gfm/eval/evaluate.h"
#include "gfm/eval/geodesic.h"

using namespace gfm;

namespace {

struct Outputs {
  std::string json, csv, svg, pairs_csv, label = "ours", title = "Cumulative geodesic error";
  std::vector<std::string> compare;  // LABEL=FILE.csv or FILE.csv
};

std::string x100(double v, bool ok = true) {
  if (!ok) return "n/a";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", 100 * v);
  return buf;
}

void print_pair(const EvaluatedPair& p) {
  std::printf("%-24s -> %-24s lines %6d  mean x100 %8s  sym x100 %8s\n", p.source.c_str(), p.target.c_str(), p.lines,
              x100(p.mean).c_str(), x100(p.mean_sym, p.has_sym).c_str());
}

void write_outputs(const Outputs& o, const Evaluation& ev, const app::Log& log) {
  std::vector<Curve> curves = evaluation_curves(ev);
  std::vector<Curve> extra;
  for (const std::string& c : o.compare) {
    const auto eq = c.find('=');
    const std::string file = eq == std::string::npos ? c : c.substr(eq + 1);
    std::vector<Curve> read = read_curves_csv(file);
    if (eq != std::string::npos) {
      read.resize(1);
      read[0].label = c.substr(0, eq);
    }
    extra.insert(extra.end(), read.begin(), read.end());
  }
  // All outputs are staged, then renamed into place together: a failure leaves no file changed.
  StagedOutputs outputs;
  std::vector<std::string> written;
  auto stage = [&](const std::string& path, const std::function<void(const std::string&)>& write) {
    if (path.empty()) return;
    outputs.stage(path, write);
    written.push_back(path);
  };
  std::vector<Curve> csv_curves = curves, svg_curves = curves;
  for (const Curve& c : extra) {
    svg_curves.push_back(c);
    if (c.thresholds == curves[0].thresholds)
      csv_curves.push_back(c);
    else if (!o.csv.empty())
      log("note: --compare curve '%s' has other thresholds; it is drawn in the SVG but not written to the CSV",
          c.label.c_str());
  }
  stage(o.csv, [&](const std::string& tmp) { write_curves_csv(tmp, csv_curves); });
  stage(o.svg, [&](const std::string& tmp) { write_curves_svg(tmp, svg_curves, o.title); });
  stage(o.pairs_csv, [&](const std::string& tmp) { write_pairs_csv(tmp, ev); });
  stage(o.json, [&](const std::string& tmp) { write_evaluation_json(tmp, ev); });
  outputs.commit();
  for (const std::string& w : written) log("wrote %s", w.c_str());
}

void print_summary(const Evaluation& ev) {
  std::printf("mean geodesic error x100: %s (symmetric: %s) over %d pairs\n", x100(ev.mean).c_str(),
              x100(ev.mean_sym, ev.has_sym).c_str(), static_cast<int>(ev.pairs.size()));
}

Eigen::VectorXi read_gt(const std::string& path, int nv) { return read_vts(path, nv); }

std::string clock(double seconds) {
  const long s = static_cast<long>(seconds + 0.5);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%ld:%02ld:%02ld", s / 3600, (s / 60) % 60, s % 60);
  return buf;
}

// The tool: the options of both subcommands, the checks and the oracle's options they give,
// then one pair or a dataset's maps.
struct EvalTool {
  app::Log log{"gfm-eval"};
  int threads = 0;
  std::string geodesic = "exact", cache_dir = default_cache_dir();
  bool no_cache = false;
  GeodesicOracleOptions gopt;
  Outputs out;
  std::string map_path, source, target, source_vts, target_vts, source_sym;  // pair
  DatasetEvalOptions dopt;                                                   // dataset
  CLI::App* pair = nullptr;
  CLI::App* dataset = nullptr;

  void add_common(CLI::App* sub);  // options of both subcommands
  void add_pair(CLI::App& cli);
  void add_dataset(CLI::App& cli);
  void check_and_configure();  // the outputs against the inputs, the oracle's options
  Evaluation evaluate_pair();
  Evaluation evaluate_folder();
};

void EvalTool::add_common(CLI::App* sub) {
  sub->add_option("--geodesic", geodesic, "Geodesic distances: exact (CGAL shortest paths) or heat (approximate)")
      ->capture_default_str()
      ->check(CLI::IsMember(enum_names<GeodesicMethod>()));
  sub->add_option("--cache-dir", cache_dir, "Folder for cached exact geodesics ($GFM_CACHE_DIR)")
      ->capture_default_str();
  sub->add_flag("--no-cache", no_cache, "Do not read or write cached geodesics");
  sub->add_option("--local-radius", gopt.local_radius,
                  "Pairs whose edge-path bound is below this (unit-area units) are solved on a local submesh")
      ->capture_default_str()
      ->check(app::non_negative);
  sub->add_option("--json", out.json, "Write a JSON summary (means x100, per-pair rows, curves)");
  sub->add_option("--csv", out.csv, "Write the cumulative curve(s) as CSV: threshold,LABEL[,LABEL (sym)]");
  sub->add_option("--svg", out.svg, "Write an SVG plot of the cumulative curve(s)");
  sub->add_option("--pairs-csv", out.pairs_csv, "Write per-pair rows as CSV");
  sub->add_option("--label", out.label, "Name of this method's curve in the CSV/SVG/JSON")->capture_default_str();
  sub->add_option("--title", out.title, "Title of the SVG plot")->capture_default_str();
  sub->add_option("--compare", out.compare,
                  "Also draw curves from an earlier --csv: LABEL=FILE.csv (its first curve, renamed) or FILE.csv "
                  "(all its curves); repeatable")
      ->check([](const std::string& s) {
        const auto eq = s.find('=');
        const std::string f = eq == std::string::npos ? s : s.substr(eq + 1);
        return std::filesystem::is_regular_file(f) ? std::string() : "file does not exist: " + f;
      });
  sub->add_option("--progress-seconds", gopt.progress_seconds,
                  "Seconds between progress lines of a long geodesic computation (local groups, full rows)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app::add_threads_option(*sub, threads);
  sub->add_flag("--quiet,-q", log.quiet, "No progress on stderr");
}

void EvalTool::add_pair(CLI::App& cli) {
  pair = cli.add_subcommand("pair", "Evaluate one map");
  pair->add_option("--map", map_path, "Point map: line i = 0-based target vertex of source vertex i")
      ->required()
      ->check(CLI::ExistingFile);
  pair->add_option("--source", source, "Source mesh")->required()->check(CLI::ExistingFile);
  pair->add_option("--target", target, "Target mesh (errors are measured on it)")->required()->check(CLI::ExistingFile);
  pair->add_option("--source-vts", source_vts, "Ground truth on the source (.vts, 1-based)")
      ->required()
      ->check(CLI::ExistingFile);
  pair->add_option("--target-vts", target_vts, "Ground truth on the target (.vts, 1-based)")
      ->required()
      ->check(CLI::ExistingFile);
  pair->add_option("--source-sym-vts", source_sym,
                   "Mirrored ground truth on the source (.sym.vts): adds the symmetric score")
      ->check(CLI::ExistingFile);
  add_common(pair);
}

void EvalTool::add_dataset(CLI::App& cli) {
  dataset = cli.add_subcommand("dataset", "Evaluate a folder of maps SOURCE_TARGET.map against a dataset");
  dataset->add_option("--root", dopt.root, "Dataset root (off/, corres/, splits/)")
      ->required()
      ->check(CLI::ExistingDirectory);
  dataset->add_option("--maps", dopt.maps_dir, "Folder of maps named SOURCE_TARGET.map")
      ->required()
      ->check(CLI::ExistingDirectory);
  dataset
      ->add_option("--split", dopt.split,
                   "Evaluate the split's unordered pairs (A_B.map or B_A.map must exist); default: every .map found")
      ->check(CLI::IsMember({"train", "test", "all"}));
  dataset->add_flag("--allow-missing", dopt.allow_missing, "With --split: skip pairs that have no map");
  add_common(dataset);
}

void EvalTool::check_and_configure() {
  if (pair->parsed() && mpi::size() > 1)
    throw InputError("gfm-eval pair does not split its work over MPI ranks: run it as one process");
  {
    const std::vector<std::string> inputs = {map_path, source, target, source_vts, target_vts, source_sym};
    for (const auto& [file, what] : std::vector<std::pair<std::string, const char*>>{{out.json, "JSON summary"},
                                                                                     {out.csv, "curve CSV"},
                                                                                     {out.svg, "SVG plot"},
                                                                                     {out.pairs_csv, "per-pair CSV"}})
      app::require_not_an_input(file, what, inputs);
  }
  gopt.method = geodesic_method_from_string(geodesic);
  gopt.cache_dir = no_cache ? std::string() : cache_dir;
  gopt.threads = threads;
  if (!log.quiet)
    gopt.progress = [this](const std::string& stage, long done, long total, double seconds) {
      const double rate = done / std::max(seconds, 1e-9);
      log("%s %ld/%ld  %.2f/s  ETA %s", stage.c_str(), done, total, rate,
          clock(static_cast<double>(total - done) / std::max(rate, 1e-9)).c_str());
    };
}

Evaluation EvalTool::evaluate_pair() {
  Evaluation ev;
  // Maps and ground truth hold the files' vertex ids; the target's are turned into its mesh's
  // (a welded seam), where the geodesics are.
  MeshReport r1, r2;
  (void)read_mesh(source, MeshCheckPolicy(), &r1);
  log("reading %s", target.c_str());
  const Mesh m2 = normalize_unit_area(read_mesh(target, MeshCheckPolicy(), &r2));
  const int n1 = r1.input_vertices, n2 = r2.input_vertices;
  const Eigen::VectorXi T12 = to_mesh_ids(read_map(map_path, n1, n2), r2.input_to_vertex);
  const Eigen::VectorXi vts1 = read_gt(source_vts, n1), vts2 = to_mesh_ids(read_gt(target_vts, n2), r2.input_to_vertex);
  if (vts1.size() != vts2.size())
    throw InputError(source_vts + ": has " + std::to_string(vts1.size()) + " lines but " + target_vts + " has " +
                     std::to_string(vts2.size()));
  Eigen::VectorXi sym1;
  if (!source_sym.empty()) {
    sym1 = read_gt(source_sym, n1);
    if (sym1.size() != vts1.size())
      throw InputError(source_sym + ": has " + std::to_string(sym1.size()) + " lines but " + source_vts + " has " +
                       std::to_string(vts1.size()));
  }
  std::unique_ptr<GeodesicOracle> oracle_ptr;
  try {
    oracle_ptr = std::make_unique<GeodesicOracle>(m2, gopt);
  } catch (const InputError& e) {
    throw InputError(target + ": " + e.what());
  }
  GeodesicOracle& oracle = *oracle_ptr;
  log("%s geodesics for %d lines%s", geodesic.c_str(), static_cast<int>(vts1.size()),
      sym1.size() ? " (+ symmetric)" : "");
  const PairErrors r = evaluate_map(T12, vts1, vts2, oracle, sym1);
  const GeodesicOracleStats& s = oracle.stats();
  log("oracle: %.2f s (local %.2f s, rows %.2f s); %ld rows computed, %ld loaded, %ld local groups (%ld pairs), "
      "%ld trivial, %ld cached local, %ld heat rows",
      s.seconds, s.seconds_local, s.seconds_rows, s.rows_computed, s.rows_loaded, s.local_groups, s.local_pairs,
      s.trivial, s.from_local_cache, s.heat_rows);
  ev.label = out.label;
  ev.geodesic = geodesic;
  ev.oracle = s;
  EvaluatedPair p;
  p.source = std::filesystem::path(source).stem().string();
  p.target = std::filesystem::path(target).stem().string();
  p.map_path = map_path;
  p.lines = static_cast<int>(r.errors.size());
  p.mean = r.mean;
  p.mean_sym = r.mean_sym;
  p.has_sym = r.has_sym();
  ev.pairs.push_back(p);
  summarize(ev, {r});
  ev.seconds = s.seconds;
  return ev;
}

Evaluation EvalTool::evaluate_folder() {
  dopt.label = out.label;
  dopt.geodesic = gopt;
  Evaluation ev = evaluate_dataset(
      dopt, [&](int done, int total, const std::string& msg) { log("%d/%d maps: %s", done, total, msg.c_str()); });
  const GeodesicOracleStats& s = ev.oracle;
  if (mpi::rank() == 0)
    log("oracle%s: %.2f s (local %.2f s, rows %.2f s); %ld rows computed, %ld loaded, %ld local groups (%ld "
        "pairs), %ld trivial, %ld cached local, %ld heat rows",
        mpi::size() > 1 ? " (summed over the ranks)" : "", s.seconds, s.seconds_local, s.seconds_rows, s.rows_computed,
        s.rows_loaded, s.local_groups, s.local_pairs, s.trivial, s.from_local_cache, s.heat_rows);
  return ev;
}

}  // namespace

int main(int argc, char** argv) {
  return app::run_main("gfm-eval", [&]() -> int {
    app::start_mpi(argc, argv, "gfm-eval", true);
    CLI::App cli{
        "Geodesic error of point maps (Kim et al. 2011 protocol): for each ground-truth line l, "
        "d(T12(vts1[l]), vts2[l]) on the unit-area target (so already divided by sqrt(area)); mean x100 as in the "
        "paper's tables, the symmetry-tolerant variant (per line the min with the mirrored ground truth of "
        ".sym.vts), and the cumulative curve for thresholds 0..0.25."};
    cli.get_formatter()->column_width(40);
    cli.require_subcommand(1);
    EvalTool tool;
    tool.add_pair(cli);
    tool.add_dataset(cli);
    try {
      cli.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app::cli_exit(cli, e);
    }
    app::apply_threads(tool.threads);
    tool.check_and_configure();
    app::remove_orphans(tool.log, {tool.gopt.cache_dir});

    // Over MPI ranks only the dataset mode splits its work (by target shape); rank 0 alone
    // prints and writes the results.
    const Evaluation ev = tool.pair->parsed() ? tool.evaluate_pair() : tool.evaluate_folder();
    if (mpi::rank() != 0) return 0;
    for (const auto& p : ev.pairs) print_pair(p);
    write_outputs(tool.out, ev, tool.log);
    print_summary(ev);
    return 0;
  });
}
