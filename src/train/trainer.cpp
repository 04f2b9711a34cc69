#include "gfm/train/trainer.h"

#include <omp.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>
#include <set>
#include <sstream>

#include "gfm/data/correspondence.h"
#include "gfm/data/dataset.h"
#include "gfm/data/remeshed.h"
#include "gfm/eval/evaluate.h"
#include "gfm/eval/geodesic.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/mesh/remesh.h"
#include "gfm/nn/optim.h"
#include "gfm/spectral/laplacian.h"
#include "gfm/util/binary.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "gfm/util/mpi.h"
#include "gfm/util/stopwatch.h"
#include "util/clock.h"
#include "util/json_fields.h"

namespace gfm::nn {

// ---------------------------------------------------------------------------------------
// Training

namespace {

using json = nlohmann::json;

// Uniform double in [0, 1) from raw 64-bit draws (the same on every platform).
double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0); }
double normal(std::mt19937_64& rng) {
  const double u1 = 1.0 - uniform01(rng), u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}
// A generator for (seed, purpose, index): splitmix64 of the three.
std::mt19937_64 stream(std::uint64_t seed, std::uint64_t purpose, std::uint64_t index) {
  std::uint64_t z = seed * 0x9e3779b97f4a7c15ull + purpose * 0xbf58476d1ce4e5b9ull + index * 0x94d049bb133111ebull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  z ^= z >> 31;
  return std::mt19937_64(z);
}
std::vector<int> permutation(int n, std::mt19937_64& rng) {
  std::vector<int> p(static_cast<size_t>(n));
  std::iota(p.begin(), p.end(), 0);
  for (int i = n - 1; i > 0; --i) {
    const int j = static_cast<int>(rng() % static_cast<std::uint64_t>(i + 1));
    std::swap(p[static_cast<size_t>(i)], p[static_cast<size_t>(j)]);
  }
  return p;
}

// Up to max unordered pairs of names, spread over the shapes: first every neighbouring pair
// (i, i+1), then (i, i+2), and so on, so that 10 pairs of 10 shapes use every shape.
std::vector<std::pair<std::string, std::string>> spread_pairs(const std::vector<std::string>& names, size_t max) {
  std::vector<std::pair<std::string, std::string>> out;
  for (size_t gap = 1; gap < names.size() && out.size() < max; ++gap)
    for (size_t i = 0; i + gap < names.size() && out.size() < max; ++i) out.emplace_back(names[i], names[i + gap]);
  return out;
}

// The rank that runs each shape of a batch through the network, the same on every rank:
// the shapes in decreasing order of their points (all levels of the pyramid: the network's
// cost follows them), each to the rank with the fewest points so far, the lower rank on a tie.
// Every rank gets a shape when there are at least as many shapes as ranks.
std::vector<int> deal_by_points(const std::vector<long>& points, int ranks) {
  std::vector<int> order(points.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return points[static_cast<size_t>(a)] > points[static_cast<size_t>(b)]; });
  std::vector<long> load(static_cast<size_t>(ranks), 0);
  std::vector<int> owner(points.size(), 0);
  for (int q : order) {
    const int r = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
    owner[static_cast<size_t>(q)] = r;
    load[static_cast<size_t>(r)] += points[static_cast<size_t>(q)];
  }
  return owner;
}

long pyramid_points(const Pyramid& p) {
  long n = 0;
  for (const auto& level : p.levels) n += static_cast<long>(level.size());
  return n;
}

// The all-reduces of one step over several ranks: how many, their payload (bytes each rank
// contributes) and their wall time, waits for the other ranks included.
struct SyncCost {
  long calls = 0;
  long bytes = 0;
  double seconds = 0;
  template <typename F>
  void time(std::size_t payload, F&& reduce) {
    Stopwatch watch;
    reduce();
    seconds += watch.lap();
    ++calls;
    bytes += static_cast<long>(payload);
  }
};

struct DataShape {
  Shape shape;
  Eigen::VectorXi vts;
  PreparedShape prepared;
};

// every_rank: every rank calls this for the same names (the training shapes), so that the
// bases can be shared out; otherwise one rank alone does (the validation shapes, on rank 0).
ShapeOptions shape_options(const TrainConfig& cfg) {
  ShapeOptions so;
  so.k = cfg.k_store;
  so.mass = cfg.mass;
  so.cache_dir = cfg.cache_dir;
  return so;
}

std::vector<DataShape> load_split(const Dataset& ds, const std::vector<std::string>& names, const TrainConfig& cfg,
                                  const std::function<void(const std::string&)>& log, bool every_rank) {
  const ShapeOptions so = shape_options(cfg);
  if (every_rank && mpi::size() > 1 && !so.cache_dir.empty()) {
    // Over MPI ranks the bases are computed first, shape i on rank i % R only, into the
    // shared cache: no two ranks compute or write the same entry. Every rank then reads all.
    for (size_t i = 0; i < names.size(); ++i)
      if (mpi::owns(static_cast<long>(i))) (void)load_shape(ds.mesh_path(names[i]), so);
    mpi::barrier();
  }
  std::vector<DataShape> out(names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    out[i].shape = load_shape(ds.mesh_path(names[i]), so);
    if (cfg.ground_truth == GroundTruthType::Identity) {
      // Vertex v of every shape corresponds to vertex v of every other one.
      out[i].vts = Eigen::VectorXi::LinSpaced(out[i].shape.num_vertices(), 0, out[i].shape.num_vertices() - 1);
    } else {
      const std::string vts = ds.vts_path(names[i]);
      if (vts.empty())
        throw InputError(ds.root + ": shape " + names[i] + " has no ground truth (corres/" + names[i] +
                         ".vts; use \"ground_truth\": \"identity\" for datasets with one connectivity)");
      out[i].vts = read_vts(vts, out[i].shape.num_vertices());
    }
    if (log && (i + 1) % 10 == 0)
      log("loaded " + std::to_string(i + 1) + " of " + std::to_string(names.size()) + " shapes");
  }
  return out;
}

// Rounds of CGAL's re-meshing for the copies (part of their cache key).
constexpr int kRemeshRounds = 3;

// The re-meshed copies of the training shapes (cfg.remesh_copies of each): entry s * N + c is
// copy c of shape s, named NAME~(c + 1). Its edge length is drawn from the stream (seed, 4,
// FNV-1a of that name), so a copy depends on the seed, the shape and c only, not on N or on
// the shape's place in the split, and the cache serves it to any run that asks for it again.
// A copy's basis has model.k eigenpairs, all that training reads of it (ground truth and
// spectral projection), not k_store. Over MPI ranks with a cache, entry i is made first on
// rank i % R alone (re-meshing and basis, into the shared cache) and read by the other ranks;
// the entries are shared out over the threads.
std::vector<DataShape> remeshed_copies(const std::vector<DataShape>& originals, const TrainConfig& cfg,
                                       const std::function<void(const std::string&)>& log) {
  const size_t N = static_cast<size_t>(cfg.remesh_copies);
  auto copy_name = [&](size_t i) { return originals[i / N].shape.name + "~" + std::to_string(i % N + 1); };
  std::vector<double> edge(originals.size() * N);
  for (size_t s = 0; s < originals.size(); ++s) {
    const double mean = mean_edge_length(originals[s].shape.mesh);
    for (size_t c = 0; c < N; ++c) {
      std::mt19937_64 rng = stream(cfg.seed, 4, fnv1a64(copy_name(s * N + c)));
      edge[s * N + c] = mean * (cfg.remesh_edge_min + (cfg.remesh_edge_max - cfg.remesh_edge_min) * uniform01(rng));
    }
  }
  ShapeOptions so = shape_options(cfg);
  so.k = cfg.model.k;
  std::vector<DataShape> out(edge.size());
  auto make = [&](size_t i) {
    const DataShape& from = originals[i / N];
    const std::string name = copy_name(i);
    const std::string where = name + " (a re-meshed copy of " + from.shape.label() + ")";
    RemeshedCopy copy = remeshed_copy(from.shape.mesh, from.vts, edge[i], kRemeshRounds, cfg.cache_dir, where);
    check_mesh(copy.mesh, so.policy, where);  // what every input mesh goes through
    DataShape d;
    d.shape = make_shape(copy.mesh, so, where);
    d.shape.name = name;
    d.shape.path = where;  // every later message names the copy so, and its original
    d.vts = std::move(copy.vts);
    return d;
  };
  std::vector<char> made(edge.size(), 0);
  auto run = [&](bool owned_only) {  // makes the entries not made yet (this rank's only, or all)
    std::vector<std::exception_ptr> failed(edge.size());
#pragma omp parallel for schedule(dynamic, 1)
    for (long i = 0; i < static_cast<long>(edge.size()); ++i) {
      const size_t iu = static_cast<size_t>(i);
      if (made[iu] || (owned_only && !mpi::owns(i))) continue;
      try {
        out[iu] = make(iu);
        made[iu] = 1;
      } catch (...) {
        failed[iu] = std::current_exception();
      }
    }
    for (const std::exception_ptr& e : failed)
      if (e) std::rethrow_exception(e);
  };
  Stopwatch watch;
  if (mpi::size() > 1 && !cfg.cache_dir.empty()) {
    run(true);  // a rank that fails ends every rank (apps/app_common.h), so none waits here
    mpi::barrier();
  }
  run(false);  // the other ranks' entries, from the cache
  long vertices = 0;
  for (const DataShape& d : out) vertices += d.shape.num_vertices();
  if (log)
    log("made " + std::to_string(out.size()) + " re-meshed copies (" + std::to_string(N) + " per shape, " +
        std::to_string(vertices) + " vertices in all) in " + std::to_string(static_cast<int>(watch.lap() + 0.5)) +
        " s");
  return out;
}

Eigen::MatrixXd ground_truth(const DataShape& a, const DataShape& b, int k) {
  if (a.vts.size() != b.vts.size())
    throw InputError(
        a.shape.name + " and " + b.shape.name +
        ": their ground truths have different lengths (different vertex counts with identity ground truth?)");
  return fmap_from_correspondences(a.vts, b.vts, a.shape.basis.evecs, b.shape.basis.evecs, k, k);
}

std::unique_ptr<Optimizer<float>> make_optimizer(const TrainConfig& cfg, const ParamLayout& layout, long total) {
  const LrSchedule sched = LrSchedule::exponential(cfg.lr_start, cfg.lr_end, static_cast<std::uint64_t>(total));
  if (cfg.optimizer == OptimizerType::Adam) {
    AdamOptions o;
    o.schedule = sched;
    return std::make_unique<Adam<float>>(layout, o);
  }
  SgdOptions o;
  o.schedule = sched;
  o.momentum = cfg.momentum;
  o.clip_norm = cfg.clip_norm;
  return std::make_unique<MomentumSgd<float>>(layout, o);
}

// The part of the configuration that a resumed run must share with the checkpoint.
json resume_key(const TrainConfig& c) {
  json j = json::parse(train_config_to_json(c));
  for (const char* k : {"threads", "output", "checkpoint_every", "validate_every", "cache_dir", "dataset"}) j.erase(k);
  j["model"].erase("conv_limits");  // calibrated at the start of the run
  j["model"].erase("pool_limits");
  return j;
}

std::string file_config(const TrainConfig& cfg, const GeomFmapsConfig& model) {
  json j = json::parse(config_to_json(model));
  j["training"] = json::parse(train_config_to_json(cfg));
  j["ranks"] = mpi::size();  // the MPI ranks that trained it (--batch-norm rank depends on them)
  return j.dump();
}

void rewrite_log(const std::string& path, long keep_through_step) {
  std::ifstream in(path);
  std::string line, kept;
  while (std::getline(in, line)) {
    try {
      const json j = json::parse(line);
      if (j.contains("step") && j["step"].get<long>() <= keep_through_step) kept += line + "\n";
    } catch (const json::exception&) {
      // A line cut by a crash: dropped.
    }
  }
  atomic_write_string(path, kept);
}

}  // namespace

Eigen::Matrix3d rotation_from_uniforms(double u1, double u2, double u3) {
  const double a = std::sqrt(1.0 - u1), b = std::sqrt(u1);
  const Eigen::Quaterniond q(b * std::cos(2.0 * M_PI * u3), a * std::sin(2.0 * M_PI * u2),
                             a * std::cos(2.0 * M_PI * u2), b * std::sin(2.0 * M_PI * u3));
  return q.normalized().toRotationMatrix();
}

TrainResult train(const TrainConfig& cfg_in, RunStart start, const TrainHooks& hooks) {
  const bool resume = start == RunStart::resume;
  validate_train_config(cfg_in, "training configuration");
  TrainConfig cfg = cfg_in;
  // Over MPI ranks every rank trains (its share of each batch); rank 0 alone logs, writes
  // the run folder and validates.
  const bool lead = mpi::rank() == 0;
  auto log = [&](const std::string& m) {
    if (hooks.log && lead) hooks.log(m);
  };
  if (cfg.threads > 0) omp_set_num_threads(cfg.threads);
  namespace fs = std::filesystem;
  if (lead && !fs::is_directory(cfg.output)) {
    std::error_code ec;
    fs::create_directories(cfg.output, ec);
    if (ec) throw InputError(cfg.output + ": cannot create the output folder (" + ec.message() + ")");
  }
  const std::string ckpt_path = (fs::path(cfg.output) / "checkpoint.gfm").string();
  const std::string model_path = (fs::path(cfg.output) / "model.gfm").string();
  const std::string log_path = (fs::path(cfg.output) / "log.jsonl").string();
  if (resume && !fs::exists(ckpt_path)) throw InputError(ckpt_path + ": no checkpoint to resume from");
  if (start == RunStart::fresh)
    for (const std::string& p : {model_path, ckpt_path, log_path})
      if (fs::exists(p))
        throw InputError(cfg.output + ": holds a run already (" + fs::path(p).filename().string() +
                         "); continue it with --resume, or replace it with --overwrite");
  mpi::barrier();  // every rank has checked the folder before rank 0 writes into it

  const Dataset ds = open_dataset(cfg.dataset);
  std::vector<std::string> train_names = ds.split(cfg.train_split);
  std::vector<std::string> val_names;
  if (cfg.val_holdout > 0) {
    if (train_names.size() < static_cast<size_t>(cfg.val_holdout) + 2)
      throw InputError(cfg.dataset + ": split '" + cfg.train_split + "' has " + std::to_string(train_names.size()) +
                       " shapes, too few to hold " + std::to_string(cfg.val_holdout) +
                       " out for validation and train on at least 2");
    val_names.assign(train_names.end() - cfg.val_holdout, train_names.end());
    train_names.resize(train_names.size() - static_cast<size_t>(cfg.val_holdout));
    for (const std::string& v : val_names)
      if (std::find(ds.test.begin(), ds.test.end(), v) != ds.test.end())
        throw InputError(cfg.dataset + ": held-out validation shape " + v + " is in the test split (split '" +
                         cfg.train_split + "' contains test shapes); validation must not see them");
    log("validating on the last " + std::to_string(cfg.val_holdout) + " shapes of split '" + cfg.train_split + "' (" +
        val_names.front() + " .. " + val_names.back() + "), held out from training");
  } else if (!cfg.val_split.empty()) {
    val_names = ds.split(cfg.val_split);
  }
  if (train_names.size() < 2)
    throw InputError(cfg.dataset + ": split '" + cfg.train_split + "' has fewer than 2 shapes");
  log("loading " + std::to_string(train_names.size()) + " training shapes");
  std::vector<DataShape> train_shapes = load_split(ds, train_names, cfg, log, true);
  // Every pair's C_gt needs ground truths of one length: checked here, on every rank alike,
  // rather than where one rank fits one pair's while the others wait for it.
  for (const DataShape& s : train_shapes)
    if (s.vts.size() != train_shapes.front().vts.size())
      throw InputError(s.shape.name + " and " + train_shapes.front().shape.name +
                       ": their ground truths have different lengths (" + std::to_string(s.vts.size()) + " and " +
                       std::to_string(train_shapes.front().vts.size()) +
                       " lines; with identity ground truth, every shape needs the same vertex count)");

  // Validation pairs.
  std::vector<DataShape> val_shapes;
  std::vector<std::pair<int, int>> val_pairs;
  if (lead && cfg.val_pairs > 0 && !val_names.empty()) {
    auto pairs = spread_pairs(val_names, static_cast<size_t>(cfg.val_pairs));
    std::vector<std::string> used;
    for (const auto& p : pairs)
      for (const std::string& n : {p.first, p.second})
        if (std::find(used.begin(), used.end(), n) == used.end()) used.push_back(n);
    log("loading " + std::to_string(used.size()) + " validation shapes");
    val_shapes = load_split(ds, used, cfg, nullptr, false);  // on rank 0 alone
    for (const auto& p : pairs) {
      const int a = static_cast<int>(std::find(used.begin(), used.end(), p.first) - used.begin());
      const int b = static_cast<int>(std::find(used.begin(), used.end(), p.second) - used.begin());
      val_pairs.emplace_back(a, b);
    }
  }

  // Model configuration: neighbour limits calibrated on the training shapes (or the checkpoint's).
  std::unique_ptr<ModelFile> ckpt;
  if (resume) {
    ckpt = std::make_unique<ModelFile>(load_model(ckpt_path));
    const json stored = json::parse(ckpt->config_json);
    if (!stored.contains("training")) throw InputError(ckpt_path + ": not a training checkpoint (no training section)");
    const TrainConfig before = train_config_from_json(stored["training"].dump(), ckpt_path);
    const json was = resume_key(before), now = resume_key(cfg);
    if (was != now) {
      std::string fields;
      for (const json& d : json::diff(was, now)) fields += (fields.empty() ? "" : ", ") + d["path"].get<std::string>();
      throw InputError(ckpt_path + ": the checkpoint was made with a different training configuration (differs in " +
                       fields + ")");
    }
    // With batch norm per rank the weights depend on the ranks that share each batch.
    if (cfg.batch_norm == BatchNormScope::Rank && stored.contains("ranks") && stored["ranks"] != mpi::size())
      throw InputError(ckpt_path + ": the checkpoint was made on " + stored["ranks"].dump() +
                       " MPI ranks with batch norm per rank (--batch-norm rank), whose weights depend on the ranks; "
                       "resume it on " +
                       stored["ranks"].dump() + " ranks (this run has " + std::to_string(mpi::size()) + ")");
    cfg.model = config_from_json(ckpt->config_json, ckpt_path);
  } else if (cfg.model.limits.conv.empty()) {
    std::vector<Pyramid> pyrs;
    for (const auto& s : train_shapes) pyrs.push_back(uncropped_pyramid(s.shape, cfg.model));
    cfg.model.limits = calibrate_neighbor_limits(pyrs, cfg.neighbor_percentile);
    std::string lim;
    for (int v : cfg.model.limits.conv) lim += " " + std::to_string(v);
    log("neighbour limits (conv):" + lim);
  }
  // The training shapes (n of them) and their re-meshed copies after them: a step runs each of
  // its shapes s as one of its items (`item` below), s itself or n + s * N + c for copy c.
  const int n = static_cast<int>(train_shapes.size());
  const int copies = cfg.remesh_copies;
  if (copies > 0) {
    log("re-meshing " + std::to_string(copies) + " copies of each training shape");
    for (DataShape& d : remeshed_copies(train_shapes, cfg, log)) train_shapes.push_back(std::move(d));
  }
  const long items = static_cast<long>(train_shapes.size());
  for (DataShape& s : train_shapes) s.prepared = prepare_shape(s.shape, cfg.model);
  for (auto& s : val_shapes) s.prepared = prepare_shape(s.shape, cfg.model);

  GeomFmaps<float> model(cfg.model);
  std::vector<float> params(model.num_params());
  {
    std::mt19937_64 rng = stream(cfg.seed, 1, 0);
    init_params(model.layout(), params.data(), rng);
  }
  const int num_pairs = n * (n - 1);
  const long per_epoch = (num_pairs + cfg.batch_pairs - 1) / cfg.batch_pairs;
  const long total = per_epoch * cfg.epochs;
  std::unique_ptr<Optimizer<float>> opt = make_optimizer(cfg, model.layout(), total);
  long step = 0;
  if (ckpt) {
    model.load_model_file(*ckpt, params);
    if (!ckpt->optimizer) throw InputError(ckpt_path + ": checkpoint has no optimizer state");
    opt->restore(*ckpt->optimizer);
    step = static_cast<long>(opt->steps());
    if (lead) rewrite_log(log_path, step);
    log("resuming at step " + std::to_string(step) + " of " + std::to_string(total));
  } else if (lead) {
    atomic_write_string(log_path, "");
  }
  if (lead) atomic_write_string((fs::path(cfg.output) / "config.json").string(), train_config_to_json(cfg) + "\n");
  if (mpi::size() > 1) {
    // The batch's shapes are dealt out to the ranks (deal_by_points), at least one to each:
    // every batch needs R shapes.
    for (int e = 0; e < cfg.epochs; ++e) {
      std::mt19937_64 order_rng = stream(cfg.seed, 2, static_cast<std::uint64_t>(e));
      const std::vector<int> ord = permutation(num_pairs, order_rng);
      for (long b = 0; b < per_epoch; ++b) {
        std::vector<int> ids;
        for (long q = b * cfg.batch_pairs; q < std::min<long>((b + 1) * cfg.batch_pairs, num_pairs); ++q) {
          const int pid = ord[static_cast<size_t>(q)], i = pid / (n - 1);
          int j = pid % (n - 1);
          if (j >= i) ++j;
          for (int sh : {i, j})
            if (std::find(ids.begin(), ids.end(), sh) == ids.end()) ids.push_back(sh);
        }
        if (static_cast<int>(ids.size()) < mpi::size())
          throw InputError("batch " + std::to_string(b) + " of epoch " + std::to_string(e + 1) + " has " +
                           std::to_string(ids.size()) + " shapes for " + std::to_string(mpi::size()) +
                           " MPI ranks (each rank needs one): use fewer ranks or a larger --batch-pairs");
      }
    }
    log("data-parallel over " + std::to_string(mpi::size()) + " MPI ranks" +
        (cfg.batch_norm == BatchNormScope::Rank ? ", batch norm over each rank's shapes" : ""));
  }
  log(std::to_string(model.num_params()) + " parameters, " + std::to_string(num_pairs) + " ordered pairs, " +
      std::to_string(per_epoch) + " steps per epoch, " + std::to_string(total) + " steps");

  // C_gt per ordered pair of items (key a * items + b), computed when a batch first needs it.
  // A step's new ones are shared out over the threads and, over MPI ranks, the j-th on rank
  // j % R only, the results then summed into every rank (a least-squares fit per pair is no
  // small part of a step in the first epoch, and every rank needs every pair's). Pairs of two
  // training shapes are kept for the rest of the run; a pair with a re-meshed copy in it is
  // kept for its step only (with N copies each pair of shapes has (N + 1)^2 of them, and one
  // seldom comes back).
  std::map<long, Eigen::MatrixXd> gt_cache, gt_step;
  auto gt_of = [&](int a, int b) -> const Eigen::MatrixXd& {
    const long key = a * items + b;
    return a < n && b < n ? gt_cache.at(key) : gt_step.at(key);
  };
  auto fill_gt = [&](const std::vector<std::pair<int, int>>& pairs_ab, SyncCost& sync) {
    gt_step.clear();
    std::vector<long> fresh;
    for (const auto& [a, b] : pairs_ab) {
      const long key = a * items + b;
      if (!gt_cache.count(key) && std::find(fresh.begin(), fresh.end(), key) == fresh.end()) fresh.push_back(key);
    }
    if (fresh.empty()) return;
    const int k = cfg.model.k;
    std::vector<Eigen::MatrixXd> C(fresh.size(), Eigen::MatrixXd::Zero(k, k));
    std::vector<std::exception_ptr> failed(fresh.size());
#pragma omp parallel for schedule(dynamic, 1)
    for (int j = 0; j < static_cast<int>(fresh.size()); ++j) {
      if (!mpi::owns(j)) continue;
      const size_t ju = static_cast<size_t>(j);
      try {
        C[ju] = ground_truth(train_shapes[static_cast<size_t>(fresh[ju] / items)],
                             train_shapes[static_cast<size_t>(fresh[ju] % items)], k);
      } catch (...) {
        failed[ju] = std::current_exception();
      }
    }
    for (const std::exception_ptr& e : failed)
      if (e) std::rethrow_exception(e);
    if (mpi::size() > 1) {
      const size_t kk = static_cast<size_t>(k) * static_cast<size_t>(k);
      std::vector<double> all(fresh.size() * kk);
      for (size_t j = 0; j < fresh.size(); ++j)
        std::copy(C[j].data(), C[j].data() + kk, all.begin() + static_cast<long>(j * kk));
      sync.time(all.size() * sizeof(double), [&] { mpi::sum_in_place(all); });
      for (size_t j = 0; j < fresh.size(); ++j)
        std::copy(all.begin() + static_cast<long>(j * kk), all.begin() + static_cast<long>((j + 1) * kk), C[j].data());
    }
    for (size_t j = 0; j < fresh.size(); ++j)
      (fresh[j] / items < n && fresh[j] % items < n ? gt_cache : gt_step).emplace(fresh[j], std::move(C[j]));
  };

  // Over several ranks an elementwise optimizer (Adam) is split: each rank updates its slice
  // of the weights and keeps that slice of the moments; the weights are gathered after every
  // step, the moments only when a checkpoint needs them.
  const bool split_update = mpi::size() > 1 && opt->elementwise();
  const std::size_t align = Optimizer<float>::kSliceAlignment;
  const std::size_t own_begin = split_update ? mpi::slice_begin(params.size(), align, mpi::rank()) : 0;
  const std::size_t own_end = split_update ? mpi::slice_begin(params.size(), align, mpi::rank() + 1) : params.size();

  auto save_checkpoint = [&] {
    if (!lead && !split_update) return;
    OptimizerState state = opt->state();
    if (split_update)  // every rank takes part; the arrays are per weight (elementwise)
      for (auto& [name, values] : state.f32) mpi::gather_slices(values.data(), values.size(), align);
    if (!lead) return;
    ModelFile f = model.to_model_file(params.data());
    f.config_json = file_config(cfg, cfg.model);
    f.optimizer = std::move(state);
    save_model(ckpt_path, f);
  };

  // One geodesic oracle per validation shape, kept across validations (rows stay in memory).
  std::vector<std::unique_ptr<GeodesicOracle>> oracles;
  {
    GeodesicOracleOptions go;
    go.cache_dir = cfg.cache_dir;
    for (const auto& s : val_shapes) oracles.push_back(std::make_unique<GeodesicOracle>(s.shape.mesh, go));
  }

  TrainResult result;
  auto validate = [&] {
    ValidationResult v;
    v.step = step;
    if (val_pairs.empty()) return;
    double loss_sum = 0, err_sum = 0;
    for (const auto& [a, b] : val_pairs) {
      const DataShape& A = val_shapes[static_cast<size_t>(a)];
      const DataShape& B = val_shapes[static_cast<size_t>(b)];
      const Eigen::MatrixXd Cgt = ground_truth(A, B, cfg.model.k);
      std::vector<GeomFmaps<float>::Pair> pr(1);
      pr[0].source = 0;
      pr[0].target = 1;
      pr[0].C_gt = &Cgt;
      loss_sum += model.loss({&A.prepared, &B.prepared}, pr, params.data());
      // T_AB from C_BA (pointmap.h), scored on B.
      const Eigen::MatrixXd C_BA = model.fmap(B.prepared, A.prepared, params.data());
      const Eigen::VectorXi T = pointmap_from_fmap(C_BA, B.shape.basis.evecs.leftCols(cfg.model.k),
                                                   A.shape.basis.evecs.leftCols(cfg.model.k));
      err_sum += evaluate_map(T, A.vts, B.vts, *oracles[static_cast<size_t>(b)]).mean;
    }
    v.loss = loss_sum / static_cast<double>(val_pairs.size());
    v.error = err_sum / static_cast<double>(val_pairs.size());
    result.validation.push_back(v);
    if (!lead) return;
    std::ofstream(log_path, std::ios::app)
        << json{{"step", step}, {"val_loss", v.loss}, {"val_error", v.error}}.dump() << "\n";
    if (hooks.validated) hooks.validated(v);
  };

  std::vector<float> grads(params.size());
  const auto t0 = std::chrono::steady_clock::now();
  const long start_step = step;
  double epoch_sum = 0;
  long epoch_count = 0;
  std::vector<int> order;
  int order_epoch = -1;
  while (step < total) {
    const int epoch = static_cast<int>(step / per_epoch);
    const long b = step % per_epoch;
    if (epoch != order_epoch) {  // the pair order of an epoch, drawn once
      std::mt19937_64 order_rng = stream(cfg.seed, 2, static_cast<std::uint64_t>(epoch));
      order = permutation(num_pairs, order_rng);
      order_epoch = epoch;
    }
    if (b == 0) epoch_sum = 0, epoch_count = 0;
    // The step's phases, timed for the log (bench/README.md, "Several processes").
    Stopwatch watch, whole_step;

    // The batch: pairs -> unique shapes.
    std::vector<int> shape_ids;
    std::vector<std::pair<int, int>> batch;
    for (long q = b * cfg.batch_pairs; q < std::min<long>((b + 1) * cfg.batch_pairs, num_pairs); ++q) {
      const int pid = order[static_cast<size_t>(q)];
      const int i = pid / (n - 1);
      int j = pid % (n - 1);
      if (j >= i) ++j;  // ordered pairs (i, j), j != i
      batch.emplace_back(i, j);
      for (int s : {i, j})
        if (std::find(shape_ids.begin(), shape_ids.end(), s) == shape_ids.end()) shape_ids.push_back(s);
    }
    auto local = [&](int s) {
      return static_cast<int>(std::find(shape_ids.begin(), shape_ids.end(), s) - shape_ids.begin());
    };
    // Augmentation of this step: every random number is drawn from this stream, in shape
    // order: first which item stands for each shape (with re-meshed copies), then the moves.
    std::mt19937_64 aug = stream(cfg.seed, 3, static_cast<std::uint64_t>(step));
    std::vector<int> item(shape_ids.begin(), shape_ids.end());
    if (copies > 0)
      for (size_t q = 0; q < item.size(); ++q) {
        const int c = static_cast<int>(aug() % static_cast<std::uint64_t>(copies + 1));  // 0: the shape itself
        if (c > 0) item[q] = n + shape_ids[q] * copies + (c - 1);
      }
    auto data = [&](size_t q) -> DataShape& { return train_shapes[static_cast<size_t>(item[q])]; };
    // Over several ranks, which rank runs each of the batch's shapes through the network.
    std::vector<int> owner(shape_ids.size(), 0);
    if (mpi::size() > 1) {
      std::vector<long> points;
      for (size_t q = 0; q < item.size(); ++q) points.push_back(pyramid_points(data(q).prepared.pyramid));
      owner = deal_by_points(points, mpi::size());
    }
    auto mine = [&](size_t q) { return owner[q] == mpi::rank(); };

    // The moved shapes are subsampled and get their pyramids on threads of their own.
    const bool move = cfg.scale_jitter > 0 || cfg.noise > 0;
    std::vector<Eigen::Matrix3d> rotations;
    std::vector<Eigen::MatrixXd> moved;
    for (size_t q = 0; q < item.size(); ++q) {
      const DataShape& d = data(q);
      Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
      if (cfg.rotate_all) {
        const double u1 = uniform01(aug), u2 = uniform01(aug), u3 = uniform01(aug);
        R = rotation_from_uniforms(u1, u2, u3);
      } else {
        const double angle = cfg.rotate_up ? 2.0 * M_PI * uniform01(aug) : 0.0;
        R(0, 0) = std::cos(angle), R(0, 2) = std::sin(angle), R(2, 0) = -std::sin(angle), R(2, 2) = std::cos(angle);
      }
      rotations.push_back(R);
      if (move) {
        Eigen::Vector3d sc = Eigen::Vector3d::Ones();
        if (cfg.scale_jitter > 0)
          for (int a = 0; a < 3; ++a) sc(a) = 1.0 + cfg.scale_jitter * (2.0 * uniform01(aug) - 1.0);
        Eigen::MatrixXd V = d.shape.mesh.V * sc.asDiagonal();
        if (cfg.noise > 0)
          for (Eigen::Index v = 0; v < V.size(); ++v) V.data()[v] += cfg.noise * normal(aug);
        moved.push_back(std::move(V));
      }
    }
    std::vector<PreparedShape> jittered(moved.size());
    std::vector<const PreparedShape*> shapes;
    if (move) {
      // An exception may not leave an OpenMP loop: each is kept, and the first rethrown.
      std::vector<std::exception_ptr> failed(moved.size());
#pragma omp parallel for schedule(dynamic, 1)
      for (int q = 0; q < static_cast<int>(moved.size()); ++q) {
        const size_t qu = static_cast<size_t>(q);
        if (!mine(qu)) continue;  // another rank runs this shape through the network
        try {
          const DataShape& original = data(qu);
          jittered[qu] = prepare_shape(original.shape, moved[qu], cfg.model, &original.prepared.orientation);
        } catch (...) {
          failed[qu] = std::current_exception();
        }
      }
      for (const std::exception_ptr& e : failed)
        if (e) std::rethrow_exception(e);
      for (size_t q = 0; q < jittered.size(); ++q) shapes.push_back(mine(q) ? &jittered[q] : &data(q).prepared);
    } else {
      for (size_t q = 0; q < item.size(); ++q) shapes.push_back(&data(q).prepared);
    }
    // Over several ranks, the step's all-reduces are counted and timed for the log (the time
    // includes the wait for the slowest rank; bench/README.md, "Several processes").
    SyncCost sync;
    const double t_augment = watch.lap();
    std::vector<std::pair<int, int>> batch_items;
    for (const auto& [i, j] : batch)
      batch_items.emplace_back(item[static_cast<size_t>(local(i))], item[static_cast<size_t>(local(j))]);
    fill_gt(batch_items, sync);
    const double t_ground_truth = watch.lap();
    std::vector<GeomFmaps<float>::Pair> pairs(batch.size());
    for (size_t q = 0; q < batch.size(); ++q) {
      pairs[q].source = local(batch[q].first);
      pairs[q].target = local(batch[q].second);
      pairs[q].C_gt = &gt_of(batch_items[q].first, batch_items[q].second);
    }
    if (hooks.batch) {
      TrainBatch view;
      view.step = step;
      for (size_t q = 0; q < item.size(); ++q) {
        view.shapes.push_back(&data(q).shape);
        view.vts.push_back(&data(q).vts);
      }
      view.prepared = shapes;
      for (const auto& p : pairs) {
        view.pairs.emplace_back(p.source, p.target);
        view.C_gt.push_back(p.C_gt);
      }
      hooks.batch(view);
    }

    std::fill(grads.begin(), grads.end(), 0.0f);
    double loss = 0;
    if (mpi::size() > 1) {
      GeomFmaps<float>::DataParallel dp;
      dp.sync_batch_norm = cfg.batch_norm == BatchNormScope::Batch;
      for (size_t q = 0; q < shapes.size(); ++q) dp.owned.push_back(mine(q) ? 1 : 0);
      // Pair q is solved on rank q % R: the last of the ranks' repeated work that grows with the batch.
      for (size_t q = 0; q < pairs.size(); ++q) dp.pairs_owned.push_back(mpi::owns(static_cast<long>(q)) ? 1 : 0);
      dp.sum = [&sync](std::vector<double>& v) { sync.time(v.size() * sizeof(double), [&] { mpi::sum_in_place(v); }); };
      loss = model.loss(shapes, pairs, params.data(), grads.data(), &rotations, &dp);
      (void)watch.lap();
      if (split_update)  // this rank's slice of the whole batch's gradient
        sync.time(grads.size() * sizeof(float), [&] { mpi::sum_own_slice(grads.data(), grads.size(), align); });
      else  // the whole batch's gradient on every rank
        sync.time(grads.size() * sizeof(float), [&] { mpi::sum_in_place(grads.data(), grads.size()); });
    } else {
      loss = model.loss(shapes, pairs, params.data(), grads.data(), &rotations);
      (void)watch.lap();
    }
    const double t_gradient_sum = watch.lap();
    // The loss is the same on every rank; each checks the gradient it holds the sums of.
    bool finite = std::isfinite(loss);
    for (size_t i = own_begin; finite && i < own_end; ++i) finite = std::isfinite(grads[i]);
    double finite_wait = 0;  // not one of the log's collectives, but a wait all the same
    if (split_update) {
      Stopwatch check;
      finite = mpi::all_ok(finite);
      finite_wait = check.lap();
    }
    if (!finite)
      throw NumericalError("training diverged at step " + std::to_string(step) + " (loss " + std::to_string(loss) +
                           "): the loss or a gradient is not finite; the last good checkpoint is " + ckpt_path);
    if (split_update) {
      opt->step_slice(params.data(), grads.data(), params.size(), own_begin, own_end);
      sync.time((own_end - own_begin) * sizeof(float),
                [&] { mpi::gather_slices(params.data(), params.size(), align); });
    } else {
      opt->step(params.data(), grads.data(), params.size());
    }
    const double t_optimizer = watch.lap();
    // Over several ranks, each rank's time in the step outside its collectives (its own work,
    // waits excluded), gathered for the log: the faster ranks wait for the slowest.
    std::vector<double> busy;
    if (mpi::size() > 1) {
      busy.assign(static_cast<size_t>(mpi::size()), 0.0);
      busy[static_cast<size_t>(mpi::rank())] = whole_step.lap() - sync.seconds - finite_wait;
      mpi::sum_in_place(busy);  // one slot per rank, the others' zero: exact
    }
    ++step;
    epoch_sum += loss;
    ++epoch_count;

    const double elapsed = seconds_since(t0);
    if (lead) {
      json row{{"step", step}, {"epoch", epoch}, {"loss", loss}, {"lr", opt->current_lr()}, {"seconds", elapsed}};
      const GeomFmaps<float>::Phases& ph = model.last_phases();
      row["phase_seconds"] = {{"augment", t_augment},
                              {"ground_truth", t_ground_truth},
                              {"forward", ph.forward},
                              {"coefficients", ph.coefficients},
                              {"pairs", ph.pairs},
                              {"backward", ph.backward},
                              {"gradient_sum", t_gradient_sum},
                              {"optimizer", t_optimizer}};
      if (sync.calls > 0) {
        row["batch_shapes"] = shapes.size();  // the coefficients' all-reduce grows with it
        row["allreduce_calls"] = sync.calls;
        row["allreduce_bytes"] = sync.bytes;
        row["allreduce_seconds"] = sync.seconds;
      }
      if (!busy.empty()) row["rank_busy_seconds"] = busy;
      std::ofstream(log_path, std::ios::app) << row.dump() << "\n";
    }
    if (hooks.progress && lead) {
      TrainProgress p;
      p.step = step;
      p.total_steps = total;
      p.epoch = epoch;
      p.epochs = cfg.epochs;
      p.loss = loss;
      p.mean_loss = epoch_sum / static_cast<double>(epoch_count);
      p.steps_per_second = static_cast<double>(step - start_step) / std::max(elapsed, 1e-9);
      p.eta_seconds = static_cast<double>(total - step) / std::max(p.steps_per_second, 1e-9);
      hooks.progress(p);
    }
    const bool epoch_end = step % per_epoch == 0;
    if (step % cfg.checkpoint_every == 0 || step == total) save_checkpoint();
    if (epoch_end && step < total && cfg.validate_every > 0 && (step / per_epoch) % cfg.validate_every == 0) validate();
    if (hooks.stop_after > 0 && step >= hooks.stop_after && step < total) {
      save_checkpoint();
      result.steps = step;
      result.finished = false;
      return result;
    }
  }
  validate();
  // Every batch norm's population statistics over the training shapes, each through the
  // network on its own as matching runs them, go into the model (gfm-match --batch-norm
  // population). Only the lead writes the model, so only the lead computes them (no
  // collective inside). They are not validated here: a map far from the truth needs many
  // exact geodesic rows to be scored, which gfm-eval caches on disk and this would not.
  if (lead) {
    std::vector<const PreparedShape*> all;
    for (int s = 0; s < n; ++s) all.push_back(&train_shapes[static_cast<size_t>(s)].prepared);  // no copies
    model.estimate_population(all, params.data());
  }
  if (lead) {
    ModelFile f = model.to_model_file(params.data());
    f.config_json = file_config(cfg, cfg.model);
    save_model(model_path, f);
  }
  mpi::barrier();
  result.steps = step;
  result.finished = true;
  result.model_path = model_path;
  return result;
}

}  // namespace gfm::nn
