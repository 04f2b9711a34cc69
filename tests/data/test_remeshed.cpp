// Re-meshed copies for training: the ground truth carried over by nearest vertex, and the
// cache of re-meshings (a hit repeats the computation's bits; a damaged entry is recomputed).
#include "gfm/data/remeshed.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "gfm/mesh/primitives.h"
#include "gfm/mesh/remesh.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;

namespace {

std::vector<std::string> entries(const std::string& folder) {
  std::vector<std::string> out;
  if (!std::filesystem::exists(folder)) return out;
  for (const auto& e : std::filesystem::directory_iterator(folder)) out.push_back(e.path().string());
  return out;
}

}  // namespace

TEST(RemeshedCopy, CarriesTheGroundTruthToTheNearestVertex) {
  const Mesh in = icosphere(3);
  Eigen::VectorXi vts(40);
  for (int l = 0; l < 40; ++l) vts(l) = (l * 37) % in.num_vertices();
  const RemeshedCopy copy = remeshed_copy(in, vts, 0.1, 3, "", "ball");
  EXPECT_FALSE(copy.from_cache);
  ASSERT_EQ(copy.vts.size(), 40);
  EXPECT_NE(copy.mesh.num_vertices(), in.num_vertices());
  for (int l = 0; l < 40; ++l) {
    const Eigen::RowVector3d p = in.V.row(vts(l));
    int best = 0;
    for (int v = 1; v < copy.mesh.num_vertices(); ++v)
      if ((copy.mesh.V.row(v) - p).squaredNorm() < (copy.mesh.V.row(best) - p).squaredNorm()) best = v;
    EXPECT_EQ(copy.vts(l), best) << l;
    EXPECT_LT((copy.mesh.V.row(best) - p).norm(), 0.1) << l;  // within an edge
  }
  Eigen::VectorXi out_of_range(1);
  out_of_range << in.num_vertices();
  EXPECT_THROW(remeshed_copy(in, out_of_range, 0.15, 3, "", "ball"), InputError);
}

TEST(RemeshedCopy, TheCacheRepeatsTheBitsAndRecomputesADamagedEntry) {
  test::TempDir dir;
  const std::string cache = dir.file("cache");
  const Mesh in = icosphere(2);
  Eigen::VectorXi vts(10);
  for (int l = 0; l < 10; ++l) vts(l) = 3 * l;
  const RemeshedCopy first = remeshed_copy(in, vts, 0.3, 2, cache, "ball");
  EXPECT_FALSE(first.from_cache);
  ASSERT_EQ(entries(cache).size(), 1u);
  const std::string file = entries(cache)[0];
  EXPECT_NE(file.find("remesh-" + remesh_cache_key(in, 0.3, 2) + ".bin"), std::string::npos) << file;
  EXPECT_NE(file.find("cgal" + remesh_library_version()), std::string::npos) << file;

  const RemeshedCopy hit = remeshed_copy(in, vts, 0.3, 2, cache, "ball");
  EXPECT_TRUE(hit.from_cache);
  EXPECT_TRUE(hit.warnings.empty());
  EXPECT_EQ(hit.mesh.V, first.mesh.V);
  EXPECT_EQ(hit.mesh.F, first.mesh.F);
  EXPECT_EQ(hit.vts, first.vts);

  // Every parameter is in the key: another edge length, another round count or another mesh
  // is another entry.
  EXPECT_NE(remesh_cache_key(in, 0.3, 2), remesh_cache_key(in, std::nextafter(0.3, 1.0), 2));
  EXPECT_NE(remesh_cache_key(in, 0.3, 2), remesh_cache_key(in, 0.3, 3));
  Mesh moved = in;
  moved.V(0, 0) += 1e-12;
  EXPECT_NE(remesh_cache_key(in, 0.3, 2), remesh_cache_key(moved, 0.3, 2));

  // A flipped byte in the payload, then a cut: each is seen, warned about and recomputed to
  // the same mesh, and the entry is rewritten.
  std::string bytes;
  {
    std::ifstream f(file, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(f), {});
  }
  for (const std::string& damaged : {bytes.substr(0, bytes.size() - 20) + std::string(1, bytes[bytes.size() - 20] ^ 4) +
                                         bytes.substr(bytes.size() - 19),
                                     bytes.substr(0, bytes.size() / 2)}) {
    std::ofstream(file, std::ios::binary | std::ios::trunc) << damaged;
    const RemeshedCopy again = remeshed_copy(in, vts, 0.3, 2, cache, "ball");
    EXPECT_FALSE(again.from_cache);
    ASSERT_EQ(again.warnings.size(), 1u);
    EXPECT_NE(again.warnings[0].find(file), std::string::npos) << again.warnings[0];
    EXPECT_NE(again.warnings[0].find("recomputed"), std::string::npos) << again.warnings[0];
    EXPECT_EQ(again.mesh.V, first.mesh.V);
    EXPECT_EQ(again.mesh.F, first.mesh.F);
    EXPECT_TRUE(remeshed_copy(in, vts, 0.3, 2, cache, "ball").from_cache);
  }
}
