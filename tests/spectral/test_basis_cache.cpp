// The basis cache cannot hand back a damaged basis: an entry with a flipped bit (in the
// payload or in the header) or cut short is recomputed, with a warning naming the entry,
// and the basis equals a fresh computation.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "gfm/spectral/shape.h"
#include "gfm/util/fileio.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::flip_bit;
using gfm::test::TempDir;

namespace {

struct BasisCache : ::testing::Test {
  TempDir dir;
  Mesh mesh = test::bumpy_sphere(2);
  ShapeOptions options;
  Shape fresh;        // computed without a cache
  std::string entry;  // the cache file
  std::string key;

  void SetUp() override {
    options.k = 12;
    fresh = make_shape(mesh, options);
    options.cache_dir = dir.file("cache");
    ASSERT_FALSE(make_shape(mesh, options).basis_from_cache);
    ASSERT_TRUE(make_shape(mesh, options).basis_from_cache);
    for (const auto& e : std::filesystem::directory_iterator(options.cache_dir)) entry = e.path().string();
    ASSERT_FALSE(entry.empty());
    key = basis_cache_key(normalize_unit_area(mesh), options);
  }

  std::size_t file_size() const { return static_cast<std::size_t>(std::filesystem::file_size(entry)); }
  // Where the fields after the key start (the vertex count).
  std::size_t after_key() const {
    const std::string bytes = read_file_bytes(entry);
    const std::size_t at = bytes.find(key);
    EXPECT_NE(at, std::string::npos);
    return at + key.size();
  }

  // The next make_shape recomputes, warns about the entry, returns the fresh basis, and
  // rewrites the entry.
  void expect_recomputed() {
    testing::internal::CaptureStderr();
    const Shape s = make_shape(mesh, options);
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_FALSE(s.basis_from_cache);
    EXPECT_NE(err.find(entry), std::string::npos) << err;
    EXPECT_NE(err.find("recomputed"), std::string::npos) << err;
    ASSERT_EQ(s.warnings.size(), 1u);
    EXPECT_NE(err.find(s.warnings[0]), std::string::npos) << err;
    ASSERT_EQ(s.basis.size(), fresh.basis.size());
    EXPECT_EQ(s.basis.evals, fresh.basis.evals);
    EXPECT_EQ(s.basis.evecs, fresh.basis.evecs);
    const Shape again = make_shape(mesh, options);
    EXPECT_TRUE(again.basis_from_cache);
    EXPECT_TRUE(again.warnings.empty());
    EXPECT_EQ(again.basis.evecs, fresh.basis.evecs);
  }
};

}  // namespace

TEST_F(BasisCache, FlippedBitInThePayloadIsRecomputed) {
  // A low bit of an eigenvector entry near the end: a small error no other check would see.
  flip_bit(entry, file_size() - 11, 0);
  expect_recomputed();
}

TEST_F(BasisCache, FlippedBitInAnEigenvalueIsRecomputed) {
  flip_bit(entry, after_key() + 60, 5);
  expect_recomputed();
}

TEST_F(BasisCache, TruncatedEntryIsRecomputed) {
  std::filesystem::resize_file(entry, file_size() - 8);
  expect_recomputed();
}

TEST_F(BasisCache, FlippedBitInTheHeaderIsRecomputed) {
  flip_bit(entry, after_key(), 0);  // the vertex count
  expect_recomputed();
}

TEST_F(BasisCache, FlippedBitInTheKeyIsRecomputed) {
  flip_bit(entry, after_key() - 3, 1);
  expect_recomputed();
}
