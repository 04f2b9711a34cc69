// Validation during training (private to src/train/): the pairs of the validation shapes, and
// their mean training loss and (with ground truth) geodesic error under the current weights.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "gfm/eval/geodesic.h"
#include "gfm/nn/geomfmaps.h"
#include "train/shapes.h"

namespace gfm::training {

// Up to max unordered pairs of names, spread over the shapes: first every neighbouring pair
// (i, i+1), then (i, i+2), and so on, so that 10 pairs of 10 shapes use every shape.
std::vector<std::pair<std::string, std::string>> spread_pairs(const std::vector<std::string>& names, size_t max);

class Validation {
 public:
  Validation() = default;
  // Loads the shapes of up to cfg.val_pairs pairs of `names` (spread_pairs), on this rank alone.
  Validation(const Dataset& ds, const std::vector<std::string>& names, const TrainConfig& cfg, const Log& log);

  bool empty() const { return pairs_.empty(); }
  // The network's preparation of every validation shape (once the model's configuration is final).
  void prepare(const GeomFmapsConfig& model);
  // One geodesic oracle per shape (its disk cache opened), kept across calls of run(): its rows
  // stay in memory. Called once, at the end of the run's set-up.
  void open_oracles();
  // The mean training loss and, when the shapes have ground truth, the mean geodesic error of
  // the point map from the layer's C (as gfm-match --model --no-zoomout computes it) over the pairs.
  ValidationResult run(GeomFmaps<float>& model, const float* params, long step);

 private:
  std::vector<DataShape> shapes_;
  std::vector<std::pair<int, int>> pairs_;  // indices into shapes_
  std::vector<std::unique_ptr<GeodesicOracle>> oracles_;
  std::string cache_dir_;
  int k_ = 0;
  bool scored_ = false;  // every shape has ground truth: the error is measured
};

}  // namespace gfm::training
