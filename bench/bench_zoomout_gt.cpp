// ZoomOut from the ground-truth map: for every test pair of a dataset in the FAUST_r layout,
// the initial map is C21 = Phi1[vts1]^+ Phi2[vts2] at k0 by k0 (method.md's C_gt of the
// reversed pair: the direction whose point map is T12, as gfm-match uses it), refined by
// gfm::zoomout as gfm-match runs it. The error of these maps, scored by gfm-eval, is what a
// network that predicted the ground truth exactly would start from: a reference for how
// much of the refined error is ZoomOut's own.
//
//   bench_zoomout_gt ROOT --out DIR [--zoomout K0:K1:STEP | --no-zoomout] [--mass lumped|voronoi]
//                    [--cache DIR] [--split test] [--reverse]
//
// Writes DIR/SOURCE_TARGET.map (for each source vertex, a target vertex) for the unordered
// pairs of the split, in gfm-match's batch-mode naming. --no-zoomout writes the point map of
// the k0 by k0 map itself. --reverse swaps source and target (the maps are then
// TARGET_SOURCE.map, scored the same way).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "gfm/data/correspondence.h"
#include "gfm/data/dataset.h"
#include "gfm/fmaps/pointmap.h"
#include "gfm/fmaps/zoomout.h"
#include "gfm/spectral/laplacian.h"
#include "gfm/spectral/shape.h"

int main(int argc, char** argv) {
  try {
    std::string root, out_dir, cache, zoom = "30:100:1", mass = "lumped", split = "test";
    bool refine = true, reverse = false;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto next = [&]() -> std::string {
        if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
        return argv[++i];
      };
      if (a == "--out")
        out_dir = next();
      else if (a == "--zoomout")
        zoom = next();
      else if (a == "--no-zoomout")
        refine = false;
      else if (a == "--mass")
        mass = next();
      else if (a == "--cache")
        cache = next();
      else if (a == "--split")
        split = next();
      else if (a == "--reverse")
        reverse = true;
      else if (!a.empty() && a[0] == '-')
        throw std::invalid_argument("unknown option " + a);
      else if (root.empty())
        root = a;
      else
        throw std::invalid_argument("unexpected argument " + a);
    }
    if (root.empty() || out_dir.empty())
      throw std::invalid_argument(
          "usage: bench_zoomout_gt ROOT --out DIR [--zoomout K0:K1:STEP | --no-zoomout] [--mass lumped|voronoi] "
          "[--cache DIR] [--split test] [--reverse]");
    std::filesystem::create_directories(out_dir);
    const gfm::ZoomOutSchedule schedule = gfm::parse_zoomout_schedule(zoom);
    gfm::ShapeOptions sopt;
    sopt.k = std::max(sopt.k, schedule.k1);
    sopt.mass = gfm::mass_type_from_string(mass);
    sopt.cache_dir = cache;

    const gfm::Dataset ds = gfm::open_dataset(root);
    const auto& names = ds.split(split);
    std::vector<gfm::Shape> shapes(names.size());
    std::vector<Eigen::VectorXi> vts(names.size());
    for (size_t i = 0; i < names.size(); ++i) {
      shapes[i] = gfm::load_shape(ds.mesh_path(names[i]), sopt);
      const std::string vts_file = ds.vts_path(names[i]);
      if (vts_file.empty())
        throw std::invalid_argument(names[i] + ": no ground truth (" + root + "/corres/" + names[i] + ".vts)");
      vts[i] = gfm::read_vts(vts_file, shapes[i].num_vertices());
    }
    const auto pairs = gfm::unordered_pairs(names);
    const int k0 = schedule.k0;
    for (size_t p = 0; p < pairs.size(); ++p) {
      auto index = [&](const std::string& n) {
        return static_cast<size_t>(std::find(names.begin(), names.end(), n) - names.begin());
      };
      size_t i1 = index(pairs[p].first), i2 = index(pairs[p].second);
      if (reverse) std::swap(i1, i2);
      const gfm::Shape &s1 = shapes[i1], &s2 = shapes[i2];
      // C21 carries target coefficients to source coefficients: C_ab with a = 2, b = 1.
      const Eigen::MatrixXd C21 =
          gfm::fmap_from_correspondences(vts[i2], vts[i1], s2.basis.evecs, s1.basis.evecs, k0, k0);
      const Eigen::VectorXi T12 = refine ? gfm::zoomout(C21, s2.basis.evecs, s1.basis.evecs, s1.mass, schedule).T
                                         : gfm::pointmap_from_fmap(C21, s2.basis.evecs, s1.basis.evecs);
      gfm::write_map(out_dir + "/" + s1.name + "_" + s2.name + ".map", T12);
      if ((p + 1) % 10 == 0 || p + 1 == pairs.size()) std::fprintf(stderr, "%zu / %zu pairs\n", p + 1, pairs.size());
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_zoomout_gt: %s\n", e.what());
    return 1;
  }
}
