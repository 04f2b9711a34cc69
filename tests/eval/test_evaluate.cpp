#include "gfm/eval/evaluate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "gfm/data/correspondence.h"
#include "gfm/mesh/mesh.h"
#include "gfm/mesh/primitives.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::TempDir;

namespace {

Eigen::VectorXi iota(int n) { return Eigen::VectorXi::LinSpaced(n, 0, n - 1); }

// Vertices of a (nx+1) x (ny+1) grid with column i < nx - shift.
Eigen::VectorXi columns_below(int nx, int ny, int limit) {
  std::vector<int> v;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i < limit; ++i) v.push_back(j * (nx + 1) + i);
  return Eigen::Map<Eigen::VectorXi>(v.data(), static_cast<Eigen::Index>(v.size()));
}

std::string slurp(const std::string& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

bool has_temp_files(const std::filesystem::path& dir) {
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp") != std::string::npos) return true;
  return false;
}

}  // namespace

TEST(Evaluate, IdentityMapScoresZero) {
  const Mesh m = normalize_unit_area(icosphere(2));
  GeodesicOracle oracle(m);
  const Eigen::VectorXi all = iota(m.num_vertices());
  const PairErrors r = evaluate_map(all, all, all, oracle, all);
  EXPECT_EQ(r.errors.size(), m.num_vertices());
  EXPECT_EQ(r.errors.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(r.mean, 0.0);
  EXPECT_EQ(r.mean_sym, 0.0);
  EXPECT_EQ(oracle.stats().computed(), 0);
}

// A map that moves every vertex of a grid by `shift` columns, each shift a case of its own.
namespace {
class EvaluateDisplacedGrid : public ::testing::TestWithParam<int> {};
}  // namespace

TEST_P(EvaluateDisplacedGrid, MapErrorIsSpacing) {
  const int nx = 10, ny = 6;
  const double w = 2.0, h = 1.2, spacing = w / nx, area = w * h;
  const Mesh m = normalize_unit_area(grid_rectangle(nx, ny, w, h));
  GeodesicOracle oracle(m);
  const int shift = GetParam();
  Eigen::VectorXi T = iota(m.num_vertices());
  const Eigen::VectorXi gt = columns_below(nx, ny, nx + 1 - shift);
  for (Eigen::Index l = 0; l < gt.size(); ++l) T(gt(l)) = gt(l) + shift;  // one column over
  const PairErrors r = evaluate_map(T, gt, gt, oracle);
  for (Eigen::Index l = 0; l < gt.size(); ++l) EXPECT_NEAR(r.errors(l), shift * spacing / std::sqrt(area), 1e-9);
  EXPECT_NEAR(r.mean, shift * spacing / std::sqrt(area), 1e-9);
  EXPECT_FALSE(r.has_sym());
}

INSTANTIATE_TEST_SUITE_P(Shifts, EvaluateDisplacedGrid, ::testing::Values(1, 3),
                         [](const ::testing::TestParamInfo<int>& c) { return "shift_" + std::to_string(c.param); });

TEST(Evaluate, AntipodalMapOnSphere) {
  const double R = 2.0;
  const Mesh orig = icosphere(3, R);
  const double area = surface_area(orig);
  const Mesh m = normalize_unit_area(orig);
  // Antipode of every vertex (the icosphere is centrally symmetric).
  Eigen::VectorXi T(m.num_vertices());
  for (int v = 0; v < m.num_vertices(); ++v) {
    Eigen::Index best = 0;
    (orig.V.rowwise() + orig.V.row(v)).rowwise().squaredNorm().minCoeff(&best);
    T(v) = static_cast<int>(best);
  }
  const Eigen::VectorXi gt = Eigen::VectorXi::LinSpaced(40, 0, m.num_vertices() - 1);
  GeodesicOracle oracle(m);
  const PairErrors r = evaluate_map(T, gt, gt, oracle);
  // The polyhedral distance approaches pi R; its area approaches 4 pi R^2.
  EXPECT_NEAR(r.mean, M_PI * R / std::sqrt(area), 0.01 * M_PI * R / std::sqrt(area));
  EXPECT_NEAR(r.mean, M_PI / std::sqrt(4 * M_PI), 0.01);
  EXPECT_LT(r.errors.maxCoeff() - r.errors.minCoeff(), 0.01);
}

TEST(Evaluate, SymmetricVariantTakesTheSmallerError) {
  const int nx = 8, ny = 4;
  const Mesh m = normalize_unit_area(grid_rectangle(nx, ny, 2.0, 1.0));
  GeodesicOracle oracle(m);
  const int n = m.num_vertices();
  // Map every vertex to its mirror x -> 2 - x; ground truth is the identity, and the
  // "symmetric ground truth" is the mirror: the symmetric error is 0 everywhere.
  Eigen::VectorXi T(n), mirror(n);
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) mirror(j * (nx + 1) + i) = j * (nx + 1) + (nx - i);
  T = mirror;
  const Eigen::VectorXi gt = iota(n);
  const PairErrors r = evaluate_map(T, gt, gt, oracle, mirror);
  ASSERT_TRUE(r.has_sym());
  EXPECT_GT(r.mean, 0.1);
  EXPECT_EQ(r.errors_sym.cwiseAbs().maxCoeff(), 0.0);
  // A scrambled map: per line, e_sym is the min of the errors against the direct and the
  // mirrored ground truth, checked against exact rows; both sides win somewhere.
  Eigen::VectorXi half(n);
  for (int v = 0; v < n; ++v) half(v) = (7 * v + 3) % n;
  const PairErrors h = evaluate_map(half, gt, gt, oracle, mirror);
  ExactGeodesicSolver exact(m);
  int direct_wins = 0, mirror_wins = 0;
  for (int l = 0; l < n; ++l) {
    const Eigen::VectorXd row = exact.distances(l);
    const double e_direct = row(half(l)), e_mirror = row(half(mirror(l)));
    EXPECT_NEAR(h.errors(l), e_direct, 1e-9);
    EXPECT_NEAR(h.errors_sym(l), std::min(e_direct, e_mirror), 1e-9);
    direct_wins += e_direct < e_mirror - 1e-9;
    mirror_wins += e_mirror < e_direct - 1e-9;
  }
  EXPECT_GT(direct_wins, 0);
  EXPECT_GT(mirror_wins, 0);
  EXPECT_LT(h.mean_sym, h.mean);
  EXPECT_THROW(evaluate_map(half, gt, gt, oracle, Eigen::VectorXi::Zero(3)), gfm::InputError);
  EXPECT_THROW(evaluate_map(Eigen::VectorXi::Constant(n, n), gt, gt, oracle), gfm::InputError);
}

TEST(Evaluate, CurveIsMonotoneAndEndsAtOne) {
  Eigen::VectorXd e(7);
  e << 0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.25;
  const Curve c = cumulative_curve(e, "x");
  ASSERT_EQ(c.thresholds.size(), 101u);
  EXPECT_DOUBLE_EQ(c.thresholds.back(), 0.25);
  EXPECT_NEAR(c.fraction.front(), 1.0 / 7, 1e-15);
  for (std::size_t i = 1; i < c.fraction.size(); ++i) EXPECT_GE(c.fraction[i], c.fraction[i - 1]);
  EXPECT_EQ(c.fraction.back(), 1.0);
  Eigen::VectorXd big(2);
  big << 0.1, 0.3;
  EXPECT_EQ(cumulative_curve(big).fraction.back(), 0.5);
}

TEST(Evaluate, WritesCsvSvgJsonAtomically) {
  TempDir dir;
  Eigen::VectorXd e(4);
  e << 0.0, 0.02, 0.04, 0.3;
  Evaluation ev;
  ev.label = "ours";
  ev.geodesic = "exact";
  PairErrors pe;
  pe.errors = e;
  pe.mean = e.mean();
  pe.errors_sym = e * 0.5;
  pe.mean_sym = pe.errors_sym.mean();
  ev.pairs.push_back({"a", "b", "a_b.map", 4, pe.mean, pe.mean_sym, true});
  summarize(ev, {pe});
  EXPECT_NEAR(ev.mean, e.mean(), 1e-15);
  ASSERT_TRUE(ev.has_sym);

  const std::string csv = dir.file("curve.csv"), svg = dir.file("curve.svg"), js = dir.file("eval.json");
  std::vector<Curve> curves = evaluation_curves(ev);
  curves.push_back(cumulative_curve(e * 2, "baseline <b&w>"));
  write_curves_csv(csv, curves);
  write_curves_svg(svg, curves);
  write_evaluation_json(js, ev);
  write_pairs_csv(dir.file("pairs.csv"), ev);

  const std::vector<Curve> back = read_curves_csv(csv);
  ASSERT_EQ(back.size(), 3u);
  EXPECT_EQ(back[1].label, "ours (sym)");
  EXPECT_EQ(back[2].label, "baseline <b&w>");
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t i = 0; i < back[c].fraction.size(); ++i)
      EXPECT_NEAR(back[c].fraction[i], curves[c].fraction[i], 1e-9);

  const std::string s = slurp(svg);
  EXPECT_EQ(s.rfind("<?xml", 0), 0u);
  EXPECT_NE(s.find("</svg>"), std::string::npos);
  EXPECT_NE(s.find("baseline &lt;b&amp;w&gt;"), std::string::npos);
  EXPECT_EQ(std::count(s.begin(), s.end(), '\n') > 10, true);
  EXPECT_NE(s.find("<polyline"), std::string::npos);

  const nlohmann::json j = nlohmann::json::parse(slurp(js));
  EXPECT_NEAR(j["mean_x100"].get<double>(), 100 * e.mean(), 1e-9);
  EXPECT_NEAR(j["mean_sym_x100"].get<double>(), 50 * e.mean(), 1e-9);
  EXPECT_EQ(j["pairs"].size(), 1u);
  EXPECT_EQ(j["curve"]["thresholds"].size(), 101u);
  EXPECT_EQ(slurp(dir.file("pairs.csv")).rfind("source,target,lines,mean_x100", 0), 0u);
  EXPECT_FALSE(has_temp_files(dir.path));

  // A failing write leaves the old file untouched and no temporary behind.
  const std::string before = slurp(csv);
  std::vector<Curve> bad = curves;
  bad[1].thresholds.pop_back();
  EXPECT_THROW(write_curves_csv(csv, bad), gfm::InputError);
  EXPECT_EQ(slurp(csv), before);
  EXPECT_THROW(write_curves_svg(dir.file("missing/x.svg"), curves), InputError);
  EXPECT_FALSE(has_temp_files(dir.path));
  EXPECT_THROW(read_curves_csv(dir.write("bad.csv", "threshold,a\n0,zz\n")), InputError);
}

TEST(Evaluate, DatasetOfMaps) {
  TempDir dir;
  namespace fs = std::filesystem;
  fs::create_directories(dir.path / "ds/off");
  fs::create_directories(dir.path / "ds/corres");
  fs::create_directories(dir.path / "ds/splits");
  fs::create_directories(dir.path / "maps");
  const Mesh a = icosphere(2), b = icosphere(2, 2.0);
  write_mesh(dir.file("ds/off/s_a.off"), a);
  write_mesh(dir.file("ds/off/s_b.off"), b);
  write_mesh(dir.file("ds/off/s_c.off"), a);
  std::string vts;
  for (int v = 0; v < a.num_vertices(); v += 3) vts += std::to_string(v + 1) + "\n";
  for (const char* n : {"s_a", "s_b", "s_c"}) dir.write(std::string("ds/corres/") + n + ".vts", vts);
  dir.write("ds/splits/test.txt", "s_a\ns_b\ns_c\n");
  write_map(dir.file("maps/s_a_s_b.map"), iota(a.num_vertices()));
  write_map(dir.file("maps/s_c_s_b.map"), iota(a.num_vertices()));
  // A temporary file that a killed writer left behind is not a map of the folder.
  dir.write("maps/.s_a_s_c.tmp12345-0.map", "0\n1\n");
  DatasetEvalOptions opt;
  opt.root = dir.file("ds");
  opt.maps_dir = dir.file("maps");
  Evaluation ev = evaluate_dataset(opt);
  ASSERT_EQ(ev.pairs.size(), 2u);
  EXPECT_EQ(ev.pairs[0].source, "s_a");
  EXPECT_EQ(ev.pairs[0].target, "s_b");
  EXPECT_EQ(ev.mean, 0.0);
  EXPECT_FALSE(ev.has_sym);
  EXPECT_EQ(ev.curve.fraction.front(), 1.0);
  // The split's unordered pairs: {s_a, s_c} has no map.
  opt.split = "test";
  EXPECT_THROW(evaluate_dataset(opt), InputError);
  opt.allow_missing = true;
  std::vector<std::string> missing;
  EXPECT_EQ(find_dataset_maps(opt, &missing).size(), 2u);
  EXPECT_EQ(missing.size(), 1u);
  // Wrong map length names the file.
  opt.split.clear();
  write_map(dir.file("maps/s_a_s_c.map"), iota(5));
  try {
    evaluate_dataset(opt);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("s_a_s_c.map"), std::string::npos) << e.what();
  }
  dir.write("maps/nonsense.map", "0\n");
  EXPECT_THROW(find_dataset_maps(opt), InputError);
}
