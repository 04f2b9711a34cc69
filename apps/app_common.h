// Helpers shared by the command-line tools: error reporting at main, progress on stderr,
// options that every tool takes.
#pragma once

#include <omp.h>
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "gfm/mesh/mesh.h"
#include "gfm/spectral/shape.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "gfm/util/memory.h"
#include "gfm/util/mpi.h"
#include "gfm/util/names.h"

namespace gfm::app {

// Runs body(); turns every exception into one line on stderr and a non-zero exit code
// (2 for bad input, 3 for numerical failure, 4 for anything else). Under an MPI launch the
// line names the rank, and the failing rank ends every rank at once (MPI_Abort), so that
// none is left waiting for it.
inline int run_main(const char* tool, const std::function<int()>& body) {
  const auto fail = [tool](int code, const char* what) {
    const std::string where = mpi::where();
    std::fprintf(stderr, "%s: %s%serror: %s\n", tool, where.c_str(), where.empty() ? "" : ": ", what);
    std::fflush(stderr);
    mpi::abort_all(code);
    return code;
  };
  // Every tool allocates and frees the same large buffers over and over (network calls,
  // eigen-solves, ZoomOut rounds): the freed memory is kept for the next ones.
  keep_freed_memory();
  try {
    return body();
  } catch (const InputError& e) {
    return fail(2, e.what());
  } catch (const NumericalError& e) {
    return fail(3, e.what());
  } catch (const std::exception& e) {
    return fail(4, e.what());
  }
}

// Starts MPI when the tool was launched by mpirun or srun (once per process; finalized at
// exit). Tools that do not split their work over ranks pass split = false: several ranks
// are then refused, since each would repeat the whole job.
inline void start_mpi(int& argc, char**& argv, const char* tool, bool split) {
  static mpi::Session session(&argc, &argv);
  if (!split && mpi::size() > 1)
    throw InputError(std::string(tool) + " does not split its work over MPI ranks: run it as one process");
}

// CLI11's parse errors (a missing file, an option out of range, excluded options) exit 2,
// as every other input error does; --help and --version exit 0.
inline int cli_exit(CLI::App& cli, const CLI::ParseError& e) {
  const int rc = cli.exit(e);
  return rc == 0 ? 0 : 2;
}

// Range checks with short messages (CLI11's own print the largest double in full).
inline CLI::Validator sign_check(bool strict) {
  return CLI::Validator(
      [strict](std::string& text) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        if (end == text.c_str() || *end != '\0') return "'" + text + "' is not a number";
        if (strict ? !(v > 0) : !(v >= 0))
          return std::string("must be ") + (strict ? "positive" : "at least 0") + " (got " + text + ")";
        return "";
      },
      strict ? "POSITIVE" : "NONNEGATIVE");
}
inline const CLI::Validator positive = sign_check(true);
inline const CLI::Validator non_negative = sign_check(false);

// Progress lines on stderr, silenced by --quiet.
struct Log {
  const char* tool = "gfm";
  bool quiet = false;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  template <typename... Args>
  void operator()(const char* fmt, Args... args) const {
    if (quiet) return;
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::fprintf(stderr, "[%s %7.2fs] ", tool, t);
    if constexpr (sizeof...(Args) == 0)
      std::fputs(fmt, stderr);
    else
      std::fprintf(stderr, fmt, args...);
    std::fputc('\n', stderr);
  }
};

// Removes the temporary files that killed runs left in each folder (remove_orphan_temporaries),
// saying how many; "" entries are skipped. Over MPI ranks, rank 0 alone does it.
inline void remove_orphans(const Log& log, std::initializer_list<std::string> dirs) {
  if (mpi::rank() != 0) return;
  for (const std::string& d : dirs) {
    if (d.empty()) continue;
    if (const int n = remove_orphan_temporaries(d))
      log("removed %d temporary file(s) that killed runs left in %s", n, d.c_str());
  }
}

// Open surfaces. A shape with a boundary is described in the log; one whose area lies mostly
// near its boundary, and a pair of an open shape (a boundary longer than kPartialLength, in
// unit-area units: a cut across a body, not a few holes) with a closed one, get a warning:
// matching part of a shape to a whole one is outside what the method assumes.
constexpr double kMostlyBoundary = 0.5, kPartialLength = 0.25;
inline void report_boundary(const Log& log, const char* role, const Shape& s) {
  const BoundaryReport& b = s.boundary;
  if (b.loops == 0) return;
  log("%s: open surface, %d boundary loop(s) of length %.3g, %.0f%% of its area within %.2g of them", role, b.loops,
      b.length, 100 * b.near_area, kNearBoundary);
  if (b.near_area > kMostlyBoundary)
    std::fprintf(stderr,
                 "warning: %s: %.0f%% of its area lies within %.2g of its boundary; its spectrum, and so its "
                 "map, describes the cut more than the shape\n",
                 s.label().c_str(), 100 * b.near_area, kNearBoundary);
}
inline void warn_partial_pair(const Shape& s1, const Shape& s2) {
  for (const auto& [open, closed] : {std::make_pair(&s1, &s2), std::make_pair(&s2, &s1)})
    if (open->boundary.length > kPartialLength && closed->boundary.loops == 0)
      std::fprintf(stderr,
                   "warning: %s is open (a boundary of length %.3g) and %s is closed: matching part of a "
                   "shape to a whole one is outside the method, expect large errors\n",
                   open->label().c_str(), open->boundary.length, closed->label().c_str());
}

// Options for reading meshes and computing bases, bound into a ShapeOptions.
struct ShapeCli {
  std::string cache_dir = default_cache_dir();
  bool no_cache = false;
  void add(CLI::App& app, ShapeOptions& o) {
    app.add_option("--k-store", o.k, "Eigenpairs computed and stored per shape (ZoomOut needs up to k1)")
        ->capture_default_str()
        ->check(CLI::Range(2, 5000));
    app.add_option_function<std::string>(
           "--mass", [&o](const std::string& name) { o.mass = mass_type_from_string(name); },
           "Mass matrix: lumped or voronoi")
        ->default_str(to_string(o.mass))
        ->check(CLI::IsMember(enum_names<MassType>()));
    app.add_option("--cache-dir", cache_dir, "Folder for cached Laplacian bases ($GFM_CACHE_DIR)")
        ->capture_default_str();
    app.add_flag("--no-cache", no_cache, "Do not read or write cached bases");
    app.add_flag("--triangulate,!--no-triangulate", o.policy.triangulate,
                 "Fan-triangulate polygons (--no-triangulate refuses them)")
        ->capture_default_str();
    app.add_flag("--allow-components", o.policy.allow_components, "Accept meshes with several connected components");
    app.add_flag("--allow-non-manifold", o.policy.allow_non_manifold, "Accept non-manifold edges");
    app.add_flag("--weld,!--no-weld", o.policy.weld,
                 "Weld seams: boundary vertices at exactly the position of another (maps keep the files' vertex ids)")
        ->capture_default_str();
    // Zero-area triangles and unreferenced vertices stay errors here: the first have no
    // cotangent weights, the second no mass, so no Laplacian basis exists for them.
  }
  void finish(ShapeOptions& o) const { o.cache_dir = no_cache ? std::string() : cache_dir; }
};

// The folder that holds `path` ("." for a bare name; "" for an empty path).
inline std::string folder_of(const std::string& path) {
  if (path.empty()) return "";
  const std::filesystem::path p(path);
  return p.has_parent_path() ? p.parent_path().string() : std::string(".");
}

// Throws InputError if the folder that would hold `path` does not exist (checked before
// any long computation, so that a typo does not cost the whole run).
inline void require_output_folder(const std::string& path, const char* what) {
  if (path.empty()) return;
  const std::string dir = folder_of(path);
  if (!std::filesystem::is_directory(dir))
    throw InputError(path + ": cannot write the " + what + ": folder '" + dir + "' does not exist");
}

// Refuses an output that would replace one of the inputs (the same file under another name
// included), or that names a folder, a device, a FIFO or a socket (a symlink is judged by its
// target, which is what gets written). Empty paths are skipped.
inline void require_not_an_input(const std::string& output, const char* what, const std::vector<std::string>& inputs) {
  if (output.empty()) return;
  require_file_name_length(output);
  std::error_code ec;
  const auto st = std::filesystem::status(output, ec);  // a symlink's target
  if (std::filesystem::is_directory(st))
    throw InputError(output + ": cannot write the " + std::string(what) + " there: it is a folder");
  if (std::filesystem::exists(st) && !std::filesystem::is_regular_file(st))
    throw InputError(output + ": cannot write the " + std::string(what) +
                     " there: it is not a regular file (a device, FIFO or socket)");
  for (const std::string& in : inputs) {
    if (in.empty()) continue;
    if (std::filesystem::exists(output, ec) && std::filesystem::equivalent(output, in, ec))
      throw InputError(output + ": the " + std::string(what) + " would overwrite the input " + in);
  }
}

inline void add_threads_option(CLI::App& app, int& threads) {
  app.add_option("--threads", threads, "Worker threads (0 = all cores)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
}
inline void apply_threads(int threads) {
  if (threads > 0) omp_set_num_threads(threads);
}

}  // namespace gfm::app
