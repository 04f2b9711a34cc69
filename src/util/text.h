// Small text formatting helpers shared by the library's writers (CSV, SVG, JSON summaries) and
// its error messages.
#pragma once

#include <cstdio>
#include <string>

namespace gfm {

// x printed with a printf format (default: 6 significant digits).
inline std::string format_number(double x, const char* format = "%.6g") {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, x);
  return buf;
}

// A CSV field: quoted (with doubled quotes) when it holds a comma, a quote or a newline.
inline std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string o = "\"";
  for (char c : s) o += c == '"' ? std::string("\"\"") : std::string(1, c);
  return o + "\"";
}

}  // namespace gfm
