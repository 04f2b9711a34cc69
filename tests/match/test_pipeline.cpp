#include "gfm/match/pipeline.h"
#include "gfm/match/refine.h"

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>

#include "gfm/data/correspondence.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::TempDir;

namespace {

// Fraction of source vertices whose match lies within `radius` (unit-area units) of the true one.
double fraction_close(const Shape& target, const Eigen::VectorXi& T12, const Eigen::VectorXi& truth, double radius) {
  int ok = 0;
  for (int i = 0; i < T12.size(); ++i)
    if ((target.mesh.V.row(T12(i)) - target.mesh.V.row(truth(i))).norm() <= radius) ++ok;
  return double(ok) / T12.size();
}

}  // namespace

TEST(Pipeline, MatchesAPermutedDeformedCopy) {
  // Target = source renumbered, then bent slightly (a near-isometry) and moved.
  const Mesh m = test::bumpy_sphere(3);
  const Eigen::VectorXi perm = test::random_permutation(m.num_vertices(), 5);  // target y = source perm(y)
  Mesh t = permute_vertices(m, perm);
  for (int i = 0; i < t.num_vertices(); ++i) {
    const double a = 0.15 * t.V(i, 1);
    const double x = t.V(i, 0), z = t.V(i, 2);
    t.V(i, 0) = std::cos(a) * x - std::sin(a) * z + 3.0;
    t.V(i, 2) = std::sin(a) * x + std::cos(a) * z;
  }
  const Shape s1 = make_shape(m, test::with_k(60)), s2 = make_shape(t, test::with_k(60));
  Eigen::VectorXi truth(m.num_vertices());  // T12: source vertex x -> target vertex
  for (int y = 0; y < perm.size(); ++y) truth(perm(y)) = y;
  MatchOptions o;
  o.schedule = parse_zoomout_schedule("20:60:2");
  o.k = 20;
  o.num_descriptors = 50;
  const MatchResult r = match_shapes(s1, s2, o);
  ASSERT_EQ(r.T12.size(), s1.num_vertices());
  EXPECT_EQ(r.C21.rows(), 60);
  EXPECT_GT(fraction_close(s2, r.T12, truth, 0.05), 0.9);
  o.zoomout = false;
  const MatchResult r0 = match_shapes(s1, s2, o);
  EXPECT_EQ(r0.C21.rows(), 20);
  EXPECT_GT(fraction_close(s2, r0.T12, truth, 0.15), 0.5);
}

TEST(Pipeline, RejectsInconsistentOptions) {
  const Shape s = make_shape(test::bumpy_sphere(2), test::with_k(40));
  MatchOptions o;
  o.schedule = parse_zoomout_schedule("30:100:1");
  EXPECT_THROW(match_shapes(s, s, o), InputError);  // k1 above the stored 40
  o.schedule = parse_zoomout_schedule("35:40:1");
  EXPECT_THROW(match_shapes(s, s, o), InputError);  // k0 above k = 30
  EXPECT_THROW(enum_parse<DescriptorType>("sift"), InputError);
  EXPECT_EQ(enum_parse<DescriptorType>("wks+hks"), DescriptorType::WksHks);
}

// A NaN that reaches the descriptors, the learned coefficients or C stops the match with a
// NumericalError naming the stage, where it once became a map of zeros.
TEST(Pipeline, ZoomOutSamplesAreChecked) {
  EXPECT_EQ(MatchOptions{}.zoomout_samples, kZoomOutAutoSamples);
  MatchOptions o;
  o.zoomout_samples = 50;  // below k1 = 80
  EXPECT_THROW(validate_match_options(o, 100), InputError);
  o.zoomout_samples = -2;
  EXPECT_THROW(validate_match_options(o, 100), InputError);
  o.zoomout_samples = 80;
  EXPECT_NO_THROW(validate_match_options(o, 100));
}

TEST(Pipeline, NonFiniteValuesStopTheMatch) {
  const Shape s = make_shape(test::bumpy_sphere(2), test::with_k(40));
  MatchOptions o;
  o.zoomout = false;
  Shape bad = s;
  bad.basis.evecs(5, 3) = std::numeric_limits<double>::quiet_NaN();
  try {
    match_shapes(s, bad, o);
    ADD_FAILURE() << "no error for a NaN in the basis";
  } catch (const NumericalError& e) {
    EXPECT_NE(std::string(e.what()).find("descriptors holds a non-finite value"), std::string::npos) << e.what();
  }
  MatchResult r;
  r.C21_init = Eigen::MatrixXd::Identity(30, 30);
  r.C21_init(2, 2) = std::numeric_limits<double>::quiet_NaN();
  for (bool zoom : {false, true}) {
    o.zoomout = zoom;
    o.schedule = parse_zoomout_schedule("30:40:1");
    EXPECT_THROW(refine_match(r, s, s, o, nullptr), NumericalError) << zoom;
  }
}

TEST(MatchApp, WritesMapFmapAndColours) {
  TempDir dir;
  const Mesh m = test::bumpy_sphere(2);
  write_mesh(dir.file("a.off"), m);
  write_mesh(dir.file("b.ply"), permute_vertices(m, test::random_permutation(m.num_vertices(), 3)));
  const std::string app = std::string(GFM_APP_DIR) + "/gfm-match";
  const std::string cmd = app + " " + dir.file("a.off") + " " + dir.file("b.ply") + " " + dir.file("out.map") +
                          " --k 20 --zoomout 20:40:4 --k-store 40 --fmap " + dir.file("c.txt") + " --colors " +
                          dir.file("vis") + " --cache-dir " + dir.file("cache") + " -q";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  EXPECT_EQ(read_map(dir.file("out.map"), m.num_vertices(), m.num_vertices()).size(), m.num_vertices());
  const Eigen::MatrixXd C = read_matrix(dir.file("c.txt"));
  EXPECT_EQ(C.rows(), 40);
  EXPECT_TRUE(std::filesystem::exists(dir.file("vis.source.ply")));
  EXPECT_TRUE(std::filesystem::exists(dir.file("vis.target.ply")));
  // Bad input: a clear error naming the file, non-zero exit, and no output written.
  dir.write("bad.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n");
  const std::string bad = app + " " + dir.file("bad.off") + " " + dir.file("b.ply") + " " + dir.file("bad.map") +
                          " -q 2> " + dir.file("err.txt");
  EXPECT_NE(std::system(bad.c_str()), 0);
  EXPECT_FALSE(std::filesystem::exists(dir.file("bad.map")));
  const std::string err = read_file_bytes(dir.file("err.txt"));
  EXPECT_NE(err.find("bad.off"), std::string::npos) << err;
  EXPECT_NE(err.find("out of range"), std::string::npos) << err;
  // An output folder that does not exist is refused before any work, and nothing is written.
  const std::string nodir = app + " " + dir.file("a.off") + " " + dir.file("b.ply") + " " + dir.file("out2.map") +
                            " --fmap " + dir.file("missing/c.txt") + " -q 2> " + dir.file("err2.txt");
  EXPECT_NE(std::system(nodir.c_str()), 0);
  EXPECT_FALSE(std::filesystem::exists(dir.file("out2.map")));
  EXPECT_NE(read_file_bytes(dir.file("err2.txt")).find("does not exist"), std::string::npos);
  // An output that is one of the inputs, under its own name or another, or a folder, is refused
  // before any work, and the input is left as it was.
  const std::string before = read_file_bytes(dir.file("a.off"));
  std::filesystem::create_symlink(dir.file("a.off"), dir.file("alias.map"));
  for (const std::string& out : {dir.file("a.off"), dir.file("alias.map"), dir.file("cache")}) {
    const std::string same =
        app + " " + dir.file("a.off") + " " + dir.file("b.ply") + " " + out + " -q 2> " + dir.file("err3.txt");
    EXPECT_EQ(WEXITSTATUS(std::system(same.c_str())), 2) << out;
    const std::string e3 = read_file_bytes(dir.file("err3.txt"));
    EXPECT_TRUE(e3.find("would overwrite the input") != std::string::npos ||
                e3.find("it is a folder") != std::string::npos)
        << e3;
  }
  EXPECT_EQ(read_file_bytes(dir.file("a.off")), before);
  // --help shows the defaults.
  const std::string help = app + " --help > " + dir.file("help.txt");
  ASSERT_EQ(std::system(help.c_str()), 0);
  const std::string h = read_file_bytes(dir.file("help.txt"));
  EXPECT_NE(h.find("20:80:1"), std::string::npos);
  EXPECT_NE(h.find("0.001"), std::string::npos);
  EXPECT_NE(h.find("--mass TEXT:{lumped,voronoi}=lumped"), std::string::npos) << h;
}

TEST(Pipeline, TheOrientationTermTellsLeftFromRight) {
  // A sphere bent into a shape whose only symmetry is the mirror x -> -x, and as the target
  // its mirror image: vertex i moved to (-x, y, z), the faces reversed so that they still wind
  // outwards. Every intrinsic quantity (WKS, eigenvalues, the Laplacian penalty) is blind to
  // which side is which: the descriptors fix the map on the eigenfunctions that the mirror
  // keeps (even) and leave it zero on those it negates (odd), so the descriptor map cannot
  // tell left from right. The orientation term fixes the odd part too, to the map that takes
  // each point to the target vertex at the same place.
  Mesh m = icosphere(3);
  for (int v = 0; v < m.num_vertices(); ++v) {
    const double x = m.V(v, 0), y = m.V(v, 1), z = m.V(v, 2);
    m.V.row(v) *= 1.0 + 0.3 * y + 0.2 * z + 0.25 * y * z + 0.3 * x * x;
  }
  Mesh t = m;
  t.V.col(0) *= -1;
  t.F.col(1).swap(t.F.col(2));
  Eigen::VectorXi truth(m.num_vertices());  // the target vertex at the source vertex's place
  for (int i = 0; i < m.num_vertices(); ++i) (t.V.rowwise() - m.V.row(i)).rowwise().squaredNorm().minCoeff(&truth(i));
  const Shape s1 = make_shape(m, test::with_k(60)), s2 = make_shape(t, test::with_k(60));
  MatchOptions o;
  o.k = 20;
  o.num_descriptors = 50;
  o.schedule = parse_zoomout_schedule("20:60:2");
  o.zoomout = false;
  // Parity of each of the first k eigenfunctions under the mirror (truth pairs mirror images on
  // the source too, as the two meshes share their numbering).
  std::vector<int> odd;
  for (int j = 0; j < o.k; ++j) {
    const Eigen::VectorXd phi = s1.basis.evecs.col(j);
    double p = 0;
    for (int i = 0; i < phi.size(); ++i) p += s1.mass(i) * phi(i) * phi(truth(i));
    ASSERT_GT(std::abs(p), 0.99) << "eigenfunction " << j << " is neither even nor odd";
    if (p < 0) odd.push_back(j);
  }
  ASSERT_GE(odd.size(), 4u);
  auto odd_block = [&](const Eigen::MatrixXd& C) {
    double n2 = 0;
    for (int a : odd)
      for (int b : odd) n2 += C(a, b) * C(a, b);
    return std::sqrt(n2 / static_cast<double>(odd.size()));
  };
  o.orient = 0;
  const MatchResult plain = match_shapes(s1, s2, o);
  EXPECT_LT(odd_block(plain.C21_init), 1e-6);
  o.orient = 1;
  const MatchResult r = match_shapes(s1, s2, o);
  EXPECT_EQ(r.faces_reoriented, 0);
  EXPECT_GT(odd_block(r.C21_init), 0.5);
  EXPECT_GT(fraction_close(s2, r.T12, truth, 0.05), 0.95);
  o.zoomout = true;
  EXPECT_GT(fraction_close(s2, match_shapes(s1, s2, o).T12, truth, 0.05), 0.95);
  // Target faces left wound inwards (not reversed after the mirror): orient_faces reads them
  // outwards, and the map is as good.
  Mesh inward = m;
  inward.V.col(0) *= -1;
  const Shape s2_inward = make_shape(inward, test::with_k(60));
  const MatchResult ri = match_shapes(s1, s2_inward, o);
  EXPECT_EQ(ri.faces_reoriented, m.num_faces());
  EXPECT_GT(fraction_close(s2_inward, ri.T12, truth, 0.05), 0.95);
}

// Shapes a, a_b, b_c and c: the pairs (a, b_c) and (a_b, c) would both write a_b_c.map.
// Batch mode refuses the list before any work, naming both pairs and the file; a pair listed
// twice is one file and is matched.
TEST(MatchApp, BatchRefusesPairsThatWouldWriteOneFile) {
  TempDir dir;
  std::filesystem::create_directories(dir.file("data/off"));
  std::filesystem::create_directories(dir.file("maps"));
  const Mesh m = test::bumpy_sphere(1);
  for (const char* name : {"a", "a_b", "b_c", "c"}) write_mesh(dir.file(std::string("data/off/") + name + ".off"), m);
  dir.write("pairs.txt", "a b_c\na_b c\n");
  const std::string app = std::string(GFM_APP_DIR) + "/gfm-match";
  const std::string cmd = app + " --dataset " + dir.file("data") + " --pairs " + dir.file("pairs.txt") + " --out-dir " +
                          dir.file("maps") + " --k 10 --zoomout 10:20:5 --k-store 20 --cache-dir " + dir.file("cache") +
                          " -q 2> " + dir.file("err.txt");
  EXPECT_EQ(WEXITSTATUS(std::system(cmd.c_str())), 2);
  const std::string err = read_file_bytes(dir.file("err.txt"));
  EXPECT_NE(err.find("(a, b_c) and (a_b, c) would both write a_b_c.map"), std::string::npos) << err;
  EXPECT_TRUE(std::filesystem::is_empty(dir.file("maps")));
  EXPECT_FALSE(std::filesystem::exists(dir.file("cache")));  // refused before any shape was read
  dir.write("pairs.txt", "a b_c\na b_c\n");
  // What a run killed mid-write an hour ago left (its pid is gone) is removed.
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);
  const std::string orphan = dir.write("maps/.a_b_c.tmp" + std::to_string(child) + "-0.map", "12\n");
  std::filesystem::last_write_time(orphan, std::filesystem::file_time_type::clock::now() - std::chrono::hours(1));
  ASSERT_EQ(std::system(cmd.c_str()), 0) << read_file_bytes(dir.file("err.txt"));
  EXPECT_FALSE(std::filesystem::exists(orphan));
  EXPECT_EQ(read_map(dir.file("maps/a_b_c.map"), m.num_vertices(), m.num_vertices()).size(), m.num_vertices());
}

// A target cut open along a seam (an OBJ whose slit vertices are duplicated) is matched as the
// whole surface: the same map, byte for byte. A cut source gives a line for each of its file's
// vertices, a copy the line of the vertex it duplicates. gfm-eval reads the files' ids, copies
// included. --no-weld keeps the cut, and says so.
TEST(MatchApp, SeamsAreWeldedAndMapsKeepTheFilesVertexIds) {
  TempDir dir;
  Mesh whole;
  std::vector<int> copied;
  const Mesh cut = test::slit_grid(16, 12, 8, 2, 10, &whole, &copied);
  test::write_exact_obj(dir.file("whole.obj"), whole);
  test::write_exact_obj(dir.file("cut.obj"), cut);
  const int n = whole.num_vertices(), c = static_cast<int>(copied.size());
  const std::string app = std::string(GFM_APP_DIR) + "/gfm-match";
  auto run = [&](const std::string& a, const std::string& b, const std::string& out, const std::string& opts = "") {
    const std::string cmd = app + " " + dir.file(a) + " " + dir.file(b) + " " + dir.file(out) +
                            " --k 20 --zoomout 20:40:4 --k-store 40 --cache-dir " + dir.file("cache") + opts + " 2> " +
                            dir.file(out + ".err");
    return WEXITSTATUS(std::system(cmd.c_str()));
  };
  ASSERT_EQ(run("whole.obj", "whole.obj", "ww.map"), 0) << read_file_bytes(dir.file("ww.map.err"));
  ASSERT_EQ(run("whole.obj", "cut.obj", "wc.map"), 0) << read_file_bytes(dir.file("wc.map.err"));
  EXPECT_EQ(read_file_bytes(dir.file("wc.map")), read_file_bytes(dir.file("ww.map")));
  EXPECT_NE(
      read_file_bytes(dir.file("wc.map.err")).find(dir.file("cut.obj") + ": " + std::to_string(c) + " seam vertex"),
      std::string::npos)
      << read_file_bytes(dir.file("wc.map.err"));
  ASSERT_EQ(run("cut.obj", "whole.obj", "cw.map"), 0) << read_file_bytes(dir.file("cw.map.err"));
  const Eigen::VectorXi ww = read_map(dir.file("ww.map"), n, n), cw = read_map(dir.file("cw.map"), n + c, n);
  EXPECT_EQ(cw.head(n), ww);
  for (int j = 0; j < c; ++j) EXPECT_EQ(cw(n + j), ww(copied[j])) << "copy " << j;
  // --colors: the cut target's PLY lists the file's vertices, a copy in its original's colour.
  ASSERT_EQ(run("whole.obj", "cut.obj", "col.map", " --colors " + dir.file("col")), 0)
      << read_file_bytes(dir.file("col.map.err"));
  MeshCheckPolicy as_is;
  as_is.weld = false;
  EXPECT_EQ(read_mesh(dir.file("col.target.ply"), as_is).num_vertices(), n + c);
  // Kept apart, the cut changes the Laplacian and so the map.
  ASSERT_EQ(run("whole.obj", "cut.obj", "kept.map", " --no-weld"), 0) << read_file_bytes(dir.file("kept.map.err"));
  EXPECT_NE(read_file_bytes(dir.file("kept.map")), read_file_bytes(dir.file("ww.map")));
  EXPECT_NE(read_file_bytes(dir.file("kept.map.err")).find("lie at exactly the position of another"),
            std::string::npos);
  // gfm-eval: the identity onto the cut grid, its slit vertices sent to their copies, and the
  // whole grid's identity vts on both sides: every error is zero.
  Eigen::VectorXi to_copies = Eigen::VectorXi::LinSpaced(n, 0, n - 1);
  for (int j = 0; j < c; ++j) to_copies(copied[j]) = n + j;
  write_map(dir.file("copies.map"), to_copies);
  std::string vts;
  for (int i = 1; i <= n; ++i) vts += std::to_string(i) + "\n";
  dir.write("id.vts", vts);
  const std::string eval = std::string(GFM_APP_DIR) + "/gfm-eval pair --map " + dir.file("copies.map") + " --source " +
                           dir.file("whole.obj") + " --target " + dir.file("cut.obj") + " --source-vts " +
                           dir.file("id.vts") + " --target-vts " + dir.file("id.vts") +
                           " --geodesic heat --no-cache -q > " + dir.file("eval.txt") + " 2>&1";
  ASSERT_EQ(std::system(eval.c_str()), 0) << read_file_bytes(dir.file("eval.txt"));
  EXPECT_NE(read_file_bytes(dir.file("eval.txt")).find("mean geodesic error x100: 0.000"), std::string::npos)
      << read_file_bytes(dir.file("eval.txt"));
}

// Half a shape matched to the whole: the log describes the open half, and a warning says that
// part-to-whole matching is outside the method. The map is still written.
TEST(MatchApp, AnOpenShapeMatchedToAClosedOneIsWarnedAbout) {
  TempDir dir;
  const Mesh whole = test::bumpy_sphere(3);
  Mesh half;
  std::vector<int> id(static_cast<std::size_t>(whole.num_vertices()), -1);
  std::vector<Eigen::RowVector3i> faces;
  int next = 0;
  for (int f = 0; f < whole.num_faces(); ++f) {
    if (whole.V(whole.F(f, 0), 2) + whole.V(whole.F(f, 1), 2) + whole.V(whole.F(f, 2), 2) < 0) continue;
    Eigen::RowVector3i t;
    for (int c = 0; c < 3; ++c) {
      int& v = id[static_cast<std::size_t>(whole.F(f, c))];
      if (v < 0) v = next++;
      t(c) = v;
    }
    faces.push_back(t);
  }
  half.V.resize(next, 3);
  for (int i = 0; i < whole.num_vertices(); ++i)
    if (id[static_cast<std::size_t>(i)] >= 0) half.V.row(id[static_cast<std::size_t>(i)]) = whole.V.row(i);
  half.F.resize(static_cast<int>(faces.size()), 3);
  for (std::size_t f = 0; f < faces.size(); ++f) half.F.row(static_cast<int>(f)) = faces[f];
  write_mesh(dir.file("half.off"), half);
  write_mesh(dir.file("whole.off"), whole);
  const std::string cmd = std::string(GFM_APP_DIR) + "/gfm-match " + dir.file("half.off") + " " +
                          dir.file("whole.off") + " " + dir.file("out.map") +
                          " --k 20 --zoomout 20:40:4 --k-store 40 --no-cache 2> " + dir.file("err.txt");
  ASSERT_EQ(std::system(cmd.c_str()), 0) << read_file_bytes(dir.file("err.txt"));
  const std::string err = read_file_bytes(dir.file("err.txt"));
  EXPECT_NE(err.find("source: open surface, 1 boundary loop(s)"), std::string::npos) << err;
  EXPECT_NE(err.find("warning: " + dir.file("half.off") + " is open"), std::string::npos) << err;
  EXPECT_NE(err.find(dir.file("whole.off") + " is closed"), std::string::npos) << err;
  EXPECT_EQ(read_map(dir.file("out.map"), half.num_vertices(), whole.num_vertices()).size(), half.num_vertices());
}

// --resume keeps the maps that a stopped run finished (complete, newer than the meshes) and
// redoes the rest: one missing, one cut short, one older than its source mesh.
TEST(MatchApp, BatchResumeSkipsFinishedMaps) {
  TempDir dir;
  std::filesystem::create_directories(dir.file("data/off"));
  std::filesystem::create_directories(dir.file("maps"));
  const Mesh m = test::bumpy_sphere(1);
  for (const char* name : {"a", "b", "c", "d"})
    write_mesh(dir.file(std::string("data/off/") + name + ".off"),
               permute_vertices(m, test::random_permutation(m.num_vertices(), name[0])));
  dir.write("pairs.txt", "a b\na c\nb c\nc d\n");
  const std::string cmd = std::string(GFM_APP_DIR) + "/gfm-match --dataset " + dir.file("data") + " --pairs " +
                          dir.file("pairs.txt") + " --out-dir " + dir.file("maps") +
                          " --k 10 --zoomout 10:20:5 --k-store 20 --cache-dir " + dir.file("cache") + " 2> " +
                          dir.file("err.txt");
  ASSERT_EQ(std::system(cmd.c_str()), 0) << read_file_bytes(dir.file("err.txt"));
  std::map<std::string, std::string> first;
  for (const char* p : {"a_b", "a_c", "b_c", "c_d"})
    first[p] = read_file_bytes(dir.file(std::string("maps/") + p + ".map"));
  std::string whole;  // a map of the right length, other than the run's
  for (int i = 0; i < m.num_vertices(); ++i) whole += "1\n";
  dir.write("maps/a_b.map", whole);  // whole and newer than its meshes: kept
  dir.write("maps/a_c.map", "0\n");  // cut short: redone
  dir.write("maps/b_c.map", whole);  // older than its meshes: redone
  std::filesystem::last_write_time(dir.file("maps/b_c.map"),
                                   std::filesystem::file_time_type::clock::now() - std::chrono::hours(1));
  std::filesystem::remove(dir.file("maps/c_d.map"));  // never written: done
  const std::string resume = cmd.substr(0, cmd.find(" 2> ")) + " --resume" + cmd.substr(cmd.find(" 2> "));
  ASSERT_EQ(std::system(resume.c_str()), 0) << read_file_bytes(dir.file("err.txt"));
  EXPECT_NE(read_file_bytes(dir.file("err.txt")).find("--resume: 1 of 4 maps were finished already and kept"),
            std::string::npos)
      << read_file_bytes(dir.file("err.txt"));
  EXPECT_EQ(read_file_bytes(dir.file("maps/a_b.map")), whole);  // kept
  for (const char* p : {"a_c", "b_c", "c_d"})
    EXPECT_EQ(read_file_bytes(dir.file(std::string("maps/") + p + ".map")), first[p]) << p;
}

TEST(MatchApp, ZoomOutSamplesOption) {
  TempDir dir;
  const Mesh m = test::bumpy_sphere(3);  // 642 vertices
  write_mesh(dir.file("a.off"), m);
  write_mesh(dir.file("b.off"), permute_vertices(m, test::random_permutation(m.num_vertices(), 4)));
  const std::string app = std::string(GFM_APP_DIR) + "/gfm-match";
  const std::string base = app + " " + dir.file("a.off") + " " + dir.file("b.off") + " ";
  const std::string tail = " --k 20 --zoomout 20:40:4 --k-store 40 --cache-dir " + dir.file("cache");
  auto run = [&](const std::string& out, const std::string& opts, const std::string& err) {
    const std::string cmd = base + dir.file(out) + tail + opts + " 2> " + dir.file(err);
    return WEXITSTATUS(std::system(cmd.c_str()));
  };
  // auto is exact for shapes this small, and the same map as an explicit 0.
  ASSERT_EQ(run("auto.map", "", "auto.txt"), 0) << read_file_bytes(dir.file("auto.txt"));
  ASSERT_EQ(run("exact.map", " --zoomout-samples 0", "exact.txt"), 0);
  EXPECT_EQ(read_file_bytes(dir.file("auto.map")), read_file_bytes(dir.file("exact.map")));
  EXPECT_NE(read_file_bytes(dir.file("auto.txt")).find("(ZoomOut exact)"), std::string::npos);
  // Sampled: the log says so, and the map has a line per source vertex.
  ASSERT_EQ(run("s.map", " --zoomout-samples 200", "s.txt"), 0) << read_file_bytes(dir.file("s.txt"));
  EXPECT_NE(read_file_bytes(dir.file("s.txt")).find("(ZoomOut on 200 samples)"), std::string::npos);
  EXPECT_EQ(read_map(dir.file("s.map"), m.num_vertices(), m.num_vertices()).size(), m.num_vertices());
  // A count below k1 or not a count: refused by name, nothing written.
  for (const char* bad : {"10", "abc", "-3"}) {
    EXPECT_EQ(run("bad.map", std::string(" --zoomout-samples ") + bad, "bad.txt"), 2) << bad;
    EXPECT_NE(read_file_bytes(dir.file("bad.txt")).find("--zoomout-samples"), std::string::npos) << bad;
    EXPECT_FALSE(std::filesystem::exists(dir.file("bad.map"))) << bad;
  }
  const std::string help = app + " --help > " + dir.file("help.txt");
  ASSERT_EQ(std::system(help.c_str()), 0);
  EXPECT_NE(read_file_bytes(dir.file("help.txt")).find("--zoomout-samples TEXT=auto"), std::string::npos);
}
