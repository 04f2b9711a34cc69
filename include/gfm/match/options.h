// The options, the result and the progress callback of both matching pipelines (pipeline.h,
// learned.h) and of the refinement stage they share (refine.h).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>

#include "gfm/fmaps/zoomout.h"
#include "gfm/util/names.h"

namespace gfm {

// The descriptors of the automatic pipeline (spectral/descriptors.h).
enum class DescriptorType {
  Wks,     // "wks": wave kernel signatures
  Hks,     // "hks": heat kernel signatures
  WksHks,  // "wks+hks": both, side by side
};
template <>
struct EnumNames<DescriptorType> {
  static constexpr const char* what = "descriptor type";
  static constexpr EnumName<DescriptorType> values[] = {
      {DescriptorType::Wks, "wks"}, {DescriptorType::Hks, "hks"}, {DescriptorType::WksHks, "wks+hks"}};
};

struct MatchOptions {
  int k = 30;  // size of the descriptor functional map
  DescriptorType descriptors = DescriptorType::Wks;
  int num_descriptors = 100;    // descriptors of each kind
  int descriptor_eigs = 100;    // eigenpairs the descriptors use (fixed, so that the ZoomOut
                                // schedule, which sets how many are stored, does not change them;
                                // fewer if fewer are stored)
  double lambda = 1e-3;         // Laplacian-commutativity weight of the regularized solve
  double orient = 10;           // weight of the orientation-preserving term, relative to the
                                // descriptors' (fmap.h, OrientedFmap); 0 = off. Chosen on pairs
                                // of FAUST_r training shapes (bench/README.md)
  int orient_descriptors = 20;  // descriptors whose orientation operators enter the term
                                // (evenly spaced over the descriptor columns; at most all)
  bool zoomout = true;
  ZoomOutSchedule schedule{20, 80, 1};        // the measured best accuracy per second (bench/zoomout_schedule.sh)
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

}  // namespace gfm
