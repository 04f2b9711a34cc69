// gfm-match SOURCE TARGET OUTPUT: dense correspondence between two meshes.
// OUTPUT gets, for each source vertex (line i = vertex i), the 0-based index of its match
// on the target. Without --model: the automatic pipeline; with it: the learned one.
// Batch mode (--dataset ROOT with --split or --pairs, and --out-dir): one map per pair,
// named SOURCE_TARGET.map, each shape read and decomposed once.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <set>

#include "app_common.h"
#include "gfm/data/correspondence.h"
#include "gfm/data/dataset.h"
#include "gfm/match/learned.h"
#include "gfm/match/pipeline.h"
#include "gfm/match/refine.h"
#include "gfm/nn/geomfmaps.h"

using namespace gfm;

namespace {

// --zoomout-samples: "auto" or a count >= 0.
int parse_zoomout_samples(const std::string& text) {
  if (text == "auto") return kZoomOutAutoSamples;
  try {
    size_t used = 0;
    const long v = std::stol(text, &used);
    if (used == text.size() && v >= 0 && v <= 100000000) return static_cast<int>(v);
  } catch (const std::exception&) {
  }
  throw InputError("--zoomout-samples '" + text + "': expected auto, 0 (exact) or a sample count");
}

// The tool: its options (as parsed), their checks, the model and the shapes' options they
// give, then one pair or a batch of pairs.
struct MatchTool {
  std::string source, target, output, fmap_out, colors_prefix, zoom = "20:80:1", model_path, zoom_samples = "auto";
  std::string dataset_root, split, pairs_file, out_dir, up = "y", source_up, target_up;
  bool no_zoomout = false, resume = false;
  int threads = 0;
  BatchNormStatistics batch_norm = BatchNormStatistics::Shape;
  Extraction extract = Extraction::Fmap;
  AdaptOptions adapt;
  ShapeOptions shape_opt;
  MatchOptions match;
  app::ShapeCli shape_cli;
  app::Log log{"gfm-match"};
  CLI::Option* model_opt = nullptr;
  CLI::Option* zoom_opt = nullptr;
  std::unique_ptr<LearnedModel> model;
  int last_pct = -1;  // the single pair's ZoomOut progress

  bool batch() const { return !dataset_root.empty(); }
  void add_options(CLI::App& cli);
  void check_options() const;  // before any work: the modes, the outputs, the axes
  void prepare();              // the model and the shapes' options (the bases' sizes)
  ProgressFn progress();
  // The chosen extraction: what the model gives a shape (its coefficients or its vertex
  // features), and one pair from those, or from the shapes themselves (with this model or an
  // adapted copy).
  bool by_features() const { return extract == Extraction::Features; }
  Eigen::MatrixXd per_shape(const Shape& s) const {
    return by_features() ? model->vertex_features(s) : model->coefficients(s);
  }
  MatchResult learned_match(const Shape& s1, const Eigen::MatrixXd& X1, const Shape& s2, const Eigen::MatrixXd& X2,
                            const ProgressFn& report) const {
    return by_features() ? match_shapes_by_features(s1, X1, s2, X2, *model, match, report)
                         : match_shapes_with_model(s1, X1, s2, X2, *model, match, report);
  }
  MatchResult learned_match(const Shape& s1, const Shape& s2, const LearnedModel& m, const ProgressFn& report) const {
    return by_features() ? match_shapes_by_features(s1, s2, m, match, report)
                         : match_shapes_with_model(s1, s2, m, match, report);
  }
  void match_batch();
  void match_pair();
};

void MatchTool::add_options(CLI::App& cli) {
  cli.add_option("SOURCE", source, "Source mesh (.off, .obj, .ply, .stl)")->check(CLI::ExistingFile);
  cli.add_option("TARGET", target, "Target mesh")->check(CLI::ExistingFile);
  cli.add_option("OUTPUT", output, "Point map to write (one target index per source vertex)");
  model_opt = cli.add_option("--model", model_path,
                             "Trained model (gfm-train's model.gfm): learned functional map instead of descriptors")
                  ->check(CLI::ExistingFile);
  cli.add_option_function<std::string>(
         "--batch-norm", [this](const std::string& name) { batch_norm = enum_parse<BatchNormStatistics>(name); },
         "With --model, batch norm's statistics: each shape's own (shape) or the training population's "
         "that the model stores (population)")
      ->check(CLI::IsMember(enum_names<BatchNormStatistics>()))
      ->default_str(enum_name(batch_norm))
      ->needs(model_opt);
  cli.add_option_function<std::string>(
         "--extract", [this](const std::string& name) { extract = enum_parse<Extraction>(name); },
         "With --model, where the first point map comes from: the layer's functional map (fmap) or each "
         "source vertex's nearest target vertex in feature space (features); ZoomOut follows either unless "
         "--no-zoomout")
      ->check(CLI::IsMember(enum_names<Extraction>()))
      ->default_str(enum_name(extract))
      ->needs(model_opt);
  cli.add_option("--adapt", adapt.steps,
                 "With --model: adapt the model to each pair first, by N Adam steps on the unsupervised loss of "
                 "that pair alone (the model file is not changed; 0: off)")
      ->capture_default_str()
      ->check(CLI::Range(0, 10000))
      ->needs(model_opt);
  cli.add_option("--adapt-lr", adapt.lr, "Learning rate of --adapt's steps")
      ->capture_default_str()
      ->check(CLI::PositiveNumber)
      ->needs(model_opt);
  cli.add_option("--adapt-seed", adapt.seed, "Seed of --adapt's dropout masks (DiffusionNet)")
      ->capture_default_str()
      ->needs(model_opt);
  cli.add_option("--dataset", dataset_root, "Batch mode: dataset folder (FAUST_r layout)")
      ->check(CLI::ExistingDirectory);
  cli.add_option("--split", split, "Batch mode: all unordered pairs of this split (train, test, all)");
  cli.add_option("--pairs", pairs_file, "Batch mode: file of 'SOURCE TARGET' shape names, one pair per line")
      ->check(CLI::ExistingFile);
  cli.add_option("--out-dir", out_dir, "Batch mode: folder for the maps SOURCE_TARGET.map")
      ->check(CLI::ExistingDirectory);
  cli.add_flag("--resume", resume,
               "Batch mode: skip the pairs whose map is complete and newer than both meshes (and the model), as a "
               "run that was stopped leaves them");
  cli.add_option("--k", match.k, "Size of the descriptor functional map")
      ->capture_default_str()
      ->check(CLI::Range(2, 1000));
  cli.add_option_function<std::string>(
         "--descriptors", [this](const std::string& name) { match.descriptors = enum_parse<DescriptorType>(name); },
         "Descriptors: " + enum_name_list<DescriptorType>())
      ->default_str(enum_name(match.descriptors))
      ->check(CLI::IsMember(enum_names<DescriptorType>()));
  cli.add_option("--num-descriptors", match.num_descriptors, "Descriptors of each kind")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  cli.add_option("--descriptor-eigs", match.descriptor_eigs, "Eigenpairs the descriptors use (at most the stored ones)")
      ->capture_default_str()
      ->check(CLI::Range(2, 5000));
  cli.add_option("--lambda", match.lambda, "Weight of the Laplacian-commutativity term")
      ->capture_default_str()
      ->check(app::non_negative);
  cli.add_option(
         "--orient", match.orient,
         "Automatic pipeline: weight of the orientation-preserving term (0 = off), relative to the descriptors' "
         "(docs/method.md)")
      ->capture_default_str()
      ->check(app::non_negative);
  cli.add_option("--orient-descriptors", match.orient_descriptors,
                 "Descriptors whose orientation operators enter the term (evenly spaced)")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  zoom_opt = cli.add_option("--zoomout", zoom,
                            "ZoomOut schedule k0:k1:step (with --model the default is K:100:1, K the model's k)")
                 ->capture_default_str();
  cli.add_option("--zoomout-samples", zoom_samples,
                 "ZoomOut's iterations on N farthest-point samples of each shape, then one full-resolution point "
                 "map (docs/method.md); 0 = exact (every vertex at every step); auto = exact when both shapes have "
                 "at most " +
                     std::to_string(kZoomOutExactMaxVertices) + " vertices, else " +
                     std::to_string(kZoomOutDefaultSamples))
      ->capture_default_str();
  cli.add_flag("--no-zoomout", no_zoomout, "Skip ZoomOut (point map from the descriptor map)");
  cli.add_option("--fmap", fmap_out, "Also write the final functional map C21 (target -> source coefficients) as text");
  cli.add_option("--colors", colors_prefix,
                 "Also write PREFIX.source.ply and PREFIX.target.ply: the target coloured by position, the source "
                 "by the colour of its match");
  cli.add_option("--up", up,
                 "Up axis of the input shapes (x, y, z, -x, -y, -z): turned to +y before the model's features, "
                 "for a KPConv model, trained with rotations about y only (a DiffusionNet model on WKS or HKS "
                 "needs none)")
      ->capture_default_str();
  cli.add_option("--source-up", source_up, "Up axis of the source (single pair; default --up)");
  cli.add_option("--target-up", target_up, "Up axis of the target (single pair; default --up)");
  shape_cli.add(cli, shape_opt);
  app::add_threads_option(cli, threads);
  cli.add_flag("--quiet,-q", log.quiet, "No progress on stderr");
}

void MatchTool::check_options() const {
  if (batch()) {
    if (!source.empty()) throw InputError("give either SOURCE TARGET OUTPUT or --dataset (batch mode), not both");
    if (split.empty() == pairs_file.empty()) throw InputError("batch mode needs exactly one of --split and --pairs");
    if (out_dir.empty()) throw InputError("batch mode needs --out-dir");
    if (!fmap_out.empty() || !colors_prefix.empty()) throw InputError("--fmap and --colors are for a single pair");
    if (!source_up.empty() || !target_up.empty())
      throw InputError("--source-up and --target-up are for a single pair; use --up");
  } else if (resume) {
    throw InputError("--resume is for batch mode (--dataset)");
  } else if (source.empty() || target.empty() || output.empty()) {
    throw InputError("SOURCE, TARGET and OUTPUT are required (or --dataset for batch mode); see --help");
  } else if (mpi::size() > 1) {
    throw InputError("a single pair is matched by one process: run it without mpirun (batch mode splits over ranks)");
  }
  app::require_output_folder(output, "point map");
  {
    const std::vector<std::string> inputs = {source, target, model_path, pairs_file};
    app::require_not_an_input(output, "point map", inputs);
    app::require_not_an_input(fmap_out, "functional map", inputs);
    if (!colors_prefix.empty()) {
      app::require_not_an_input(colors_prefix + ".source.ply", "coloured source", inputs);
      app::require_not_an_input(colors_prefix + ".target.ply", "coloured target", inputs);
    }
    if (!output.empty() && !fmap_out.empty() && std::filesystem::path(output) == std::filesystem::path(fmap_out))
      throw InputError(output + ": given as both the point map and the functional map");
  }
  app::require_output_folder(fmap_out, "functional map");
  app::require_output_folder(colors_prefix + ".source.ply", "coloured meshes");
}

void MatchTool::prepare() {
  shape_cli.finish(shape_opt);
  if (source_up.empty()) source_up = up;
  if (target_up.empty()) target_up = up;
  for (const std::string* axis : {&up, &source_up, &target_up}) rotation_to_y_up(*axis);  // reject bad axes early
  match.zoomout = !no_zoomout;
  match.zoomout_samples = parse_zoomout_samples(zoom_samples);
  if (match.zoomout) {
    match.schedule = parse_zoomout_schedule(zoom);
    shape_opt.k = std::max(shape_opt.k, match.schedule.k1);
  }
  shape_opt.k = std::max(shape_opt.k, match.k);
  if (!model_path.empty()) {
    model = std::make_unique<LearnedModel>(model_path);
    model->use_statistics(batch_norm);
    shape_opt.k = std::max(shape_opt.k, model->config().eigs_needed());
    if (match.zoomout && zoom_opt->count() == 0) {
      match.schedule = ZoomOutSchedule{model->k(), std::max(100, model->k()), 1};
      shape_opt.k = std::max(shape_opt.k, match.schedule.k1);
    }
    const nn::GeomFmapsConfig& mc = model->config();
    if (mc.kpconv())
      log("model %s: KPConv, k = %d, widths %zu levels", model_path.c_str(), model->k(), mc.network.widths.size());
    else
      log("model %s: DiffusionNet on %s, k = %d, %d blocks of %d channels", model_path.c_str(),
          enum_name(mc.diffusion.input), model->k(), mc.diffusion.blocks, mc.diffusion.width);
  }
  validate_zoomout_samples(match);
}

ProgressFn MatchTool::progress() {
  return [this](const std::string& stage, int done, int total) {
    if (stage != "zoomout") {
      if (!batch()) log("%s", stage.c_str());
      return;
    }
    if (batch()) return;
    const int pct = total > 0 ? 100 * done / total : 100;
    if (pct / 25 != last_pct / 25 || done == total) {
      log("zoomout %s: %d/%d", match.schedule.to_string().c_str(), done, total);
      last_pct = pct;
    }
  };
}

// Batch mode: every pair of a split or a list, each shape read and decomposed once; pair i on
// rank i % R.
void MatchTool::match_batch() {
  const ProgressFn report = progress();
  const Dataset ds = open_dataset(dataset_root);
  const auto pairs = split.empty() ? read_pair_list(pairs_file) : unordered_pairs(ds.split(split));
  if (pairs.empty()) throw InputError("batch mode: no pairs to match");
  for (const auto& [a, b] : pairs) (void)ds.mesh_path(a), (void)ds.mesh_path(b);  // every mesh exists, before any work
  // Two pairs may not write one file: SOURCE_TARGET.map is ambiguous when names hold '_'
  // ((a, b_c) and (a_b, c) are both a_b_c.map). Refused before any work.
  std::map<std::string, std::pair<std::string, std::string>> written;
  for (const auto& [a, b] : pairs) {
    const auto [it, fresh] = written.emplace(a + "_" + b + ".map", std::make_pair(a, b));
    if (!fresh && it->second != std::make_pair(a, b))
      throw InputError("batch mode: the pairs (" + it->second.first + ", " + it->second.second + ") and (" + a + ", " +
                       b + ") would both write " + it->first + " in " + out_dir +
                       "; rename a shape or match one of the pairs on its own");
  }
  std::map<std::string, Shape> shapes;
  std::map<std::string, Eigen::MatrixXd> coeffs;  // the model's per shape: coefficients or vertex features
  auto get = [&](const std::string& name) -> const Shape& {
    auto it = shapes.find(name);
    if (it == shapes.end()) {
      it = shapes.emplace(name, load_shape(ds.mesh_path(name), shape_opt)).first;
      turn_up(it->second, up);
      app::report_boundary(log, name.c_str(), it->second);
      if (model && adapt.steps == 0) coeffs[name] = per_shape(it->second);
    }
    return it->second;
  };
  const std::string rank = mpi::size() > 1 ? mpi::where() + ": " : "";
  if (mpi::rank() == 0)
    log("batch: %zu pairs from %s%s", pairs.size(), dataset_root.c_str(),
        mpi::size() > 1 ? (" over " + std::to_string(mpi::size()) + " MPI ranks").c_str() : "");
  if (mpi::size() > 1 && !shape_opt.cache_dir.empty()) {
    // The bases first, each shape's on one rank only, into the shared cache: no two ranks
    // compute or write the same entry. The pairs then read them from the cache.
    // A shape that one of this rank's pairs uses is kept, not read back from the cache.
    std::vector<std::string> names;
    std::set<std::string> used_here;
    for (size_t i = 0; i < pairs.size(); ++i)
      for (const std::string& n : {pairs[i].first, pairs[i].second}) {
        if (std::find(names.begin(), names.end(), n) == names.end()) names.push_back(n);
        if (mpi::owns(static_cast<long>(i))) used_here.insert(n);
      }
    for (size_t j = 0; j < names.size(); ++j) {
      if (!mpi::owns(static_cast<long>(j))) continue;
      if (used_here.count(names[j]))
        (void)get(names[j]);
      else
        (void)load_shape(ds.mesh_path(names[j]), shape_opt);
    }
    mpi::barrier();
  }
  // --resume: a map is finished when it is newer than its inputs and reads back whole (a line
  // for every vertex of the source's file, each a vertex of the target's).
  std::map<std::string, int> file_vertices;
  auto vertices_of = [&](const std::string& name) {
    auto it = file_vertices.find(name);
    if (it != file_vertices.end()) return it->second;
    MeshReport mesh_report;
    (void)read_mesh(ds.mesh_path(name), shape_opt.policy, &mesh_report);
    return file_vertices[name] = mesh_report.input_vertices;
  };
  auto finished = [&](const std::string& a, const std::string& b, const std::string& map) {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::file_time_type map_time = fs::last_write_time(map, ec);
    if (ec) return false;
    for (const std::string& input : {ds.mesh_path(a), ds.mesh_path(b), model_path})
      if (!input.empty() && !(fs::last_write_time(input, ec) < map_time && !ec)) return false;
    try {
      (void)read_map(map, vertices_of(a), vertices_of(b));
      return true;
    } catch (const InputError&) {
      return false;
    }
  };
  long skipped = 0;
  // Pair i is matched on rank i % R; each map is the one a single process writes.
  for (size_t i = 0; i < pairs.size(); ++i) {
    if (!mpi::owns(static_cast<long>(i))) continue;
    const auto& [a, b] = pairs[i];
    const std::string map_path = (std::filesystem::path(out_dir) / (a + "_" + b + ".map")).string();
    if (resume && finished(a, b, map_path)) {
      ++skipped;
      continue;
    }
    const Shape& s1 = get(a);
    const Shape& s2 = get(b);
    app::warn_partial_pair(s1, s2);
    MatchResult r;
    if (model && adapt.steps > 0) {  // each pair its own weights
      r = learned_match(s1, s2, model->adapted(s1, s2, adapt), report);
    } else if (model) {
      r = learned_match(s1, coeffs[a], s2, coeffs[b], report);
    } else {
      r = match_shapes(s1, s2, match, report);
    }
    write_map(map_path, map_to_input_ids(r.T12, s1.input_to_vertex, s2.input_to_vertex));
    log("%s%zu/%zu %s -> %s", rank.c_str(), i + 1, pairs.size(), a.c_str(), b.c_str());
  }
  if (resume) {  // every rank's count (all take part)
    std::vector<double> count{static_cast<double>(skipped)};
    mpi::sum_in_place(count);
    skipped = static_cast<long>(count[0]);
  }
  mpi::barrier();
  if (mpi::rank() == 0) {
    if (resume) log("--resume: %ld of %zu maps were finished already and kept", skipped, pairs.size());
    log("wrote %zu maps to %s", pairs.size() - static_cast<std::size_t>(skipped), out_dir.c_str());
  }
}

void MatchTool::match_pair() {
  const ProgressFn report = progress();
  log("reading %s", source.c_str());
  Shape s1 = load_shape(source, shape_opt);
  turn_up(s1, source_up);
  log("source: %d vertices, basis of %d %s", s1.num_vertices(), s1.basis.size(),
      s1.basis_from_cache ? "(cached)" : "computed");
  log("reading %s", target.c_str());
  Shape s2 = load_shape(target, shape_opt);
  turn_up(s2, target_up);
  log("target: %d vertices, basis of %d %s", s2.num_vertices(), s2.basis.size(),
      s2.basis_from_cache ? "(cached)" : "computed");
  app::report_boundary(log, "source", s1);
  app::report_boundary(log, "target", s2);
  app::warn_partial_pair(s1, s2);
  std::optional<LearnedModel> adapted;
  if (model && adapt.steps > 0) {
    log("adapting the model to the pair: %d steps", adapt.steps);
    const auto t0 = std::chrono::steady_clock::now();
    AdaptReport ar;
    adapted.emplace(model->adapted(s1, s2, adapt, &ar));
    log("adapted in %.2fs: unsupervised loss %.6g -> %.6g",
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), ar.loss_before, ar.loss_after);
  }
  const LearnedModel* use = adapted ? &*adapted : model.get();
  const MatchResult r = use ? learned_match(s1, s2, *use, report) : match_shapes(s1, s2, match, report);
  const std::string refinement = !match.zoomout ? "no ZoomOut"
                                 : r.zoomout_samples == 0
                                     ? "ZoomOut exact"
                                     : "ZoomOut on " + std::to_string(r.zoomout_samples) + " samples";
  log("%s %.2fs, %s %.3fs, refinement %.2fs (%s)", model ? "learned features" : "descriptors", r.seconds_descriptors,
      model && by_features() ? "feature point map" : "functional map", r.seconds_fmap, r.seconds_zoomout,
      refinement.c_str());
  if (r.faces_reoriented > 0)
    log("orientation term: %d face(s) wound against their neighbours or inwards were read reversed",
        r.faces_reoriented);
  // Every output is staged first and all are renamed into place together at the end, so a
  // run that fails part-way changes no file.
  StagedOutputs outputs;
  if (!fmap_out.empty()) outputs.stage(fmap_out, [&](const std::string& tmp) { write_matrix(tmp, r.C21); });
  if (!colors_prefix.empty()) {
    // The files' meshes as they are (seams not welded), so that vertex i of each PLY is vertex
    // i of its input file and of the map; a copy takes its welded vertex's colour.
    MeshCheckPolicy as_read = shape_opt.policy;
    as_read.weld = false;
    const Mesh m2 = read_mesh(target, as_read), m1 = read_mesh(source, as_read);
    auto welded = [](const Shape& s, const Mesh& file) {  // each file vertex's shape vertex
      return to_mesh_ids(Eigen::VectorXi::LinSpaced(file.num_vertices(), 0, file.num_vertices() - 1),
                         s.input_to_vertex);
    };
    const Eigen::VectorXi w1 = welded(s1, m1), w2 = welded(s2, m2);

    const Eigen::RowVector3d lo = s2.mesh.V.colwise().minCoeff(), hi = s2.mesh.V.colwise().maxCoeff();
    const Eigen::RowVector3d range = (hi - lo).cwiseMax(1e-12);  // a flat target has a zero extent
    auto colour = [&](int v) -> Eigen::RowVector3d { return (s2.mesh.V.row(v) - lo).cwiseQuotient(range); };
    Eigen::MatrixXd col2(m2.num_vertices(), 3), col1(m1.num_vertices(), 3);
    for (int i = 0; i < col2.rows(); ++i) col2.row(i) = colour(w2(i));
    for (int i = 0; i < col1.rows(); ++i) col1.row(i) = colour(r.T12(w1(i)));
    outputs.stage(colors_prefix + ".source.ply", [&](const std::string& tmp) { write_mesh(tmp, m1, col1); });
    outputs.stage(colors_prefix + ".target.ply", [&](const std::string& tmp) { write_mesh(tmp, m2, col2); });
  }
  const Eigen::VectorXi T12 = map_to_input_ids(r.T12, s1.input_to_vertex, s2.input_to_vertex);  // the files' ids
  outputs.stage(output, [&](const std::string& tmp) { write_map(tmp, T12); });
  outputs.commit();
  if (!fmap_out.empty())
    log("wrote %s (%dx%d)", fmap_out.c_str(), static_cast<int>(r.C21.rows()), static_cast<int>(r.C21.cols()));
  if (!colors_prefix.empty())
    log("wrote %s.source.ply and %s.target.ply", colors_prefix.c_str(), colors_prefix.c_str());
  log("wrote %s (%d lines)", output.c_str(), static_cast<int>(T12.size()));
}

}  // namespace

int main(int argc, char** argv) {
  return app::run_main("gfm-match", [&]() -> int {
    app::start_mpi(argc, argv, "gfm-match", true);
    CLI::App cli{
        "Dense correspondence between two triangle meshes (automatic pipeline: descriptors -> regularized "
        "functional map -> ZoomOut).\nOUTPUT gets one line per source vertex: the 0-based index of the matching "
        "target vertex."};
    cli.get_formatter()->column_width(36);
    MatchTool tool;
    tool.add_options(cli);
    try {
      cli.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app::cli_exit(cli, e);
    }
    app::apply_threads(tool.threads);
    tool.check_options();
    tool.prepare();
    app::remove_orphans(tool.log, {tool.shape_opt.cache_dir, tool.batch() ? tool.out_dir : std::string(),
                                   tool.batch() ? std::string() : app::folder_of(tool.output)});
    if (tool.batch())
      tool.match_batch();
    else
      tool.match_pair();
    return 0;
  });
}
