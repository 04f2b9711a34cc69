// The toolkit's binary files (the model file, the basis cache, the geodesic cache) share one
// byte order, one hash and one hex form of it:
//  - every integer and floating-point value is stored little-endian, whatever the host;
//  - the hash is 64-bit FNV-1a, used for checksums and cache keys;
//  - a hash is written as 16 lower-case hexadecimal digits.
// BinaryWriter builds a file's bytes in memory; BinaryReader reads them back with every read
// bounds-checked, throwing InputError that names the file and the field. The caches' files
// are sealed entries (below): checksums of their header and of their payload.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>

namespace gfm {

// FNV-1a, 64-bit: h = (h xor byte) * 1099511628211 over the bytes, from `h` (by default the
// offset basis 14695981039346656037). Chaining calls equals one call over the concatenation.
constexpr std::uint64_t kFnv1a64Basis = 14695981039346656037ull;
std::uint64_t fnv1a64(const void* data, std::size_t size, std::uint64_t h = kFnv1a64Basis);
inline std::uint64_t fnv1a64(const std::string& bytes, std::uint64_t h = kFnv1a64Basis) {
  return fnv1a64(bytes.data(), bytes.size(), h);
}

// 16 lower-case hexadecimal digits, most significant first.
std::string hex64(std::uint64_t v);
// The inverse of hex64 (either case accepted); false unless `s` is exactly 16 hex digits.
bool parse_hex64(const std::string& s, std::uint64_t& v);

class BinaryWriter {
 public:
  void u32(std::uint32_t v);
  void u64(std::uint64_t v);
  void i32(std::int32_t v) { u32(static_cast<std::uint32_t>(v)); }
  void i64(std::int64_t v) { u64(static_cast<std::uint64_t>(v)); }
  void f64(double v);
  // Arrays of n values, each little-endian.
  void f32s(const float* data, std::size_t n);
  void f64s(const double* data, std::size_t n);
  void i32s(const std::int32_t* data, std::size_t n);
  // Bytes as they are (magic numbers, text).
  void bytes(const void* data, std::size_t n);
  void bytes(const std::string& s) { bytes(s.data(), s.size()); }

  std::size_t size() const { return out_.size(); }
  const std::string& str() const { return out_; }
  std::string take() { return std::move(out_); }

 private:
  std::string out_;
};

class BinaryReader {
 public:
  // Reads data[0, size), which must outlive the reader. `name` (the file) leads every error.
  BinaryReader(const char* data, std::size_t size, std::string name);
  BinaryReader(const std::string& bytes, std::string name)
      : BinaryReader(bytes.data(), bytes.size(), std::move(name)) {}

  // Each read names the field it wanted; a read past the end throws
  // InputError("<name>: truncated in <what> (...)").
  std::uint32_t u32(const char* what);
  std::uint64_t u64(const char* what);
  std::int32_t i32(const char* what) { return static_cast<std::int32_t>(u32(what)); }
  std::int64_t i64(const char* what) { return static_cast<std::int64_t>(u64(what)); }
  double f64(const char* what);
  void f32s(float* out, std::size_t n, const char* what);
  void f64s(double* out, std::size_t n, const char* what);
  void i32s(std::int32_t* out, std::size_t n, const char* what);
  // The next n bytes, as they are: a pointer into the data.
  const char* bytes(std::size_t n, const char* what);

  std::size_t pos() const { return pos_; }
  std::size_t size() const { return size_; }
  std::size_t remaining() const { return size_ - pos_; }
  const char* data() const { return data_; }
  // Moves to `pos` (at most size()).
  void seek(std::size_t pos, const char* what);
  const std::string& name() const { return name_; }

  // Throws InputError("<name>: <message>").
  [[noreturn]] void fail(const std::string& message) const;

 private:
  const char* need(std::size_t n, const char* what);
  template <typename T>
  void values(T* out, std::size_t n, const char* what);
  const char* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  std::string name_;
};

// Sealed entries (the caches' files): a format's own header fields, then u64 payload bytes,
// u64 FNV-1a of the payload, u64 FNV-1a of every byte before this one (the header), then the
// payload. A flipped bit anywhere, a cut or an appendix is seen on reading.
std::string sealed_entry(const BinaryWriter& header, const BinaryWriter& payload);

// Reads and verifies the checksum fields that follow a header read with `in`: the header's
// checksum, the payload length (the rest of the data, no more, no less) and the payload's
// checksum. Throws InputError naming the file ("header checksum mismatch", "truncated in the
// payload", "payload checksum mismatch", ...). Leaves `in` at the start of the payload.
void check_sealed_entry(BinaryReader& in);

// Keyed entries (the basis cache, the re-meshing cache): a sealed entry whose header is an
// 8-byte magic, u32 version, u32 key length, the key and two i64 sizes of the format's own.
std::string keyed_entry(const char magic[8], std::uint32_t version, const std::string& key, std::int64_t size1,
                        std::int64_t size2, const BinaryWriter& payload);
struct KeyedSizes {
  std::int64_t size1 = 0, size2 = 0;
};
// Reads a keyed entry's header and checks it: the magic ("not a <what> cache entry (bad
// magic)"), the checksums (check_sealed_entry), then the version and the key (once the header
// is known to be intact, a mismatch is a stale entry under this name: "version V, expected W",
// "holds the <what> of another key (K)"). Throws InputError naming the file; leaves `in` at
// the payload.
KeyedSizes read_keyed_entry(BinaryReader& in, const char magic[8], std::uint32_t version, const std::string& key,
                            const std::string& what);

}  // namespace gfm
