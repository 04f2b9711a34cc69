// gfm-synth OUTPUT_DIR: a family of near-isometric shapes with ground truth, in the FAUST_r
// layout (off/, corres/, splits/), made from nothing but a seed.
#include <filesystem>

#include "app_common.h"
#include "gfm/data/synth.h"

using namespace gfm;

int main(int argc, char** argv) {
  return app::run_main("gfm-synth", [&]() -> int {
    app::start_mpi(argc, argv, "gfm-synth", false);
    CLI::App cli{
        "Make a family of deformed, independently re-meshed shapes with ground-truth correspondences "
        "(FAUST_r layout: off/, corres/*.vts, splits/)."};
    std::string out;
    SynthOptions o;
    app::Log log{"gfm-synth"};
    cli.add_option("OUTPUT_DIR", out, "Folder to write (created if missing)")->required();
    cli.add_option("--shapes", o.num_shapes, "Shapes in the family")
        ->capture_default_str()
        ->check(CLI::Range(2, 10000));
    cli.add_option("--test", o.num_test, "The last N shapes form the test split")
        ->capture_default_str()
        ->check(CLI::Range(1, 10000));
    cli.add_option("--levels", o.base_levels, "Subdivision level of the base shape")
        ->capture_default_str()
        ->check(CLI::Range(2, 7));
    cli.add_option("--edge-length", o.edge_length, "Target edge length of the re-meshing (unit-area units)")
        ->capture_default_str()
        ->check(CLI::Range(0.005, 0.5));
    cli.add_option("--samples", o.num_samples, "Ground-truth sample points (lines per .vts)")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000000));
    cli.add_option("--bend", o.bend, "Largest bend angle (radians)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 3.0));
    cli.add_option("--twist", o.twist, "Largest twist angle (radians)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 3.0));
    cli.add_option("--pose", o.pose,
                   "Rigid pose of each shape: any (random rotation about a random axis) or upright (about the up "
                   "axis y only, as a learned model expects)")
        ->capture_default_str()
        ->check(CLI::IsMember({"any", "upright"}));
    cli.add_option("--seed", o.seed, "Random seed")->capture_default_str();
    cli.add_flag("--quiet,-q", log.quiet, "No progress on stderr");
    try {
      cli.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app::cli_exit(cli, e);
    }
    if (o.num_test >= o.num_shapes) throw InputError("--test must be smaller than --shapes");
    log("making %d shapes (seed %u)", o.num_shapes, o.seed);
    const auto shapes = make_synth_family(o);
    write_synth_dataset(out, shapes, o.num_test);
    log(
        "wrote %s: %d shapes of %d-%d vertices, %d ground-truth points each", out.c_str(), o.num_shapes,
        [&] {
          int m = 1 << 30;
          for (auto& s : shapes) m = std::min(m, s.mesh.num_vertices());
          return m;
        }(),
        [&] {
          int m = 0;
          for (auto& s : shapes) m = std::max(m, s.mesh.num_vertices());
          return m;
        }(),
        static_cast<int>(shapes[0].vts.size()));
    return 0;
  });
}
