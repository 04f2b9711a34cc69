#include "train/shapes.h"

#include <exception>

#include "gfm/data/correspondence.h"
#include "gfm/data/remeshed.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/mesh/remesh.h"
#include "gfm/util/binary.h"
#include "gfm/util/error.h"
#include "gfm/util/mpi.h"
#include "gfm/util/stopwatch.h"
#include "train/random.h"
#include "util/threads.h"

namespace gfm::training {

namespace {

// Rounds of CGAL's re-meshing for the copies (part of their cache key).
constexpr int kRemeshRounds = 3;

}  // namespace

ShapeOptions shape_options(const TrainConfig& cfg) {
  ShapeOptions so;
  so.k = cfg.k_store;
  so.mass = cfg.mass;
  so.cache_dir = cfg.cache_dir;
  return so;
}

std::vector<DataShape> load_split(const Dataset& ds, const std::vector<std::string>& names, const TrainConfig& cfg,
                                  const Log& log, bool every_rank, GroundTruthNeed need) {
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
    if (need == GroundTruthNeed::None) {
      // No ground truth is read.
    } else if (cfg.ground_truth == GroundTruthType::Identity) {
      // Vertex v of every shape's file corresponds to vertex v of every other one.
      const int n = out[i].shape.input_vertices();
      out[i].vts = to_mesh_ids(Eigen::VectorXi::LinSpaced(n, 0, n - 1), out[i].shape.input_to_vertex);
    } else if (const std::string vts = ds.vts_path(names[i]); !vts.empty() || need == GroundTruthNeed::Required) {
      if (vts.empty())
        throw InputError(ds.root + ": shape " + names[i] + " has no ground truth (corres/" + names[i] +
                         ".vts; use \"ground_truth\": \"identity\" for datasets with one connectivity, or train "
                         "without ground truth: --loss unsupervised)");
      out[i].vts = to_mesh_ids(read_vts(vts, out[i].shape.input_vertices()), out[i].shape.input_to_vertex, vts);
    }
    if (log && (i + 1) % 10 == 0)
      log("loaded " + std::to_string(i + 1) + " of " + std::to_string(names.size()) + " shapes");
  }
  return out;
}

void check_ground_truth_lengths(const std::vector<DataShape>& shapes) {
  for (const DataShape& s : shapes)
    if (s.vts.size() != shapes.front().vts.size())
      throw InputError(s.shape.name + " and " + shapes.front().shape.name +
                       ": their ground truths have different lengths (" + std::to_string(s.vts.size()) + " and " +
                       std::to_string(shapes.front().vts.size()) +
                       " lines; with identity ground truth, every shape needs the same vertex count)");
}

std::vector<DataShape> remeshed_copies(const std::vector<DataShape>& originals, const TrainConfig& cfg,
                                       const Log& log) {
  const size_t N = static_cast<size_t>(cfg.remesh_copies);
  auto copy_name = [&](size_t i) { return originals[i / N].shape.name + "~" + std::to_string(i % N + 1); };
  std::vector<double> edge(originals.size() * N);
  for (size_t s = 0; s < originals.size(); ++s) {
    const double mean = mean_edge_length(originals[s].shape.mesh);
    for (size_t c = 0; c < N; ++c) {
      std::mt19937_64 rng = stream(cfg.seed, kRemeshEdge, fnv1a64(copy_name(s * N + c)));
      edge[s * N + c] = mean * (cfg.remesh_edge_min + (cfg.remesh_edge_max - cfg.remesh_edge_min) * uniform01(rng));
    }
  }
  ShapeOptions so = shape_options(cfg);
  so.k = cfg.model.eigs_needed();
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
    parallel_for(static_cast<int>(edge.size()), 0, [&](int i) {
      const size_t iu = static_cast<size_t>(i);
      if (made[iu] || (owned_only && !mpi::owns(i))) return;
      out[iu] = make(iu);
      made[iu] = 1;
    });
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

Eigen::MatrixXd fit_ground_truth(const DataShape& a, const DataShape& b, int k) {
  if (a.vts.size() != b.vts.size())
    throw InputError(
        a.shape.name + " and " + b.shape.name +
        ": their ground truths have different lengths (different vertex counts with identity ground truth?)");
  return fmap_from_correspondences(a.vts, b.vts, a.shape.basis.evecs, b.shape.basis.evecs, k, k);
}

}  // namespace gfm::training
