// gfm-train: trains the GeomFmaps model (KPConv features + regularized functional-map
// layer) on a dataset in the FAUST_r layout. Every hyperparameter lives in a JSON
// configuration (--print-config shows it with the defaults); options override it.
#include <unistd.h>

#include <cstdio>
#include <sstream>

#include "app_common.h"
#include "gfm/util/fileio.h"
#include "gfm/nn/trainer.h"

using namespace gfm;

namespace {

std::vector<int> parse_widths(const std::string& s) {
  std::vector<int> w;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      size_t used = 0;
      w.push_back(std::stoi(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw InputError("--widths: '" + s + "' is not a comma-separated list of integers");
    }
  }
  return w;
}

std::string clock(double seconds) {
  const long s = static_cast<long>(seconds + 0.5);
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%ld:%02ld:%02ld", s / 3600, (s / 60) % 60, s % 60);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  return app::run_main("gfm-train", [&]() -> int {
    CLI::App cli{
        "Trains the GeomFmaps model on a dataset in the FAUST_r layout (off/, corres/*.vts, splits/).\n"
        "Writes OUTPUT/model.gfm, OUTPUT/checkpoint.gfm (with the optimizer state), OUTPUT/log.jsonl and "
        "OUTPUT/config.json."};
    cli.get_formatter()->column_width(38);
    nn::TrainConfig cfg;
    std::string config_file, widths;
    bool print_config = false, resume = false, no_rotate = false;
    long stop_after = 0;
    app::Log log{"gfm-train"};
    // Options that override the configuration file (only when given).
    std::string o_dataset, o_output, o_optimizer, o_cache, o_gt, o_valsplit;
    int o_holdout = -1, o_epochs = -1, o_batch = -1, o_k = -1, o_threads = -1, o_ckpt = -1, o_val = -1, o_valevery = -1, o_out = -1;
    double o_lambda = -1, o_lr0 = -1, o_lr1 = -1, o_dl = -1, o_scale = -1, o_noise = -1;
    long long o_seed = -1;
    cli.add_option("--config", config_file, "JSON configuration (fields left out keep their defaults)")
        ->check(CLI::ExistingFile);
    cli.add_flag("--print-config", print_config, "Print the configuration (defaults, file, options) and exit");
    cli.add_flag("--resume", resume, "Continue from OUTPUT/checkpoint.gfm exactly where it stopped");
    cli.add_option("--dataset", o_dataset, "Dataset folder (FAUST_r layout)");
    cli.add_option("--output", o_output, "Output folder");
    cli.add_option("--ground-truth", o_gt, "vts (corres/NAME.vts) or identity (shapes sharing one connectivity)")
        ->check(CLI::IsMember({"vts", "identity"}));
    cli.add_option("--epochs", o_epochs, "Epochs over all ordered training pairs")->check(CLI::PositiveNumber);
    cli.add_option("--batch-pairs", o_batch, "Pairs per step")->check(CLI::PositiveNumber);
    cli.add_option("--widths", widths, "Network widths per pyramid level, e.g. 32,64,128,256,512");
    cli.add_option("--out-features", o_out, "Features per point")->check(CLI::PositiveNumber);
    cli.add_option("--k", o_k, "Size of the functional map")->check(CLI::PositiveNumber);
    cli.add_option("--lambda", o_lambda, "Laplacian regularization of the fmap layer (0: the old layer)")
        ->check(CLI::NonNegativeNumber);
    cli.add_option("--dl", o_dl, "Level-0 grid cell (unit-area shapes)")->check(CLI::PositiveNumber);
    cli.add_option("--optimizer", o_optimizer, "adam or sgd")->check(CLI::IsMember({"adam", "sgd"}));
    cli.add_option("--lr-start", o_lr0, "Initial learning rate")->check(CLI::PositiveNumber);
    cli.add_option("--lr-end", o_lr1, "Final learning rate (exponential decay)")->check(CLI::PositiveNumber);
    cli.add_flag("--no-rotate", no_rotate, "No random rotation about the up axis");
    cli.add_option("--scale-jitter", o_scale, "Anisotropic scaling in [1-s, 1+s]")->check(CLI::Range(0.0, 0.99));
    cli.add_option("--noise", o_noise, "Gaussian vertex noise sigma")->check(CLI::NonNegativeNumber);
    cli.add_option("--val-holdout", o_holdout,
                   "Hold the last N training shapes out of training and validate on their pairs")
        ->check(CLI::NonNegativeNumber);
    cli.add_option("--val-split", o_valsplit, "Validate on the pairs of this split instead (e.g. test, to watch a run)");
    cli.add_option("--val-pairs", o_val, "Validation pairs at most (0: none)")->check(CLI::NonNegativeNumber);
    cli.add_option("--validate-every", o_valevery, "Validate every N epochs (0: at the end only)")
        ->check(CLI::NonNegativeNumber);
    cli.add_option("--checkpoint-every", o_ckpt, "Checkpoint every N steps")->check(CLI::PositiveNumber);
    cli.add_option("--seed", o_seed, "Seed of the weights, pair order and augmentation")->check(CLI::NonNegativeNumber);
    cli.add_option("--cache-dir", o_cache, "Folder for cached bases and geodesics");
    cli.add_option("--stop-after", stop_after, "Stop after this many steps (with a checkpoint; --resume continues)")
        ->check(CLI::NonNegativeNumber);
    app::add_threads_option(cli, o_threads);
    cli.add_flag("--quiet,-q", log.quiet, "No progress on stderr");
    try {
      cli.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return cli.exit(e);
    }
    cfg.cache_dir = default_cache_dir();
    if (!config_file.empty()) cfg = nn::train_config_from_json(read_file_bytes(config_file), config_file);
    if (!o_dataset.empty()) cfg.dataset = o_dataset;
    if (!o_output.empty()) cfg.output = o_output;
    if (!o_optimizer.empty()) cfg.optimizer = o_optimizer;
    if (!o_gt.empty()) cfg.ground_truth = o_gt;
    if (!o_cache.empty()) cfg.cache_dir = o_cache;
    if (!widths.empty()) cfg.model.network.widths = parse_widths(widths);
    if (o_epochs > 0) cfg.epochs = o_epochs;
    if (o_batch > 0) cfg.batch_pairs = o_batch;
    if (o_out > 0) cfg.model.network.out_features = o_out;
    if (o_k > 0) cfg.model.k = o_k;
    if (o_lambda >= 0) cfg.model.lambda = o_lambda;
    if (o_dl > 0) cfg.model.network.dl = o_dl;
    if (o_lr0 > 0) cfg.lr_start = o_lr0;
    if (o_lr1 > 0) cfg.lr_end = o_lr1;
    if (no_rotate) cfg.rotate_up = false;
    if (o_scale >= 0) cfg.scale_jitter = o_scale;
    if (o_noise >= 0) cfg.noise = o_noise;
    if (o_holdout >= 0) cfg.val_holdout = o_holdout;
    if (!o_valsplit.empty()) cfg.val_split = o_valsplit;
    if (o_val >= 0) cfg.val_pairs = o_val;
    if (o_valevery >= 0) cfg.validate_every = o_valevery;
    if (o_ckpt > 0) cfg.checkpoint_every = o_ckpt;
    if (o_seed >= 0) cfg.seed = static_cast<std::uint64_t>(o_seed);
    if (o_threads >= 0) cfg.threads = o_threads;
    // The model section is checked by the same rules as a model file's.
    cfg.model = nn::config_from_json(nn::config_to_json(cfg.model), "options");
    if (print_config) {
      std::printf("%s\n", nn::train_config_to_json(cfg).c_str());
      return 0;
    }
    nn::validate_train_config(cfg, config_file.empty() ? "options" : config_file);

    nn::TrainHooks hooks;
    hooks.stop_after = stop_after;
    hooks.log = [&](const std::string& m) { log("%s", m.c_str()); };
    bool bar_open = false;
    const bool tty = isatty(fileno(stderr)) != 0;
    long next_line = 0;
    hooks.progress = [&](const nn::TrainProgress& p) {
      if (log.quiet) return;
      if (!tty) {  // a log file: one line per 5% instead of a redrawn bar
        if (p.step < next_line && p.step != p.total_steps) return;
        next_line = p.step + std::max<long>(1, p.total_steps / 20);
        log("step %ld/%ld  epoch %d/%d  loss %.4g (epoch mean %.4g)  %.2f steps/s  ETA %s", p.step, p.total_steps,
            p.epoch + 1, p.epochs, p.loss, p.mean_loss, p.steps_per_second, clock(p.eta_seconds).c_str());
        return;
      }
      const int width = 30;
      const int filled = static_cast<int>(width * p.step / std::max<long>(1, p.total_steps));
      std::fprintf(stderr, "\r[%.*s%*s] %ld/%ld  epoch %d/%d  loss %.4g (epoch mean %.4g)  %.2f steps/s  ETA %s ",
                   filled, "##############################", width - filled, "", p.step, p.total_steps, p.epoch + 1,
                   p.epochs, p.loss, p.mean_loss, p.steps_per_second, clock(p.eta_seconds).c_str());
      std::fflush(stderr);
      bar_open = true;
    };
    hooks.validated = [&](const nn::ValidationResult& v) {
      if (bar_open) std::fputc('\n', stderr), bar_open = false;
      log("validation at step %ld: spectral loss %.4g, mean geodesic error x100 %.3f", v.step, v.loss, 100 * v.error);
    };
    nn::TrainResult r;
    try {
      r = nn::train(cfg, resume, hooks);
    } catch (...) {
      if (bar_open) std::fputc('\n', stderr);
      throw;
    }
    if (bar_open) std::fputc('\n', stderr);
    if (r.finished)
      log("done: %ld steps, model %s", r.steps, r.model_path.c_str());
    else
      log("stopped after %ld steps; continue with --resume", r.steps);
    return 0;
  });
}
