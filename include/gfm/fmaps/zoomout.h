// ZoomOut (Melzi et al. 2019): spectral upsampling of a functional map.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>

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
  Eigen::MatrixXd C;  // C_ab at size k1 by k1
  Eigen::VectorXi T;  // T_ba: for every vertex of b, a vertex of a
};

// Starting from C_ab (at least k0 by k0; its top-left k0 block is used), alternates
// T_ba = pointmap_from_fmap(C_ab) and C_ab = fmap_from_pointmap(T_ba) at growing sizes
// k0, k0+step, ..., k1; returns the final C_ab (k1 by k1) and the point map it induces.
// progress (optional) is called with (iteration, total).
ZoomOutResult zoomout(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                      const Eigen::VectorXd& mass_b, const ZoomOutSchedule& schedule,
                      const std::function<void(int, int)>& progress = nullptr);

}  // namespace gfm
