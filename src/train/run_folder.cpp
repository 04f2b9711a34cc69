#include "train/run_folder.h"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "gfm/util/mpi.h"

namespace gfm::training {

namespace {

using json = nlohmann::json;
namespace fs = std::filesystem;

// The part of the configuration that a resumed run must share with the checkpoint.
json resume_key(const TrainConfig& c) {
  json j = json::parse(train_config_to_json(c));
  for (const char* k : {"threads", "output", "checkpoint_every", "validate_every", "cache_dir", "dataset"}) j.erase(k);
  j["model"].erase("conv_limits");  // calibrated at the start of the run
  j["model"].erase("pool_limits");
  return j;
}

}  // namespace

RunFolder::RunFolder(const std::string& output)
    : root(output),
      checkpoint((fs::path(output) / "checkpoint.gfm").string()),
      model((fs::path(output) / "model.gfm").string()),
      log((fs::path(output) / "log.jsonl").string()),
      config((fs::path(output) / "config.json").string()) {}

void RunFolder::open(RunStart start, bool create) const {
  if (create && !fs::is_directory(root)) {
    std::error_code ec;
    fs::create_directories(root, ec);
    if (ec) throw InputError(root + ": cannot create the output folder (" + ec.message() + ")");
  }
  if (start == RunStart::resume && !fs::exists(checkpoint))
    throw InputError(checkpoint + ": no checkpoint to resume from");
  if (start == RunStart::fresh)
    for (const std::string& p : {model, checkpoint, log})
      if (fs::exists(p))
        throw InputError(root + ": holds a run already (" + fs::path(p).filename().string() +
                         "); continue it with --resume, or replace it with --overwrite");
}

void RunFolder::rewrite_log(long keep_through_step) const {
  std::ifstream in(log);
  std::string line, kept;
  while (std::getline(in, line)) {
    try {
      const json j = json::parse(line);
      if (j.contains("step") && j["step"].get<long>() <= keep_through_step) kept += line + "\n";
    } catch (const json::exception&) {
      // A line cut by a crash: dropped.
    }
  }
  atomic_write_string(log, kept);
}

GeomFmapsConfig check_resume(const ModelFile& checkpoint, const TrainConfig& cfg, const std::string& where) {
  const json stored = json::parse(checkpoint.config_json);
  if (!stored.contains("training")) throw InputError(where + ": not a training checkpoint (no training section)");
  const TrainConfig before = train_config_from_json(stored["training"].dump(), where);
  const json was = resume_key(before), now = resume_key(cfg);
  if (was != now) {
    std::string fields;
    for (const json& d : json::diff(was, now)) fields += (fields.empty() ? "" : ", ") + d["path"].get<std::string>();
    throw InputError(where + ": the checkpoint was made with a different training configuration (differs in " + fields +
                     ")");
  }
  // With batch norm per rank the weights depend on the ranks that share each batch.
  if (cfg.batch_norm == BatchNormScope::Rank && stored.contains("ranks") && stored["ranks"] != mpi::size())
    throw InputError(where + ": the checkpoint was made on " + stored["ranks"].dump() +
                     " MPI ranks with batch norm per rank (--batch-norm rank), whose weights depend on the ranks; "
                     "resume it on " +
                     stored["ranks"].dump() + " ranks (this run has " + std::to_string(mpi::size()) + ")");
  return config_from_json(checkpoint.config_json, where);
}

std::string file_config(const TrainConfig& cfg) {
  json j = json::parse(config_to_json(cfg.model));
  j["training"] = json::parse(train_config_to_json(cfg));
  j["ranks"] = mpi::size();  // the MPI ranks that trained it (--batch-norm rank depends on them)
  return j.dump();
}

}  // namespace gfm::training
