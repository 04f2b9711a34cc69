#include "gfm/util/binary.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "gfm/util/error.h"

using namespace gfm;

namespace {

// Expects f() to throw InputError whose message contains every one of `parts`.
template <typename F>
void expect_input_error(F f, const std::vector<std::string>& parts) {
  try {
    f();
    ADD_FAILURE() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
  }
}

}  // namespace

TEST(Binary, Fnv1a64MatchesTheReferenceValues) {
  EXPECT_EQ(fnv1a64(std::string()), 0xcbf29ce484222325ull);
  EXPECT_EQ(fnv1a64(std::string("a")), 0xaf63dc4c8601ec8cull);
  EXPECT_EQ(fnv1a64(std::string("foobar")), 0x85944171f73967e8ull);
  // Chained calls hash the concatenation.
  EXPECT_EQ(fnv1a64(std::string("bar"), fnv1a64(std::string("foo"))), fnv1a64(std::string("foobar")));
}

TEST(Binary, Hex64RoundTrip) {
  EXPECT_EQ(hex64(0x0123456789abcdefull), "0123456789abcdef");
  EXPECT_EQ(hex64(0), "0000000000000000");
  std::uint64_t v = 0;
  EXPECT_TRUE(parse_hex64("0123456789ABCDEF", v));
  EXPECT_EQ(v, 0x0123456789abcdefull);
  EXPECT_FALSE(parse_hex64("0123456789abcde", v));
  EXPECT_FALSE(parse_hex64("0123456789abcdeg", v));
  EXPECT_EQ(v, 0x0123456789abcdefull);  // untouched on failure
}

TEST(Binary, WriterIsLittleEndian) {
  BinaryWriter w;
  w.u32(0x01020304u);
  w.i64(-2);
  w.f64(1.0);
  const float f[2] = {1.0f, -2.0f};
  w.f32s(f, 2);
  const std::string expected = std::string("\x04\x03\x02\x01", 4) + std::string("\xfe\xff\xff\xff\xff\xff\xff\xff", 8) +
                               std::string("\x00\x00\x00\x00\x00\x00\xf0\x3f", 8) + std::string("\x00\x00\x80\x3f", 4) +
                               std::string("\x00\x00\x00\xc0", 4);
  EXPECT_EQ(w.str(), expected);
}

TEST(Binary, ReaderReadsWhatTheWriterWrote) {
  BinaryWriter w;
  w.bytes("MAGIC", 5);
  w.u64(0xfedcba9876543210ull);
  w.i32(-7);
  const double d[3] = {0.5, -1e300, 3.25};
  w.f64s(d, 3);
  const std::int32_t ix[2] = {-1, 1 << 30};
  w.i32s(ix, 2);
  BinaryReader r(w.str(), "mem.bin");
  EXPECT_EQ(std::string(r.bytes(5, "magic"), 5), "MAGIC");
  EXPECT_EQ(r.u64("a"), 0xfedcba9876543210ull);
  EXPECT_EQ(r.i32("b"), -7);
  double back[3];
  r.f64s(back, 3, "c");
  EXPECT_EQ(back[1], -1e300);
  std::int32_t iback[2];
  r.i32s(iback, 2, "d");
  EXPECT_EQ(iback[1], 1 << 30);
  EXPECT_EQ(r.remaining(), 0u);
}

TEST(Binary, ReadsPastTheEndNameTheFileAndTheField) {
  const std::string bytes("\x01\x02\x03", 3);
  BinaryReader r(bytes, "some/file.bin");
  expect_input_error([&] { r.u32("the vertex count"); }, {"some/file.bin", "truncated in the vertex count"});
  double x[4];
  // A count whose byte size overflows is refused, not wrapped.
  expect_input_error([&] { r.f64s(x, static_cast<std::size_t>(-1) / 4, "the row"); }, {"some/file.bin", "the row"});
  expect_input_error([&] { r.seek(4, "the payload"); }, {"some/file.bin", "the payload"});
}

TEST(Binary, SealedEntriesSeeEveryFlippedBitCutAndAppendix) {
  BinaryWriter header, payload;
  header.bytes("HEAD", 4);
  header.i64(42);
  for (int i = 0; i < 10; ++i) payload.f64(i * 0.1);
  const std::string entry = sealed_entry(header, payload);
  const auto check = [](const std::string& bytes) {
    BinaryReader in(bytes, "entry.bin");
    in.bytes(4, "the magic number");
    in.i64("the header");
    check_sealed_entry(in);
    return in.remaining();
  };
  EXPECT_EQ(check(entry), payload.size());
  for (std::size_t i = 4; i < entry.size(); ++i)
    for (int bit = 0; bit < 8; bit += 3) {
      std::string bad = entry;
      bad[i] = static_cast<char>(bad[i] ^ (1 << bit));
      EXPECT_THROW(check(bad), InputError) << "byte " << i << " bit " << bit;
    }
  expect_input_error([&] { check(entry.substr(0, entry.size() - 1)); }, {"entry.bin", "truncated in the payload"});
  expect_input_error([&] { check(entry + "x"); }, {"entry.bin", "unexpected bytes"});
  std::string bad_payload = entry;
  bad_payload.back() = static_cast<char>(bad_payload.back() ^ 1);
  expect_input_error([&] { check(bad_payload); }, {"entry.bin", "payload checksum mismatch"});
  std::string bad_header = entry;
  bad_header[5] = static_cast<char>(bad_header[5] ^ 1);
  expect_input_error([&] { check(bad_header); }, {"entry.bin", "header checksum mismatch"});
}

// A keyed entry reads back its two sizes and leaves the reader at its payload; a wrong magic,
// version or key is named, and only after the checksums have passed.
TEST(Binary, KeyedEntriesCheckMagicVersionAndKey) {
  const char magic[8] = {'G', 'F', 'M', 'T', 'E', 'S', 'T', '1'};
  BinaryWriter payload;
  payload.f64(2.5);
  const std::string entry = keyed_entry(magic, 7, "key-a", 11, -3, payload);
  {
    BinaryReader in(entry, "e.bin");
    const KeyedSizes sizes = read_keyed_entry(in, magic, 7, "key-a", "test");
    EXPECT_EQ(sizes.size1, 11);
    EXPECT_EQ(sizes.size2, -3);
    EXPECT_EQ(in.f64("the value"), 2.5);
    EXPECT_EQ(in.remaining(), 0u);
  }
  auto error = [&](const std::string& bytes, const char* m, std::uint32_t version, const std::string& key) {
    BinaryReader in(bytes, "e.bin");
    try {
      (void)read_keyed_entry(in, m, version, key, "test");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const char other[8] = {'G', 'F', 'M', 'T', 'E', 'S', 'T', '2'};
  EXPECT_EQ(error(entry, other, 7, "key-a"), "e.bin: not a test cache entry (bad magic)");
  EXPECT_EQ(error(entry, magic, 8, "key-a"), "e.bin: version 7, expected 8");
  EXPECT_EQ(error(entry, magic, 7, "key-b"), "e.bin: holds the test of another key (key-a)");
  std::string damaged = entry;
  damaged[20] ^= 1;  // inside the key: the header checksum fails before the key is compared
  EXPECT_EQ(error(damaged, magic, 7, "key-a"), "e.bin: header checksum mismatch");
}
