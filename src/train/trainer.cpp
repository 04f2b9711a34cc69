#include "gfm/train/trainer.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "gfm/nn/optim.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "gfm/util/mpi.h"
#include "gfm/util/stopwatch.h"
#include "train/data_parallel.h"
#include "train/ground_truths.h"
#include "train/random.h"
#include "train/run_folder.h"
#include "train/shapes.h"
#include "train/validation.h"
#include "util/clock.h"
#include "util/threads.h"

namespace gfm {

namespace {

using json = nlohmann::json;
using namespace training;
using nn::GeomFmaps;
using nn::PreparedShape;

std::unique_ptr<nn::Optimizer<float>> make_optimizer(const TrainConfig& cfg, const nn::ParamLayout& layout,
                                                     long total) {
  const nn::LrSchedule sched = nn::LrSchedule::exponential(cfg.lr_start, cfg.lr_end, static_cast<std::uint64_t>(total));
  if (cfg.optimizer == OptimizerType::Adam) {
    nn::AdamOptions o;
    o.schedule = sched;
    return std::make_unique<nn::Adam<float>>(layout, o);
  }
  nn::SgdOptions o;
  o.schedule = sched;
  o.momentum = cfg.momentum;
  o.clip_norm = cfg.clip_norm;
  return std::make_unique<nn::MomentumSgd<float>>(layout, o);
}

// What one step trains on and what it measured: its phases fill it in turn.
struct Step {
  long index = 0;  // 0-based
  int epoch = 0;
  std::vector<int> shape_ids;                // the batch's distinct training shapes
  std::vector<std::pair<int, int>> batch;    // its pairs of training shapes
  std::vector<int> item;                     // the item each shape is run as (itself or a copy)
  std::vector<int> owner;                    // the rank that runs each shape through the network
  std::vector<Eigen::Matrix3d> rotations;    // of each shape
  std::vector<PreparedShape> jittered;       // the moved shapes' preparations (this rank's)
  std::vector<const PreparedShape*> shapes;  // what the network reads for each shape
  std::vector<GeomFmaps<float>::Pair> pairs;
  double loss = 0;
  SyncCost sync;           // the step's all-reduces (several ranks)
  double finite_wait = 0;  // the ranks' agreement on a finite gradient: a wait, not a collective
  double t_augment = 0, t_ground_truth = 0, t_gradient_sum = 0, t_optimizer = 0;
  std::vector<double> busy;  // each rank's time outside its collectives (several ranks)
  Stopwatch watch, whole;

  int local(int s) const {
    return static_cast<int>(std::find(shape_ids.begin(), shape_ids.end(), s) - shape_ids.begin());
  }
  bool mine(size_t q) const { return owner[q] == mpi::rank(); }
};

// A training run: its set-up in the constructor, then run(), a loop over the step's phases in
// the order of the log's phase_seconds (augment, ground_truth, forward, coefficients, pairs,
// backward: the network's loss; gradient_sum, optimizer), with its checkpoints and validations.
// Over MPI ranks every rank trains (its share of each batch); rank 0 alone logs, writes the
// run folder and validates.
class Trainer {
 public:
  Trainer(const TrainConfig& config, RunStart start, const TrainHooks& hooks);
  TrainResult run();

 private:
  void log(const std::string& m) const {
    if (hooks_.log && lead_) hooks_.log(m);
  }
  bool supervised() const { return cfg_.loss.supervised > 0; }  // the loss needs each pair's C_gt
  // Set-up.
  void load_data(const Dataset& ds);
  void configure_model(RunStart start);
  void add_copies_and_prepare();
  void start_weights();
  // The step's phases.
  void draw_batch(Step& s);
  void augment(Step& s);
  void ground_truth(Step& s);
  void loss_and_gradients(Step& s);
  std::optional<std::uint64_t> dropout_seed(const Step& s) const;
  void check_finite(Step& s);
  void optimizer(Step& s);
  // Around the steps.
  void log_step(const Step& s, double elapsed);
  void report_progress(const Step& s, double elapsed, long steps_done);  // steps_done: by this run
  void save_checkpoint();
  void validate();
  void finish();

  TrainConfig cfg_;
  const TrainHooks& hooks_;
  const bool lead_;
  const RunFolder folder_;
  std::unique_ptr<ModelFile> checkpoint_;  // the one resumed from
  // The training shapes (n_ of them) and their re-meshed copies after them: a step runs each
  // of its shapes s as one of these items, s itself or n_ + s * copies + c for copy c.
  std::vector<DataShape> items_;
  int n_ = 0, copies_ = 0;
  Validation validation_;
  std::unique_ptr<GeomFmaps<float>> model_;
  std::vector<float> params_, grads_;
  std::unique_ptr<nn::Optimizer<float>> opt_;
  std::unique_ptr<PairGroundTruths> ground_truths_;
  int num_pairs_ = 0;
  long per_epoch_ = 0, total_ = 0, step_ = 0;
  // Over several ranks an elementwise optimizer (Adam) is split: each rank updates its slice
  // of the weights and keeps that slice of the moments; the weights are gathered after every
  // step, the moments only when a checkpoint needs them.
  bool split_update_ = false;
  std::size_t own_begin_ = 0, own_end_ = 0;
  std::vector<int> order_;  // the pair order of order_epoch_
  int order_epoch_ = -1;
  double epoch_sum_ = 0;
  long epoch_count_ = 0;
  TrainResult result_;
};

Trainer::Trainer(const TrainConfig& config, RunStart start, const TrainHooks& hooks)
    : cfg_(config), hooks_(hooks), lead_(mpi::rank() == 0), folder_(config.output) {
  validate_train_config(config, "training configuration");
  if (cfg_.threads > 0) omp_set_num_threads(cfg_.threads);
  folder_.open(start, lead_);
  mpi::barrier();  // every rank has checked the folder before rank 0 writes into it
  load_data(open_dataset(cfg_.dataset));
  configure_model(start);
  add_copies_and_prepare();
  start_weights();
  validation_.open_oracles();
}

// The training shapes and, on rank 0, the validation pairs' shapes.
void Trainer::load_data(const Dataset& ds) {
  std::vector<std::string> train_names = ds.split(cfg_.train_split);
  std::vector<std::string> val_names;
  if (cfg_.val_holdout > 0) {
    if (train_names.size() < static_cast<size_t>(cfg_.val_holdout) + 2)
      throw InputError(cfg_.dataset + ": split '" + cfg_.train_split + "' has " + std::to_string(train_names.size()) +
                       " shapes, too few to hold " + std::to_string(cfg_.val_holdout) +
                       " out for validation and train on at least 2");
    val_names.assign(train_names.end() - cfg_.val_holdout, train_names.end());
    train_names.resize(train_names.size() - static_cast<size_t>(cfg_.val_holdout));
    for (const std::string& v : val_names)
      if (std::find(ds.test.begin(), ds.test.end(), v) != ds.test.end())
        throw InputError(cfg_.dataset + ": held-out validation shape " + v + " is in the test split (split '" +
                         cfg_.train_split + "' contains test shapes); validation must not see them");
    log("validating on the last " + std::to_string(cfg_.val_holdout) + " shapes of split '" + cfg_.train_split + "' (" +
        val_names.front() + " .. " + val_names.back() + "), held out from training");
  } else if (!cfg_.val_split.empty()) {
    val_names = ds.split(cfg_.val_split);
  }
  if (train_names.size() < 2)
    throw InputError(cfg_.dataset + ": split '" + cfg_.train_split + "' has fewer than 2 shapes");
  log("loading " + std::to_string(train_names.size()) + " training shapes");
  items_ = load_split(
      ds, train_names, cfg_, [this](const std::string& m) { log(m); }, true,
      supervised() ? GroundTruthNeed::Required : GroundTruthNeed::None);
  // Every pair's C_gt needs ground truths of one length: checked here, on every rank alike,
  // rather than where one rank fits one pair's while the others wait for it.
  if (supervised())
    check_ground_truth_lengths(items_);
  else
    log("training without ground truth (the loss has no supervised term)");
  n_ = static_cast<int>(items_.size());
  if (lead_ && cfg_.val_pairs > 0 && !val_names.empty())
    validation_ = Validation(ds, val_names, cfg_, [this](const std::string& m) { log(m); });
}

// The model's configuration: the checkpoint's when resuming, else with neighbour limits
// calibrated on the training shapes (unless the configuration gives them).
void Trainer::configure_model(RunStart start) {
  if (start == RunStart::resume) {
    checkpoint_ = std::make_unique<ModelFile>(load_model(folder_.checkpoint));
    cfg_.model = check_resume(*checkpoint_, cfg_, folder_.checkpoint);
  } else if (cfg_.model.kpconv() && cfg_.model.limits.conv.empty()) {
    std::vector<Pyramid> pyrs;
    for (const DataShape& s : items_) pyrs.push_back(nn::uncropped_pyramid(s.shape, cfg_.model));
    cfg_.model.limits = calibrate_neighbor_limits(pyrs, cfg_.neighbor_percentile);
    std::string lim;
    for (int v : cfg_.model.limits.conv) lim += " " + std::to_string(v);
    log("neighbour limits (conv):" + lim);
  }
}

void Trainer::add_copies_and_prepare() {
  copies_ = cfg_.remesh_copies;
  if (copies_ > 0) {
    log("re-meshing " + std::to_string(copies_) + " copies of each training shape");
    for (DataShape& d : remeshed_copies(items_, cfg_, [this](const std::string& m) { log(m); }))
      items_.push_back(std::move(d));
  }
  for (DataShape& s : items_) s.prepared = nn::prepare_shape(s.shape, cfg_.model);
  validation_.prepare(cfg_.model);
}

// The weights, drawn or resumed, the optimizer, and the run folder's log and configuration.
void Trainer::start_weights() {
  model_ = std::make_unique<GeomFmaps<float>>(cfg_.model);
  model_->set_loss_weights(cfg_.loss);
  params_.assign(model_->num_params(), 0.0f);
  {
    std::mt19937_64 rng = stream(cfg_.seed, kInitialWeights, 0);
    nn::init_params(model_->layout(), params_.data(), rng);
  }
  num_pairs_ = n_ * (n_ - 1);
  per_epoch_ = (num_pairs_ + cfg_.batch_pairs - 1) / cfg_.batch_pairs;
  total_ = per_epoch_ * cfg_.epochs;
  opt_ = make_optimizer(cfg_, model_->layout(), total_);
  if (checkpoint_) {
    model_->load_model_file(*checkpoint_, params_);
    if (!checkpoint_->optimizer) throw InputError(folder_.checkpoint + ": checkpoint has no optimizer state");
    opt_->restore(*checkpoint_->optimizer);
    step_ = static_cast<long>(opt_->steps());
    if (lead_) folder_.rewrite_log(step_);
    log("resuming at step " + std::to_string(step_) + " of " + std::to_string(total_));
  } else if (lead_) {
    atomic_write_string(folder_.log, "");
  }
  if (lead_) atomic_write_string(folder_.config, train_config_to_json(cfg_) + "\n");
  if (mpi::size() > 1) {
    check_batches_fill_ranks(cfg_.seed, cfg_.epochs, n_, cfg_.batch_pairs, mpi::size());
    log("data-parallel over " + std::to_string(mpi::size()) + " MPI ranks" +
        (cfg_.batch_norm == BatchNormScope::Rank ? ", batch norm over each rank's shapes" : ""));
  }
  log(std::to_string(model_->num_params()) + " parameters, " + std::to_string(num_pairs_) + " ordered pairs, " +
      std::to_string(per_epoch_) + " steps per epoch, " + std::to_string(total_) + " steps");
  ground_truths_ = std::make_unique<PairGroundTruths>(items_, n_, cfg_.model.k);
  split_update_ = mpi::size() > 1 && opt_->elementwise();
  const std::size_t align = nn::Optimizer<float>::kSliceAlignment;
  own_begin_ = split_update_ ? mpi::slice_begin(params_.size(), align, mpi::rank()) : 0;
  own_end_ = split_update_ ? mpi::slice_begin(params_.size(), align, mpi::rank() + 1) : params_.size();
  grads_.assign(params_.size(), 0.0f);
}

// The step's pairs and their shapes, and the item that stands for each shape.
void Trainer::draw_batch(Step& s) {
  if (s.epoch != order_epoch_) {  // the pair order of an epoch, drawn once
    std::mt19937_64 order_rng = stream(cfg_.seed, kPairOrder, static_cast<std::uint64_t>(s.epoch));
    order_ = permutation(num_pairs_, order_rng);
    order_epoch_ = s.epoch;
  }
  s.watch = Stopwatch();  // the step's phases are timed from here (the pair order is not in them)
  s.whole = Stopwatch();
  s.batch = batch_pairs_of(order_, s.index % per_epoch_, cfg_.batch_pairs, n_);
  s.shape_ids = shapes_of(s.batch);
}

// Phase "augment": which item stands for each shape, which rank runs it, and its moves. Every
// random number is drawn from the step's stream, in shape order: first the items (with
// re-meshed copies), then the moves. The moved shapes are subsampled and get their pyramids on
// threads of their own.
void Trainer::augment(Step& s) {
  std::mt19937_64 aug = stream(cfg_.seed, kAugmentation, static_cast<std::uint64_t>(s.index));
  s.item.assign(s.shape_ids.begin(), s.shape_ids.end());
  if (copies_ > 0)
    for (size_t q = 0; q < s.item.size(); ++q) {
      const int c = static_cast<int>(aug() % static_cast<std::uint64_t>(copies_ + 1));  // 0: the shape itself
      if (c > 0) s.item[q] = n_ + s.shape_ids[q] * copies_ + (c - 1);
    }
  auto data = [&](size_t q) -> const DataShape& { return items_[static_cast<size_t>(s.item[q])]; };
  s.owner.assign(s.item.size(), 0);
  if (mpi::size() > 1) {
    std::vector<long> points;
    for (size_t q = 0; q < s.item.size(); ++q) points.push_back(network_points(data(q).prepared));
    s.owner = deal_by_points(points, mpi::size());
  }
  std::vector<const Eigen::MatrixXd*> vertices;
  for (size_t q = 0; q < s.item.size(); ++q) vertices.push_back(&data(q).shape.mesh.V);
  StepMoves moves = draw_moves(cfg_, vertices, aug);
  s.rotations = std::move(moves.rotations);
  s.jittered.resize(moves.moved.size());
  parallel_for(static_cast<int>(moves.moved.size()), 0, [&](int q) {
    const size_t qu = static_cast<size_t>(q);
    if (!s.mine(qu)) return;  // another rank runs this shape through the network
    const DataShape& original = data(qu);
    s.jittered[qu] = nn::prepare_shape(original.shape, moves.moved[qu], cfg_.model, &original.prepared);
  });
  const bool moved = !moves.moved.empty();
  for (size_t q = 0; q < s.item.size(); ++q)
    s.shapes.push_back(moved && s.mine(q) ? &s.jittered[q] : &data(q).prepared);
  s.t_augment = s.watch.lap();
}

// Phase "ground_truth": the C_gt of each of the step's pairs of items.
void Trainer::ground_truth(Step& s) {
  std::vector<std::pair<int, int>> batch_items;
  for (const auto& [i, j] : s.batch)
    batch_items.emplace_back(s.item[static_cast<size_t>(s.local(i))], s.item[static_cast<size_t>(s.local(j))]);
  if (supervised()) ground_truths_->fill(batch_items, s.sync);
  s.t_ground_truth = s.watch.lap();
  s.pairs.resize(s.batch.size());
  for (size_t q = 0; q < s.batch.size(); ++q) {
    s.pairs[q].source = s.local(s.batch[q].first);
    s.pairs[q].target = s.local(s.batch[q].second);
    if (supervised()) s.pairs[q].C_gt = &ground_truths_->at(batch_items[q].first, batch_items[q].second);
  }
  if (hooks_.batch) {
    TrainBatch view;
    view.step = s.index;
    for (const int it : s.item) {
      view.shapes.push_back(&items_[static_cast<size_t>(it)].shape);
      view.vts.push_back(&items_[static_cast<size_t>(it)].vts);
    }
    view.prepared = s.shapes;
    for (const auto& p : s.pairs) {
      view.pairs.emplace_back(p.source, p.target);
      view.C_gt.push_back(p.C_gt);
    }
    hooks_.batch(view);
  }
}

// The seed of the step's dropout masks (a backbone with dropout), the same on every rank.
std::optional<std::uint64_t> Trainer::dropout_seed(const Step& s) const {
  if (cfg_.model.kpconv()) return std::nullopt;
  return stream(cfg_.seed, kDropout, static_cast<std::uint64_t>(s.index))();
}

// Phases "forward" to "backward" (the network's loss, timed inside it), then "gradient_sum":
// over several ranks, the whole batch's gradient (or this rank's slice of it) in every rank.
void Trainer::loss_and_gradients(Step& s) {
  std::fill(grads_.begin(), grads_.end(), 0.0f);
  if (mpi::size() > 1) {
    GeomFmaps<float>::DataParallel dp;
    dp.sync_batch_norm = cfg_.batch_norm == BatchNormScope::Batch;
    for (size_t q = 0; q < s.shapes.size(); ++q) dp.owned.push_back(s.mine(q) ? 1 : 0);
    // Pair q is solved on rank q % R: the last of the ranks' repeated work that grows with the batch.
    for (size_t q = 0; q < s.pairs.size(); ++q) dp.pairs_owned.push_back(mpi::owns(static_cast<long>(q)) ? 1 : 0);
    SyncCost& sync = s.sync;
    dp.sum = [&sync](std::vector<double>& v) { sync.time(v.size() * sizeof(double), [&] { mpi::sum_in_place(v); }); };
    s.loss = model_->loss(s.shapes, s.pairs, params_.data(), grads_.data(), &s.rotations, &dp, dropout_seed(s));
    (void)s.watch.lap();
    const std::size_t align = nn::Optimizer<float>::kSliceAlignment;
    if (split_update_)  // this rank's slice of the whole batch's gradient
      s.sync.time(grads_.size() * sizeof(float), [&] { mpi::sum_own_slice(grads_.data(), grads_.size(), align); });
    else  // the whole batch's gradient on every rank
      s.sync.time(grads_.size() * sizeof(float), [&] { mpi::sum_in_place(grads_.data(), grads_.size()); });
  } else {
    s.loss = model_->loss(s.shapes, s.pairs, params_.data(), grads_.data(), &s.rotations, nullptr, dropout_seed(s));
    (void)s.watch.lap();
  }
  s.t_gradient_sum = s.watch.lap();
}

// The loss is the same on every rank; each checks the gradient it holds the sums of.
void Trainer::check_finite(Step& s) {
  bool finite = std::isfinite(s.loss);
  for (size_t i = own_begin_; finite && i < own_end_; ++i) finite = std::isfinite(grads_[i]);
  if (split_update_) {
    Stopwatch check;
    finite = mpi::all_ok(finite);
    s.finite_wait = check.lap();
  }
  if (!finite)
    throw NumericalError("training diverged at step " + std::to_string(s.index) + " (loss " + std::to_string(s.loss) +
                         "): the loss or a gradient is not finite; the last good checkpoint is " + folder_.checkpoint);
}

// Phase "optimizer" (with the finiteness check before it), then each rank's busy time.
void Trainer::optimizer(Step& s) {
  check_finite(s);
  if (split_update_) {
    const std::size_t align = nn::Optimizer<float>::kSliceAlignment;
    opt_->step_slice(params_.data(), grads_.data(), params_.size(), own_begin_, own_end_);
    s.sync.time((own_end_ - own_begin_) * sizeof(float),
                [&] { mpi::gather_slices(params_.data(), params_.size(), align); });
  } else {
    opt_->step(params_.data(), grads_.data(), params_.size());
  }
  s.t_optimizer = s.watch.lap();
  // Over several ranks, each rank's time in the step outside its collectives (its own work,
  // waits excluded), gathered for the log: the faster ranks wait for the slowest.
  if (mpi::size() > 1) {
    s.busy.assign(static_cast<size_t>(mpi::size()), 0.0);
    s.busy[static_cast<size_t>(mpi::rank())] = s.whole.lap() - s.sync.seconds - s.finite_wait;
    mpi::sum_in_place(s.busy);  // one slot per rank, the others' zero: exact
  }
}

// The step's line of log.jsonl (rank 0), with its phases' wall times.
void Trainer::log_step(const Step& s, double elapsed) {
  if (!lead_) return;
  json row{{"step", step_}, {"epoch", s.epoch}, {"loss", s.loss}, {"lr", opt_->current_lr()}, {"seconds", elapsed}};
  if (cfg_.loss.structural()) {  // each term, unweighted (those of weight 0 are not computed)
    const nn::LossParts& p = model_->last_parts();
    json terms;
    if (cfg_.loss.supervised > 0) terms["supervised"] = p.supervised;
    if (cfg_.loss.bijectivity > 0) terms["bijectivity"] = p.bijectivity;
    if (cfg_.loss.orthogonality > 0) terms["orthogonality"] = p.orthogonality;
    if (cfg_.loss.laplacian > 0) terms["laplacian"] = p.laplacian;
    if (cfg_.loss.coupling > 0) terms["coupling"] = p.coupling;
    row["loss_terms"] = terms;
  }
  const GeomFmaps<float>::Phases& ph = model_->last_phases();
  row["phase_seconds"] = {{"augment", s.t_augment},
                          {"ground_truth", s.t_ground_truth},
                          {"forward", ph.forward},
                          {"coefficients", ph.coefficients},
                          {"pairs", ph.pairs},
                          {"backward", ph.backward},
                          {"gradient_sum", s.t_gradient_sum},
                          {"optimizer", s.t_optimizer}};
  if (s.sync.calls > 0) {
    row["batch_shapes"] = s.shapes.size();  // the coefficients' all-reduce grows with it
    row["allreduce_calls"] = s.sync.calls;
    row["allreduce_bytes"] = s.sync.bytes;
    row["allreduce_seconds"] = s.sync.seconds;
  }
  if (!s.busy.empty()) row["rank_busy_seconds"] = s.busy;
  std::ofstream(folder_.log, std::ios::app) << row.dump() << "\n";
}

void Trainer::report_progress(const Step& s, double elapsed, long steps_done) {
  if (!hooks_.progress || !lead_) return;
  TrainProgress p;
  p.step = step_;
  p.total_steps = total_;
  p.epoch = s.epoch;
  p.epochs = cfg_.epochs;
  p.loss = s.loss;
  p.mean_loss = epoch_sum_ / static_cast<double>(epoch_count_);
  p.steps_per_second = static_cast<double>(steps_done) / std::max(elapsed, 1e-9);
  p.eta_seconds = static_cast<double>(total_ - step_) / std::max(p.steps_per_second, 1e-9);
  hooks_.progress(p);
}

void Trainer::save_checkpoint() {
  if (!lead_ && !split_update_) return;
  nn::OptimizerState state = opt_->state();
  if (split_update_)  // every rank takes part; the arrays are per weight (elementwise)
    for (auto& [name, values] : state.f32)
      mpi::gather_slices(values.data(), values.size(), nn::Optimizer<float>::kSliceAlignment);
  if (!lead_) return;
  ModelFile f = model_->to_model_file(params_.data());
  f.config_json = file_config(cfg_);
  f.optimizer = std::move(state);
  save_model(folder_.checkpoint, f);
}

void Trainer::validate() {
  if (validation_.empty()) return;
  const ValidationResult v = validation_.run(*model_, params_.data(), step_);
  result_.validation.push_back(v);
  if (!lead_) return;
  json row{{"step", step_}, {"val_loss", v.loss}};
  if (v.scored) row["val_error"] = v.error;  // the validation shapes have ground truth
  std::ofstream(folder_.log, std::ios::app) << row.dump() << "\n";
  if (hooks_.validated) hooks_.validated(v);
}

// Every batch norm's population statistics over the training shapes, each through the
// network on its own as matching runs them, go into the model (gfm-match --batch-norm
// population). Only the lead writes the model, so only the lead computes them (no
// collective inside). They are not validated here: a map far from the truth needs many
// exact geodesic rows to be scored, which gfm-eval caches on disk and this would not.
void Trainer::finish() {
  validate();
  if (lead_) {
    std::vector<const PreparedShape*> all;
    for (int s = 0; s < n_; ++s) all.push_back(&items_[static_cast<size_t>(s)].prepared);  // no copies
    model_->estimate_population(all, params_.data());
    ModelFile f = model_->to_model_file(params_.data());
    f.config_json = file_config(cfg_);
    save_model(folder_.model, f);
  }
  mpi::barrier();
  result_.steps = step_;
  result_.finished = true;
  result_.model_path = folder_.model;
}

TrainResult Trainer::run() {
  const auto t0 = std::chrono::steady_clock::now();
  const long start_step = step_;
  while (step_ < total_) {
    Step s;  // the step's phases, timed for the log (bench/README.md, "Several processes")
    s.index = step_;
    s.epoch = static_cast<int>(step_ / per_epoch_);
    if (step_ % per_epoch_ == 0) epoch_sum_ = 0, epoch_count_ = 0;
    draw_batch(s);
    augment(s);
    ground_truth(s);
    loss_and_gradients(s);
    optimizer(s);
    ++step_;
    epoch_sum_ += s.loss;
    ++epoch_count_;
    const double elapsed = seconds_since(t0);
    log_step(s, elapsed);
    report_progress(s, elapsed, step_ - start_step);
    const bool epoch_end = step_ % per_epoch_ == 0;
    if (step_ % cfg_.checkpoint_every == 0 || step_ == total_) save_checkpoint();
    if (epoch_end && step_ < total_ && cfg_.validate_every > 0 && (step_ / per_epoch_) % cfg_.validate_every == 0)
      validate();
    if (hooks_.stop_after > 0 && step_ >= hooks_.stop_after && step_ < total_) {
      save_checkpoint();
      result_.steps = step_;
      result_.finished = false;
      return result_;
    }
  }
  finish();
  return result_;
}

}  // namespace

TrainResult train(const TrainConfig& config, RunStart start, const TrainHooks& hooks) {
  return Trainer(config, start, hooks).run();
}

}  // namespace gfm
