// The automatic (learning-free) matching pipeline:
//   WKS/HKS descriptors -> regularized functional map -> ZoomOut -> point map
// (the last two are the refinement stage, refine.h).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "gfm/match/options.h"
#include "gfm/spectral/shape.h"

namespace gfm {

// Matches source S1 to target S2. The functional maps are C21 (pull-back by T12:
// functions on the target to functions on the source), the direction whose induced point
// map is T12 (see pointmap.h).
MatchResult match_shapes(const Shape& source, const Shape& target, const MatchOptions& options,
                         const ProgressFn& progress = nullptr);

// Descriptors of a shape as the pipeline computes them (#V by d, columns of unit M-norm).
Eigen::MatrixXd pipeline_descriptors(const Shape& shape, const MatchOptions& options);

// The orientation operators (fmaps/orientation.h) of `count` of the columns of F, evenly
// spaced from the first to the last (all of them when count >= F.cols()), in the first k
// eigenfunctions of the shape, with the faces wound outwards (orient_faces). Adds the faces
// whose winding was reversed to *reoriented, if given.
std::vector<Eigen::MatrixXd> pipeline_orientation_operators(const Shape& shape, const Eigen::MatrixXd& F, int k,
                                                            int count, int* reoriented = nullptr);

// Throws InputError when the options are inconsistent with each other or with the shapes' bases.
void validate_match_options(const MatchOptions& options, int basis_size);

}  // namespace gfm
