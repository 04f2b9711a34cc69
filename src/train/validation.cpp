#include "train/validation.h"

#include <algorithm>

#include "gfm/eval/evaluate.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/util/error.h"

namespace gfm::training {

std::vector<std::pair<std::string, std::string>> spread_pairs(const std::vector<std::string>& names, size_t max) {
  std::vector<std::pair<std::string, std::string>> out;
  for (size_t gap = 1; gap < names.size() && out.size() < max; ++gap)
    for (size_t i = 0; i + gap < names.size() && out.size() < max; ++i) out.emplace_back(names[i], names[i + gap]);
  return out;
}

Validation::Validation(const Dataset& ds, const std::vector<std::string>& names, const TrainConfig& cfg, const Log& log)
    : cache_dir_(cfg.cache_dir) {
  const auto pairs = spread_pairs(names, static_cast<size_t>(cfg.val_pairs));
  std::vector<std::string> used;
  for (const auto& p : pairs)
    for (const std::string& n : {p.first, p.second})
      if (std::find(used.begin(), used.end(), n) == used.end()) used.push_back(n);
  if (log) log("loading " + std::to_string(used.size()) + " validation shapes");
  // Without a supervised term the loss needs no ground truth; the geodesic error is then
  // measured when every validation shape has one.
  shapes_ = load_split(ds, used, cfg, nullptr, false,
                       cfg.loss.supervised > 0 ? GroundTruthNeed::Required : GroundTruthNeed::IfPresent);
  const long with = std::count_if(shapes_.begin(), shapes_.end(), [](const DataShape& s) { return s.vts.size() > 0; });
  scored_ = with == static_cast<long>(shapes_.size());
  std::string why;
  if (with == 0) why = "the validation shapes have no ground truth";
  if (with > 0 && !scored_)
    why = std::to_string(shapes_.size() - static_cast<size_t>(with)) + " of the " + std::to_string(shapes_.size()) +
          " validation shapes have no ground truth";
  if (scored_) {
    if (cfg.loss.supervised > 0) {
      check_ground_truth_lengths(shapes_);  // the supervised loss needs every pair's C_gt
    } else {
      try {
        check_ground_truth_lengths(shapes_);
      } catch (const InputError& e) {
        scored_ = false;
        why = e.what();
      }
    }
  }
  if (log && !scored_) log(why + ": validation gives the loss only");
  auto index = [&](const std::string& n) {
    return static_cast<int>(std::find(used.begin(), used.end(), n) - used.begin());
  };
  for (const auto& p : pairs) pairs_.emplace_back(index(p.first), index(p.second));
}

void Validation::prepare(const GeomFmapsConfig& model) {
  k_ = model.k;
  for (DataShape& s : shapes_) s.prepared = prepare_shape(s.shape, model);
}

void Validation::open_oracles() {
  if (!scored_) return;  // no map is scored
  GeodesicOracleOptions go;
  go.cache_dir = cache_dir_;
  for (const DataShape& s : shapes_) oracles_.push_back(std::make_unique<GeodesicOracle>(s.shape.mesh, go));
}

ValidationResult Validation::run(GeomFmaps<float>& model, const float* params, long step) {
  ValidationResult v;
  v.step = step;
  double loss_sum = 0, err_sum = 0;
  for (const auto& [a, b] : pairs_) {
    const DataShape& A = shapes_[static_cast<size_t>(a)];
    const DataShape& B = shapes_[static_cast<size_t>(b)];
    const Eigen::MatrixXd Cgt = scored_ ? fit_ground_truth(A, B, k_) : Eigen::MatrixXd();
    std::vector<GeomFmaps<float>::Pair> pr(1);
    pr[0].source = 0;
    pr[0].target = 1;
    if (scored_) pr[0].C_gt = &Cgt;
    loss_sum += model.loss({&A.prepared, &B.prepared}, pr, params);
    if (!scored_) continue;
    // T_AB from C_BA (pointmap.h), scored on B.
    const Eigen::MatrixXd C_BA = model.fmap(B.prepared, A.prepared, params);
    const Eigen::VectorXi T =
        pointmap_from_fmap(C_BA, B.shape.basis.evecs.leftCols(k_), A.shape.basis.evecs.leftCols(k_));
    err_sum += evaluate_map(T, A.vts, B.vts, *oracles_[static_cast<size_t>(b)]).mean;
  }
  v.loss = loss_sum / static_cast<double>(pairs_.size());
  v.scored = scored_;
  v.error = scored_ ? err_sum / static_cast<double>(pairs_.size()) : 0.0;
  return v;
}

}  // namespace gfm::training
