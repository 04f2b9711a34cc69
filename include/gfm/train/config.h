// The configuration of a training run (method.md, "Training"): data, model, optimization,
// augmentation and the run, with its JSON form (config.json, the checkpoint's training section,
// gfm-train --config) and its checks.
#pragma once

#include <cstdint>
#include <string>

#include "gfm/nn/geomfmaps.h"
#include "gfm/spectral/laplacian.h"
#include "gfm/util/names.h"

namespace gfm {

// Where the training pairs' correspondences come from.
enum class GroundTruthType {
  Vts,       // "vts": corres/NAME.vts of each shape
  Identity,  // "identity": vertex v of every shape is vertex v of every other (one connectivity, e.g. FAUST_orig)
};
// The optimizer of a training run.
enum class OptimizerType {
  Adam,  // "adam"
  Sgd,   // "sgd": momentum, per-tensor clipping
};
// Which shapes batch norm's statistics come from in training over several MPI ranks.
enum class BatchNormScope {
  Batch,  // "batch": the whole step's batch, summed over the ranks (the weights of one process)
  Rank,   // "rank": each rank's own shapes of it (no sums inside the network; other weights)
};

template <>
struct EnumNames<GroundTruthType> {
  static constexpr const char* what = "ground truth";
  static constexpr EnumName<GroundTruthType> values[] = {{GroundTruthType::Vts, "vts"},
                                                         {GroundTruthType::Identity, "identity"}};
};
template <>
struct EnumNames<OptimizerType> {
  static constexpr const char* what = "optimizer";
  static constexpr EnumName<OptimizerType> values[] = {{OptimizerType::Adam, "adam"}, {OptimizerType::Sgd, "sgd"}};
};
template <>
struct EnumNames<BatchNormScope> {
  static constexpr const char* what = "batch-norm scope";
  static constexpr EnumName<BatchNormScope> values[] = {{BatchNormScope::Batch, "batch"},
                                                        {BatchNormScope::Rank, "rank"}};
};

const char* to_string(GroundTruthType type);                             // "vts" | "identity"
GroundTruthType ground_truth_type_from_string(const std::string& name);  // throws InputError for another name
const char* to_string(OptimizerType type);                               // "adam" | "sgd"
OptimizerType optimizer_type_from_string(const std::string& name);       // throws InputError for another name

struct TrainConfig {
  // Data.
  std::string dataset;                // root folder (off/, corres/, splits/)
  std::string train_split = "train";  // split names ("train", "test", "all")
  // Validation shapes, one of two ways (neither: no validation). val_holdout = N takes the
  // last N shapes of train_split out of training and validates on their pairs, so that
  // choices are made on shapes that are neither trained on nor test shapes (a held-out shape
  // that is in the test split is refused); val_split names another split
  // (scoring a run on it as it goes; not for choosing anything if it is the test split).
  int val_holdout = 0;
  std::string val_split;
  int val_pairs = 10;  // up to N unordered pairs of the validation shapes, spread
                       // over them: (i, i+1) first, then (i, i+2), ... (0: none)
  GroundTruthType ground_truth =
      GroundTruthType::Vts;          // "vts" (corres/NAME.vts) or "identity" (one connectivity, e.g. FAUST_orig)
  int k_store = 100;                 // eigenpairs per shape (cached; gfm-match's default)
  MassType mass = MassType::Lumped;  // "lumped" or "voronoi"
  std::string cache_dir;             // basis cache ("" = none)
  double neighbor_percentile = 0.8;  // neighbour limits calibrated on the training shapes
  // Model.
  nn::GeomFmapsConfig model;
  // The loss: the paper's supervised loss (ground truth read for every training shape), or
  // structural terms that need none (nn::LossWeights), or both. Without a supervised term
  // the training shapes' ground truths are not read; validation scores the geodesic error
  // only when its shapes have theirs.
  nn::LossWeights loss;
  // Optimization.
  OptimizerType optimizer = OptimizerType::Adam;  // "adam" or "sgd" (momentum, per-tensor clipping)
  double lr_start = 1e-3, lr_end = 1e-4;          // exponential decay over the whole run
  double momentum = 0.98;
  double clip_norm = 100;
  int epochs = 6;  // 6: 3.06 / 1.91 on FAUST_r in 16.5 min (docs/results.md)
  int batch_pairs = 4;
  // Over several MPI ranks (one process: no effect). "rank" drops the 74 sums of batch norm's
  // statistics from every step, each a wait for the slower rank (bench/README.md, "Several
  // processes"), and trains other weights than one process would.
  BatchNormScope batch_norm = BatchNormScope::Batch;
  // Augmentation.
  bool rotate_up = true;    // random rotation about the up axis (y)
  bool rotate_all = false;  // random rotation about every axis, uniform over all rotations
                            // (for shapes in any orientation; rotate_up is then ignored)
  double scale_jitter = 0;  // anisotropic scaling in [1 - s, 1 + s] per axis (0: off)
  double noise = 0;         // Gaussian noise on the vertices, sigma (0: off)
  // Re-meshed copies (data/remeshed.h): N copies of every training shape, each re-meshed
  // once before training at an edge length drawn uniformly in [remesh_edge_min,
  // remesh_edge_max] times the shape's mean edge, cached like the bases; every step takes
  // each of its shapes as the original or one of its copies, with equal chances (0: off).
  int remesh_copies = 0;
  double remesh_edge_min = 0.8, remesh_edge_max = 1.25;
  // Run.
  std::uint64_t seed = 1;
  int threads = 0;             // 0 = all cores
  int checkpoint_every = 100;  // steps
  int validate_every = 1;      // epochs (0: only at the end)
  std::string output;          // folder: model.gfm, checkpoint.gfm, log.jsonl, config.json
};

std::string train_config_to_json(const TrainConfig& config, int indent = 2);
// Fields left out keep their defaults; unknown fields are errors (typos must not pass).
TrainConfig train_config_from_json(const std::string& json, const std::string& where);
// Checks ranges and consistency; throws InputError naming `where` and the field.
void validate_train_config(const TrainConfig& config, const std::string& where);

}  // namespace gfm
