#include "gfm/pointcloud/pyramid.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "gfm/pointcloud/subsample.h"
#include "gfm/util/error.h"
#include "util/text.h"

namespace gfm {

namespace {

void check_limits(const NeighborLimits& limits, int levels, const char* where) {
  const auto check = [&](const std::vector<int>& v, size_t expected, const char* name) {
    if (!v.empty() && v.size() != expected)
      throw InputError(std::string(where) + ": " + name + " limits have " + std::to_string(v.size()) +
                       " entries, expected " + std::to_string(expected) + " (or none)");
    for (int x : v)
      if (x < 0) throw InputError(std::string(where) + ": " + name + " limits must be >= 0");
  };
  check(limits.conv, static_cast<size_t>(levels), "conv");
  check(limits.pool, static_cast<size_t>(std::max(levels - 1, 0)), "pool");
}

int limit_at(const std::vector<int>& v, int l) { return v.empty() ? 0 : v[static_cast<size_t>(l)]; }

}  // namespace

Pyramid build_pyramid(const Eigen::MatrixXd& points, const PyramidOptions& options) {
  if (options.levels < 1) throw InputError("build_pyramid: levels must be >= 1");
  if (!(options.dl > 0) || !std::isfinite(options.dl)) throw InputError("build_pyramid: dl must be positive");
  if (!(options.radius_factor > 0) || !std::isfinite(options.radius_factor))
    throw InputError("build_pyramid: radius_factor must be positive");
  if (points.rows() == 0) throw InputError("build_pyramid: no points");
  check_limits(options.limits, options.levels, "build_pyramid");

  const int nl = options.levels;
  Pyramid pyr;
  pyr.levels.resize(static_cast<size_t>(nl));
  for (int l = 0; l < nl; ++l) {
    PyramidLevel& lev = pyr.levels[static_cast<size_t>(l)];
    lev.cell = std::ldexp(options.dl, l);
    lev.radius = options.radius_factor * lev.cell;
    lev.sigma = lev.cell;
    lev.points = l == 0 ? points : grid_subsample(pyr.levels[static_cast<size_t>(l - 1)].points, lev.cell).points;
    lev.lengths = {lev.size()};
    lev.offsets = {0};
  }

  // One tree per level serves its conv lists, the pool lists of the next level's points and
  // the upsampling of the previous level.
  std::vector<PointTree> trees;
  trees.reserve(static_cast<size_t>(nl));
  for (int l = 0; l < nl; ++l) trees.emplace_back(pyr.levels[static_cast<size_t>(l)].points);
  for (int l = 0; l < nl; ++l) {
    PyramidLevel& lev = pyr.levels[static_cast<size_t>(l)];
    const PointTree& tree = trees[static_cast<size_t>(l)];
    lev.conv = tree.radius_neighbors(lev.points, lev.radius, limit_at(options.limits.conv, l));
    if (l + 1 < nl) {
      const PyramidLevel& next = pyr.levels[static_cast<size_t>(l + 1)];
      lev.pool = tree.radius_neighbors(next.points, lev.radius, limit_at(options.limits.pool, l));
      lev.upsample = trees[static_cast<size_t>(l + 1)].nearest(lev.points);
    }
  }
  return pyr;
}

int count_percentile(const std::vector<int>& counts, double fraction) {
  if (!(fraction > 0 && fraction <= 1))
    throw InputError("count_percentile: fraction must be in (0, 1] (got " + format_number(fraction) + ")");
  if (counts.empty()) return 0;
  // m = the number of counts that must be <= n; the small relative slack keeps products
  // such as 0.07 * 100 = 7.000000000000001 from asking for one more.
  const double total = static_cast<double>(counts.size());
  size_t m = static_cast<size_t>(std::ceil(fraction * total * (1 - 1e-12)));
  m = std::clamp<size_t>(m, 1, counts.size());
  std::vector<int> sorted = counts;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(m - 1), sorted.end());
  return sorted[m - 1];
}

NeighborLimits calibrate_neighbor_limits(const std::vector<Pyramid>& pyramids, double fraction) {
  if (pyramids.empty()) throw InputError("calibrate_neighbor_limits: no pyramids");
  const int nl = pyramids[0].num_levels();
  for (const Pyramid& p : pyramids)
    if (p.num_levels() != nl) throw InputError("calibrate_neighbor_limits: pyramids have different numbers of levels");
  NeighborLimits limits;
  for (int l = 0; l < nl; ++l) {
    std::vector<int> conv, pool;
    for (const Pyramid& p : pyramids) {
      const PyramidLevel& lev = p.levels[static_cast<size_t>(l)];
      const Eigen::VectorXi c = neighbor_counts(lev.conv, lev.size());
      conv.insert(conv.end(), c.data(), c.data() + c.size());
      if (l + 1 < nl) {
        const Eigen::VectorXi q = neighbor_counts(lev.pool, lev.size());
        pool.insert(pool.end(), q.data(), q.data() + q.size());
      }
    }
    limits.conv.push_back(count_percentile(conv, fraction));
    if (l + 1 < nl) limits.pool.push_back(count_percentile(pool, fraction));
  }
  return limits;
}

Pyramid crop_pyramid(const Pyramid& pyramid, const NeighborLimits& limits) {
  const int nl = pyramid.num_levels();
  check_limits(limits, nl, "crop_pyramid");
  Pyramid out = pyramid;
  for (int l = 0; l < nl; ++l) {
    PyramidLevel& lev = out.levels[static_cast<size_t>(l)];
    lev.conv = crop_neighbors(lev.conv, lev.size(), limit_at(limits.conv, l));
    if (l + 1 < nl) lev.pool = crop_neighbors(lev.pool, lev.size(), limit_at(limits.pool, l));
  }
  return out;
}

namespace {

// Copies `src` (rows of one part, shadow src_shadow) into rows [row0, ...) of `dst` (already
// filled with the stacked shadow), adding `shift` to every non-shadow index.
void place_neighbors(NeighborMatrix& dst, Eigen::Index row0, const NeighborMatrix& src, int src_shadow, int shift) {
  for (Eigen::Index i = 0; i < src.rows(); ++i)
    for (Eigen::Index j = 0; j < src.cols(); ++j) {
      const int v = src(i, j);
      if (v == src_shadow) break;  // the rest of the row is padding
      dst(row0 + i, j) = v + shift;
    }
}

}  // namespace

Pyramid stack_pyramids(const std::vector<const Pyramid*>& parts) {
  if (parts.empty()) throw InputError("stack_pyramids: no pyramids");
  for (const Pyramid* p : parts)
    if (!p) throw InputError("stack_pyramids: null pyramid");
  const int nl = parts[0]->num_levels();
  for (const Pyramid* p : parts) {
    if (p->num_levels() != nl) throw InputError("stack_pyramids: pyramids have different numbers of levels");
    for (int l = 0; l < nl; ++l) {
      const PyramidLevel& a = parts[0]->levels[static_cast<size_t>(l)];
      const PyramidLevel& b = p->levels[static_cast<size_t>(l)];
      if (a.cell != b.cell || a.radius != b.radius || a.sigma != b.sigma)
        throw InputError("stack_pyramids: pyramids built with different cells, radii or sigmas at level " +
                         std::to_string(l));
    }
  }
  const size_t np = parts.size();

  // offset[l][p]: first row of part p at level l.
  std::vector<std::vector<int>> offset(static_cast<size_t>(nl), std::vector<int>(np + 1, 0));
  for (int l = 0; l < nl; ++l)
    for (size_t p = 0; p < np; ++p)
      offset[static_cast<size_t>(l)][p + 1] =
          offset[static_cast<size_t>(l)][p] + parts[p]->levels[static_cast<size_t>(l)].size();

  Pyramid out;
  out.levels.resize(static_cast<size_t>(nl));
  for (int l = 0; l < nl; ++l) {
    const size_t ls = static_cast<size_t>(l);
    PyramidLevel& lev = out.levels[ls];
    const PyramidLevel& first = parts[0]->levels[ls];
    lev.cell = first.cell;
    lev.radius = first.radius;
    lev.sigma = first.sigma;
    const std::vector<int>& off = offset[ls];
    const int total = off[np];

    lev.points.resize(total, 3);
    Eigen::Index conv_width = 0, pool_width = 0;
    for (size_t p = 0; p < np; ++p) {
      const PyramidLevel& src = parts[p]->levels[ls];
      lev.points.middleRows(off[p], src.size()) = src.points;
      conv_width = std::max(conv_width, src.conv.cols());
      pool_width = std::max(pool_width, src.pool.cols());
      for (size_t s = 0; s < src.lengths.size(); ++s) {
        lev.offsets.push_back(off[p] + src.offsets[s]);
        lev.lengths.push_back(src.lengths[s]);
      }
    }

    lev.conv = NeighborMatrix::Constant(total, conv_width, total);
    for (size_t p = 0; p < np; ++p) {
      const PyramidLevel& src = parts[p]->levels[ls];
      if (src.conv.rows() != src.size())
        throw InputError("stack_pyramids: a pyramid has conv lists of the wrong size at level " + std::to_string(l));
      place_neighbors(lev.conv, off[p], src.conv, src.size(), off[p]);
    }
    if (l + 1 < nl) {
      const std::vector<int>& next_off = offset[ls + 1];
      lev.pool = NeighborMatrix::Constant(next_off[np], pool_width, total);
      lev.upsample.resize(total);
      for (size_t p = 0; p < np; ++p) {
        const PyramidLevel& src = parts[p]->levels[ls];
        if (src.pool.rows() != parts[p]->levels[ls + 1].size() || src.upsample.size() != src.size())
          throw InputError("stack_pyramids: a pyramid has pool or upsample lists of the wrong size at level " +
                           std::to_string(l));
        place_neighbors(lev.pool, next_off[p], src.pool, src.size(), off[p]);
        lev.upsample.segment(off[p], src.size()) = src.upsample.array() + next_off[p];
      }
    }
  }
  return out;
}

}  // namespace gfm
