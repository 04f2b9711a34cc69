// A training run's folder (private to src/train/): model.gfm, checkpoint.gfm, log.jsonl and
// config.json, how a run meets a folder that holds one already, and what a resumed run must
// share with its checkpoint.
#pragma once

#include <string>

#include "gfm/nn/model_file.h"
#include "gfm/train/trainer.h"

namespace gfm::training {

// The network's types (GeomFmaps, PreparedShape, ModelFile, ...) by their own names.
using namespace ::gfm::nn;

struct RunFolder {
  std::string root, checkpoint, model, log, config;

  explicit RunFolder(const std::string& output);
  // Creates the folder if `create` (rank 0) and checks it against `start`: a fresh start
  // refuses a folder that holds a run, a resumed one needs its checkpoint. Throws InputError.
  void open(RunStart start, bool create) const;
  // Keeps the log's lines up to step `keep_through_step` (a resumed run's), and drops a line
  // cut by a crash.
  void rewrite_log(long keep_through_step) const;
};

// The checkpoint's configuration, checked against this run's: the training fields a resumed
// run must share with it (all but the run's own: threads, output, cadences, cache, dataset
// folder), and the ranks when batch norm is per rank. Returns the checkpoint's model
// configuration (its calibrated neighbour limits). Throws InputError naming the fields that
// differ.
GeomFmapsConfig check_resume(const ModelFile& checkpoint, const TrainConfig& cfg, const std::string& where);

// The configuration a model or checkpoint file holds: the model's, with the training
// configuration and the MPI ranks that trained it.
std::string file_config(const TrainConfig& cfg);

}  // namespace gfm::training
