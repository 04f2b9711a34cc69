// Correspondence files: FAUST_r ground truth (.vts), point maps (.map), and dense
// matrices (functional maps) as text.
#pragma once

#include <Eigen/Core>
#include <string>

namespace gfm {

// A .vts file: one 1-based vertex index per line (FAUST_r; line l of A.vts and line l of
// B.vts are corresponding vertices). Returns 0-based indices. num_vertices > 0 checks the
// range. Throws InputError naming the file and line for a malformed or out-of-range entry.
Eigen::VectorXi read_vts(const std::string& path, int num_vertices = 0);

// A point map file: one 0-based index per line, line i for vertex i of the source,
// the value a vertex of the target. expected_size > 0 checks the line count,
// target_vertices > 0 checks the range.
Eigen::VectorXi read_map(const std::string& path, int expected_size = 0, int target_vertices = 0);
void write_map(const std::string& path, const Eigen::VectorXi& map);  // atomic

// A dense matrix as text: one row per line, entries separated by spaces (full precision).
void write_matrix(const std::string& path, const Eigen::MatrixXd& M);  // atomic
Eigen::MatrixXd read_matrix(const std::string& path);

}  // namespace gfm
