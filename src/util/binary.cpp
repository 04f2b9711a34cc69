#include "gfm/util/binary.h"

#include <cstring>
#include <type_traits>

#include "gfm/util/error.h"

namespace gfm {
namespace {

#if defined(__BYTE_ORDER__) && defined(__ORDER_BIG_ENDIAN__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
constexpr bool kLittleEndianHost = false;
#else
constexpr bool kLittleEndianHost = true;
#endif

template <typename U>
void put_uint(std::string& out, U v) {
  static_assert(std::is_unsigned_v<U>, "unsigned");
  for (std::size_t i = 0; i < sizeof(U); ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

template <typename U>
U get_uint(const char* p) {
  U v = 0;
  for (std::size_t i = 0; i < sizeof(U); ++i) v |= static_cast<U>(static_cast<unsigned char>(p[i])) << (8 * i);
  return v;
}

template <typename T>
using UintOf = std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>;

template <typename T>
void put_array(std::string& out, const T* data, std::size_t n) {
  static_assert(sizeof(T) == 4 || sizeof(T) == 8, "4- or 8-byte values");
  if (kLittleEndianHost) {
    out.append(reinterpret_cast<const char*>(data), n * sizeof(T));
    return;
  }
  for (std::size_t i = 0; i < n; ++i) {
    UintOf<T> u;
    std::memcpy(&u, data + i, sizeof(T));
    put_uint(out, u);
  }
}

template <typename T>
void get_array(const char* p, T* data, std::size_t n) {
  if (kLittleEndianHost) {
    if (n > 0) std::memcpy(data, p, n * sizeof(T));
    return;
  }
  for (std::size_t i = 0; i < n; ++i) {
    const UintOf<T> u = get_uint<UintOf<T>>(p + i * sizeof(T));
    std::memcpy(data + i, &u, sizeof(T));
  }
}

}  // namespace

std::uint64_t fnv1a64(const void* data, std::size_t size, std::uint64_t h) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < size; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

std::string hex64(std::uint64_t v) {
  static const char* digits = "0123456789abcdef";
  std::string s(16, '0');
  for (int i = 15; i >= 0; --i, v >>= 4) s[static_cast<std::size_t>(i)] = digits[v & 15];
  return s;
}

bool parse_hex64(const std::string& s, std::uint64_t& v) {
  if (s.size() != 16) return false;
  std::uint64_t r = 0;
  for (char c : s) {
    int d;
    if (c >= '0' && c <= '9')
      d = c - '0';
    else if (c >= 'a' && c <= 'f')
      d = c - 'a' + 10;
    else if (c >= 'A' && c <= 'F')
      d = c - 'A' + 10;
    else
      return false;
    r = (r << 4) | static_cast<std::uint64_t>(d);
  }
  v = r;
  return true;
}

// ------------------------------------------------------------------------------ writer

void BinaryWriter::u32(std::uint32_t v) { put_uint(out_, v); }
void BinaryWriter::u64(std::uint64_t v) { put_uint(out_, v); }
void BinaryWriter::f64(double v) { put_array(out_, &v, 1); }
void BinaryWriter::f32s(const float* data, std::size_t n) { put_array(out_, data, n); }
void BinaryWriter::f64s(const double* data, std::size_t n) { put_array(out_, data, n); }
void BinaryWriter::i32s(const std::int32_t* data, std::size_t n) { put_array(out_, data, n); }
void BinaryWriter::bytes(const void* data, std::size_t n) {
  if (n > 0) out_.append(static_cast<const char*>(data), n);
}

// ------------------------------------------------------------------------------ reader

BinaryReader::BinaryReader(const char* data, std::size_t size, std::string name)
    : data_(data), size_(size), name_(std::move(name)) {}

void BinaryReader::fail(const std::string& message) const { throw InputError(name_ + ": " + message); }

const char* BinaryReader::need(std::size_t n, const char* what) {
  if (n > remaining())
    fail(std::string("truncated in ") + what + " (" + std::to_string(n) + " bytes needed at offset " +
         std::to_string(pos_) + ", " + std::to_string(remaining()) + " left)");
  const char* p = data_ + pos_;
  pos_ += n;
  return p;
}

std::uint32_t BinaryReader::u32(const char* what) { return get_uint<std::uint32_t>(need(4, what)); }
std::uint64_t BinaryReader::u64(const char* what) { return get_uint<std::uint64_t>(need(8, what)); }
double BinaryReader::f64(const char* what) {
  double v;
  get_array(need(8, what), &v, 1);
  return v;
}

template <typename T>
void BinaryReader::values(T* out, std::size_t n, const char* what) {
  // n * sizeof(T) may overflow for a damaged count: compare with what is left first.
  if (n > remaining() / sizeof(T))
    fail(std::string("truncated in ") + what + " (" + std::to_string(n) + " values of " + std::to_string(sizeof(T)) +
         " bytes at offset " + std::to_string(pos_) + ", " + std::to_string(remaining()) + " bytes left)");
  get_array(need(n * sizeof(T), what), out, n);
}

void BinaryReader::f32s(float* out, std::size_t n, const char* what) { values(out, n, what); }
void BinaryReader::f64s(double* out, std::size_t n, const char* what) { values(out, n, what); }
void BinaryReader::i32s(std::int32_t* out, std::size_t n, const char* what) { values(out, n, what); }

const char* BinaryReader::bytes(std::size_t n, const char* what) { return need(n, what); }

void BinaryReader::seek(std::size_t pos, const char* what) {
  if (pos > size_)
    fail(std::string("truncated in ") + what + " (offset " + std::to_string(pos) + " beyond the " +
         std::to_string(size_) + " bytes)");
  pos_ = pos;
}

// ----------------------------------------------------------------------- sealed entries

std::string sealed_entry(const BinaryWriter& header, const BinaryWriter& payload) {
  BinaryWriter out;
  out.bytes(header.str());
  out.u64(payload.size());
  out.u64(fnv1a64(payload.str()));
  out.u64(fnv1a64(out.str()));
  out.bytes(payload.str());
  return out.take();
}

void check_sealed_entry(BinaryReader& in) {
  const std::uint64_t bytes = in.u64("the header");
  const std::uint64_t payload_hash = in.u64("the header");
  const std::uint64_t header_hash = fnv1a64(in.data(), in.pos());
  if (in.u64("the header checksum") != header_hash) in.fail("header checksum mismatch");
  if (in.remaining() < bytes)
    in.fail("truncated in the payload (" + std::to_string(bytes) + " bytes announced, " +
            std::to_string(in.remaining()) + " present)");
  if (in.remaining() > bytes) in.fail(std::to_string(in.remaining() - bytes) + " unexpected bytes after the payload");
  if (fnv1a64(in.data() + in.pos(), static_cast<std::size_t>(bytes)) != payload_hash)
    in.fail("payload checksum mismatch");
}

std::string keyed_entry(const char magic[8], std::uint32_t version, const std::string& key, std::int64_t size1,
                        std::int64_t size2, const BinaryWriter& payload) {
  BinaryWriter header;
  header.bytes(magic, 8);
  header.u32(version);
  header.u32(static_cast<std::uint32_t>(key.size()));
  header.bytes(key);
  header.i64(size1);
  header.i64(size2);
  return sealed_entry(header, payload);
}

KeyedSizes read_keyed_entry(BinaryReader& in, const char magic[8], std::uint32_t version, const std::string& key,
                            const std::string& what) {
  if (std::memcmp(in.bytes(8, "the magic number"), magic, 8) != 0)
    in.fail("not a " + what + " cache entry (bad magic)");
  const std::uint32_t stored_version = in.u32("the header");
  const std::uint32_t keylen = in.u32("the header");
  const std::string stored(in.bytes(keylen, "the key"), keylen);
  KeyedSizes sizes;
  sizes.size1 = in.i64("the header");
  sizes.size2 = in.i64("the header");
  check_sealed_entry(in);
  if (stored_version != version)
    in.fail("version " + std::to_string(stored_version) + ", expected " + std::to_string(version));
  if (stored != key) in.fail("holds the " + what + " of another key (" + stored + ")");
  return sizes;
}

}  // namespace gfm
