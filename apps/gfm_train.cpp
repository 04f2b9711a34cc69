// gfm-train: trains the GeomFmaps model (KPConv or DiffusionNet features + regularized
// functional-map layer) on a dataset in the FAUST_r layout. Every hyperparameter lives in a JSON
// configuration (--print-config shows it with the defaults); options override it.
#include <unistd.h>

#include <cstdio>
#include <functional>
#include <sstream>
#include <type_traits>
#include <utility>

#include <nlohmann/json.hpp>

#include "app_common.h"
#include "gfm/train/trainer.h"
#include "gfm/util/fileio.h"
#include "gfm/util/names.h"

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

// The tool: options bound to the configuration's fields, so that --help shows each default.
// After parsing, the options that were given are copied onto the configuration read from
// --config: the command line overrides the file.
struct TrainTool {
  TrainConfig cfg;
  std::string config_file, widths, loss_preset;
  nn::LossWeights loss_given;  // the values of the loss's options (--w-*, --coupling-*)
  // Each loss option and how it sets its field (after --loss's preset, in configure()).
  std::vector<std::pair<CLI::Option*, std::function<void(TrainConfig&)>>> loss_overrides;
  CLI::Option* orient_option = nullptr;
  bool print_config = false, resume = false, overwrite = false, no_rotate = false, rotate_all = false;
  long stop_after = 0;
  app::Log log{"gfm-train"};
  CLI::App* cli_ = nullptr;
  std::vector<std::function<void(TrainConfig&)>> overrides;
  std::vector<CLI::Option*> kpconv_options, diffusion_options;  // of one backbone only
  // The progress bar (or, into a file, a line per 5%).
  bool bar_open = false;
  const bool tty = isatty(fileno(stderr)) != 0;
  long next_line = 0;

  TrainTool() { cfg.cache_dir = default_cache_dir(); }
  void add_options(CLI::App& cli) {
    cli_ = &cli;
    add_run_options(cli);
    add_model_options(cli);
    add_augmentation_and_validation_options(cli);
  }
  void add_run_options(CLI::App& cli);
  void add_model_options(CLI::App& cli);
  void add_augmentation_and_validation_options(CLI::App& cli);
  void configure();  // the file, then the options given over it
  TrainHooks make_hooks();
  void run();

  // An option bound to a field of the configuration.
  template <typename Field>
  CLI::Option* bind(const std::string& name, Field field, const std::string& help) {
    return overriding(cli_->add_option(name, field(cfg), help)->capture_default_str(), field);
  }
  // The same for a field that holds a named enum (gfm/util/names.h): the option takes the
  // enum's names and shows the default by its name.
  template <typename Field>
  CLI::Option* bind_choice(const std::string& name, Field field, const std::string& help) {
    using E = std::decay_t<decltype(field(cfg))>;
    CLI::Option* opt =
        cli_->add_option_function<std::string>(
                name, [this, field](const std::string& value) { field(cfg) = enum_parse<E>(value); }, help)
            ->default_str(enum_name(field(cfg)))
            ->check(CLI::IsMember(enum_names<E>()));
    return overriding(opt, field);
  }
  // An option of the loss's field `field`, applied over the file and --loss's preset.
  template <typename T>
  CLI::Option* loss_option(const std::string& name, T nn::LossWeights::*field, const std::string& help) {
    CLI::Option* opt = cli_->add_option(name, loss_given.*field, help)->capture_default_str();
    loss_overrides.emplace_back(opt, [this, field](TrainConfig& to) { to.loss.*field = loss_given.*field; });
    return opt;
  }
  // A given option's value then overrides the configuration file's (configure()).
  template <typename Field>
  CLI::Option* overriding(CLI::Option* opt, Field field) {
    overrides.push_back([this, opt, field](TrainConfig& to) {
      if (opt->count() > 0) field(to) = field(cfg);
    });
    return opt;
  }
};

void TrainTool::add_run_options(CLI::App& cli) {
  cli.add_option("--config", config_file, "JSON configuration (fields left out keep their defaults)")
      ->check(CLI::ExistingFile);
  cli.add_flag("--print-config", print_config, "Print the configuration (defaults, file, options) and exit");
  cli.add_flag("--resume", resume, "Continue from OUTPUT/checkpoint.gfm exactly where it stopped");
  cli.add_flag("--overwrite", overwrite, "Start afresh in an OUTPUT that holds a run, replacing it")
      ->excludes("--resume");
  bind(
      "--dataset", [](auto& c) -> auto& { return c.dataset; }, "Dataset folder (FAUST_r layout)");
  bind(
      "--output", [](auto& c) -> auto& { return c.output; }, "Output folder");
  bind_choice(
      "--ground-truth", [](auto& c) -> auto& { return c.ground_truth; },
      "vts (corres/NAME.vts) or identity (shapes sharing one connectivity)");
  bind(
      "--epochs", [](auto& c) -> auto& { return c.epochs; }, "Epochs over all ordered training pairs")
      ->check(app::positive);
  bind(
      "--batch-pairs", [](auto& c) -> auto& { return c.batch_pairs; }, "Pairs per step")
      ->check(app::positive);
  bind_choice(
      "--batch-norm", [](auto& c) -> auto& { return c.batch_norm; },
      "Over MPI ranks, batch norm's statistics: the whole batch's (batch; the weights of one process) or "
      "each rank's own shapes' (rank; faster, other weights)");
}

void TrainTool::add_model_options(CLI::App& cli) {
  bind_choice(
      "--backbone", [](auto& c) -> auto& { return c.model.backbone; },
      "Feature extractor: kpconv (the paper's, on subsampled points, reads xyz) or diffusionnet (on the mesh, "
      "reads --input)");
  diffusion_options.push_back(bind_choice(
      "--input", [](auto& c) -> auto& { return c.model.diffusion.input; },
      "diffusionnet: input features, wks or hks (intrinsic: no up axis) or xyz"));
  diffusion_options.push_back(bind(
                                  "--input-features", [](auto& c) -> auto& { return c.model.diffusion.input_features; },
                                  "diffusionnet: WKS energies or HKS times")
                                  ->check(app::positive));
  diffusion_options.push_back(
      bind(
          "--diffusion-eigs", [](auto& c) -> auto& { return c.model.diffusion.eigs; },
          "diffusionnet: eigenpairs of the learned diffusion and of the input (at most --k-store)")
          ->check(app::positive));
  diffusion_options.push_back(bind(
                                  "--diffusion-width", [](auto& c) -> auto& { return c.model.diffusion.width; },
                                  "diffusionnet: channels inside the blocks")
                                  ->check(app::positive));
  diffusion_options.push_back(
      bind(
          "--diffusion-blocks", [](auto& c) -> auto& { return c.model.diffusion.blocks; }, "diffusionnet: blocks")
          ->check(app::positive));
  diffusion_options.push_back(bind(
                                  "--dropout", [](auto& c) -> auto& { return c.model.diffusion.dropout; },
                                  "diffusionnet: dropout probability in the blocks' MLPs (training only)")
                                  ->check(CLI::Range(0.0, 0.99)));
  std::string default_widths;
  for (int w : cfg.model.network.widths) default_widths += (default_widths.empty() ? "" : ",") + std::to_string(w);
  kpconv_options.push_back(
      cli.add_option("--widths", widths, "kpconv: network widths per pyramid level")->default_str(default_widths));
  bind(
      "--out-features", [](auto& c) -> auto& { return c.model.network.out_features; }, "Features per point")
      ->check(app::positive);
  bind(
      "--k", [](auto& c) -> auto& { return c.model.k; }, "Size of the functional map")
      ->check(app::positive);
  bind(
      "--k-store", [](auto& c) -> auto& { return c.k_store; },
      "Eigenpairs computed and cached per shape (at least --k, and --diffusion-eigs)")
      ->check(app::positive);
  bind(
      "--lambda", [](auto& c) -> auto& { return c.model.lambda; },
      "Laplacian regularization of the fmap layer (0: the old layer)")
      ->check(app::non_negative);
  orient_option = bind(
                      "--orient", [](auto& c) -> auto& { return c.model.orient; },
                      "Weight of the orientation-preserving term in the fmap layer, relative to the features' (0: "
                      "off; --loss unsupervised: 1 unless given)")
                      ->check(app::non_negative);
  bind(
      "--orient-features", [](auto& c) -> auto& { return c.model.orient_features; },
      "Learned features whose orientation operators enter the term (evenly spaced)")
      ->check(app::positive);
  kpconv_options.push_back(
      bind(
          "--dl", [](auto& c) -> auto& { return c.model.network.dl; }, "kpconv: level-0 grid cell (unit-area shapes)")
          ->check(app::positive));
  cli.add_option("--loss", loss_preset,
                 "supervised (the paper's loss, on corres/*.vts) or unsupervised (bijectivity, orthogonality and "
                 "coupling with the features' point map, both ways: no ground truth is read); --w-* then change "
                 "single weights")
      ->check(CLI::IsMember({"supervised", "unsupervised"}));
  using W = nn::LossWeights;
  loss_option("--w-supervised", &W::supervised, "Weight of ||C - C_gt||^2")->check(app::non_negative);
  loss_option("--w-bijectivity", &W::bijectivity, "Weight of ||C_ab C_ba - I||^2 (both ways)")
      ->check(app::non_negative);
  loss_option("--w-orthogonality", &W::orthogonality, "Weight of ||C^T C - I||^2 (both maps)")
      ->check(app::non_negative);
  loss_option("--w-laplacian", &W::laplacian, "Weight of ||C L_a - L_b C||^2 (both maps; L: the eigenvalues)")
      ->check(app::non_negative);
  loss_option("--w-coupling", &W::coupling,
              "Weight of ||C_ab - Phi_b^+ Pi_ba Phi_a||^2 (both ways; Pi: the soft point map of the features; "
              "unsupervised: 10)")
      ->check(app::non_negative);
  loss_option("--coupling-temperature", &W::coupling_temperature,
              "Temperature of the coupling term's softmax (features of unit length)")
      ->check(app::positive);
  loss_option("--coupling-samples", &W::coupling_samples,
              "Farthest-point samples per shape of the coupling term (cost grows as their square)")
      ->check(CLI::Range(1, 20000));
  bind_choice(
      "--optimizer", [](auto& c) -> auto& { return c.optimizer; }, "adam or sgd");
  bind(
      "--lr-start", [](auto& c) -> auto& { return c.lr_start; }, "Initial learning rate")
      ->check(app::positive);
  bind(
      "--lr-end", [](auto& c) -> auto& { return c.lr_end; }, "Final learning rate (exponential decay)")
      ->check(app::positive);
}

void TrainTool::add_augmentation_and_validation_options(CLI::App& cli) {
  cli.add_flag("--no-rotate", no_rotate, "No random rotation (about the up axis, or about every axis)");
  cli.add_flag("--rotate-all", rotate_all,
               "Random rotations about every axis, uniform over all rotations (for shapes in any orientation)")
      ->excludes("--no-rotate");
  bind(
      "--scale-jitter", [](auto& c) -> auto& { return c.scale_jitter; }, "Anisotropic scaling in [1-s, 1+s]")
      ->check(CLI::Range(0.0, 0.99));
  bind(
      "--noise", [](auto& c) -> auto& { return c.noise; }, "Gaussian vertex noise sigma")
      ->check(app::non_negative);
  bind(
      "--remesh-copies", [](auto& c) -> auto& { return c.remesh_copies; },
      "Re-meshed copies of each training shape (made once, cached); each step takes a shape or one of its "
      "copies")
      ->check(CLI::Range(0, 16));
  bind(
      "--remesh-edge-min", [](auto& c) -> auto& { return c.remesh_edge_min; },
      "Shortest target edge of a copy, times the shape's mean edge")
      ->check(app::positive);
  bind(
      "--remesh-edge-max", [](auto& c) -> auto& { return c.remesh_edge_max; },
      "Longest target edge of a copy, times the shape's mean edge")
      ->check(app::positive);
  bind(
      "--val-holdout", [](auto& c) -> auto& { return c.val_holdout; },
      "Hold the last N training shapes out of training and validate on their pairs")
      ->check(app::non_negative);
  bind(
      "--val-split", [](auto& c) -> auto& { return c.val_split; },
      "Validate on the pairs of this split instead (e.g. test, to watch a run; \"\" for none)");
  bind(
      "--val-pairs", [](auto& c) -> auto& { return c.val_pairs; }, "Validation pairs at most (0: none)")
      ->check(app::non_negative);
  bind(
      "--validate-every", [](auto& c) -> auto& { return c.validate_every; },
      "Validate every N epochs (0: at the end only)")
      ->check(app::non_negative);
  bind(
      "--checkpoint-every", [](auto& c) -> auto& { return c.checkpoint_every; }, "Checkpoint every N steps")
      ->check(app::positive);
  bind(
      "--seed", [](auto& c) -> auto& { return c.seed; }, "Seed of the weights, pair order and augmentation");
  bind(
      "--cache-dir", [](auto& c) -> auto& { return c.cache_dir; }, "Folder for cached bases and geodesics");
  cli.add_option("--stop-after", stop_after,
                 "Stop after this many steps (with a checkpoint; --resume continues; 0: no stop)")
      ->capture_default_str()
      ->check(app::non_negative);
  bind(
      "--threads", [](auto& c) -> auto& { return c.threads; }, "Worker threads (0 = all cores)")
      ->check(CLI::Range(0, 1024));
  cli.add_flag("--quiet,-q", log.quiet, "No progress on stderr");
}

void TrainTool::configure() {
  if (mpi::rank() != 0) log.quiet = true;  // rank 0 speaks for a data-parallel run
  bool file_sets_orient = false;
  if (!config_file.empty()) {
    const std::string text = read_file_bytes(config_file);
    TrainConfig from_file = train_config_from_json(text, config_file);
    const nlohmann::json j = nlohmann::json::parse(text);  // valid: read above
    file_sets_orient = j.contains("model") && j["model"].contains("orient");
    for (const auto& apply : overrides) apply(from_file);
    cfg = from_file;
  }
  const bool kpconv = cfg.model.kpconv();
  for (const CLI::Option* opt : kpconv ? diffusion_options : kpconv_options)
    if (opt->count() > 0)
      throw InputError(opt->get_name() + " is an option of the " + (kpconv ? "diffusionnet" : "kpconv") +
                       " backbone, and this run's is " + enum_name(cfg.model.backbone) + " (--backbone)");
  if (!widths.empty()) cfg.model.network.widths = parse_widths(widths);
  // The loss: the file's, then --loss's preset, then single weights.
  if (loss_preset == "supervised") cfg.loss = nn::LossWeights();
  if (loss_preset == "unsupervised") {
    cfg.loss = nn::LossWeights::unsupervised();
    // Every term of the loss is blind to a left-right flip: the layer's orientation term tells
    // them apart (without it, maps of whole pairs came out flipped; docs/method.md).
    if (orient_option->count() == 0 && !file_sets_orient) cfg.model.orient = 1;
  }
  for (const auto& [opt, apply] : loss_overrides)
    if (opt->count() > 0) apply(cfg);
  if (no_rotate) cfg.rotate_up = cfg.rotate_all = false;
  if (rotate_all) cfg.rotate_all = true;
  // The model section is checked by the same rules as a model file's.
  cfg.model = nn::config_from_json(nn::config_to_json(cfg.model), "options");
}

TrainHooks TrainTool::make_hooks() {
  TrainHooks hooks;
  hooks.stop_after = stop_after;
  hooks.log = [this](const std::string& m) { log("%s", m.c_str()); };
  hooks.progress = [this](const TrainProgress& p) {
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
    std::fprintf(stderr, "\r[%.*s%*s] %ld/%ld  epoch %d/%d  loss %.4g (epoch mean %.4g)  %.2f steps/s  ETA %s ", filled,
                 "##############################", width - filled, "", p.step, p.total_steps, p.epoch + 1, p.epochs,
                 p.loss, p.mean_loss, p.steps_per_second, clock(p.eta_seconds).c_str());
    std::fflush(stderr);
    bar_open = true;
  };
  hooks.validated = [this](const ValidationResult& v) {
    if (bar_open) std::fputc('\n', stderr), bar_open = false;
    if (v.scored)
      log("validation at step %ld: loss %.4g, mean geodesic error x100 %.3f", v.step, v.loss, 100 * v.error);
    else
      log("validation at step %ld: loss %.4g (no ground truth to score the maps)", v.step, v.loss);
  };
  return hooks;
}

void TrainTool::run() {
  app::remove_orphans(log, {cfg.cache_dir, cfg.output});
  TrainResult r;
  try {
    r = train(cfg, resume ? RunStart::resume : overwrite ? RunStart::overwrite : RunStart::fresh, make_hooks());
  } catch (...) {
    if (bar_open) std::fputc('\n', stderr);
    throw;
  }
  if (bar_open) std::fputc('\n', stderr);
  if (r.finished)
    log("done: %ld steps, model %s", r.steps, r.model_path.c_str());
  else
    log("stopped after %ld steps; continue with --resume", r.steps);
}

}  // namespace

int main(int argc, char** argv) {
  return app::run_main("gfm-train", [&]() -> int {
    app::start_mpi(argc, argv, "gfm-train", true);
    CLI::App cli{
        "Trains the GeomFmaps model on a dataset in the FAUST_r layout (off/, corres/*.vts, splits/; corres/ is not "
        "needed with --loss unsupervised).\n"
        "Writes OUTPUT/model.gfm, OUTPUT/checkpoint.gfm (with the optimizer state), OUTPUT/log.jsonl and "
        "OUTPUT/config.json."};
    cli.get_formatter()->column_width(38);
    TrainTool tool;
    tool.add_options(cli);
    try {
      cli.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app::cli_exit(cli, e);
    }
    tool.configure();
    if (tool.print_config) {
      std::printf("%s\n", train_config_to_json(tool.cfg).c_str());
      return 0;
    }
    validate_train_config(tool.cfg, tool.config_file.empty() ? "options" : tool.config_file);
    tool.run();
    return 0;
  });
}
