#include "mesh/formats.h"

#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "gfm/util/error.h"

namespace gfm {

namespace {

// A token for an error message: at most 30 bytes, control bytes (a NUL would end the
// message) shown as '?'.
std::string quoted(const std::string& t) {
  std::string s = t.size() > 30 ? t.substr(0, 30) + "..." : t;
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
  return "'" + s + "'";
}

// The lines of a text, one at a time, with '#' comments cut and blank lines skipped; the
// tokens of the current line are split on whitespace.
class TextLines {
 public:
  explicit TextLines(const std::string& bytes) : bytes_(bytes) {}

  // Advances to the next line that holds a token; false at the end of the text.
  bool next() {
    while (pos_ < bytes_.size()) {
      const size_t end = std::min(bytes_.find('\n', pos_), bytes_.size());
      std::string line = bytes_.substr(pos_, end - pos_);
      line_end_ = end;
      pos_ = end + 1;
      ++lineno_;
      const size_t hash = line.find('#');
      if (hash != std::string::npos) line.resize(hash);
      tokens_.clear();
      std::istringstream in(line);
      for (std::string t; in >> t;) tokens_.push_back(t);
      if (!tokens_.empty()) return true;
    }
    return false;
  }
  const std::vector<std::string>& tokens() const { return tokens_; }
  int lineno() const { return lineno_; }
  // The offset just past the current line's newline (where binary data would start).
  size_t after_line() const { return line_end_ + 1; }

 private:
  const std::string& bytes_;
  size_t pos_ = 0, line_end_ = 0;
  int lineno_ = 0;
  std::vector<std::string> tokens_;
};

bool parse_int(const std::string& t, long long& v) {
  char* end = nullptr;
  errno = 0;
  v = std::strtoll(t.c_str(), &end, 10);
  return end != t.c_str() && *end == '\0' && errno != ERANGE;
}

// A coordinate in full double range; names the line and the token otherwise.
double parse_coordinate(const std::string& path, int lineno, long long vertex, const std::string& t) {
  char* end = nullptr;
  errno = 0;
  const double x = std::strtod(t.c_str(), &end);
  const std::string where = path + ":" + std::to_string(lineno) + ": vertex " + std::to_string(vertex);
  if (end == t.c_str() || *end != '\0') throw InputError(where + ": " + quoted(t) + " is not a number");
  if (!std::isfinite(x))
    throw InputError(where + ": non-finite coordinate " + quoted(t) + " (NaN, Inf or beyond double range)");
  return x;
}

struct OffKeyword {
  bool normals = false, colours = false, texture = false, homogeneous = false, ndim = false;
};

// [ST][C][N][4][n]OFF, or throws.
OffKeyword parse_off_keyword(const std::string& path, const std::string& word) {
  OffKeyword k;
  size_t i = 0;
  auto take = [&](const char* s) {
    const size_t n = std::strlen(s);
    if (word.compare(i, n, s) != 0) return false;
    i += n;
    return true;
  };
  k.texture = take("ST");
  k.colours = take("C");
  k.normals = take("N");
  k.homogeneous = take("4");
  k.ndim = take("n");
  if (word.compare(i, std::string::npos, "OFF") != 0)
    throw InputError(path + ": not an OFF file (first word is " + quoted(word) + ", expected OFF)");
  return k;
}

// Big-endian 32-bit values of binary OFF, bounds-checked.
class BigEndianReader {
 public:
  BigEndianReader(const std::string& path, const std::string& bytes, size_t pos)
      : path_(path), bytes_(bytes), pos_(pos) {}
  std::uint32_t u32(const std::string& what) {
    if (pos_ > bytes_.size() || bytes_.size() - pos_ < 4)
      throw InputError(path_ + ": binary OFF truncated at " + what + " (offset " + std::to_string(pos_) + " of " +
                       std::to_string(bytes_.size()) + " bytes)");
    const auto* b = reinterpret_cast<const unsigned char*>(bytes_.data() + pos_);
    pos_ += 4;
    return (std::uint32_t(b[0]) << 24) | (std::uint32_t(b[1]) << 16) | (std::uint32_t(b[2]) << 8) | std::uint32_t(b[3]);
  }
  std::int32_t i32(const std::string& what) {
    const std::uint32_t u = u32(what);
    std::int32_t v;
    std::memcpy(&v, &u, 4);
    return v;
  }
  float f32(const std::string& what) {
    const std::uint32_t u = u32(what);
    float v;
    std::memcpy(&v, &u, 4);
    return v;
  }
  size_t remaining() const { return pos_ <= bytes_.size() ? bytes_.size() - pos_ : 0; }

 private:
  const std::string& path_;
  const std::string& bytes_;
  size_t pos_;
};

MeshSoup read_binary_off(const std::string& path, const std::string& bytes, size_t start, const OffKeyword& k) {
  if (k.ndim) throw InputError(path + ": binary nOFF is not supported (use 3-dimensional OFF)");
  BigEndianReader in(path, bytes, start);
  const std::int32_t nv = in.i32("the vertex count"), nf = in.i32("the face count");
  in.i32("the edge count");
  if (nv <= 0) throw InputError(path + ": binary OFF header declares " + std::to_string(nv) + " vertices");
  if (nf < 0) throw InputError(path + ": binary OFF header declares " + std::to_string(nf) + " faces");
  const int per_vertex = (k.homogeneous ? 4 : 3) + (k.normals ? 3 : 0) + (k.colours ? 4 : 0) + (k.texture ? 2 : 0);
  // Each face holds at least its corner count, three corners and its colour count.
  const unsigned long long need =
      4ull * per_vertex * static_cast<unsigned long long>(nv) + 20ull * static_cast<unsigned long long>(nf);
  if (need > in.remaining())
    throw InputError(path + ": binary OFF header declares " + std::to_string(nv) + " vertices and " +
                     std::to_string(nf) + " faces, at least " + std::to_string(need) + " bytes, but " +
                     std::to_string(in.remaining()) + " follow the header (truncated file?)");
  MeshSoup soup;
  soup.V.resize(nv, 3);
  for (int v = 0; v < nv; ++v) {
    const std::string what = "vertex " + std::to_string(v);
    double p[4] = {0, 0, 0, 1};
    for (int c = 0; c < (k.homogeneous ? 4 : 3); ++c) p[c] = in.f32(what);
    for (int c = (k.homogeneous ? 4 : 3); c < per_vertex; ++c) in.f32(what);
    for (int c = 0; c < 3; ++c) {
      soup.V(v, c) = p[c] / p[3];
      if (!std::isfinite(soup.V(v, c)))
        throw InputError(path + ": binary OFF: " + what + " has a non-finite coordinate (NaN or Inf)");
    }
  }
  soup.faces.reserve(static_cast<size_t>(nf));
  for (int f = 0; f < nf; ++f) {
    const std::string what = "face " + std::to_string(f);
    const std::int32_t n = in.i32(what);
    if (n < 0 || static_cast<unsigned long long>(n) * 4 > in.remaining())
      throw InputError(path + ": binary OFF: " + what + " declares " + std::to_string(n) + " corners, more than the " +
                       std::to_string(in.remaining()) + " bytes left hold");
    std::vector<int> face(static_cast<size_t>(n));
    for (auto& c : face) c = in.i32(what);
    const std::int32_t ncol = in.i32(what + "'s colour count");
    if (ncol < 0 || ncol > 4)
      throw InputError(path + ": binary OFF: " + what + " declares " + std::to_string(ncol) +
                       " colour values (0-4 expected)");
    for (int c = 0; c < ncol; ++c) in.f32(what + "'s colour");
    soup.faces.push_back(std::move(face));
  }
  return soup;
}

}  // namespace

MeshSoup read_off(const std::string& path, const std::string& bytes) {
  TextLines lines(bytes);
  if (!lines.next()) throw InputError(path + ": empty file");
  std::vector<std::string> tok = lines.tokens();
  const OffKeyword k = parse_off_keyword(path, tok[0]);
  tok.erase(tok.begin());
  if (!tok.empty() && tok[0] == "BINARY") {
    if (tok.size() > 1)
      throw InputError(path + ":" + std::to_string(lines.lineno()) + ": unexpected " + quoted(tok[1]) +
                       " after BINARY");
    return read_binary_off(path, bytes, lines.after_line(), k);
  }

  // The counts: [dimension] vertices faces [edges], on the keyword's line or after it.
  const size_t needed = k.ndim ? 3 : 2;
  std::vector<long long> counts;
  const char* const names_3d[] = {"vertex", "face", "edge"};
  const char* const names_nd[] = {"dimension", "vertex", "face", "edge"};
  auto read_counts = [&]() {
    for (const auto& t : tok) {
      long long v = 0;
      const std::string at = path + ":" + std::to_string(lines.lineno()) + ": OFF header: ";
      if (counts.size() >= needed + 1) throw InputError(at + "unexpected " + quoted(t) + " after the counts");
      if (!parse_int(t, v) || v < 0)
        throw InputError(at + "bad " + (k.ndim ? names_nd : names_3d)[counts.size()] + " count " + quoted(t));
      counts.push_back(v);
    }
  };
  read_counts();
  while (counts.size() < needed) {
    if (!lines.next()) throw InputError(path + ": OFF header has no vertex and face counts");
    tok = lines.tokens();
    read_counts();
  }
  if (k.ndim && counts[0] != 3)
    throw InputError(path + ": nOFF of dimension " + std::to_string(counts[0]) + " (only 3 is supported)");
  const long long nv = counts[needed - 2], nf = counts[needed - 1];
  if (nv == 0) throw InputError(path + ": mesh has no vertices");
  // Each vertex line needs at least 6 bytes ("0 0 0\n"), each face line at least 8.
  const long long size = static_cast<long long>(bytes.size()) + 16;
  if (nv > size / 6 || nf > size / 8 || nv * 6 + nf * 8 > size)
    throw InputError(path + ": OFF header declares " + std::to_string(nv) + " vertices and " + std::to_string(nf) +
                     " faces, more than the file's " + std::to_string(bytes.size()) +
                     " bytes can hold (truncated file?)");
  if (nv > INT_MAX || nf > INT_MAX) throw InputError(path + ": OFF header: more than 2^31 vertices or faces");

  MeshSoup soup;
  soup.V.resize(nv, 3);
  const int coords = k.homogeneous ? 4 : 3;
  for (long long v = 0; v < nv; ++v) {
    if (!lines.next())
      throw InputError(path + ": truncated: the header declares " + std::to_string(nv) + " vertices, the file holds " +
                       std::to_string(v));
    const auto& t = lines.tokens();
    if (static_cast<int>(t.size()) < coords)
      throw InputError(path + ":" + std::to_string(lines.lineno()) + ": vertex " + std::to_string(v) + " has " +
                       std::to_string(t.size()) + " coordinate(s), " + std::to_string(coords) + " expected");
    double p[4] = {0, 0, 0, 1};
    for (int c = 0; c < coords; ++c) p[c] = parse_coordinate(path, lines.lineno(), v, t[c]);
    for (int c = 0; c < 3; ++c) {
      soup.V(v, c) = p[c] / p[3];
      if (!std::isfinite(soup.V(v, c)))
        throw InputError(path + ":" + std::to_string(lines.lineno()) + ": vertex " + std::to_string(v) +
                         ": w = 0 gives a point at infinity");
    }
  }
  soup.faces.reserve(static_cast<size_t>(nf));
  for (long long f = 0; f < nf; ++f) {
    if (!lines.next())
      throw InputError(path + ": truncated: the header declares " + std::to_string(nf) + " faces, the file holds " +
                       std::to_string(f));
    const auto& t = lines.tokens();
    const std::string where = path + ":" + std::to_string(lines.lineno()) + ": face " + std::to_string(f);
    long long n = 0;
    if (!parse_int(t[0], n) || n < 0) throw InputError(where + ": bad corner count " + quoted(t[0]));
    if (n > static_cast<long long>(t.size()) - 1)
      throw InputError(where + " declares " + std::to_string(n) + " corners but lists " + std::to_string(t.size() - 1));
    std::vector<int> face(static_cast<size_t>(n));
    for (long long c = 0; c < n; ++c) {
      long long idx = 0;
      if (!parse_int(t[c + 1], idx) || idx < INT_MIN || idx > INT_MAX)
        throw InputError(where + ": corner " + quoted(t[c + 1]) + " is not a vertex index");
      face[c] = static_cast<int>(idx);
    }
    // Anything after the corners is the face's colour, which the toolkit does not use.
    soup.faces.push_back(std::move(face));
  }
  return soup;
}

MeshSoup read_obj(const std::string& path, const std::string& bytes) {
  TextLines lines(bytes);
  std::vector<double> coords;  // 3 per vertex
  MeshSoup soup;
  while (lines.next()) {
    const auto& t = lines.tokens();
    const std::string at = path + ":" + std::to_string(lines.lineno());
    if (t[0] == "v") {
      const long long v = static_cast<long long>(coords.size() / 3);
      if (t.size() < 4)
        throw InputError(at + ": vertex " + std::to_string(v) + " has " + std::to_string(t.size() - 1) +
                         " coordinate(s), 3 expected");
      if (v >= INT_MAX) throw InputError(at + ": more than 2^31 - 1 vertices");
      // Anything after x y z (a weight, a colour) is not used.
      for (int c = 1; c <= 3; ++c)
        coords.push_back(parse_coordinate(path, lines.lineno(), v, t[static_cast<size_t>(c)]));
    } else if (t[0] == "f") {
      const long long nv = static_cast<long long>(coords.size() / 3);
      std::vector<int> face;
      face.reserve(t.size() - 1);
      for (size_t c = 1; c < t.size(); ++c) {
        // v, v/vt, v/vt/vn or v//vn: the vertex is the part before the first slash.
        const std::string& corner = t[c];
        long long idx = 0;
        if (!parse_int(corner.substr(0, corner.find('/')), idx))
          throw InputError(at + ": face corner " + quoted(corner) + " does not start with a vertex index");
        // 1-based, or negative: relative to the vertices read so far (-1 is the last one).
        const long long v = idx > 0 ? idx - 1 : nv + idx;
        if (idx == 0 || v < 0 || v > INT_MAX)
          throw InputError(at + ": face corner " + quoted(corner) + " is not a vertex (" + std::to_string(nv) +
                           " read so far; indices are 1-based, negative ones count back from the last)");
        face.push_back(static_cast<int>(v));
      }
      soup.faces.push_back(std::move(face));
    }
    // Other statements (vt, vn, o, g, s, usemtl, mtllib, l, p, ...) do not shape the mesh.
  }
  const Eigen::Index n = static_cast<Eigen::Index>(coords.size() / 3);
  soup.V = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(coords.data(), n, 3);
  return soup;
}

namespace {

// An element of a PLY header: its name, its count, and its properties.
struct PlyElement {
  std::string name;
  long long count = 0;
  long long min_bytes = 0;  // binary: the fixed part of one element
  struct Property {
    bool list = false;
    int size = 0;       // a scalar's, or a list's count
    int item_size = 0;  // a list's items
    bool count_signed = false;
  };
  std::vector<Property> properties;
};

// Every list of a PLY body against what follows it (OpenMesh reserves and reads a list's
// declared count of items whatever the file holds): ASCII, the values on the list's line;
// binary, the bytes left.
void check_ply_lists(const std::string& path, const std::string& bytes, size_t start, const std::string& format,
                     const std::vector<PlyElement>& elements) {
  size_t pos = start;
  long long element_index = 0;
  auto fail = [&](const std::string& what) {
    throw InputError(path + ": PLY element " + std::to_string(element_index) + ": " + what);
  };
  if (format == "ascii") {
    int lineno = 0;
    auto next_line = [&]() {
      std::vector<std::string> t;
      while (t.empty() && pos < bytes.size()) {
        const size_t end = std::min(bytes.find('\n', pos), bytes.size());
        std::istringstream ls(bytes.substr(pos, end - pos));
        pos = end + 1;
        ++lineno;
        for (std::string w; ls >> w;) t.push_back(w);
      }
      return t;
    };
    for (const auto& e : elements) {
      if (e.properties.empty()) continue;
      for (long long i = 0; i < e.count; ++i, ++element_index) {
        const std::vector<std::string> t = next_line();
        size_t k = 0;
        for (const auto& p : e.properties) {
          if (!p.list) {
            ++k;
            continue;
          }
          long long n = 0;
          if (k >= t.size() || !parse_int(t[k], n) || n < 0 || n > static_cast<long long>(t.size() - k - 1))
            fail("a list whose count " + (k < t.size() ? quoted(t[k]) : std::string("(missing)")) +
                 " its line does not hold (" + std::to_string(t.size()) + " values on the line)");
          k += 1 + static_cast<size_t>(n);
        }
      }
    }
    return;
  }
  const bool big = format == "binary_big_endian";
  for (const auto& e : elements) {
    if (e.properties.empty()) continue;
    for (long long i = 0; i < e.count; ++i, ++element_index) {
      for (const auto& p : e.properties) {
        if (pos > bytes.size() || bytes.size() - pos < static_cast<size_t>(p.size)) fail("truncated");
        if (!p.list) {
          pos += static_cast<size_t>(p.size);
          continue;
        }
        std::uint64_t u = 0;
        for (int b = 0; b < p.size; ++b) {
          const auto byte = static_cast<unsigned char>(bytes[pos + static_cast<size_t>(big ? b : p.size - 1 - b)]);
          u = (u << 8) | byte;
        }
        pos += static_cast<size_t>(p.size);
        const bool negative = p.count_signed && (u >> (8 * p.size - 1)) != 0;
        if (negative || u > (bytes.size() - pos) / static_cast<std::uint64_t>(p.item_size))
          fail("a list of " + (negative ? std::string("a negative count") : std::to_string(u) + " items") +
               ", more than the " + std::to_string(bytes.size() - pos) + " bytes left hold");
        pos += static_cast<size_t>(u) * static_cast<size_t>(p.item_size);
      }
    }
  }
}

// OpenMesh takes "PLY" and a magic word after blank space too: every .ply header is
// checked here, and the first word must be exactly "ply".
void check_ply_magic(const std::string& path, const std::string& bytes) {
  std::istringstream first(bytes.substr(0, 64));
  std::string magic;
  first >> magic;
  if (magic != "ply") throw InputError(path + ": not a PLY file (first word is " + quoted(magic) + ", expected ply)");
}

// Bytes of a PLY scalar type.
int ply_type_size(const std::string& path, const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  throw InputError(path + ": PLY header: unknown property type " + quoted(t));
}

// What a PLY header declares, and where it ends: `body` is the position of the end_header
// line's newline.
struct PlyHeader {
  std::string format;
  std::vector<PlyElement> elements;
  size_t body = std::string::npos;
};

// The fields of a ply, format, element or property line (keyword `word`, the rest in ls) into
// h. `at` starts an error message with the file and line.
void read_ply_keyword_fields(const std::string& path, const std::string& at, const std::string& word,
                             std::istringstream& ls, PlyHeader& h) {
  // OpenMesh loops without end on a format it does not know, and a line that lacks a
  // field makes it take the next line's first word for it.
  if (word == "ply") {
    // the magic word, alone on its line
  } else if (word == "format") {
    std::string version;
    ls >> h.format >> version;
    if (h.format != "ascii" && h.format != "binary_little_endian" && h.format != "binary_big_endian")
      throw InputError(at + "unknown format " + quoted(h.format) +
                       " (ascii, binary_little_endian or binary_big_endian)");
    if (version != "1.0") throw InputError(at + "unsupported version " + quoted(version) + " (1.0 expected)");
  } else if (word == "element") {
    PlyElement e;
    std::string count;
    ls >> e.name >> count;
    if (!parse_int(count, e.count) || e.count < 0 || e.count > INT_MAX)
      throw InputError(at + "bad count " + quoted(count) + " for element " + quoted(e.name));
    h.elements.push_back(e);
  } else {
    PlyElement& e = h.elements.back();
    std::string type, name;
    ls >> type;
    if (type == "list") {
      std::string count_type, item_type;
      ls >> count_type >> item_type >> name;
      const int count_size = ply_type_size(path, count_type), item_size = ply_type_size(path, item_type);
      if (count_type.find("float") != std::string::npos || count_type == "double")
        throw InputError(at + "a list counted by " + quoted(count_type) + " (an integer type expected)");
      // A face lists at least three corners.
      e.min_bytes += count_size + (e.name == "face" ? 3 * item_size : 0);
      e.properties.push_back({true, count_size, item_size, count_type[0] != 'u'});
    } else {
      ls >> name;
      e.min_bytes += ply_type_size(path, type);
      e.properties.push_back({false, ply_type_size(path, type), 0, false});
    }
    if (name.empty()) throw InputError(at + "a property without a name");
  }
}

// The header: the lines up to the one whose first word is end_header, as OpenMesh reads it.
PlyHeader read_ply_header(const std::string& path, const std::string& bytes) {
  PlyHeader h;
  int lineno = 0;
  size_t pos = 0;
  while (pos < bytes.size()) {
    const size_t end = std::min(bytes.find('\n', pos), bytes.size());
    const std::string line = bytes.substr(pos, end - pos);
    pos = end + 1;
    ++lineno;
    const std::string at = path + ":" + std::to_string(lineno) + ": PLY header: ";
    // OpenMesh's header parser writes through the last element of a property line, so a
    // property before any element crashes it, and it splits lines otherwise than here on
    // control characters: every line is checked here first.
    for (const char ch : line)
      if (static_cast<unsigned char>(ch) < 0x20 && ch != '\t' && ch != '\r')
        throw InputError(at + "control character " + std::to_string(static_cast<int>(static_cast<unsigned char>(ch))) +
                         " in a header line");
    std::istringstream ls(line);
    std::string word;
    if (!(ls >> word)) continue;  // a blank line
    if (word == "end_header") {
      h.body = end;
      break;
    }
    if (word == "comment" || word == "obj_info") continue;
    if (word != "ply" && word != "format" && word != "element" && word != "property")
      throw InputError(at + "unknown keyword " + quoted(word) + " (expected format, element, property or comment)");
    if (word == "property" && h.elements.empty()) throw InputError(at + "a property before any element");
    read_ply_keyword_fields(path, at, word, ls, h);
    // OpenMesh reads these lines by fields, not by line: whatever follows would be taken for
    // the next keyword.
    if (std::string extra; ls >> extra)
      throw InputError(at + "unexpected " + quoted(extra) + " after the " + word + " line's fields");
  }
  if (h.body == std::string::npos) throw InputError(path + ": PLY header has no end_header line");
  // Without one, the body's encoding is unknown (OpenMesh would guess).
  if (h.format.empty()) throw InputError(path + ": PLY header has no format line");
  return h;
}

// The body's size against the elements the header declares: at least each element's fixed
// part in binary, a value and a newline in ASCII, where the non-blank lines must also be as
// many as the elements.
void check_ply_body_size(const std::string& path, const std::string& bytes, const PlyHeader& h) {
  const size_t body = h.body;
  const size_t body_bytes = body >= bytes.size() ? 0 : bytes.size() - body - 1;
  long long total = 0, need = 0;
  std::string declared;
  for (const auto& e : h.elements) {
    total += e.count;
    need += e.count * (h.format == "ascii" ? 2 : e.min_bytes);  // ASCII: a value and a newline at least
    declared += (declared.empty() ? "" : ", ") + std::to_string(e.count) + " " + e.name;
  }
  if (need > static_cast<long long>(body_bytes))
    throw InputError(path + ": PLY header declares " + declared + " elements, more than the " +
                     std::to_string(body_bytes) + " bytes after the header can hold (truncated file?)");
  if (h.format == "ascii") {
    long long lines = 0;
    std::istringstream b(body + 1 >= bytes.size() ? std::string() : bytes.substr(body + 1));
    for (std::string line; std::getline(b, line);)
      if (line.find_first_not_of(" \t\r") != std::string::npos) ++lines;
    if (lines < total)
      throw InputError(path + ": truncated: the PLY header declares " + declared + " elements (" +
                       std::to_string(total) + " lines), the file holds " + std::to_string(lines) + " lines");
  }
}

}  // namespace

void check_ply_counts(const std::string& path, const std::string& bytes) {
  check_ply_magic(path, bytes);
  const PlyHeader header = read_ply_header(path, bytes);
  check_ply_body_size(path, bytes, header);
  check_ply_lists(path, bytes, header.body + 1, header.format, header.elements);
}

void check_stl_counts(const std::string& path, const std::string& bytes) {
  const bool solid = bytes.compare(0, 5, "solid") == 0;
  if (bytes.size() < 84) {
    if (!solid)
      throw InputError(path + ": binary STL shorter than its 84-byte header (" + std::to_string(bytes.size()) +
                       " bytes)");
    return;
  }
  const auto* b = reinterpret_cast<const unsigned char*>(bytes.data() + 80);
  const unsigned long long n =
      std::uint32_t(b[0]) | (std::uint32_t(b[1]) << 8) | (std::uint32_t(b[2]) << 16) | (std::uint32_t(b[3]) << 24);
  if (84 + 50 * n == bytes.size() || solid) return;  // binary of the right size, or ASCII
  throw InputError(path + ": binary STL header declares " + std::to_string(n) + " triangles (" +
                   std::to_string(84 + 50 * n) + " bytes), the file has " + std::to_string(bytes.size()) + " bytes");
}

}  // namespace gfm
