// The training configuration: its JSON form and its checks (train/config.h).
#include <algorithm>
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>
#include <utility>

#include "gfm/train/config.h"
#include "gfm/util/error.h"
#include "util/json_fields.h"

namespace gfm {

const char* to_string(GroundTruthType type) { return enum_name(type); }
GroundTruthType ground_truth_type_from_string(const std::string& name) { return enum_parse<GroundTruthType>(name); }
const char* to_string(OptimizerType type) { return enum_name(type); }
OptimizerType optimizer_type_from_string(const std::string& name) { return enum_parse<OptimizerType>(name); }

namespace {

using json = nlohmann::json;

// The configuration's fields, in one list for both directions (util/json_fields.h). "model"
// is an object of its own (config_to_json, config_from_json).
template <typename Config, typename Field>
void for_each_field(Config& c, Field&& f) {
  f("dataset", c.dataset);
  f("train_split", c.train_split);
  f("val_holdout", c.val_holdout);
  f("val_split", c.val_split);
  f("val_pairs", c.val_pairs);
  f("ground_truth", c.ground_truth);
  f("k_store", c.k_store);
  f("mass", c.mass);
  f("cache_dir", c.cache_dir);
  f("neighbor_percentile", c.neighbor_percentile);
  f("model", c.model);
  f("optimizer", c.optimizer);
  f("lr_start", c.lr_start);
  f("lr_end", c.lr_end);
  f("momentum", c.momentum);
  f("clip_norm", c.clip_norm);
  f("epochs", c.epochs);
  f("batch_pairs", c.batch_pairs);
  f("batch_norm", c.batch_norm);
  f("rotate_up", c.rotate_up);
  f("rotate_all", c.rotate_all);
  f("scale_jitter", c.scale_jitter);
  f("noise", c.noise);
  f("remesh_copies", c.remesh_copies);
  f("remesh_edge_min", c.remesh_edge_min);
  f("remesh_edge_max", c.remesh_edge_max);
  f("seed", c.seed);
  f("threads", c.threads);
  f("checkpoint_every", c.checkpoint_every);
  f("validate_every", c.validate_every);
  f("output", c.output);
}

template <typename Weights, typename Field>
void for_each_loss_field(Weights& w, Field&& f) {
  f("supervised", w.supervised);
  f("bijectivity", w.bijectivity);
  f("orthogonality", w.orthogonality);
  f("laplacian", w.laplacian);
  f("coupling", w.coupling);
  f("coupling_temperature", w.coupling_temperature);
  f("coupling_samples", w.coupling_samples);
}

template <typename T>
constexpr bool is_model = std::is_same_v<std::decay_t<T>, nn::GeomFmapsConfig>;

// "loss" is written only when it is not the paper's supervised loss, so that the
// configuration of a supervised run reads as it did before the other terms.
json train_json(const TrainConfig& c) {
  json j;
  for_each_field(c, [&](const char* key, const auto& value) {
    if constexpr (is_model<decltype(value)>)
      j[key] = json::parse(nn::config_to_json(value));
    else
      j[key] = json_field_value(value);
  });
  if (c.loss != nn::LossWeights()) {
    json l;
    for_each_loss_field(c.loss, [&](const char* key, const auto& value) { l[key] = value; });
    j["loss"] = l;
  }
  return j;
}

}  // namespace

std::string train_config_to_json(const TrainConfig& config, int indent) { return train_json(config).dump(indent); }

TrainConfig train_config_from_json(const std::string& text, const std::string& where) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(where + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.is_object()) throw InputError(where + ": the configuration must be a JSON object");
  const json known = train_json(TrainConfig());
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!known.contains(it.key()) && it.key() != "loss") throw InputError(where + ": unknown field '" + it.key() + "'");
  TrainConfig c;
  if (j.contains("loss")) {
    const json& l = j["loss"];
    if (!l.is_object()) throw InputError(where + ": field 'loss' must be an object");
    json names;
    for_each_loss_field(c.loss, [&](const char* key, auto&) { names[key] = 0; });
    for (auto it = l.begin(); it != l.end(); ++it)
      if (!names.contains(it.key())) throw InputError(where + ": unknown field 'loss." + it.key() + "'");
    for_each_loss_field(c.loss,
                        [&](const char* key, auto& value) { read_json_field(l, key, value, where + " (loss)"); });
  }
  for_each_field(c, [&](const char* key, auto& value) {
    if constexpr (is_model<decltype(value)>) {
      if (!j.contains(key)) return;
      if (!j[key].is_object()) throw InputError(where + ": field 'model' must be an object");
      const std::vector<std::string> km = nn::config_field_names();
      for (auto it = j[key].begin(); it != j[key].end(); ++it)
        if (std::find(km.begin(), km.end(), it.key()) == km.end())
          throw InputError(where + ": unknown field 'model." + it.key() + "'");
      value = nn::config_from_json(j[key].dump(), where + " (model)");
    } else {
      read_json_field(j, key, value, where);
    }
  });
  return c;
}

void validate_train_config(const TrainConfig& c, const std::string& where) {
  auto bad = [&](const std::string& what) { throw InputError(where + ": " + what); };
  if (c.dataset.empty()) bad("'dataset' (the dataset folder) is required");
  if (c.output.empty()) bad("'output' (the output folder) is required");
  if (c.val_pairs < 0) bad("'val_pairs' must be >= 0");
  if (c.val_holdout < 0) bad("'val_holdout' must be >= 0");
  if (c.val_holdout > 0 && !c.val_split.empty())
    bad("'val_holdout' and 'val_split' are two ways to choose validation shapes: give one");
  if (c.val_holdout > 0 && c.val_pairs == 0)
    bad("'val_holdout' takes shapes out of training for validation, but 'val_pairs' is 0");
  if (c.val_holdout == 1) bad("'val_holdout' must be at least 2 (validation needs pairs)");
  if (c.k_store < c.model.eigs_needed())
    bad("'k_store' must be at least model.k" + std::string(c.model.kpconv() ? "" : " and model.diffusion_eigs") + " (" +
        std::to_string(c.model.eigs_needed()) + ")");
  if (!(c.neighbor_percentile > 0 && c.neighbor_percentile <= 1)) bad("'neighbor_percentile' must be in (0, 1]");
  if (!(c.lr_start > 0) || !(c.lr_end > 0)) bad("learning rates must be positive");
  if (!(c.momentum >= 0 && c.momentum < 1)) bad("'momentum' must be in [0, 1)");
  if (!(c.clip_norm >= 0)) bad("'clip_norm' must be >= 0");
  if (c.epochs < 1) bad("'epochs' must be >= 1");
  if (c.batch_pairs < 1) bad("'batch_pairs' must be >= 1");
  if (!(c.scale_jitter >= 0 && c.scale_jitter < 1)) bad("'scale_jitter' must be in [0, 1)");
  if (!(c.noise >= 0)) bad("'noise' must be >= 0");
  // Every copy is kept in memory with its basis: N copies of edges down to 0.5 x the mean
  // edge hold up to 4 N times the training shapes' vertices.
  if (c.remesh_copies < 0 || c.remesh_copies > 16) bad("'remesh_copies' must be in [0, 16]");
  if (!(c.remesh_edge_min >= 0.5 && c.remesh_edge_min <= c.remesh_edge_max && c.remesh_edge_max <= 4))
    bad("'remesh_edge_min' and 'remesh_edge_max' must satisfy 0.5 <= min <= max <= 4 (times the mean edge)");
  const nn::LossWeights& w = c.loss;
  for (auto [name, value] : {std::pair<const char*, double>{"supervised", w.supervised},
                             {"bijectivity", w.bijectivity},
                             {"orthogonality", w.orthogonality},
                             {"laplacian", w.laplacian},
                             {"coupling", w.coupling}})
    if (!(value >= 0)) bad("'loss." + std::string(name) + "' must be >= 0 (got " + std::to_string(value) + ")");
  if (!(w.supervised > 0) && !w.structural()) bad("every term of the loss has weight 0");
  if (!(w.coupling_temperature > 0)) bad("'loss.coupling_temperature' must be > 0");
  if (w.coupling_samples < 1 || w.coupling_samples > 20000) bad("'loss.coupling_samples' must be in [1, 20000]");
  // Fewer samples than basis functions make the coupling's target map low-rank, and pull C to it.
  if (w.coupling > 0 && w.coupling_samples < c.model.k)
    bad("'loss.coupling_samples' (" + std::to_string(w.coupling_samples) + ") must be at least model.k (" +
        std::to_string(c.model.k) + ")");
  if (c.threads < 0) bad("'threads' must be >= 0");
  if (c.checkpoint_every < 1) bad("'checkpoint_every' must be >= 1");
  if (c.validate_every < 0) bad("'validate_every' must be >= 0");
}

}  // namespace gfm
