// The point pyramid of the KPConv feature extractor (method.md, feature extractor 1-3): per
// level the points, their neighbour lists for convolution, pooling (strided blocks) and
// nearest upsampling; calibration of the neighbour limits over a dataset; cropping; and
// stacking of several shapes into one batch that the layers run over at once.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "gfm/pointcloud/neighbors.h"

namespace gfm {

// Per-level neighbour limits: conv[l] for the convolution lists of level l (`levels`
// entries), pool[l] for the lists of level l+1 points in level l (`levels - 1` entries).
// 0 = no crop. Empty vectors mean no crop at any level.
struct NeighborLimits {
  std::vector<int> conv;
  std::vector<int> pool;
};

struct PyramidOptions {
  double dl = 0.03;            // cell of level 0; level l has cell dl * 2^l
  int levels = 5;              // levels 0 .. levels-1
  double radius_factor = 2.5;  // neighbour radius r_l = radius_factor * dl * 2^l
  NeighborLimits limits;       // crop at build time (calibrate_neighbor_limits); empty = none
};

// One level of a pyramid; in a stacked pyramid the shapes' points follow one another.
// N_l = points.rows(). Neighbour rows are sorted by distance and padded with the shadow
// index N_l (the stacked total in a batch), which stands for a far point of feature 0.
struct PyramidLevel {
  double cell = 0;           // grid cell: dl * 2^l
  double radius = 0;         // r_l = radius_factor * dl * 2^l (conv and pool)
  double sigma = 0;          // kernel extent sigma_l = dl * 2^l
  Eigen::MatrixXd points;    // N_l by 3
  NeighborMatrix conv;       // N_l by H: level l points within r_l of each level l point
  NeighborMatrix pool;       // N_{l+1} by H: level l points within r_l of each level l+1
                             // point (0 by 0 at the last level)
  Eigen::VectorXi upsample;  // N_l: nearest level l+1 point of each level l point
                             // (empty at the last level)
  std::vector<int> lengths;  // points of each shape of the batch at this level
  std::vector<int> offsets;  // first row of each shape (offsets[s] = sum of lengths[< s])
  int size() const { return static_cast<int>(points.rows()); }
};

struct Pyramid {
  std::vector<PyramidLevel> levels;
  int num_levels() const { return static_cast<int>(levels.size()); }
  int num_shapes() const { return levels.empty() ? 0 : static_cast<int>(levels[0].lengths.size()); }
};

// The pyramid of one shape. `points` (N_0 by 3) are the level 0 points: the shape's
// vertices grid-subsampled at options.dl by the caller (subsample_shape in subsample.h).
// Level l+1 = grid_subsample of level l at cell dl * 2^(l+1). Neighbour lists are cropped to
// options.limits. Throws InputError for no points, levels < 1, dl or radius_factor <= 0,
// or limits of the wrong length or negative.
Pyramid build_pyramid(const Eigen::MatrixXd& points, const PyramidOptions& options = {});

// The smallest n such that at least `fraction` (in (0, 1]) of the counts are <= n:
// KPConv's calibration rule (fraction 0.8: about the 80th percentile). 0 for no counts.
// Throws InputError for a fraction outside (0, 1].
int count_percentile(const std::vector<int>& counts, double fraction);

// Per-level limits from the neighbour counts of uncropped pyramids (a dataset's shapes,
// stacked or not): count_percentile over all rows of each level's conv (resp. pool) lists.
// All pyramids must have the same number of levels. Throws InputError otherwise.
NeighborLimits calibrate_neighbor_limits(const std::vector<Pyramid>& pyramids, double fraction = 0.8);

// The pyramid with each level's lists cropped to the limits (crop_neighbors: the nearest are
// kept, the width shrinks to the largest remaining count). Throws InputError for limits of
// the wrong length or negative.
Pyramid crop_pyramid(const Pyramid& pyramid, const NeighborLimits& limits);

// One batch from several pyramids with the same levels, radii and sigmas: per level the
// points are concatenated, indices shifted by each part's offset (conv and pool into this
// level, upsample into the next), each part's shadow index replaced by the stacked N_l, the
// width the largest of the parts; lengths and offsets list every shape in order. Parts may be
// stacked pyramids themselves. Throws InputError for no parts or mismatched parts.
Pyramid stack_pyramids(const std::vector<const Pyramid*>& parts);

}  // namespace gfm
