// Benchmark of gfm::zoomout, with its inputs exported so that pyFM's zoomout_refine
// (bench/bench_peers.py) refines the very same initial map in the very same bases.
//
//   bench_zoomout SOURCE TARGET --out DIR [--export] [--reps R] [--cache DIR] [--zoomout 30:100:1]
//
// The shapes are loaded as gfm-match loads them (unit area, lumped mass, k = 100 basis).
// C21_init is the descriptor map of gfm::match_shapes (ZoomOut off). Then
// gfm::zoomout(C21_init, Phi2, Phi1, mass1, schedule) is timed R times (what match_shapes
// runs), one JSON line per run on stdout, and its point map T12 (for each source vertex, a
// target vertex) is written to DIR/T12_gfm.txt.
//   --export  also writes, with gfm::write_matrix / write_map (text, full precision):
//             C21_init.txt (30 by 30), Phi1.txt, Phi2.txt (#V by 100), mass1.txt, mass2.txt,
//             V1.txt, V2.txt (the unit-area vertices), T12_init.txt (the point map of C21_init).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "gfm/data/correspondence.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/fmaps/zoomout.h"
#include "gfm/match/pipeline.h"
#include "gfm/spectral/shape.h"

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

}  // namespace

int main(int argc, char** argv) {
  try {
    std::string src, tgt, out_dir, cache, zoom = "30:100:1";
    int reps = 1;
    bool do_export = false;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto next = [&]() -> std::string {
        if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
        return argv[++i];
      };
      if (a == "--out")
        out_dir = next();
      else if (a == "--export")
        do_export = true;
      else if (a == "--reps")
        reps = std::max(1, std::stoi(next()));
      else if (a == "--cache")
        cache = next();
      else if (a == "--zoomout")
        zoom = next();
      else if (!a.empty() && a[0] == '-')
        throw std::invalid_argument("unknown option " + a);
      else if (src.empty())
        src = a;
      else
        tgt = a;
    }
    if (src.empty() || tgt.empty() || out_dir.empty())
      throw std::invalid_argument("usage: bench_zoomout SOURCE TARGET --out DIR [--export] [--reps R] [--cache DIR]");
    std::filesystem::create_directories(out_dir);

    gfm::MatchOptions match;
    match.schedule = gfm::parse_zoomout_schedule(zoom);
    gfm::ShapeOptions sopt;
    sopt.k = std::max(sopt.k, match.schedule.k1);
    sopt.cache_dir = cache;
    const gfm::Shape s1 = gfm::load_shape(src, sopt), s2 = gfm::load_shape(tgt, sopt);

    match.zoomout = false;
    const gfm::MatchResult init = gfm::match_shapes(s1, s2, match);
    if (do_export) {
      gfm::write_matrix(out_dir + "/C21_init.txt", init.C21_init);
      gfm::write_matrix(out_dir + "/Phi1.txt", s1.basis.evecs);
      gfm::write_matrix(out_dir + "/Phi2.txt", s2.basis.evecs);
      gfm::write_matrix(out_dir + "/mass1.txt", s1.mass);
      gfm::write_matrix(out_dir + "/mass2.txt", s2.mass);
      gfm::write_matrix(out_dir + "/V1.txt", s1.mesh.V);
      gfm::write_matrix(out_dir + "/V2.txt", s2.mesh.V);
      gfm::write_map(out_dir + "/T12_init.txt", gfm::pointmap_from_fmap(init.C21_init, s2.basis.evecs, s1.basis.evecs));
    }
    for (int r = 0; r < reps; ++r) {
      const double t0 = now();
      const gfm::ZoomOutResult z = gfm::zoomout(init.C21_init, s2.basis.evecs, s1.basis.evecs, s1.mass, match.schedule);
      const double secs = now() - t0;
      std::printf(
          "{\"bench\":\"zoomout\",\"impl\":\"gfm\",\"pair\":\"%s-%s\",\"n1\":%d,\"n2\":%d,\"schedule\":\"%s\","
          "\"seconds\":%.6f}\n",
          s1.name.c_str(), s2.name.c_str(), s1.num_vertices(), s2.num_vertices(), match.schedule.to_string().c_str(),
          secs);
      std::fflush(stdout);
      if (r == 0) gfm::write_map(out_dir + "/T12_gfm.txt", z.T);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_zoomout: %s\n", e.what());
    return 1;
  }
}
