// Evaluation of point maps by the protocol of Kim et al. 2011 (method.md, "Evaluation"):
// geodesic errors on the target against ground truth, their mean (x100 in the paper's
// tables), and a whole dataset of maps, with CSV and JSON outputs; the cumulative curves
// and their CSV and SVG files are in curves.h.
//
// Errors are measured on the TARGET with T_12 (for each source vertex, a target vertex):
//   e_l = d_S2(T12(vts1[l]), vts2[l])   for every ground-truth line l,
// with d_S2 the geodesic distance on the unit-area target, i.e. already divided by
// sqrt(area(S2)). The oracle is asked for d(vts2[l], T12(vts1[l])): the ground-truth
// vertex first (its rows are reused by every map into the same target).
//
// Symmetry-tolerant variant (FAUST_r's A.sym.vts: line l is the vertex of A that is the
// left-right mirror of the vertex on line l of A.vts). The reflected ground truth matches
// sym1[l] on S1 with vts2[l] on S2. Per line:
//   e_sym_l = min( d_S2(T12(vts1[l]), vts2[l]),  d_S2(T12(sym1[l]), vts2[l]) ),
// so e_sym_l <= e_l line by line; its mean is the "symmetric" score. The second distance
// is only computed where it can win: when |T12(sym1[l]) - vts2[l]| (Euclidean, a lower
// bound of the geodesic) is >= e_l, e_sym_l = e_l exactly without a geodesic query.
// (With heat-method distances this shortcut is approximate, like the distances.)
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "gfm/eval/curves.h"
#include "gfm/eval/geodesic.h"
#include "gfm/util/error.h"

namespace gfm {

// Per-line errors of one map. T12: #V1 entries (target vertices); vts1, vts2 (and sym1 if
// non-empty): same length, 0-based. Throws InputError on mismatched lengths or
// out-of-range indices.
struct PairErrors {
  Eigen::VectorXd errors;      // e_l, one per ground-truth line
  Eigen::VectorXd errors_sym;  // e_sym_l (empty without sym1)
  double mean = 0;             // mean of errors (fraction of sqrt(area); x100 for the tables)
  double mean_sym = 0;         // mean of errors_sym (0 without sym1)
  bool has_sym() const { return errors_sym.size() > 0; }
};

struct MapToEvaluate {
  const Eigen::VectorXi* T12 = nullptr;
  const Eigen::VectorXi* vts1 = nullptr;
  const Eigen::VectorXi* vts2 = nullptr;
  const Eigen::VectorXi* sym1 = nullptr;  // optional
};

PairErrors evaluate_map(const Eigen::VectorXi& T12, const Eigen::VectorXi& vts1, const Eigen::VectorXi& vts2,
                        GeodesicOracle& target, const Eigen::VectorXi& sym1 = Eigen::VectorXi());

// Several maps into the same target in one oracle call (the oracle groups the pairs of
// one ground-truth vertex across maps). Result i for maps[i].
std::vector<PairErrors> evaluate_maps(const std::vector<MapToEvaluate>& maps, GeodesicOracle& target);

// ------------------------------------------------------------------------- datasets
struct EvaluatedPair {
  std::string source, target, map_path;
  int lines = 0;
  double mean = 0;      // fraction of sqrt(area)
  double mean_sym = 0;  // when has_sym
  bool has_sym = false;
};

struct Evaluation {
  std::string label;
  std::string geodesic;  // "exact" or "heat"
  std::vector<EvaluatedPair> pairs;
  double mean = 0;      // mean over pairs of the per-pair means
  double mean_sym = 0;  // same, symmetric variant (when has_sym: every pair had sym.vts)
  bool has_sym = false;
  Curve curve, curve_sym;  // over all lines of all pairs
  GeodesicOracleStats oracle;
  double seconds = 0;
  std::string root, maps_dir, split;  // dataset mode only
};

// Fills mean/mean_sym/has_sym/curves from per-pair results (errors pooled for curves).
void summarize(Evaluation& ev, const std::vector<PairErrors>& errors);

struct DatasetEvalOptions {
  std::string root;            // FAUST_r layout (gfm::open_dataset)
  std::string maps_dir;        // SOURCE_TARGET.map files
  std::string split;           // "" = every .map found; else "train"/"test"/"all": its unordered pairs
  bool allow_missing = false;  // with a split: skip pairs without a map instead of failing
  std::string label = "ours";
  GeodesicOracleOptions geodesic;
};

// Maps found in the folder (SOURCE_TARGET.map, both names shapes of the dataset), or the
// split's unordered pairs {a, b} (file a_b.map, else b_a.map). Throws InputError naming
// the file for an unparsable name, and listing the missing maps unless allow_missing.
std::vector<EvaluatedPair> find_dataset_maps(const DatasetEvalOptions& options,
                                             std::vector<std::string>* missing = nullptr);

// Evaluates every map, grouped by target shape (one oracle per target). progress(done,
// total, message) after each target. Under MPI every rank must call it: the targets are
// shared out (the g-th on rank g % R), the pairs' errors exchanged, and every rank returns
// the whole evaluation; progress then counts the calling rank's pairs.
using EvalProgress = std::function<void(int done, int total, const std::string& message)>;
Evaluation evaluate_dataset(const DatasetEvalOptions& options, const EvalProgress& progress = {});

// JSON summary (means x100, per-pair rows, curves, oracle statistics). Atomic.
void write_evaluation_json(const std::string& path, const Evaluation& ev);
// Per-pair rows as CSV: source,target,lines,mean_x100,mean_sym_x100,map. Atomic.
void write_pairs_csv(const std::string& path, const Evaluation& ev);
// The curves of an evaluation: {curve} or {curve, curve_sym (label + " (sym)")}.
std::vector<Curve> evaluation_curves(const Evaluation& ev);

}  // namespace gfm
