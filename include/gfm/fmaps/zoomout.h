// ZoomOut (Melzi et al. 2019): spectral upsampling of a functional map.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include "gfm/util/error.h"

namespace gfm {

// k0:k1:step. The map grows from k0 to k1 basis functions, step at a time.
struct ZoomOutSchedule {
  int k0 = 30;
  int k1 = 100;
  int step = 1;
  int iterations() const { return (k1 - k0 + step - 1) / step; }
  std::string to_string() const;
};

// Parses "k0:k1:step" (or "k0:k1", step 1); throws InputError on a malformed schedule.
ZoomOutSchedule parse_zoomout_schedule(const std::string& text);

struct ZoomOutResult {
  Eigen::MatrixXd C;                   // C_ab at size k1 by k1
  Eigen::VectorXi T;                   // T_ba: for every vertex of b, a vertex of a
  int iterated_a = 0, iterated_b = 0;  // vertices of a and b the iterations ran on (#V when exact)
};

// Starting from C_ab (at least k0 by k0; its top-left k0 block is used), alternates
// T_ba = pointmap_from_fmap(C_ab) and C_ab = fmap_from_pointmap(T_ba) at growing sizes
// k0, k0+step, ..., k1; returns the final C_ab (k1 by k1) and the point map it induces.
// progress (optional) is called with (iteration, total). This is the exact variant: every
// iteration searches all of a's vertices for every vertex of b, a cost that grows with
// #V_a * #V_b (bench/README.md, "Large meshes": 123.5 s for 20:80:1 at 110k vertices).
ZoomOutResult zoomout(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                      const Eigen::VectorXd& mass_b, const ZoomOutSchedule& schedule,
                      const std::function<void(int, int)>& progress = nullptr);

// Sampled ZoomOut (Melzi et al. 2019, large meshes): the same iterations on `samples`
// farthest-point samples of each shape (farthest_point_sampling of the vertex positions
// V_a, V_b, Euclidean, starting from vertex 0), then one point map at full resolution.
//   - Sample: S_a, S_b. A shape with at most `samples` vertices is used whole (S = all of
//     its vertices, in order); samples = 0 means exact for both, the function above.
//   - Point map: for every sample y of b, the sample x of a whose row of
//     Phi_a[S_a, :k] C_ab^T is nearest to Phi_b[y, :k].
//   - Functional map: C_ab = Phi_b[S_b, :k]^T W Pi Phi_a[S_a, :k], W the diagonal of cell
//     masses: the weight of a sample of b is the sum of mass_b over the vertices of b whose
//     nearest sample (Euclidean) it is. The weights add up to the area of b, each sample
//     stands for the patch of surface around it, and a whole shape gets W = M_b exactly.
//   - At the end: T_ba for every vertex of b, from the final C_ab (k1 by k1), as in the
//     exact variant's last step.
// With both shapes whole the result is that of the exact variant, bit for bit. The
// iterations search samples by samples; only the final point map searches the full shapes.
// samples must be 0 or at least k1 (the fit needs as many samples as basis functions);
// throws InputError otherwise or when V_a, V_b do not have a row per vertex.
ZoomOutResult zoomout(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                      const Eigen::VectorXd& mass_b, const Eigen::MatrixXd& V_a, const Eigen::MatrixXd& V_b,
                      const ZoomOutSchedule& schedule, int samples,
                      const std::function<void(int, int)>& progress = nullptr);

// The automatic choice between the variants: samples < 0 ("auto") gives 0 (exact) when
// both shapes have at most kZoomOutExactMaxVertices vertices, else kZoomOutDefaultSamples;
// samples >= 0 is returned as given. The threshold keeps shapes of FAUST_r's size (5000
// vertices, and 20k once subdivided) exact, where the exact variant takes seconds; at 110k it
// takes minutes (measured in bench/README.md, "Large meshes").
constexpr int kZoomOutAutoSamples = -1;
constexpr int kZoomOutExactMaxVertices = 20000;
constexpr int kZoomOutDefaultSamples = 3000;
int resolve_zoomout_samples(int samples, int num_vertices_a, int num_vertices_b);

}  // namespace gfm
