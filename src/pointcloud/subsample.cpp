#include "gfm/pointcloud/subsample.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>

#include "gfm/util/error.h"
#include "util/text.h"

namespace gfm {

namespace {

constexpr int kAxisBits = 21;  // three axes packed into one 63-bit key
constexpr std::int64_t kAxisCells = std::int64_t(1) << kAxisBits;

}  // namespace

GridSubsample grid_subsample(const Eigen::MatrixXd& points, double dl, const std::vector<CarriedRows>& carried) {
  if (!(dl > 0) || !std::isfinite(dl))
    throw InputError("grid_subsample: cell size must be positive and finite (got " + format_number(dl) + ")");
  if (points.cols() != 3)
    throw InputError("grid_subsample: points must be N by 3 (got " + std::to_string(points.cols()) + " columns)");
  const Eigen::Index n = points.rows();
  for (size_t j = 0; j < carried.size(); ++j)
    if (carried[j].rows.rows() != n)
      throw InputError("grid_subsample: carried matrix " + std::to_string(j) + " has " +
                       std::to_string(carried[j].rows.rows()) + " rows, expected " + std::to_string(n));
  if (!points.allFinite()) throw InputError("grid_subsample: points have NaN or infinite coordinates");

  GridSubsample out;
  out.assignment.resize(n);
  if (n == 0) {
    out.points.resize(0, 3);
    out.counts.resize(0);
    for (const CarriedRows& c : carried) out.rows.emplace_back(0, c.rows.cols());
    return out;
  }

  // Integer cell of every point, relative to the lowest cell on each axis.
  Eigen::Matrix<std::int64_t, Eigen::Dynamic, 3, Eigen::RowMajor> cell(n, 3);
  std::int64_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double cmin = points.col(a).minCoeff() / dl, cmax = points.col(a).maxCoeff() / dl;
    if (std::abs(cmin) > 0x1p62 || std::abs(cmax) > 0x1p62)
      throw InputError("grid_subsample: coordinates are too large for cell size " + format_number(dl));
    if (std::floor(cmax) - std::floor(cmin) >= static_cast<double>(kAxisCells))
      throw InputError("grid_subsample: cell size " + format_number(dl) + " is too small for the extent of axis " +
                       std::to_string(a) + " (more than 2^21 cells)");
    lo[a] = static_cast<std::int64_t>(std::floor(cmin));
    hi[a] = static_cast<std::int64_t>(std::floor(cmax));
  }
  for (Eigen::Index i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      // floor is monotone, so the result lies in [lo, hi]; the clamp only guards rounding.
      const std::int64_t c = static_cast<std::int64_t>(std::floor(points(i, a) / dl));
      cell(i, a) = std::clamp(c, lo[a], hi[a]) - lo[a];
    }

  // Sort (key, index): voxels in lexicographic (ix, iy, iz) order, members by input index.
  std::vector<std::pair<std::uint64_t, int>> order(static_cast<size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    const std::uint64_t key = (static_cast<std::uint64_t>(cell(i, 0)) << (2 * kAxisBits)) |
                              (static_cast<std::uint64_t>(cell(i, 1)) << kAxisBits) |
                              static_cast<std::uint64_t>(cell(i, 2));
    order[static_cast<size_t>(i)] = {key, static_cast<int>(i)};
  }
  std::sort(order.begin(), order.end());

  // Runs of equal keys: start[v] .. start[v+1] in `order` are the members of voxel v.
  std::vector<int> start;
  start.reserve(order.size() + 1);
  for (size_t s = 0; s < order.size(); ++s)
    if (s == 0 || order[s].first != order[s - 1].first) start.push_back(static_cast<int>(s));
  start.push_back(static_cast<int>(order.size()));
  const int nv = static_cast<int>(start.size()) - 1;

  out.counts.resize(nv);
  out.points.resize(nv, 3);
  for (int v = 0; v < nv; ++v) {
    out.counts(v) = start[v + 1] - start[v];
    double sum[3] = {0, 0, 0};
    for (int s = start[v]; s < start[v + 1]; ++s) {
      const int i = order[s].second;
      out.assignment(i) = v;
      for (int a = 0; a < 3; ++a) sum[a] += points(i, a);
    }
    for (int a = 0; a < 3; ++a) out.points(v, a) = sum[a] / out.counts(v);
  }

  out.rows.reserve(carried.size());
  for (const CarriedRows& c : carried) {
    Eigen::MatrixXd r(nv, c.rows.cols());
    for (Eigen::Index col = 0; col < c.rows.cols(); ++col)
      for (int v = 0; v < nv; ++v) {
        double sum = 0;
        for (int s = start[v]; s < start[v + 1]; ++s) sum += c.rows(order[s].second, col);
        r(v, col) = c.reduction == Reduction::Mean ? sum / out.counts(v) : sum;
      }
    out.rows.push_back(std::move(r));
  }
  return out;
}

SubsampledShape subsample_shape(const Eigen::MatrixXd& V, const Eigen::MatrixXd& Phi, const Eigen::VectorXd& mass,
                                double dl) {
  if (Phi.cols() > 0 && (Phi.rows() != V.rows() || mass.size() != V.rows()))
    throw InputError("subsample_shape: Phi (" + std::to_string(Phi.rows()) + " rows) and mass (" +
                     std::to_string(mass.size()) + ") must have one row per vertex (" + std::to_string(V.rows()) + ")");
  SubsampledShape s;
  if (Phi.cols() == 0) {
    GridSubsample g = grid_subsample(V, dl);
    s.points = std::move(g.points);
    s.Phi_sub.resize(s.points.rows(), 0);
    s.MPhi_sub.resize(s.points.rows(), 0);
    s.assignment = std::move(g.assignment);
    return s;
  }
  const Eigen::MatrixXd MPhi = mass.asDiagonal() * Phi;
  GridSubsample g = grid_subsample(V, dl, {{Phi, Reduction::Mean}, {MPhi, Reduction::Sum}});
  s.points = std::move(g.points);
  s.Phi_sub = std::move(g.rows[0]);
  s.MPhi_sub = std::move(g.rows[1]);
  s.assignment = std::move(g.assignment);
  return s;
}

}  // namespace gfm
