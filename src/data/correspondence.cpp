#include "gfm/data/correspondence.h"

#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <vector>

#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm {

namespace {

// A token for an error message: at most 40 bytes, control bytes (a NUL would end the
// message) shown as '?'.
std::string shown(const std::string& tok) {
  std::string s = tok.substr(0, 40);
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  return s;
}

// Integers, one per non-empty line; `base` is subtracted; range check against [0, limit) when limit > 0.
Eigen::VectorXi read_index_lines(const std::string& path, int base, int limit, const char* what) {
  const std::string bytes = read_file_bytes(path);
  std::vector<int> out;
  std::istringstream in(bytes);
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const size_t a = line.find_first_not_of(" \t\r");
    if (a == std::string::npos) continue;
    const size_t b = line.find_last_not_of(" \t\r");
    const std::string tok = line.substr(a, b - a + 1);
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(tok.c_str(), &end, 10);
    // The whole token (a NUL byte inside it ends strtoll's reading, not the token).
    if (end != tok.c_str() + tok.size() || errno != 0)
      throw InputError(path + ":" + std::to_string(lineno) + ": '" + shown(tok) + "' is not an integer " + what);
    // Compared before any arithmetic: v - base cannot wrap, and an index beyond int is
    // refused, not narrowed, also when no vertex count is given.
    const std::string range =
        std::string("(") + (base == 1 ? "1-based, " : "0-based, ") +
        (limit > 0 ? "the mesh has " + std::to_string(limit) + " vertices)" : "at most 2^31 - 1)");
    if (v < base || v - base > INT_MAX || (limit > 0 && v - base >= limit))
      throw InputError(path + ":" + std::to_string(lineno) + ": " + what + " " + std::to_string(v) +
                       " is out of range " + range);
    out.push_back(static_cast<int>(v - base));
  }
  if (out.empty()) throw InputError(path + ": empty file (expected one " + std::string(what) + " per line)");
  return Eigen::Map<Eigen::VectorXi>(out.data(), static_cast<Eigen::Index>(out.size()));
}

}  // namespace

Eigen::VectorXi read_vts(const std::string& path, int num_vertices) {
  return read_index_lines(path, 1, num_vertices, "vertex index");
}

Eigen::VectorXi read_map(const std::string& path, int expected_size, int target_vertices) {
  Eigen::VectorXi m = read_index_lines(path, 0, target_vertices, "target vertex index");
  if (expected_size > 0 && m.size() != expected_size)
    throw InputError(path + ": has " + std::to_string(m.size()) + " entries, expected " +
                     std::to_string(expected_size) + " (one per source vertex)");
  return m;
}

void write_map(const std::string& path, const Eigen::VectorXi& map) {
  std::string s;
  s.reserve(static_cast<size_t>(map.size()) * 6);
  char buf[16];
  for (Eigen::Index i = 0; i < map.size(); ++i) {
    const int n = std::snprintf(buf, sizeof buf, "%d\n", map(i));
    s.append(buf, static_cast<size_t>(n));
  }
  atomic_write_string(path, s);
}

void write_matrix(const std::string& path, const Eigen::MatrixXd& M) {
  std::string s;
  char buf[32];
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    for (Eigen::Index j = 0; j < M.cols(); ++j) {
      const int n = std::snprintf(buf, sizeof buf, j + 1 < M.cols() ? "%.17g " : "%.17g", M(i, j));
      s.append(buf, static_cast<size_t>(n));
    }
    s += '\n';
  }
  atomic_write_string(path, s);
}

Eigen::MatrixXd read_matrix(const std::string& path) {
  const std::string bytes = read_file_bytes(path);
  std::istringstream in(bytes);
  std::string line;
  std::vector<std::vector<double>> rows;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    std::istringstream ls(line);
    std::vector<double> row;
    std::string tok;
    while (ls >> tok) {
      char* end = nullptr;
      const double v = std::strtod(tok.c_str(), &end);
      if (end != tok.c_str() + tok.size())
        throw InputError(path + ":" + std::to_string(lineno) + ": '" + shown(tok) + "' is not a number");
      if (!std::isfinite(v))
        throw InputError(path + ":" + std::to_string(lineno) + ": '" + shown(tok) +
                         "' is not finite (NaN, Inf or beyond double range)");
      row.push_back(v);
    }
    if (row.empty()) continue;
    if (!rows.empty() && row.size() != rows[0].size())
      throw InputError(path + ":" + std::to_string(lineno) + ": has " + std::to_string(row.size()) +
                       " entries, the first row has " + std::to_string(rows[0].size()));
    rows.push_back(std::move(row));
  }
  if (rows.empty()) throw InputError(path + ": empty matrix file");
  Eigen::MatrixXd M(rows.size(), rows[0].size());
  for (size_t i = 0; i < rows.size(); ++i)
    for (size_t j = 0; j < rows[i].size(); ++j)
      M(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = rows[i][j];
  return M;
}

}  // namespace gfm
