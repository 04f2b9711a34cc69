#include "gfm/zoomout.h"

#include <sstream>
#include <stdexcept>

#include "gfm/error.h"
#include "gfm/pointmap.h"

namespace gfm {

std::string ZoomOutSchedule::to_string() const {
  return std::to_string(k0) + ":" + std::to_string(k1) + ":" + std::to_string(step);
}

ZoomOutSchedule parse_zoomout_schedule(const std::string& text) {
  ZoomOutSchedule s;
  std::istringstream in(text);
  std::string part;
  int vals[3] = {0, 0, 1}, count = 0;
  while (std::getline(in, part, ':')) {
    if (count == 3) throw InputError("ZoomOut schedule '" + text + "': expected k0:k1[:step]");
    try {
      size_t used = 0;
      vals[count] = std::stoi(part, &used);
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      throw InputError("ZoomOut schedule '" + text + "': '" + part + "' is not an integer");
    }
    ++count;
  }
  if (count < 2) throw InputError("ZoomOut schedule '" + text + "': expected k0:k1[:step]");
  s.k0 = vals[0];
  s.k1 = vals[1];
  s.step = vals[2];
  if (s.k0 < 1 || s.k1 < s.k0 || s.step < 1)
    throw InputError("ZoomOut schedule '" + text + "': need 1 <= k0 <= k1 and step >= 1");
  return s;
}

ZoomOutResult zoomout(const Eigen::MatrixXd& C_ab, const Eigen::MatrixXd& Phi_a, const Eigen::MatrixXd& Phi_b,
                      const Eigen::VectorXd& mass_b, const ZoomOutSchedule& schedule,
                      const std::function<void(int, int)>& progress) {
  const int k0 = schedule.k0, k1 = schedule.k1;
  if (C_ab.rows() < k0 || C_ab.cols() < k0)
    throw std::invalid_argument("zoomout: the initial map is smaller than k0 = " + std::to_string(k0));
  if (Phi_a.cols() < k1 || Phi_b.cols() < k1)
    throw std::invalid_argument("zoomout: k1 = " + std::to_string(k1) + " exceeds the basis size (" +
                                std::to_string(std::min(Phi_a.cols(), Phi_b.cols())) + ")");
  ZoomOutResult r;
  r.C = C_ab.topLeftCorner(k0, k0);
  int k = k0;
  const int total = schedule.iterations();
  for (int it = 0; k < k1; ++it) {
    if (progress) progress(it, total);
    r.T = pointmap_from_fmap(r.C, Phi_a, Phi_b);
    k = std::min(k + schedule.step, k1);
    r.C = fmap_from_pointmap(r.T, Phi_a, Phi_b, mass_b, k, k);
  }
  r.T = pointmap_from_fmap(r.C, Phi_a, Phi_b);
  if (progress) progress(total, total);
  return r;
}

}  // namespace gfm
