// Training of the GeomFmaps model on a dataset in the FAUST_r layout (method.md,
// "Training"): all ordered pairs of the training shapes, batches of pairs, augmentation,
// Adam or momentum SGD, checkpoints that resume exactly, validation on held-out pairs.
//
// Determinism: the pair order of epoch e and the augmentation of step s are drawn from
// generators seeded by (seed, e) and (seed, s), so a run is a function of its
// configuration and its thread count, and a resumed run repeats the uninterrupted one
// bit for bit (the checkpoint holds the weights, the optimizer state and the step).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "gfm/nn/geomfmaps.h"
#include "gfm/spectral/shape.h"
#include "gfm/train/augment.h"
#include "gfm/train/config.h"

namespace gfm {

struct TrainProgress {
  long step = 0, total_steps = 0;
  int epoch = 0, epochs = 0;
  double loss = 0;       // of the last step
  double mean_loss = 0;  // over the epoch so far
  double steps_per_second = 0;
  double eta_seconds = 0;
};

struct ValidationResult {
  long step = 0;
  double loss = 0;      // mean training loss over the validation pairs
  double error = 0;     // mean geodesic error (x100 not applied), point map from the layer's C
  bool scored = false;  // error is measured (the validation shapes have ground truth)
};

// What one step trains on (TrainHooks::batch, called before the step's loss; for tests and
// debugging). Each of the batch's shapes is a training shape or one of its re-meshed copies
// (name NAME~c), with its ground truth; `prepared` is what the network gets (a moved shape's
// own preparation when the step moves it, on the rank that runs it).
struct TrainBatch {
  long step = 0;  // 0-based
  std::vector<const Shape*> shapes;
  std::vector<const Eigen::VectorXi*> vts;
  std::vector<const nn::PreparedShape*> prepared;
  std::vector<std::pair<int, int>> pairs;    // (source, target), indices into shapes
  std::vector<const Eigen::MatrixXd*> C_gt;  // k by k, of each pair
};

struct TrainHooks {
  std::function<void(const std::string&)> log;         // messages
  std::function<void(const TrainProgress&)> progress;  // after every step
  std::function<void(const ValidationResult&)> validated;
  std::function<void(const TrainBatch&)> batch;  // before every step's loss
  long stop_after = 0;                           // stop (with a checkpoint) once this many steps are done; 0 = never
};

struct TrainResult {
  long steps = 0;
  bool finished = false;  // false when stopped by stop_after
  std::vector<ValidationResult> validation;
  std::string model_path;  // the final model (when finished)
};

// How a run meets its output folder. fresh: the folder must not hold a run yet (a
// model.gfm, checkpoint.gfm or log.jsonl); resume: continue from output/checkpoint.gfm;
// overwrite: start afresh and replace the run that is there.
enum class RunStart { fresh, resume, overwrite };

// Trains. Throws InputError for bad data or configuration (and for a fresh start in a folder
// that holds a run), NumericalError when the loss or a gradient turns non-finite (the last
// good checkpoint is kept).
TrainResult train(const TrainConfig& config, RunStart start, const TrainHooks& hooks = {});

}  // namespace gfm
