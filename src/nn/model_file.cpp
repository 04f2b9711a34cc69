#include "gfm/nn/model_file.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>

#include "gfm/util/binary.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"

namespace gfm::nn {

namespace {

// Insertion-ordered, so the manifest reads "format", "version", ... first, and a config keeps
// its key order.
using json = nlohmann::ordered_json;

constexpr char kMagic[8] = {'G', 'F', 'M', 'M', 'O', 'D', 'E', 'L'};
// The format versions this build reads and writes: 1, and 2 for a model whose configuration
// names a backbone other than KPConv (so that a build from before backbones refuses it by its
// version rather than by a missing tensor). The layout is the same.
constexpr std::uint32_t kVersion = 1;
constexpr std::uint32_t kLatestVersion = 2;
constexpr std::size_t kHeaderBytes = 8 + 4 + 8 + 8;
constexpr const char* kFormatName = "gfm-model";

// First non-finite entry of data[0..n), or n.
template <typename T>
std::size_t first_non_finite(const T* data, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(data[i])) return i;
  return n;
}

template <typename T>
std::string value_name(T v) {
  return std::isnan(v) ? "NaN" : (v > 0 ? "+Inf" : "-Inf");
}

std::string shape(Eigen::Index rows, Eigen::Index cols) { return std::to_string(rows) + " x " + std::to_string(cols); }

// Consistency of a model in memory; returns "" or the first problem found.
std::string model_problem(const ModelFile& m) {
  if (m.version < kVersion || m.version > kLatestVersion)
    return "format version " + std::to_string(m.version) + " is not one this build writes";
  std::set<std::string> names;
  std::size_t next = 0;
  for (std::size_t i = 0; i < m.tensors.size(); ++i) {
    const TensorInfo& t = m.tensors[i];
    if (t.name.empty()) return "tensor #" + std::to_string(i) + " has an empty name";
    if (!names.insert(t.name).second) return "duplicate tensor name '" + t.name + "'";
    if (t.rows <= 0 || t.cols <= 0) return "tensor '" + t.name + "' has an empty shape " + shape(t.rows, t.cols);
    if (t.offset != next)
      return "tensor '" + t.name + "' starts at offset " + std::to_string(t.offset) + ", expected " +
             std::to_string(next) + " (tensors must tile the weight buffer in order)";
    next += static_cast<std::size_t>(t.rows) * static_cast<std::size_t>(t.cols);
    if (next > m.weights.size())
      return "tensor '" + t.name + "' (" + shape(t.rows, t.cols) + " at offset " + std::to_string(t.offset) +
             ") runs past the end of the weight buffer (" + std::to_string(m.weights.size()) + " scalars)";
  }
  if (next != m.weights.size())
    return "the tensors cover " + std::to_string(next) + " scalars but the weight buffer has " +
           std::to_string(m.weights.size()) + " (tensor offsets/sizes inconsistent with the buffer length)";
  for (const TensorInfo& t : m.tensors) {
    const std::size_t n = static_cast<std::size_t>(t.rows) * static_cast<std::size_t>(t.cols);
    const std::size_t k = first_non_finite(m.weights.data() + t.offset, n);
    if (k < n)
      return "tensor '" + t.name + "' has a non-finite weight (" + value_name(m.weights[t.offset + k]) + " at row " +
             std::to_string(k / static_cast<std::size_t>(t.cols)) + ", col " +
             std::to_string(k % static_cast<std::size_t>(t.cols)) + ")";
  }
  for (const auto& [name, c] : m.constants) {
    if (name.empty()) return "a constant has an empty name";
    for (Eigen::Index i = 0; i < c.rows(); ++i)
      for (Eigen::Index j = 0; j < c.cols(); ++j)
        if (!std::isfinite(c(i, j)))
          return "constant '" + name + "' has a non-finite value (" + value_name(c(i, j)) + " at row " +
                 std::to_string(i) + ", col " + std::to_string(j) + ")";
  }
  if (m.optimizer) {
    const OptimizerState& s = *m.optimizer;
    if (s.kind.empty()) return "optimizer state has an empty kind";
    for (const auto& [name, a] : s.f32) {
      if (name.empty()) return "an optimizer array has an empty name";
      const std::size_t k = first_non_finite(a.data(), a.size());
      if (k < a.size()) return "optimizer array '" + name + "' has a non-finite value at entry " + std::to_string(k);
    }
    for (const auto& [name, a] : s.f64) {
      if (name.empty()) return "an optimizer array has an empty name";
      const std::size_t k = first_non_finite(a.data(), a.size());
      if (k < a.size()) return "optimizer array '" + name + "' has a non-finite value at entry " + std::to_string(k);
    }
  }
  return "";
}

json section(std::uint64_t offset, std::uint64_t bytes) { return json{{"offset", offset}, {"bytes", bytes}}; }

// ---- Reading the manifest: each accessor names the field it wanted. ----

struct ManifestReader {
  const std::string& path;

  [[noreturn]] void fail(const std::string& what) const { throw InputError(path + ": manifest: " + what); }

  const json& field(const json& obj, const char* key, const std::string& where) const {
    if (!obj.is_object()) fail("'" + where + "' is not a JSON object");
    const auto it = obj.find(key);
    if (it == obj.end()) fail("missing field '" + (where.empty() ? std::string() : where + ".") + key + "'");
    return *it;
  }
  std::uint64_t uint(const json& obj, const char* key, const std::string& where) const {
    const json& v = field(obj, key, where);
    if (!v.is_number_unsigned() && !(v.is_number_integer() && v.get<std::int64_t>() >= 0))
      fail("field '" + (where.empty() ? std::string() : where + ".") + key + "' is not a non-negative integer");
    return v.get<std::uint64_t>();
  }
  std::string str(const json& obj, const char* key, const std::string& where) const {
    const json& v = field(obj, key, where);
    if (!v.is_string()) fail("field '" + (where.empty() ? std::string() : where + ".") + key + "' is not a string");
    return v.get<std::string>();
  }
  const json& array(const json& obj, const char* key, const std::string& where) const {
    const json& v = field(obj, key, where);
    if (!v.is_array()) fail("field '" + (where.empty() ? std::string() : where + ".") + key + "' is not an array");
    return v;
  }
  // A matrix dimension: positive (or non-negative for constants) and at most 2^31 - 1.
  Eigen::Index dim(const json& obj, const char* key, const std::string& where, bool allow_zero) const {
    const std::uint64_t d = uint(obj, key, where);
    if (d > static_cast<std::uint64_t>(std::numeric_limits<std::int32_t>::max()) || (d == 0 && !allow_zero))
      fail("'" + where + "." + key + "' = " + std::to_string(d) + " is not a valid dimension");
    return static_cast<Eigen::Index>(d);
  }
};

// A byte range of the payload, for bounds and truncation checks.
struct Section {
  std::string what;
  std::uint64_t offset = 0;
  std::uint64_t bytes = 0;
};

// ---- Reading a model file: the header, the manifest, its tables of sections, the payload. ----

// The fixed-size header after the magic: the format version, the manifest's length and checksum.
struct Header {
  std::uint32_t version = 0;
  std::uint64_t manifest_bytes = 0;
  std::uint64_t manifest_hash = 0;
};

Header read_header(const std::string& path, const std::string& bytes) {
  const std::size_t size = bytes.size();
  if (size == 0) throw InputError(path + ": empty file, not a gfm model file");
  if (std::memcmp(bytes.data(), kMagic, std::min(size, sizeof(kMagic))) != 0)
    throw InputError(path + ": not a gfm model file (bad magic)");
  if (size < kHeaderBytes)
    throw InputError(path + ": truncated in the header (" + std::to_string(size) + " bytes, the header alone is " +
                     std::to_string(kHeaderBytes) + ")");
  BinaryReader header(bytes, path);
  header.seek(sizeof(kMagic), "the header");
  Header h;
  h.version = header.u32("the header");
  if (h.version < kVersion || h.version > kLatestVersion)
    throw InputError(path + ": unsupported model format version " + std::to_string(h.version) +
                     " (this build reads versions " + std::to_string(kVersion) + " to " +
                     std::to_string(kLatestVersion) + ")");
  h.manifest_bytes = header.u64("the header");
  h.manifest_hash = header.u64("the header");
  return h;
}

// The manifest's text (its length and checksum against the header's) parsed as JSON.
json parse_manifest(const std::string& path, const std::string& bytes, const Header& h) {
  const std::size_t size = bytes.size();
  if (h.manifest_bytes > size - kHeaderBytes)
    throw InputError(path + ": truncated in the manifest (the header announces " + std::to_string(h.manifest_bytes) +
                     " bytes of manifest, only " + std::to_string(size - kHeaderBytes) + " follow the header)");
  const char* manifest_text = bytes.data() + kHeaderBytes;
  if (fnv1a64(manifest_text, h.manifest_bytes) != h.manifest_hash)
    throw InputError(path + ": corrupted file: manifest checksum mismatch");
  try {
    return json::parse(manifest_text, manifest_text + h.manifest_bytes);
  } catch (const json::exception& e) {
    throw InputError(path + ": manifest is not valid JSON (" + e.what() + ")");
  }
}

// The manifest's top-level fields besides the tables: the config, and the payload's length and
// checksum.
struct ManifestTop {
  std::string config_json;
  std::uint64_t payload_bytes = 0;
  std::uint64_t payload_hash = 0;
};

ManifestTop read_manifest_top(const ManifestReader& rd, const json& manifest, std::uint32_t version) {
  if (!manifest.is_object()) rd.fail("not a JSON object");
  if (const std::string f = rd.str(manifest, "format", ""); f != kFormatName)
    rd.fail("format is '" + f + "', expected '" + kFormatName + "'");
  if (const std::uint64_t v = rd.uint(manifest, "version", ""); v != version)
    rd.fail("version " + std::to_string(v) + " differs from the header's " + std::to_string(version));
  if (const std::string s = rd.str(manifest, "scalar", ""); s != "float32")
    rd.fail("unsupported scalar type '" + s + "' (this build reads float32)");
  const json& config = rd.field(manifest, "config", "");
  if (!config.is_object()) rd.fail("'config' is not a JSON object");
  ManifestTop top;
  const json& payload_info = rd.field(manifest, "payload", "");
  top.payload_bytes = rd.uint(payload_info, "bytes", "payload");
  if (!parse_hex64(rd.str(payload_info, "fnv1a64", "payload"), top.payload_hash))
    rd.fail("'payload.fnv1a64' is not 16 hexadecimal digits");
  top.config_json = config.dump();
  return top;
}

// The sections the manifest names, each checked to lie inside the payload as it is read, and
// all kept (a truncated payload is reported in the first section it cuts).
struct SectionReader {
  const ManifestReader& rd;
  std::uint64_t payload_bytes;
  std::vector<Section> sections;

  Section read(const json& obj, const std::string& where, const std::string& what) {
    Section s;
    s.what = what;
    s.offset = rd.uint(obj, "offset", where);
    s.bytes = rd.uint(obj, "bytes", where);
    if (s.offset > payload_bytes || s.bytes > payload_bytes - s.offset)
      rd.fail(what + " (bytes " + std::to_string(s.offset) + " to " + std::to_string(s.offset + s.bytes) +
              ") lies outside the payload (" + std::to_string(payload_bytes) + " bytes)");
    sections.push_back(s);
    return s;
  }
};

std::vector<TensorInfo> read_tensor_table(const ManifestReader& rd, const json& manifest) {
  std::vector<TensorInfo> out;
  const json& tensors = rd.array(manifest, "tensors", "");
  for (std::size_t i = 0; i < tensors.size(); ++i) {
    const std::string where = "tensors[" + std::to_string(i) + "]";
    TensorInfo t;
    t.name = rd.str(tensors[i], "name", where);
    t.rows = rd.dim(tensors[i], "rows", where, false);
    t.cols = rd.dim(tensors[i], "cols", where, false);
    t.offset = rd.uint(tensors[i], "offset", where);
    out.push_back(t);
  }
  return out;
}

struct ConstantInfo {
  std::string name;
  Eigen::Index rows, cols;
  Section s;
};

std::vector<ConstantInfo> read_constant_table(const ManifestReader& rd, const json& manifest, SectionReader& sections) {
  std::vector<ConstantInfo> constants;
  const json& cj = rd.array(manifest, "constants", "");
  for (std::size_t i = 0; i < cj.size(); ++i) {
    const std::string where = "constants[" + std::to_string(i) + "]";
    ConstantInfo c{rd.str(cj[i], "name", where), rd.dim(cj[i], "rows", where, true), rd.dim(cj[i], "cols", where, true),
                   Section()};
    if (const std::string d = rd.str(cj[i], "dtype", where); d != "float64")
      rd.fail(where + ": unsupported dtype '" + d + "' (expected float64)");
    c.s = sections.read(cj[i], where, "constant '" + c.name + "'");
    if (c.s.bytes % 8 != 0 || c.s.bytes / 8 != static_cast<std::uint64_t>(c.rows) * static_cast<std::uint64_t>(c.cols))
      rd.fail("constant '" + c.name + "' is " + shape(c.rows, c.cols) + " but its section holds " +
              std::to_string(c.s.bytes) + " bytes");
    for (const ConstantInfo& prev : constants)
      if (prev.name == c.name) rd.fail("duplicate constant name '" + c.name + "'");
    constants.push_back(c);
  }
  return constants;
}

struct ArrayInfo {
  std::string name;
  bool f64;
  Section s;
};

// The arrays of the manifest's "optimizer" object `oj`.
std::vector<ArrayInfo> read_optimizer_arrays(const ManifestReader& rd, const json& oj, SectionReader& sections) {
  std::vector<ArrayInfo> arrays;
  const json& aj = rd.array(oj, "arrays", "optimizer");
  for (std::size_t i = 0; i < aj.size(); ++i) {
    const std::string where = "optimizer.arrays[" + std::to_string(i) + "]";
    ArrayInfo a{rd.str(aj[i], "name", where), false, Section()};
    const std::string d = rd.str(aj[i], "dtype", where);
    if (d != "float32" && d != "float64") rd.fail(where + ": unsupported dtype '" + d + "'");
    a.f64 = d == "float64";
    a.s = sections.read(aj[i], where, "optimizer array '" + a.name + "'");
    if (a.s.bytes % (a.f64 ? 8 : 4) != 0)
      rd.fail("optimizer array '" + a.name + "': " + std::to_string(a.s.bytes) + " bytes is not a whole number of " +
              d);
    for (const ArrayInfo& prev : arrays)
      if (prev.name == a.name && prev.f64 == a.f64) rd.fail("duplicate optimizer array '" + a.name + "' (" + d + ")");
    arrays.push_back(a);
  }
  return arrays;
}

// The payload's length (`available` bytes follow the manifest), then its checksum.
void check_payload(const std::string& path, const char* payload, std::uint64_t available, const ManifestTop& top,
                   std::vector<Section> sections) {
  if (available < top.payload_bytes) {
    std::sort(sections.begin(), sections.end(), [](const Section& a, const Section& b) { return a.offset < b.offset; });
    std::string where = "the payload";
    for (const Section& s : sections)
      if (s.offset + s.bytes > available) {
        where = s.what;
        break;
      }
    throw InputError(path + ": truncated in " + where + " (the payload should be " + std::to_string(top.payload_bytes) +
                     " bytes, the file holds " + std::to_string(available) + ")");
  }
  if (available > top.payload_bytes)
    throw InputError(path + ": corrupted file: " + std::to_string(available - top.payload_bytes) +
                     " unexpected bytes after the payload");
  if (fnv1a64(payload, top.payload_bytes) != top.payload_hash)
    throw InputError(path + ": corrupted file: payload checksum mismatch");
}

// The weights, constants and optimizer arrays out of the payload into m (whose m.optimizer is
// set when there are arrays).
void read_contents(const std::string& path, const char* payload, std::uint64_t payload_bytes, const Section& weights,
                   const std::vector<ConstantInfo>& constants, const std::vector<ArrayInfo>& arrays, ModelFile& m) {
  if (weights.bytes % 4 != 0)
    throw InputError(path + ": the weight buffer is " + std::to_string(weights.bytes) +
                     " bytes, not a whole number of float32");
  // Every section lies inside the payload (checked with the manifest).
  BinaryReader in(payload, payload_bytes, path);
  m.weights.resize(weights.bytes / 4);
  in.seek(weights.offset, "the weight buffer");
  in.f32s(m.weights.data(), m.weights.size(), "the weight buffer");
  for (const ConstantInfo& c : constants) {
    Eigen::MatrixXd v(c.rows, c.cols);
    in.seek(c.s.offset, "a constant");
    for (Eigen::Index i = 0; i < c.rows; ++i)
      for (Eigen::Index j = 0; j < c.cols; ++j) v(i, j) = in.f64("a constant");
    m.constants[c.name] = std::move(v);
  }
  for (const ArrayInfo& a : arrays) {
    in.seek(a.s.offset, "an optimizer array");
    if (a.f64) {
      auto& dst = m.optimizer->f64[a.name];
      dst.resize(a.s.bytes / 8);
      in.f64s(dst.data(), dst.size(), "an optimizer array");
    } else {
      auto& dst = m.optimizer->f32[a.name];
      dst.resize(a.s.bytes / 4);
      in.f32s(dst.data(), dst.size(), "an optimizer array");
    }
  }
}
}  // namespace

std::vector<TensorInfo> tensor_infos(const ParamLayout& layout) {
  std::vector<TensorInfo> out;
  out.reserve(layout.specs().size());
  for (const auto& s : layout.specs()) {
    TensorInfo t;
    t.name = s.name;
    t.rows = s.ref.rows;
    t.cols = s.ref.cols;
    t.offset = s.ref.offset;
    out.push_back(t);
  }
  return out;
}

void save_model(const std::string& path, const ModelFile& m) {
  if (const std::string problem = model_problem(m); !problem.empty())
    throw InputError(path + ": cannot save model: " + problem);
  json config;
  try {
    config = m.config_json.empty() ? json::object() : json::parse(m.config_json);
  } catch (const json::exception& e) {
    throw InputError(path + ": cannot save model: config is not valid JSON (" + e.what() + ")");
  }
  if (!config.is_object()) throw InputError(path + ": cannot save model: config is not a JSON object");

  // Payload: weights, constants (row-major float64), optimizer arrays (f32 then f64).
  BinaryWriter payload;
  json manifest;
  manifest["format"] = kFormatName;
  manifest["version"] = m.version;
  manifest["scalar"] = "float32";
  manifest["config"] = config;
  json tensors = json::array();
  for (const TensorInfo& t : m.tensors)
    tensors.push_back(json{{"name", t.name}, {"rows", t.rows}, {"cols", t.cols}, {"offset", t.offset}});
  manifest["tensors"] = tensors;
  payload.f32s(m.weights.data(), m.weights.size());
  manifest["weights"] = section(0, payload.size());

  json constants = json::array();
  for (const auto& [name, c] : m.constants) {
    const std::uint64_t offset = payload.size();
    for (Eigen::Index i = 0; i < c.rows(); ++i)
      for (Eigen::Index j = 0; j < c.cols(); ++j) {
        payload.f64(c(i, j));
      }
    constants.push_back(json{{"name", name},
                             {"rows", c.rows()},
                             {"cols", c.cols()},
                             {"dtype", "float64"},
                             {"offset", offset},
                             {"bytes", payload.size() - offset}});
  }
  manifest["constants"] = constants;

  if (m.optimizer) {
    const OptimizerState& s = *m.optimizer;
    json arrays = json::array();
    for (const auto& [name, a] : s.f32) {
      const std::uint64_t offset = payload.size();
      payload.f32s(a.data(), a.size());
      arrays.push_back(
          json{{"name", name}, {"dtype", "float32"}, {"offset", offset}, {"bytes", payload.size() - offset}});
    }
    for (const auto& [name, a] : s.f64) {
      const std::uint64_t offset = payload.size();
      payload.f64s(a.data(), a.size());
      arrays.push_back(
          json{{"name", name}, {"dtype", "float64"}, {"offset", offset}, {"bytes", payload.size() - offset}});
    }
    manifest["optimizer"] = json{{"kind", s.kind}, {"step", s.step}, {"arrays", arrays}};
  }
  manifest["payload"] = json{{"bytes", payload.size()}, {"fnv1a64", hex64(fnv1a64(payload.str()))}};

  const std::string text = manifest.dump(1);
  BinaryWriter header;
  header.bytes(kMagic, sizeof(kMagic));
  header.u32(m.version);
  header.u64(text.size());
  header.u64(fnv1a64(text));

  atomic_write(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw_write_failure(path, "cannot open for writing", errno);
    out.write(header.str().data(), static_cast<std::streamsize>(header.size()));
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.write(payload.str().data(), static_cast<std::streamsize>(payload.size()));
    out.close();
    if (!out) throw_write_failure(path, "write failed", errno);
  });
}

ModelFile load_model(const std::string& path) {
  const std::string bytes = read_file_bytes(path);
  const Header header = read_header(path, bytes);
  json manifest = parse_manifest(path, bytes, header);
  const ManifestReader rd{path};
  const ManifestTop top = read_manifest_top(rd, manifest, header.version);
  SectionReader sections{rd, top.payload_bytes, {}};

  ModelFile m;
  m.path = path;
  m.version = header.version;
  m.config_json = top.config_json;
  m.tensors = read_tensor_table(rd, manifest);
  const Section weights = sections.read(rd.field(manifest, "weights", ""), "weights", "the weight buffer");
  const std::vector<ConstantInfo> constants = read_constant_table(rd, manifest, sections);
  std::vector<ArrayInfo> arrays;
  if (manifest.contains("optimizer")) {
    const json& oj = manifest["optimizer"];
    OptimizerState st;
    st.kind = rd.str(oj, "kind", "optimizer");
    st.step = rd.uint(oj, "step", "optimizer");
    arrays = read_optimizer_arrays(rd, oj, sections);
    m.optimizer = st;
  }

  const char* payload = bytes.data() + kHeaderBytes + header.manifest_bytes;
  check_payload(path, payload, bytes.size() - kHeaderBytes - header.manifest_bytes, top, sections.sections);
  read_contents(path, payload, top.payload_bytes, weights, constants, arrays, m);
  if (const std::string problem = model_problem(m); !problem.empty()) throw InputError(path + ": " + problem);
  return m;
}

void check_layout(const ModelFile& m, const ParamLayout& layout) {
  const std::string where = m.path.empty() ? std::string("model") : m.path;
  const auto& specs = layout.specs();
  for (std::size_t i = 0; i < specs.size(); ++i) {
    const ParamSpec& s = specs[i];
    if (i >= m.tensors.size())
      throw InputError(where + ": does not fit the network: the network expects tensor '" + s.name + "' (" +
                       shape(s.ref.rows, s.ref.cols) + ") at position " + std::to_string(i) + ", the model has only " +
                       std::to_string(m.tensors.size()) + " tensors");
    const TensorInfo& t = m.tensors[i];
    if (t.name != s.name)
      throw InputError(where + ": does not fit the network: tensor #" + std::to_string(i) + ": the network expects '" +
                       s.name + "' (" + shape(s.ref.rows, s.ref.cols) + "), the model has '" + t.name + "' (" +
                       shape(t.rows, t.cols) + ")");
    if (t.rows != s.ref.rows || t.cols != s.ref.cols)
      throw InputError(where + ": does not fit the network: tensor '" + s.name + "': the network expects " +
                       shape(s.ref.rows, s.ref.cols) + ", the model has " + shape(t.rows, t.cols));
    if (t.offset != s.ref.offset)
      throw InputError(where + ": does not fit the network: tensor '" + s.name + "' is at offset " +
                       std::to_string(t.offset) + ", the network expects " + std::to_string(s.ref.offset));
  }
  if (m.tensors.size() > specs.size()) {
    const TensorInfo& t = m.tensors[specs.size()];
    throw InputError(where + ": does not fit the network: the model has " + std::to_string(m.tensors.size()) +
                     " tensors, the network expects " + std::to_string(specs.size()) + " (first extra: '" + t.name +
                     "', " + shape(t.rows, t.cols) + ")");
  }
  if (m.weights.size() != layout.size())
    throw InputError(where + ": does not fit the network: the weight buffer has " + std::to_string(m.weights.size()) +
                     " scalars, the network expects " + std::to_string(layout.size()));
}

}  // namespace gfm::nn
