#include "gfm/mesh/mesh.h"

#include <gtest/gtest.h>

#include <cerrno>
#include <limits>
#include <system_error>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>

#include "gfm/mesh/primitives.h"
#include "gfm/util/error.h"
#include "gfm/util/fileio.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::TempDir;

namespace {

const char* kTetraOff = "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

// Expects read_mesh to throw InputError whose message contains every fragment.
void expect_error(const std::string& path, std::initializer_list<const char*> fragments,
                  const MeshCheckPolicy& policy = {}) {
  try {
    read_mesh(path, policy);
    FAIL() << "no error for " << path;
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    for (const char* f : fragments) EXPECT_NE(msg.find(f), std::string::npos) << "missing '" << f << "' in: " << msg;
  }
}

}  // namespace

TEST(Mesh, ReadsOffTetrahedron) {
  TempDir dir;
  const Mesh m = read_mesh(dir.write("t.off", kTetraOff));
  EXPECT_EQ(m.num_vertices(), 4);
  EXPECT_EQ(m.num_faces(), 4);
  EXPECT_DOUBLE_EQ(m.V(1, 0), 1.0);
  EXPECT_EQ(m.F(0, 1), 2);
}

TEST(Mesh, RoundTripsEveryFormat) {
  TempDir dir;
  const Mesh sphere = icosphere(2);
  for (const char* ext : {".off", ".ply"}) {
    const std::string p = dir.file(std::string("s") + ext);
    write_mesh(p, sphere);
    const Mesh back = read_mesh(p);
    ASSERT_EQ(back.num_vertices(), sphere.num_vertices()) << ext;
    ASSERT_EQ(back.num_faces(), sphere.num_faces()) << ext;
    EXPECT_LT((back.V - sphere.V).cwiseAbs().maxCoeff(), 1e-6) << ext;
    EXPECT_EQ(back.F, sphere.F) << ext;
  }
  // OBJ and STL in (written here by hand).
  const Mesh obj =
      read_mesh(dir.write("t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"));
  EXPECT_EQ(obj.num_vertices(), 4);
  EXPECT_EQ(obj.num_faces(), 4);
  const std::string stl =
      "solid t\n"
      "facet normal 0 0 -1\nouter loop\nvertex 0 0 0\nvertex 0 1 0\nvertex 1 0 0\nendloop\nendfacet\n"
      "facet normal 0 -1 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 0 1\nendloop\nendfacet\n"
      "facet normal -1 0 0\nouter loop\nvertex 0 0 0\nvertex 0 0 1\nvertex 0 1 0\nendloop\nendfacet\n"
      "facet normal 1 1 1\nouter loop\nvertex 1 0 0\nvertex 0 1 0\nvertex 0 0 1\nendloop\nendfacet\n"
      "endsolid t\n";
  const Mesh s = read_mesh(dir.write("t.stl", stl));
  EXPECT_EQ(s.num_vertices(), 4);  // shared corners are merged
  EXPECT_EQ(s.num_faces(), 4);
}

TEST(Mesh, WritesPlyColours) {
  TempDir dir;
  const Mesh m = icosphere(1);
  Eigen::MatrixXd colors = Eigen::MatrixXd::Zero(m.num_vertices(), 3);
  colors.col(0).setConstant(1.0);
  write_mesh(dir.file("c.ply"), m, colors);
  const std::string text = gfm::read_file_bytes(dir.file("c.ply"));
  EXPECT_NE(text.find("property uchar red"), std::string::npos);
  EXPECT_EQ(read_mesh(dir.file("c.ply")).num_vertices(), m.num_vertices());
}

TEST(Mesh, MissingEmptyAndUnparsableFiles) {
  TempDir dir;
  expect_error(dir.file("nope.off"), {"no such file"});
  expect_error(dir.write("empty.off", ""), {"empty"});
  expect_error(dir.write("blank.obj", "  \n\n"), {"empty"});
  expect_error(dir.write("junk.off", "hello world\n"), {"not an OFF file"});
  expect_error(dir.write("trunc.off", "OFF\n4 4 0\n0 0 0\n1 0 0\n"), {});
  expect_error(dir.write("huge.off", "OFF\n1000000000 1 0\n0 0 0\n"), {"more than the file"});
  expect_error(dir.write("overflow.off", "OFF\n9223372036854775807 1 0\n0 0 0\n"), {"more than the file"});
  expect_error(dir.write("erange.off", "OFF\n99999999999999999999999 1 0\n0 0 0\n"), {"bad vertex count"});
  expect_error(dir.write("overflow2.off", "OFF\n1537228672809129301 1 0\n0 0 0\n"), {"more than the file"});
  expect_error(dir.write("corners.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3000000000 0 1 2\n"), {"face 0", "corners"});
  expect_error(dir.write("badcoord.off", "OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n"), {"vertex 1", "not a number"});
  expect_error(dir.write("x.xyz", "1 2 3\n"), {"unsupported mesh format"});
  expect_error(dir.write("nofaces.off", "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n"), {"no faces"});
  expect_error(dir.write("garbage.ply", "ply\nformat ascii 1.0\nelement vertex 3\nend_header\nfoo bar\n"), {});
}

TEST(Mesh, OffCoordinatesKeepDoublePrecision) {
  TempDir dir;
  const Mesh m =
      read_mesh(dir.write("p.off", "OFF\n3 1 0\n0.1234567890123456 0 0\n1 0 0\n0 1 0.9876543210987654\n3 0 1 2\n"));
  EXPECT_EQ(m.V(0, 0), 0.1234567890123456);
  EXPECT_EQ(m.V(2, 2), 0.9876543210987654);
  // write_mesh keeps 10 significant digits; OBJ, PLY and STL are read in single precision.
}

TEST(Mesh, NonTriangleFacesTriangulatedOrRefused) {
  TempDir dir;
  const std::string quad = dir.write("q.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n");
  MeshReport report;
  const Mesh m = read_mesh(quad, {}, &report);
  EXPECT_EQ(m.num_faces(), 2);
  EXPECT_EQ(report.polygons_triangulated, 1);
  EXPECT_FALSE(report.warnings.empty());
  MeshCheckPolicy strict;
  strict.triangulate = false;
  expect_error(quad, {"face 0", "4 corners"}, strict);
}

TEST(Mesh, NonFiniteCoordinates) {
  TempDir dir;
  expect_error(dir.write("nan.off", "OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n"), {":4:", "non-finite"});
  expect_error(dir.write("inf.obj", "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n"), {":3:", "non-finite"});
}

TEST(Mesh, NonFiniteCoordinatesInMemory) {
  Mesh m = icosphere(1);
  m.V(3, 1) = std::numeric_limits<double>::quiet_NaN();
  try {
    check_mesh(m, {}, "in-memory");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("vertex 3"), std::string::npos) << e.what();
  }
}

TEST(Mesh, FaceIndexOutOfRange) {
  TempDir dir;
  expect_error(dir.write("oob.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"),
               {"face 0", "vertex 7", "out of range"});
  expect_error(dir.write("neg.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n"), {"face 0", "out of range"});
  expect_error(dir.write("rep.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 1\n"), {"face 0", "repeats vertex 1"});
}

TEST(Mesh, ZeroAreaTriangles) {
  TempDir dir;
  // Face 1 has three collinear corners.
  const std::string p = dir.write("deg.off", "OFF\n5 2 0\n0 0 0\n1 0 0\n0 1 0\n2 0 0\n3 0 0\n3 0 1 2\n3 1 3 4\n");
  expect_error(p, {"zero area", "face 1"});
  MeshCheckPolicy lenient;
  lenient.allow_degenerate = true;
  lenient.allow_components = true;
  MeshReport r;
  EXPECT_NO_THROW(read_mesh(p, lenient, &r));
  EXPECT_FALSE(r.warnings.empty());
}

TEST(Mesh, UnreferencedVertices) {
  TempDir dir;
  const std::string p = dir.write("unref.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n5 5 5\n3 0 1 2\n");
  expect_error(p, {"not used by any face", "vertex 3"});
  MeshCheckPolicy lenient;
  lenient.allow_unreferenced = true;
  EXPECT_NO_THROW(read_mesh(p, lenient));
}

TEST(Mesh, NonManifoldEdges) {
  TempDir dir;
  // Three triangles share the edge 0-1.
  const std::string p =
      dir.write("nm.off", "OFF\n5 3 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n3 0 1 2\n3 1 0 3\n3 0 1 4\n");
  expect_error(p, {"non-manifold", "vertices 0-1"});
  MeshCheckPolicy lenient;
  lenient.allow_non_manifold = true;
  EXPECT_NO_THROW(read_mesh(p, lenient));
}

TEST(Mesh, SeveralComponents) {
  TempDir dir;
  const std::string p =
      dir.write("two.off", "OFF\n6 2 0\n0 0 0\n1 0 0\n0 1 0\n5 0 0\n6 0 0\n5 1 0\n3 0 1 2\n3 3 4 5\n");
  expect_error(p, {"2 connected components"});
  MeshCheckPolicy lenient;
  lenient.allow_components = true;
  MeshReport r;
  read_mesh(p, lenient, &r);
  EXPECT_EQ(r.components, 2);
}

// A grid cut open along a line, as a UV seam leaves it, is welded back into the whole grid:
// the same vertices in the same order and the same triangles.
TEST(Mesh, SeamsAreWeldedBackIntoTheWholeSurface) {
  Mesh whole;
  std::vector<int> copied;
  Mesh cut = test::slit_grid(12, 10, 6, 2, 8, &whole, &copied);
  ASSERT_EQ(copied.size(), 5u);
  const SeamWeld w = weld_seams(cut);
  EXPECT_EQ(w.merged, 5);
  EXPECT_EQ(cut.V, whole.V);
  EXPECT_EQ(cut.F, whole.F);
  ASSERT_EQ(w.input_to_vertex.size(), whole.num_vertices() + 5);
  for (int i = 0; i < whole.num_vertices(); ++i) EXPECT_EQ(w.input_to_vertex(i), i);
  for (int c = 0; c < 5; ++c) EXPECT_EQ(w.input_to_vertex(whole.num_vertices() + c), copied[c]);
  Mesh again = whole;  // nothing to weld: untouched
  EXPECT_EQ(weld_seams(again).merged, 0);
  EXPECT_EQ(again.V, whole.V);
}

// read_mesh welds by default and says so, naming the file and the count; the report maps the
// file's ids. policy.weld = false keeps the cut, with a warning.
TEST(Mesh, ReadingWeldsSeamsOrWarnsAboutThem) {
  TempDir dir;
  Mesh whole;
  const Mesh cut = test::slit_grid(12, 10, 6, 2, 8, &whole);
  const std::string path = dir.file("cut.obj");
  test::write_exact_obj(path, cut);
  MeshReport r;
  const Mesh m = read_mesh(path, {}, &r);
  EXPECT_EQ(m.V, whole.V);
  EXPECT_EQ(m.F, whole.F);
  EXPECT_EQ(r.input_vertices, cut.num_vertices());
  EXPECT_EQ(r.seam_vertices_welded, 5);
  EXPECT_EQ(r.input_to_vertex.size(), cut.num_vertices());
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find(path + ": 5 seam vertex(es) welded"), std::string::npos) << r.warnings[0];
  MeshCheckPolicy keep;
  keep.weld = false;
  const Mesh k = read_mesh(path, keep, &r);
  EXPECT_EQ(k.num_vertices(), cut.num_vertices());
  EXPECT_EQ(r.seam_vertices_welded, 0);
  EXPECT_EQ(r.input_to_vertex.size(), 0);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find(path + ": 5 boundary vertex(es) lie at exactly the position of another"),
            std::string::npos)
      << r.warnings[0];
}

// Coincident vertices inside the surface (each with its whole fan, as in some FAUST_r shapes)
// are not a seam: a vertex of a closed sphere and a corner of a separate triangle at the same
// place stay apart.
TEST(Mesh, CoincidentVerticesInsideTheSurfaceAreNotWelded) {
  Mesh m = icosphere(1);
  const int n = m.num_vertices(), f = m.num_faces();
  m.V.conservativeResize(n + 3, 3);
  for (int v = n; v < n + 3; ++v) m.V.row(v) = m.V.row(0);
  m.V(n, 0) += 0.5;
  m.V(n + 1, 1) += 0.5;
  m.F.conservativeResize(f + 1, 3);
  m.F.row(f) << n + 2, n, n + 1;  // a boundary corner at the place of the interior vertex 0
  Mesh probe = m;
  EXPECT_EQ(weld_seams(probe).merged, 0);
  EXPECT_EQ(probe.V, m.V);
}

// File ids and mesh ids: a map between welded meshes lists every file vertex of the source,
// and each target vertex by its lowest file id.
TEST(Mesh, MapsBetweenWeldedMeshesUseTheFilesIds) {
  const Eigen::VectorXi src = (Eigen::VectorXi(5) << 0, 1, 2, 1, 0).finished();  // file ids 3, 4 are copies
  const Eigen::VectorXi tgt = (Eigen::VectorXi(4) << 0, 1, 0, 2).finished();     // file id 2 is a copy of 0
  const Eigen::VectorXi T12 = (Eigen::VectorXi(3) << 2, 0, 1).finished();        // between the meshes
  EXPECT_EQ(map_to_input_ids(T12, src, tgt), (Eigen::VectorXi(5) << 3, 0, 1, 0, 3).finished());
  EXPECT_EQ(map_to_input_ids(T12, Eigen::VectorXi(), Eigen::VectorXi()), T12);
  EXPECT_EQ(to_mesh_ids((Eigen::VectorXi(3) << 2, 3, 0).finished(), tgt), (Eigen::VectorXi(3) << 0, 2, 0).finished());
  EXPECT_THROW(to_mesh_ids((Eigen::VectorXi(1) << 4).finished(), tgt), InputError);
}

// The unit square's grid: one loop of length 4; along the grid's edges every point is within
// 0.5 of it, and only the boundary vertices' share of the area is within 0. A hole adds a
// loop; a sphere has none.
TEST(Mesh, BoundaryReportOfSquaresAndSpheres) {
  const Mesh square = grid_rectangle(10, 10, 1, 1);
  const BoundaryReport b = boundary_report(square, 0.5);
  EXPECT_EQ(b.loops, 1);
  EXPECT_NEAR(b.length, 4.0, 1e-12);
  EXPECT_NEAR(b.near_area, 1.0, 1e-12);
  const double rim = boundary_report(square, 0).near_area;
  EXPECT_GT(rim, 0.05);
  EXPECT_LT(rim, 0.2);
  EXPECT_LT(rim, boundary_report(square, 0.15).near_area);
  Mesh holed = square;  // without the four cells around the centre
  int kept = 0;
  for (int f = 0; f < square.num_faces(); ++f) {
    double cx = 0, cy = 0;
    for (int c = 0; c < 3; ++c) cx += square.V(square.F(f, c), 0) / 3, cy += square.V(square.F(f, c), 1) / 3;
    if (std::max(std::abs(cx - 0.5), std::abs(cy - 0.5)) > 0.1) holed.F.row(kept++) = square.F.row(f);
  }
  holed.F.conservativeResize(kept, 3);
  const BoundaryReport h = boundary_report(holed, 0.05);
  EXPECT_EQ(h.loops, 2);
  EXPECT_NEAR(h.length, 4.8, 1e-12);
  const BoundaryReport s = boundary_report(icosphere(2), 0.05);
  EXPECT_EQ(s.loops, 0);
  EXPECT_EQ(s.length, 0);
  EXPECT_EQ(s.near_area, 0);
}

TEST(Mesh, NormalizationGivesUnitAreaAndZeroMean) {
  Mesh m = icosphere(3, 2.5);
  m.V.rowwise() += Eigen::RowVector3d(10, -3, 7);
  double scale = 0;
  const Mesh n = normalize_unit_area(m, &scale);
  EXPECT_NEAR(surface_area(n), 1.0, 1e-12);
  EXPECT_LT(n.V.colwise().mean().norm(), 1e-12);
  EXPECT_NEAR(scale, 1.0 / std::sqrt(surface_area(m)), 1e-12);
}

TEST(Mesh, AtomicWriteLeavesNoPartialFile) {
  TempDir dir;
  const std::string p = dir.file("out.off");
  write_mesh(p, icosphere(1));
  const auto before = std::filesystem::file_size(p);
  // A mesh the writer refuses (non-manifold) must leave the previous file untouched.
  Mesh bad;
  bad.V = Eigen::MatrixXd::Random(5, 3);
  bad.F.resize(3, 3);
  bad.F << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  EXPECT_THROW(write_mesh(p, bad), InputError);
  EXPECT_EQ(std::filesystem::file_size(p), before);
  int files = 0;
  for (auto& e : std::filesystem::directory_iterator(dir.path)) (void)e, ++files;
  EXPECT_EQ(files, 1);
}

// An output that is a symlink is written through (the link stays a link); a FIFO or a device
// is refused before anything is written.
TEST(Mesh, AtomicWriteFollowsSymlinksAndRefusesSpecialFiles) {
  TempDir dir;
  const std::string real = dir.file("real.txt"), link = dir.file("link.txt");
  atomic_write_string(real, "old\n");
  std::filesystem::create_symlink("real.txt", link);
  atomic_write_string(link, "new\n");
  EXPECT_TRUE(std::filesystem::is_symlink(link));
  EXPECT_EQ(test::slurp(real), "new\n");
  const std::string fifo = dir.file("fifo.txt");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  try {
    atomic_write_string(fifo, "x");
    ADD_FAILURE() << "no error for a FIFO";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("not a regular file"), std::string::npos) << e.what();
  }
  EXPECT_THROW(atomic_write_string("/dev/null", "x"), InputError);
  EXPECT_THROW(atomic_write_string(dir.path.string(), "x"), InputError);
}

// A kill during a write leaves ".STEM.tmpPID-N.EXT". It is removed once its process is gone
// and it is old enough; a running writer's file, a fresh one and every other file stay.
TEST(Mesh, OrphanTemporariesOfDeadProcessesAreRemoved) {
  TempDir dir;
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ASSERT_EQ(::waitpid(child, nullptr, 0), child);  // its pid is now free
  const std::string dead = std::to_string(child), live = std::to_string(::getpid());
  const std::vector<std::string> names = {"." + std::string("a_b.tmp") + dead + "-0.map",  // removed
                                          ".a_b.tmp" + live + "-3.map",                    // its writer runs
                                          ".fresh.tmp" + dead + "-1.map",                  // too recent
                                          "a_b.map",
                                          ".hidden",
                                          "x.tmp" + dead + "-0.map"};
  for (const std::string& n : names) dir.write(n, "x");
  const auto old = std::filesystem::file_time_type::clock::now() - std::chrono::hours(2);
  for (std::size_t i = 0; i < names.size(); ++i)
    if (i != 2) std::filesystem::last_write_time(dir.file(names[i]), old);
  EXPECT_EQ(remove_orphan_temporaries(dir.path.string()), 1);
  EXPECT_FALSE(std::filesystem::exists(dir.file(names[0])));
  for (std::size_t i = 1; i < names.size(); ++i) EXPECT_TRUE(std::filesystem::exists(dir.file(names[i]))) << names[i];
  EXPECT_EQ(remove_orphan_temporaries(dir.file("missing")), 0);
}

// Inputs that are not regular files are refused before they are opened: /dev/zero would be
// read without end, a FIFO would block.
TEST(Mesh, ReadingRefusesDevicesAndFifos) {
  TempDir dir;
  const std::string fifo = dir.file("in.off");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const std::string& path : {std::string("/dev/zero"), fifo}) {
    try {
      read_file_bytes(path);
      ADD_FAILURE() << "no error for " << path;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(path + ": cannot read: it is not a regular file"), std::string::npos)
          << e.what();
    }
  }
  EXPECT_THROW(read_mesh(fifo), InputError);
}

// A long output name (up to the file systems' 255 bytes) is written, staged or not: the
// temporary names stay short. A longer one is refused by name before anything is written.
TEST(Mesh, LongOutputNamesAreWrittenAndTooLongOnesRefused) {
  TempDir dir;
  const std::string longest = dir.file(std::string(251, 'a') + ".map");
  atomic_write_string(longest, "1\n");
  EXPECT_EQ(test::slurp(longest), "1\n");
  {
    StagedOutputs out;
    out.stage(longest, [&](const std::string& tmp) { atomic_write_string(tmp, "2\n"); });
    out.commit();
  }
  EXPECT_EQ(test::slurp(longest), "2\n");
  const std::string over = dir.file(std::string(252, 'b') + ".map");
  try {
    atomic_write_string(over, "x");
    ADD_FAILURE() << "no error for a 256-byte name";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("the file name is 256 bytes long"), std::string::npos) << e.what();
  }
  EXPECT_THROW(require_file_name_length(over), InputError);
  EXPECT_NO_THROW(require_file_name_length(longest));
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path), {}), 1);
}

// A write that the machine fails (here an injected ENOSPC, as a full disk gives) is a
// std::system_error naming the output, not its temporary file, and the old file stays; a
// failure of the caller's making (a permission) stays an InputError.
TEST(Mesh, AFullDiskNamesTheOutputAndKeepsTheOldFile) {
  TempDir dir;
  const std::string out = dir.file("out.map");
  atomic_write_string(out, "old\n");
  for (bool staged : {false, true}) {
    try {
      const auto full = [&](const std::string& tmp) {
        atomic_write_string(tmp, "partial");
        throw_write_failure(tmp, "write failed", ENOSPC);
      };
      if (staged) {
        StagedOutputs outputs;
        outputs.stage(out, full);
      } else {
        atomic_write(out, full);
      }
      ADD_FAILURE() << "no error";
    } catch (const std::system_error& e) {
      EXPECT_EQ(e.code().value(), ENOSPC);
      EXPECT_EQ(std::string(e.what()).rfind(out + ": cannot write: ", 0), 0u) << e.what();
      EXPECT_EQ(std::string(e.what()).find(".tmp"), std::string::npos) << e.what();
    }
    EXPECT_EQ(test::slurp(out), "old\n");
    EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path), {}), 1);
  }
  EXPECT_THROW(throw_write_failure(out, "cannot open for writing", EACCES), InputError);
}

// The outputs of one run are renamed into place together: a run that fails after staging
// some of them leaves every file as it was, and no temporary file behind.
TEST(Mesh, StagedOutputsCommitTogetherOrNotAtAll) {
  TempDir dir;
  const std::string a = dir.file("a.txt"), b = dir.file("b.off");
  atomic_write_string(a, "old a\n");
  try {
    StagedOutputs out;
    out.stage(a, [&](const std::string& tmp) { atomic_write_string(tmp, "new a\n"); });
    out.stage(b, [&](const std::string& tmp) { write_mesh(tmp, icosphere(0)); });
    EXPECT_THROW(out.stage(a, [](const std::string&) {}), InputError);  // the same output twice
    throw std::runtime_error("the run fails before its commit");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(test::slurp(a), "old a\n");
  EXPECT_FALSE(std::filesystem::exists(b));
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path), {}), 1);
  {
    StagedOutputs out;
    out.stage(a, [&](const std::string& tmp) { atomic_write_string(tmp, "new a\n"); });
    out.stage(b, [&](const std::string& tmp) { write_mesh(tmp, icosphere(0)); });
    EXPECT_EQ(test::slurp(a), "old a\n");  // nothing is in place before the commit
    out.commit();
  }
  EXPECT_EQ(test::slurp(a), "new a\n");
  EXPECT_EQ(read_mesh(b).num_vertices(), 12);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path), {}), 2);
  StagedOutputs out;
  EXPECT_THROW(out.stage(dir.file("missing/c.txt"), [](const std::string&) {}), InputError);
}
