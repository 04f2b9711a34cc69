// The geodesic cache cannot hand back damaged distances: a row or a file of local results
// with a flipped bit (in the payload or in the header) or cut short is recomputed, with a
// warning naming the file, and the distances equal a fresh computation.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "gfm/eval/geodesic.h"
#include "gfm/util/fileio.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::flip_bit;
using gfm::test::TempDir;

namespace {

std::size_t file_size(const std::string& path) { return static_cast<std::size_t>(std::filesystem::file_size(path)); }

// The files of a folder whose names start with `prefix`.
std::vector<std::string> files(const std::string& folder, const std::string& prefix) {
  std::vector<std::string> out;
  for (const auto& e : std::filesystem::directory_iterator(folder))
    if (e.path().filename().string().rfind(prefix, 0) == 0) out.push_back(e.path().string());
  return out;
}

// The kind of entry a test damages: a full row (far pairs, full rows only), or a file of
// local results (near pairs, local route).
enum class Entry { Row, Pairs };

struct GeodesicCache : ::testing::TestWithParam<Entry> {
  TempDir dir;
  Mesh mesh = test::bumpy_sphere(2);
  GeodesicOracleOptions options;
  Eigen::VectorXi a, b;
  Eigen::VectorXd fresh;  // without a cache
  std::string entry;      // the one cache file of the kind under test

  void SetUp() override {
    const bool row = GetParam() == Entry::Row;
    options.use_local = !row;
    options.local_radius = 2.0;
    options.local_max_face_fraction = 1.0;  // a coarse mesh: every near pair stays local
    options.threads = 1;
    // Pairs from vertex 5: the vertices two rings away (near) or beyond (far).
    std::vector<std::set<int>> nb(static_cast<std::size_t>(mesh.num_vertices()));
    for (int f = 0; f < mesh.num_faces(); ++f)
      for (int j = 0; j < 3; ++j) nb[static_cast<std::size_t>(mesh.F(f, j))].insert(mesh.F(f, (j + 1) % 3));
    std::set<int> ring1 = nb[5], ring2;
    for (int v : ring1)
      for (int w : nb[static_cast<std::size_t>(v)])
        if (w != 5 && !ring1.count(w)) ring2.insert(w);
    std::vector<int> targets;
    if (row) {
      for (int v = 0; v < mesh.num_vertices() && targets.size() < 8; v += 17)
        if (v != 5 && !ring1.count(v) && !ring2.count(v)) targets.push_back(v);
    } else {
      targets.assign(ring2.begin(), ring2.end());
      targets.resize(4);
    }
    a = Eigen::VectorXi::Constant(static_cast<Eigen::Index>(targets.size()), 5);
    b = Eigen::Map<const Eigen::VectorXi>(targets.data(), static_cast<Eigen::Index>(targets.size()));

    fresh = GeodesicOracle(mesh, options).distances(a, b);
    options.cache_dir = dir.path.string();
    std::string folder;
    {
      GeodesicOracle first(mesh, options);
      EXPECT_EQ(first.distances(a, b), fresh);
      folder = first.cache_folder();
      if (row)
        ASSERT_EQ(first.stats().rows_computed, 1);
      else
        ASSERT_GT(first.stats().local_groups, 0);
    }
    {
      GeodesicOracle second(mesh, options);
      EXPECT_EQ(second.distances(a, b), fresh);
      ASSERT_EQ(second.stats().computed(), 0);
    }
    const std::vector<std::string> found = files(folder, row ? "row-" : "pairs-");
    ASSERT_EQ(found.size(), 1u);
    entry = found[0];
  }

  // The next oracle recomputes, warns about the entry and answers as a fresh one.
  void expect_recomputed() {
    testing::internal::CaptureStderr();
    GeodesicOracle oracle(mesh, options);
    const Eigen::VectorXd d = oracle.distances(a, b);
    const std::string err = testing::internal::GetCapturedStderr();
    EXPECT_EQ(d, fresh);
    EXPECT_GT(oracle.stats().computed(), 0);
    EXPECT_EQ(oracle.stats().rows_loaded, 0);
    EXPECT_EQ(oracle.stats().from_local_cache, 0);
    EXPECT_NE(err.find(entry), std::string::npos) << err;
    EXPECT_NE(err.find("recomputed"), std::string::npos) << err;
    ASSERT_EQ(oracle.cache_warnings().size(), 1u);
    EXPECT_NE(err.find(oracle.cache_warnings()[0]), std::string::npos) << err;
    EXPECT_FALSE(std::filesystem::exists(entry) && GetParam() == Entry::Pairs);  // a damaged file is removed
    // What was recomputed is cached again.
    GeodesicOracle again(mesh, options);
    EXPECT_EQ(again.distances(a, b), fresh);
    EXPECT_EQ(again.stats().computed(), 0);
    EXPECT_TRUE(again.cache_warnings().empty());
  }
};

}  // namespace

TEST_P(GeodesicCache, FlippedBitInThePayloadIsRecomputed) {
  flip_bit(entry, file_size(entry) - 6, 0);  // a low mantissa bit of the last distance
  expect_recomputed();
}

TEST_P(GeodesicCache, TruncatedEntryIsRecomputed) {
  std::filesystem::resize_file(entry, file_size(entry) - 8);
  expect_recomputed();
}

TEST_P(GeodesicCache, FlippedBitInTheHeaderIsRecomputed) {
  flip_bit(entry, 8, 0);  // the vertex count, after the magic number
  expect_recomputed();
}

INSTANTIATE_TEST_SUITE_P(Entries, GeodesicCache, ::testing::Values(Entry::Row, Entry::Pairs),
                         [](const ::testing::TestParamInfo<Entry>& p) {
                           return std::string(p.param == Entry::Row ? "Row" : "Pairs");
                         });
