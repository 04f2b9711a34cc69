// Runs the built gfm-eval binary (GFM_APP_DIR; tests/CMakeLists.txt makes gfm_tests depend
// on the apps, so they are built first).
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "gfm/data/correspondence.h"
#include "gfm/mesh/mesh.h"
#include "gfm/mesh/primitives.h"
#include "test_util.h"

using gfm::test::slurp;
using gfm::test::TempDir;

namespace {

std::string eval_binary() { return std::string(GFM_APP_DIR) + "/gfm-eval"; }

// gfm-eval with the given arguments (output in dir, as gfm::test::run).
int run_eval(const std::string& args, const TempDir& dir) { return gfm::test::run(eval_binary() + " " + args, dir); }

}  // namespace

TEST(EvalApp, PairJsonAndErrors) {
  if (!std::filesystem::exists(eval_binary())) GTEST_SKIP() << "gfm-eval not built at " << eval_binary();
  TempDir dir;
  // Flat grid, 6 x 4 cells on [0,3] x [0,2]: spacing 0.5, area 6. Map: one column over.
  const int nx = 6, ny = 4;
  const gfm::Mesh m = gfm::grid_rectangle(nx, ny, 3.0, 2.0);
  gfm::write_mesh(dir.file("g.off"), m);
  Eigen::VectorXi T = Eigen::VectorXi::LinSpaced(m.num_vertices(), 0, m.num_vertices() - 1);
  std::string vts;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int v = j * (nx + 1) + i;
      T(v) = v + 1;
      vts += std::to_string(v + 1) + "\n";
    }
  gfm::write_map(dir.file("g.map"), T);
  dir.write("g.vts", vts);
  const std::string base = "pair --map " + dir.file("g.map") + " --source " + dir.file("g.off") + " --target " +
                           dir.file("g.off") + " --source-vts " + dir.file("g.vts") + " --target-vts " +
                           dir.file("g.vts") + " --no-cache -q";
  ASSERT_EQ(
      run_eval(base + " --json " + dir.file("out.json") + " --svg " + dir.file("c.svg") + " --csv " + dir.file("c.csv"),
               dir),
      0)
      << slurp(dir.file("stderr.txt"));
  const nlohmann::json j = nlohmann::json::parse(slurp(dir.file("out.json")));
  EXPECT_NEAR(j["mean_x100"].get<double>(), 100 * 0.5 / std::sqrt(6.0), 1e-9);
  EXPECT_EQ(j["num_pairs"].get<int>(), 1);
  EXPECT_NE(slurp(dir.file("stdout.txt")).find("mean geodesic error x100: 20.412 (symmetric: n/a) over 1 pairs"),
            std::string::npos)
      << slurp(dir.file("stdout.txt"));
  EXPECT_NE(slurp(dir.file("c.svg")).find("</svg>"), std::string::npos);

  // A map with the wrong number of lines: exit 2, the message names the file.
  dir.write("short.map", "0\n1\n2\n");
  const std::string bad = "pair --map " + dir.file("short.map") + " --source " + dir.file("g.off") + " --target " +
                          dir.file("g.off") + " --source-vts " + dir.file("g.vts") + " --target-vts " +
                          dir.file("g.vts") + " --no-cache -q";
  EXPECT_EQ(run_eval(bad, dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("short.map"), std::string::npos) << slurp(dir.file("stderr.txt"));
  // An out-of-range ground-truth index.
  dir.write("bad.vts", vts + "9999\n");
  EXPECT_EQ(run_eval(base + " --source-sym-vts " + dir.file("bad.vts"), dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("bad.vts"), std::string::npos) << slurp(dir.file("stderr.txt"));
  // An output that is an input (the map given as --json, say) is refused, and the map is kept.
  const std::string map_before = slurp(dir.file("g.map"));
  EXPECT_EQ(run_eval(base + " --json " + dir.file("g.map"), dir), 2);
  EXPECT_NE(slurp(dir.file("stderr.txt")).find("would overwrite the input"), std::string::npos)
      << slurp(dir.file("stderr.txt"));
  EXPECT_EQ(run_eval(base + " --csv " + dir.file("g.vts"), dir), 2);
  EXPECT_EQ(slurp(dir.file("g.map")), map_before);
  // A missing file is refused by the option validator.
  EXPECT_NE(
      run_eval("pair --map " + dir.file("nope.map") + " --source x --target y --source-vts a --target-vts b", dir), 0);
  // Help shows the defaults.
  EXPECT_EQ(run_eval("dataset --help", dir), 0);
  EXPECT_NE(slurp(dir.file("stdout.txt")).find("=exact"), std::string::npos) << slurp(dir.file("stdout.txt"));
}

TEST(EvalApp, LongGeodesicWorkPrintsProgress) {
  if (!std::filesystem::exists(eval_binary())) GTEST_SKIP() << "gfm-eval not built at " << eval_binary();
  TempDir dir;
  // Every vertex mapped to its mirror image through the centre: apart from the centre and its
  // neighbours no pair is trivial, with --local-radius 0 none is local, and the distinct pairs
  // {v, n-1-v} need a full row each, every one reported with --progress-seconds 0.
  const gfm::Mesh m = gfm::grid_rectangle(8, 8, 1.0, 1.0);
  gfm::write_mesh(dir.file("g.off"), m);
  const int n = m.num_vertices();
  gfm::write_map(dir.file("g.map"), Eigen::VectorXi::LinSpaced(n, n - 1, 0));
  std::string vts;
  for (int v = 0; v < n; ++v) vts += std::to_string(v + 1) + "\n";
  dir.write("g.vts", vts);
  const std::string base = "pair --map " + dir.file("g.map") + " --source " + dir.file("g.off") + " --target " +
                           dir.file("g.off") + " --source-vts " + dir.file("g.vts") + " --target-vts " +
                           dir.file("g.vts") + " --no-cache --local-radius 0 --threads 1 --progress-seconds 0";
  ASSERT_EQ(run_eval(base, dir), 0) << slurp(dir.file("stderr.txt"));
  const std::string err = slurp(dir.file("stderr.txt"));
  EXPECT_NE(err.find("geodesic rows 1/"), std::string::npos) << err;
  EXPECT_NE(err.find("geodesic rows 20/"), std::string::npos) << err;
  EXPECT_NE(err.find("/s  ETA 0:00:"), std::string::npos) << err;
  ASSERT_EQ(run_eval(base + " -q", dir), 0);
  EXPECT_EQ(slurp(dir.file("stderr.txt")).find("geodesic rows"), std::string::npos);
}
