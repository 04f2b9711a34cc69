#include "gfm/eval/curves.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "util/text.h"

namespace gfm {
namespace {

std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '&':
        o += "&amp;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

}  // namespace

Curve cumulative_curve(const Eigen::VectorXd& errors, const std::string& label, double max_threshold, int count) {
  if (count < 2) throw InputError("cumulative_curve: count must be >= 2");
  if (!(max_threshold > 0)) throw InputError("cumulative_curve: max_threshold must be > 0");
  std::vector<double> e(errors.data(), errors.data() + errors.size());
  std::sort(e.begin(), e.end());
  Curve c;
  c.label = label;
  for (int i = 0; i < count; ++i) {
    const double t = max_threshold * i / (count - 1);
    c.thresholds.push_back(t);
    const auto n_le = std::upper_bound(e.begin(), e.end(), t) - e.begin();
    c.fraction.push_back(e.empty() ? 0.0 : static_cast<double>(n_le) / static_cast<double>(e.size()));
  }
  return c;
}

void write_curves_csv(const std::string& path, const std::vector<Curve>& curves) {
  if (curves.empty()) throw InputError("write_curves_csv: no curves");
  for (const auto& c : curves)
    if (c.thresholds != curves[0].thresholds || c.fraction.size() != c.thresholds.size())
      throw InputError("write_curves_csv: curves do not share their thresholds");
  std::ostringstream o;
  o << "threshold";
  for (const auto& c : curves) o << "," << csv_field(c.label);
  o << "\n";
  for (std::size_t i = 0; i < curves[0].thresholds.size(); ++i) {
    o << format_number(curves[0].thresholds[i], "%.10g");
    for (const auto& c : curves) o << "," << format_number(c.fraction[i], "%.10g");
    o << "\n";
  }
  atomic_write_string(path, o.str());
}

std::vector<Curve> read_curves_csv(const std::string& path) {
  std::istringstream in(read_file_bytes(path));
  std::string line;
  if (!std::getline(in, line)) throw InputError(path + ": empty file (expected a curve CSV)");
  auto split = [](const std::string& s) {
    std::vector<std::string> f;
    std::string cur;
    bool quoted = false;
    for (std::size_t i = 0; i < s.size(); ++i) {
      const char c = s[i];
      if (quoted) {
        if (c == '"' && i + 1 < s.size() && s[i + 1] == '"')
          cur += '"', ++i;
        else if (c == '"')
          quoted = false;
        else
          cur += c;
      } else if (c == '"')
        quoted = true;
      else if (c == ',')
        f.push_back(cur), cur.clear();
      else if (c != '\r')
        cur += c;
    }
    f.push_back(cur);
    return f;
  };
  const auto header = split(line);
  if (header.size() < 2 || header[0] != "threshold")
    throw InputError(path + ":1: expected a header 'threshold,LABEL,...'");
  std::vector<Curve> curves(header.size() - 1);
  for (std::size_t j = 1; j < header.size(); ++j) curves[j - 1].label = header[j];
  int lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || line == "\r") continue;
    const auto f = split(line);
    if (f.size() != header.size())
      throw InputError(path + ":" + std::to_string(lineno) + ": has " + std::to_string(f.size()) +
                       " fields, expected " + std::to_string(header.size()));
    std::vector<double> v;
    for (const auto& s : f) {
      char* end = nullptr;
      const double x = std::strtod(s.c_str(), &end);
      if (s.empty() || *end != '\0')
        throw InputError(path + ":" + std::to_string(lineno) + ": '" + s + "' is not a number");
      v.push_back(x);
    }
    for (std::size_t j = 1; j < v.size(); ++j) {
      curves[j - 1].thresholds.push_back(v[0]);
      curves[j - 1].fraction.push_back(v[j]);
    }
  }
  if (curves[0].thresholds.empty()) throw InputError(path + ": no rows");
  return curves;
}

void write_curves_svg(const std::string& path, const std::vector<Curve>& curves, const std::string& title) {
  if (curves.empty()) throw InputError("write_curves_svg: no curves");
  const double W = 640, H = 480, left = 70, right = 20, top = 40, bottom = 60;
  const double pw = W - left - right, ph = H - top - bottom;
  double xmax = 0;
  for (const auto& c : curves)
    for (double t : c.thresholds) xmax = std::max(xmax, t);
  if (!(xmax > 0)) xmax = 0.25;
  auto X = [&](double t) { return left + pw * t / xmax; };
  auto Y = [&](double f) { return top + ph * (1 - f); };
  static const char* colors[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e",
                                 "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"};
  std::ostringstream o;
  o << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << W << "\" height=\"" << H << "\" viewBox=\"0 0 " << W
    << " " << H << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << W / 2 << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\">" << xml_escape(title)
    << "</text>\n";
  // Grid and ticks.
  const int nx = 5, ny = 5;
  for (int i = 0; i <= nx; ++i) {
    const double t = xmax * i / nx, x = X(t);
    o << "<line x1=\"" << format_number(x) << "\" y1=\"" << top << "\" x2=\"" << format_number(x) << "\" y2=\""
      << top + ph << "\" stroke=\"#e0e0e0\"/>\n"
      << "<text x=\"" << format_number(x) << "\" y=\"" << top + ph + 18 << "\" text-anchor=\"middle\">"
      << format_number(t, "%.3g") << "</text>\n";
  }
  for (int i = 0; i <= ny; ++i) {
    const double f = 1.0 * i / ny, y = Y(f);
    o << "<line x1=\"" << left << "\" y1=\"" << format_number(y) << "\" x2=\"" << left + pw << "\" y2=\""
      << format_number(y) << "\" stroke=\"#e0e0e0\"/>\n"
      << "<text x=\"" << left - 8 << "\" y=\"" << format_number(y + 4) << "\" text-anchor=\"end\">"
      << format_number(f, "%.1f") << "</text>\n";
  }
  o << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << pw << "\" height=\"" << ph
    << "\" fill=\"none\" stroke=\"black\"/>\n"
    << "<text x=\"" << left + pw / 2 << "\" y=\"" << H - 18
    << "\" text-anchor=\"middle\">geodesic error (fraction of sqrt(area))</text>\n"
    << "<text x=\"18\" y=\"" << top + ph / 2 << "\" text-anchor=\"middle\" transform=\"rotate(-90 18 " << top + ph / 2
    << ")\">fraction of correspondences</text>\n";
  for (std::size_t c = 0; c < curves.size(); ++c) {
    o << "<polyline fill=\"none\" stroke-width=\"2\" stroke=\"" << colors[c % 8] << "\" points=\"";
    for (std::size_t i = 0; i < curves[c].thresholds.size() && i < curves[c].fraction.size(); ++i)
      o << (i ? " " : "") << format_number(X(curves[c].thresholds[i])) << ","
        << format_number(Y(curves[c].fraction[i]));
    o << "\"><title>" << xml_escape(curves[c].label) << "</title></polyline>\n";
  }
  // Legend, bottom right (the curves rise from the bottom left).
  const double lx = left + pw - 200, ly0 = top + ph - 14 - 20.0 * static_cast<double>(curves.size());
  o << "<rect x=\"" << lx - 8 << "\" y=\"" << ly0 - 6 << "\" width=\"200\" height=\"" << 20 * curves.size() + 8
    << "\" fill=\"white\" stroke=\"#999\"/>\n";
  for (std::size_t c = 0; c < curves.size(); ++c) {
    const double ly = ly0 + 20.0 * static_cast<double>(c) + 8;
    o << "<line x1=\"" << lx << "\" y1=\"" << ly << "\" x2=\"" << lx + 24 << "\" y2=\"" << ly << "\" stroke=\""
      << colors[c % 8] << "\" stroke-width=\"2\"/>\n"
      << "<text x=\"" << lx + 30 << "\" y=\"" << ly + 4 << "\">" << xml_escape(curves[c].label) << "</text>\n";
  }
  o << "</svg>\n";
  atomic_write_string(path, o.str());
}

}  // namespace gfm
