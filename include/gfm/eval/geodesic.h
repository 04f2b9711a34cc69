// Geodesic distances on triangle meshes: exact (CGAL Surface_mesh_shortest_path, the
// Mitchell-Mount-Papadimitriou / Xin-Wang exact polyhedral distance), the heat method
// (CGAL Heat_method_3 on the intrinsic Delaunay triangulation), and an exact per-shape
// oracle for the evaluation protocol that answers lists of vertex pairs as cheaply as
// it can and caches its work on disk.
//
// All distances are in the units of the mesh given. The evaluation passes the unit-area
// mesh (gfm::normalize_unit_area), so its distances are already divided by sqrt(area).
// Meshes must be valid triangle meshes (gfm::check_mesh); a vertex not reachable from the
// source (another connected component) gets +infinity.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "gfm/mesh/mesh.h"
#include "gfm/util/error.h"
#include "gfm/util/names.h"

namespace gfm {

// Exact geodesic distance from vertex `source` to every vertex (#V). One call builds the
// CGAL mesh; use ExactGeodesicSolver for many sources.
Eigen::VectorXd exact_geodesic_distances(const Mesh& mesh, int source);

// Keeps the CGAL mesh built once; rows for many sources, in parallel (OpenMP threads, one
// independent shortest-path object per thread on the shared read-only mesh; results are
// identical to the serial ones). Cost: ~0.14 s per source on a 5000-vertex mesh.
class ExactGeodesicSolver {
 public:
  explicit ExactGeodesicSolver(const Mesh& mesh);
  ~ExactGeodesicSolver();
  ExactGeodesicSolver(const ExactGeodesicSolver&) = delete;
  ExactGeodesicSolver& operator=(const ExactGeodesicSolver&) = delete;

  int num_vertices() const;
  // Distances from `source` to every vertex (#V).
  Eigen::VectorXd distances(int source) const;
  // Distances from `source` to the listed vertices only (same cost as a full row: the
  // expensive part is the propagation from the source).
  Eigen::VectorXd distances(int source, const Eigen::VectorXi& targets) const;
  // Rows for many sources: sources.size() by #V, row i for sources[i]. threads <= 0: all.
  // row_done (optional) is called after each row, one call at a time, with the rows done.
  Eigen::MatrixXd rows(const std::vector<int>& sources, int threads = 0,
                       const std::function<void(int done)>& row_done = nullptr) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Heat method (Crane et al. 2013) with CGAL's intrinsic Delaunay refinement: approximate
// geodesic distance from `source` to every vertex (#V). Measured on FAUST_r (5000 V):
// ~11% low for d < 0.02 sqrt(area), ~2% mean relative error overall.
Eigen::VectorXd heat_geodesic_distances(const Mesh& mesh, int source);

// Keeps the heat method's precomputation (intrinsic Delaunay triangulation and the two
// factorized systems): ~0.02 s once, then ~1.6 ms per source on a 5000-vertex mesh.
// Not thread-safe (one solver per thread).
class HeatGeodesicSolver {
 public:
  explicit HeatGeodesicSolver(const Mesh& mesh);
  ~HeatGeodesicSolver();
  HeatGeodesicSolver(const HeatGeodesicSolver&) = delete;
  HeatGeodesicSolver& operator=(const HeatGeodesicSolver&) = delete;

  int num_vertices() const;
  Eigen::VectorXd distances(int source);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// ---------------------------------------------------------------------------------------
// GeodesicOracle: d(a[i], b[i]) for a list of vertex pairs on one mesh.
//
// Exact mode answers every pair with the exact polyhedral distance, choosing per pair the
// cheapest exact route (in this order):
//   1. a == b: 0.
//   2. a cached exact row for a or for b (d is symmetric), in memory or on disk.
//   3. a cached local result for the unordered pair {a, b}.
//   4. a and b share an edge: the edge length (a surface path is never shorter than the
//      straight segment, and the edge is a surface path).
//   5. Local route. R = Dijkstra distance along mesh edges, an upper bound of d(a, b).
//      The geodesic path of length d <= R is a set of points p with |p-a| + |p-b| <= R
//      (an ellipsoid with foci a and b), so every face it crosses has a vertex v with
//      |v-a| + |v-b| <= R + 2 L (L = longest edge). The exact distance on the submesh of
//      those faces (pinched vertices split, only the component of a kept) equals the
//      distance on the full mesh. All local pairs of one vertex a are grouped into one
//      computation on the union of their ellipsoids. A pair goes local when its Dijkstra
//      bound is at most local_radius (and the group's submesh stays below
//      local_max_face_fraction of the mesh; else the group falls through to 6).
//   6. Full rows for the remaining ("far") pairs. Sources are picked greedily among the
//      endpoints of the far pairs (the vertex that covers most of the remaining pairs
//      first), so a vertex that many far pairs share is propagated once. Rows are cached.
// Cost model (5000-vertex FAUST_r mesh, one core): a full row ~0.14 s; a local group costs
// roughly in proportion to its submesh (~1-2 ms for a few hundred faces); Dijkstra bounds
// and submesh extraction are O(#V) per group. Measured (FAUST_r tr_reg_080 -> tr_reg_081,
// a gfm-match map with error 1.18 x100, 2 threads on a loaded machine): 5000 lines ->
// 4364 trivial, 672 pairs in 589 local groups, 0 rows: 0.8 s; the same pair from the disk
// cache: < 0.01 s. The full-row route would need one row per distinct non-trivial
// ground-truth vertex (~640 rows, ~90 s on one core; 5000 rows = ~12 min for all of them).
// A bad map (far errors) degrades to full rows: about one per distinct ground-truth vertex. A good map (errors of a few
// % of sqrt(area)) is therefore answered almost entirely by routes 4-5, and the far pairs of maps into the same target
// share rows. Everything computed is written to cache_dir/geodesic-<hash of the mesh>/ (rows: row-<v>.bin; local
// results: one pairs-*.bin file per call), atomically, so a second run computes nothing. Each file carries checksums of
// its header and payload; a damaged one is never used (see cache_warnings()).
//
// Heat mode: one heat-method row per distinct a (the ground-truth vertex in the
// evaluation); approximate (on the pair above: 1.04 x100 against the exact 1.18, i.e. ~12%
// low, as expected at short range); not cached on disk (~5 s per target shape).
enum class GeodesicMethod {
  Exact,  // "exact"
  Heat,   // "heat"
};
template <>
struct EnumNames<GeodesicMethod> {
  static constexpr const char* what = "geodesic method";
  static constexpr EnumName<GeodesicMethod> values[] = {{GeodesicMethod::Exact, "exact"},
                                                        {GeodesicMethod::Heat, "heat"}};
};
GeodesicMethod geodesic_method_from_string(const std::string& s);  // throws InputError for another name
const char* to_string(GeodesicMethod m);                           // "exact" | "heat"

struct GeodesicOracleOptions {
  GeodesicMethod method = GeodesicMethod::Exact;
  std::string cache_dir;                  // "" = memory only
  int threads = 0;                        // <= 0: all cores
  double local_radius = 0.25;             // max Dijkstra bound (mesh units) for the local route
  double local_max_face_fraction = 0.25;  // a local group larger than this goes to full rows
  bool use_local = true;                  // false: full rows only (for measurements and tests)
  // Progress of a long distances() call: progress(stage, done, total, seconds) with stage
  // "local groups" or "geodesic rows", the items done of that stage's total and the seconds
  // since the stage began; at most one call per progress_seconds (and none for a stage that
  // ends sooner), from one thread at a time.
  std::function<void(const std::string& stage, long done, long total, double seconds)> progress;
  double progress_seconds = 5;
};

struct GeodesicOracleStats {
  long pairs = 0;             // pairs asked
  long trivial = 0;           // a == b or adjacent
  long from_rows = 0;         // answered by a cached or computed row
  long from_local_cache = 0;  // answered by a cached local result
  long local_pairs = 0;       // pairs computed on a local submesh
  long local_groups = 0;      // local submesh computations
  long local_faces = 0;       // sum of submesh faces
  long rows_computed = 0;     // full rows computed
  long rows_loaded = 0;       // full rows read from the disk cache
  long heat_rows = 0;         // heat-method rows computed
  double seconds = 0;         // wall time inside distances()
  double seconds_local = 0;   // of which: Dijkstra bounds + local submeshes
  double seconds_rows = 0;    // of which: full rows
  long computed() const { return local_groups + rows_computed + heat_rows; }
  // Every field once, counts and times apart: the sum below and the exchange between
  // processes (evaluate.cpp) both go through these lists.
  using Stats = GeodesicOracleStats;
  static constexpr std::array<long Stats::*, 10> count_fields() {
    return {&Stats::pairs,       &Stats::trivial,      &Stats::from_rows,   &Stats::from_local_cache,
            &Stats::local_pairs, &Stats::local_groups, &Stats::local_faces, &Stats::rows_computed,
            &Stats::rows_loaded, &Stats::heat_rows};
  }
  static constexpr std::array<double Stats::*, 3> time_fields() {
    return {&Stats::seconds, &Stats::seconds_local, &Stats::seconds_rows};
  }
  GeodesicOracleStats& operator+=(const GeodesicOracleStats& o) {
    for (auto f : count_fields()) this->*f += o.*f;
    for (auto f : time_fields()) this->*f += o.*f;
    return *this;
  }
};
// A field added to the struct must join one of the two lists above.
static_assert(sizeof(GeodesicOracleStats) == 10 * sizeof(long) + 3 * sizeof(double),
              "GeodesicOracleStats: a field is missing from count_fields() or time_fields()");

class GeodesicOracle {
 public:
  // `mesh` as given (the evaluation passes the unit-area mesh).
  explicit GeodesicOracle(const Mesh& mesh, const GeodesicOracleOptions& options = {});
  ~GeodesicOracle();
  GeodesicOracle(const GeodesicOracle&) = delete;
  GeodesicOracle& operator=(const GeodesicOracle&) = delete;

  // d(a[i], b[i]) for every i (a, b: same length, 0-based vertices). Throws
  // InputError for mismatched lengths or out-of-range vertices.
  Eigen::VectorXd distances(const Eigen::VectorXi& a, const Eigen::VectorXi& b);

  const GeodesicOracleStats& stats() const;
  void reset_stats();
  GeodesicMethod method() const;
  const Mesh& mesh() const;
  // Cache folder of this mesh ("" when there is no cache).
  std::string cache_folder() const;
  // The damaged cache entries met so far, one line each (also printed to stderr as
  // "warning: ..."): each was ignored, removed, and what it held recomputed.
  const std::vector<std::string>& cache_warnings() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Cache key of a mesh's geodesics: content hash of V and F, hex.
std::string geodesic_cache_key(const Mesh& mesh);

}  // namespace gfm
