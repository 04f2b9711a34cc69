// The automatic (learning-free) matching pipeline:
//   WKS/HKS descriptors -> regularized functional map -> ZoomOut -> point map.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>

#include "gfm/spectral/shape.h"
#include "gfm/fmaps/zoomout.h"

namespace gfm {

struct MatchOptions {
  int k = 30;                       // size of the descriptor functional map
  std::string descriptors = "wks";  // "wks", "hks" or "wks+hks"
  int num_descriptors = 100;        // descriptors of each kind
  int descriptor_eigs = 100;        // eigenpairs the descriptors use (fixed, so that the ZoomOut
                                    // schedule, which sets how many are stored, does not change them;
                                    // fewer if fewer are stored)
  double lambda = 1e-3;             // Laplacian-commutativity weight of the regularized solve
  bool zoomout = true;
  ZoomOutSchedule schedule{20, 80, 1};  // the measured best accuracy per second (bench/zoomout_schedule.sh)
};

struct MatchResult {
  Eigen::VectorXi T12;       // for each source vertex, its target vertex (0-based)
  Eigen::MatrixXd C21_init;  // k by k descriptor map, target coefficients -> source coefficients
  Eigen::MatrixXd C21;       // final map (k1 by k1 after ZoomOut, else C21_init)
  double seconds_descriptors = 0, seconds_fmap = 0, seconds_zoomout = 0;  // descriptors: learned features with a model
};

using ProgressFn = std::function<void(const std::string& stage, int done, int total)>;

// Matches source S1 to target S2. The functional maps are C21 (pull-back by T12:
// functions on the target to functions on the source), the direction whose induced point
// map is T12 (see pointmap.h).
MatchResult match_shapes(const Shape& source, const Shape& target, const MatchOptions& options,
                         const ProgressFn& progress = nullptr);

// The last stage of both pipelines: from r.C21_init, ZoomOut (options.zoomout, with
// options.schedule) or the point map of C21_init; fills r.C21, r.T12 and r.seconds_zoomout.
void refine_match(MatchResult& r, const Shape& source, const Shape& target, const MatchOptions& options,
                  const ProgressFn& progress = nullptr);

// Descriptors of a shape as the pipeline computes them (#V by d, columns of unit M-norm).
Eigen::MatrixXd pipeline_descriptors(const Shape& shape, const MatchOptions& options);

// Throws InputError when the options are inconsistent with each other or with the shapes' bases.
void validate_match_options(const MatchOptions& options, int basis_size);

}  // namespace gfm
