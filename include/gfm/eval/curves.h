// Cumulative error curves (the fraction of ground-truth lines below each error threshold,
// method.md "Evaluation"), and their files: CSV for the numbers, SVG for a chart.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>
#include "gfm/util/error.h"

namespace gfm {

// Cumulative curve: fraction[i] = fraction of errors <= thresholds[i], thresholds
// i * max_threshold / (count - 1), i = 0..count-1 (default 0, 0.0025, ..., 0.25).
struct Curve {
  std::string label;
  std::vector<double> thresholds;
  std::vector<double> fraction;
};
Curve cumulative_curve(const Eigen::VectorXd& errors, const std::string& label = "", double max_threshold = 0.25,
                       int count = 101);

// CSV: header "threshold,LABEL1,LABEL2,...", one row per threshold. All curves must share
// their thresholds (InputError otherwise). Atomic.
void write_curves_csv(const std::string& path, const std::vector<Curve>& curves);
// Reads a file written by write_curves_csv (InputError naming the file when malformed).
std::vector<Curve> read_curves_csv(const std::string& path);
// SVG line chart of one or more curves: axes, ticks, grid, axis labels, legend. Atomic.
void write_curves_svg(const std::string& path, const std::vector<Curve>& curves,
                      const std::string& title = "Cumulative geodesic error");

}  // namespace gfm
