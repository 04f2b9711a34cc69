// The automatic (learning-free) matching pipeline:
//   WKS/HKS descriptors -> regularized functional map -> ZoomOut -> point map.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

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
  double orient = 10;               // weight of the orientation-preserving term, relative to the
                                    // descriptors' (fmap.h, OrientedFmap); 0 = off. Chosen on pairs
                                    // of FAUST_r training shapes (bench/README.md)
  int orient_descriptors = 20;      // descriptors whose orientation operators enter the term
                                    // (evenly spaced over the descriptor columns; at most all)
  bool zoomout = true;
  ZoomOutSchedule schedule{20, 80, 1};  // the measured best accuracy per second (bench/zoomout_schedule.sh)
  int zoomout_samples = kZoomOutAutoSamples;  // ZoomOut's iterations on this many farthest-point samples
                                              // of each shape (zoomout.h); 0 = exact; kZoomOutAutoSamples:
                                              // exact up to kZoomOutExactMaxVertices vertices on both shapes,
                                              // else kZoomOutDefaultSamples (resolve_zoomout_samples)
};

struct MatchResult {
  Eigen::VectorXi T12;       // for each source vertex, its target vertex (0-based)
  Eigen::MatrixXd C21_init;  // k by k descriptor map, target coefficients -> source coefficients
  Eigen::MatrixXd C21;       // final map (k1 by k1 after ZoomOut, else C21_init)
  double seconds_descriptors = 0, seconds_fmap = 0, seconds_zoomout = 0;  // descriptors: learned features with a model
  int zoomout_samples = 0;   // the samples ZoomOut ran with (0: exact, or no ZoomOut)
  int faces_reoriented = 0;  // faces of either mesh whose winding the orientation term reversed (orient_faces)
};

using ProgressFn = std::function<void(const std::string& stage, int done, int total)>;

// Matches source S1 to target S2. The functional maps are C21 (pull-back by T12:
// functions on the target to functions on the source), the direction whose induced point
// map is T12 (see pointmap.h).
MatchResult match_shapes(const Shape& source, const Shape& target, const MatchOptions& options,
                         const ProgressFn& progress = nullptr);

// The last stage of both pipelines: from r.C21_init, ZoomOut (options.zoomout, with
// options.schedule, options.zoomout_samples) or the point map of C21_init; fills r.C21, r.T12,
// r.zoomout_samples and r.seconds_zoomout.
void refine_match(MatchResult& r, const Shape& source, const Shape& target, const MatchOptions& options,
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

// Throws InputError when options.zoomout_samples is neither kZoomOutAutoSamples, 0 nor at
// least the schedule's k1 (both pipelines check it; the tools before reading any shape).
void validate_zoomout_samples(const MatchOptions& options);

}  // namespace gfm
