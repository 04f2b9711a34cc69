// The mesh readers on valid variants of each format, and on headers whose counts the file
// cannot hold (which must fail before allocating, also under a memory cap).
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>

#include "gfm/mesh/mesh.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::TempDir;

namespace {

const char* kTetraBody = "0 0 0\n1 0 0\n0 1 0\n0 0 1\n";
const char* kTetraFaces = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

Mesh tetra() {
  Mesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  m.F.resize(4, 3);
  m.F << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  return m;
}

void expect_tetra(const Mesh& m, double scale = 1.0) {
  const Mesh t = tetra();
  ASSERT_EQ(m.num_vertices(), 4);
  ASSERT_EQ(m.num_faces(), 4);
  EXPECT_EQ(m.V, t.V * scale);
  EXPECT_EQ(m.F, t.F);
}

std::string error_of(const std::string& path) {
  try {
    read_mesh(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no error)";
}

void put_be32(std::string& s, std::uint32_t u) {
  for (int b = 3; b >= 0; --b) s += static_cast<char>((u >> (8 * b)) & 0xff);
}
void put_be_float(std::string& s, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  put_be32(s, u);
}

// Binary OFF of the tetrahedron; face colours of `colours` values each.
std::string binary_tetra(int colours) {
  const Mesh t = tetra();
  std::string s = "OFF BINARY\n";
  put_be32(s, 4);
  put_be32(s, 4);
  put_be32(s, 0);
  for (int v = 0; v < 4; ++v)
    for (int c = 0; c < 3; ++c) put_be_float(s, static_cast<float>(t.V(v, c)));
  for (int f = 0; f < 4; ++f) {
    put_be32(s, 3);
    for (int c = 0; c < 3; ++c) put_be32(s, static_cast<std::uint32_t>(t.F(f, c)));
    put_be32(s, static_cast<std::uint32_t>(colours));
    for (int c = 0; c < colours; ++c) put_be_float(s, 0.5f);
  }
  return s;
}

}  // namespace

TEST(MeshFormats, OffCommentsAnywhere) {
  TempDir dir;
  const std::string text = std::string("# made by hand\nOFF # keyword\n# counts next\n4 4 0 # four of each\n") +
                           "0 0 0\n# a comment between vertices\n1 0 0 # trailing\n0 1 0\n\n0 0 1\n" + "# faces\n" +
                           kTetraFaces + "# the end\n";
  expect_tetra(read_mesh(dir.write("c.off", text)));
}

TEST(MeshFormats, OffCountsOnTheKeywordLine) {
  TempDir dir;
  expect_tetra(read_mesh(dir.write("h.off", std::string("OFF 4 4 0\n") + kTetraBody + kTetraFaces)));
  expect_tetra(read_mesh(dir.write("h2.off", std::string("OFF\n4 4\n") + kTetraBody + kTetraFaces)));
}

TEST(MeshFormats, OffPerFaceAndPerVertexExtras) {
  TempDir dir;
  // Per-face colours (integers or floats, with or without alpha) after the corners.
  expect_tetra(read_mesh(dir.write("fc.off", std::string("OFF\n4 4 0\n") + kTetraBody +
                                                 "3 0 2 1 255 0 0\n3 0 1 3 0.1 0.2 0.3 1\n3 0 3 2 7\n3 1 2 3\n")));
  // COFF: vertex colours; NOFF: vertex normals; 4OFF: homogeneous coordinates.
  expect_tetra(read_mesh(dir.write(
      "c2.off",
      std::string("COFF\n4 4 0\n0 0 0 1 0 0 1\n1 0 0 0 1 0 1\n0 1 0 0 0 1 1\n0 0 1 1 1 1 1\n") + kTetraFaces)));
  expect_tetra(read_mesh(dir.write(
      "n.off", std::string("NOFF\n4 4 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n0 0 1 0 0 1\n") + kTetraFaces)));
  expect_tetra(read_mesh(
      dir.write("h.off", std::string("4OFF\n4 4 0\n0 0 0 2\n2 0 0 2\n0 3 0 3\n0 0 0.5 0.5\n") + kTetraFaces)));
  expect_tetra(read_mesh(dir.write("nd.off", std::string("nOFF\n3\n4 4 0\n") + kTetraBody + kTetraFaces)));
  EXPECT_NE(
      error_of(dir.write("nd5.off", std::string("nOFF\n5\n4 4 0\n") + kTetraBody + kTetraFaces)).find("dimension 5"),
      std::string::npos);
}

TEST(MeshFormats, OffTheWordBinaryInAnAsciiFile) {
  TempDir dir;
  expect_tetra(
      read_mesh(dir.write("b.off", std::string("OFF\n# not BINARY at all\n4 4 0\n") + kTetraBody + kTetraFaces)));
}

TEST(MeshFormats, OffFullDoubleRange) {
  TempDir dir;
  for (double scale : {1e39, 1e150, 1e-150}) {
    char buf[256];
    std::string body;
    const Mesh t = tetra();
    for (int v = 0; v < 4; ++v) {
      std::snprintf(buf, sizeof buf, "%.17g %.17g %.17g\n", t.V(v, 0) * scale, t.V(v, 1) * scale, t.V(v, 2) * scale);
      body += buf;
    }
    const Mesh m = read_mesh(dir.write("s.off", "OFF\n4 4 0\n" + body + kTetraFaces));
    expect_tetra(m, scale);
    double s = 0;
    const Mesh n = normalize_unit_area(m, &s);
    EXPECT_NEAR(surface_area(n), 1.0, 1e-12) << scale;
  }
  EXPECT_NE(
      error_of(dir.write("big.off", std::string("OFF\n4 4 0\n1e400 0 0\n") + "1 0 0\n0 1 0\n0 0 1\n" + kTetraFaces))
          .find("beyond double range"),
      std::string::npos);
}

TEST(MeshFormats, OffErrorsNameTheElement) {
  TempDir dir;
  const std::string short_face =
      dir.write("f.off", std::string("OFF\n4 4 0\n") + kTetraBody + "3 0 2 1\n5 0 1 3\n3 0 3 2\n3 1 2 3\n");
  const std::string e = error_of(short_face);
  EXPECT_NE(e.find(short_face + ":8: face 1 declares 5 corners but lists 3"), std::string::npos) << e;
  const std::string bad_index =
      dir.write("i.off", std::string("OFF\n4 4 0\n") + kTetraBody + "3 0 2 1\n3 0 1 3\n3 0 x 2\n3 1 2 3\n");
  EXPECT_NE(error_of(bad_index).find(":9: face 2: corner 'x'"), std::string::npos) << error_of(bad_index);
  const std::string few = dir.write("v.off", std::string("OFF\n4 4 0\n0 0 0\n1 0\n0 1 0\n0 0 1\n") + kTetraFaces);
  EXPECT_NE(error_of(few).find(":4: vertex 1 has 2 coordinate(s)"), std::string::npos) << error_of(few);
}

TEST(MeshFormats, BinaryOff) {
  TempDir dir;
  const Mesh m = read_mesh(dir.write("b.off", binary_tetra(0)));
  expect_tetra(m);
  expect_tetra(read_mesh(dir.write("bc.off", binary_tetra(3))));
  std::string cut = binary_tetra(0);
  cut.resize(cut.size() - 6);
  EXPECT_NE(error_of(dir.write("cut.off", cut)).find("truncated"), std::string::npos) << error_of(dir.file("cut.off"));
  std::string huge = "OFF BINARY\n";
  put_be32(huge, 2000000000u);
  put_be32(huge, 2000000000u);
  put_be32(huge, 0);
  huge += std::string(100, '\0');
  EXPECT_NE(error_of(dir.write("huge.off", huge)).find("2000000000 vertices"), std::string::npos);
  std::string corners = binary_tetra(0);
  const size_t first_face = 11 + 12 + 4 * 12;
  corners[first_face] = '\x7f';  // a corner count of about 2^31
  EXPECT_NE(error_of(dir.write("corners.off", corners)).find("face 0 declares"), std::string::npos)
      << error_of(dir.file("corners.off"));
}

TEST(MeshFormats, PlyAndStlCountsAgainstTheFileSize) {
  TempDir dir;
  const std::string header =
      "ply\nformat ascii 1.0\nelement vertex 5000\nproperty float x\nproperty float y\n"
      "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";
  const std::string ply = dir.write("short.ply", header + kTetraBody + "3 0 2 1\n3 0 1 3\n");
  const std::string e = error_of(ply);
  EXPECT_NE(e.find("5000 vertex"), std::string::npos) << e;
  const std::string bin = dir.write("bin.ply",
                                    "ply\nformat binary_little_endian 1.0\nelement vertex 100000000\nproperty float x\n"
                                    "property float y\nproperty float z\nend_header\n" +
                                        std::string(64, '\0'));
  EXPECT_NE(error_of(bin).find("more than the 64 bytes"), std::string::npos) << error_of(bin);
  std::string stl(80, ' ');
  stl += std::string("\xff\xff\xff\x0f", 4) + std::string(50, '\0');
  const std::string s = dir.write("big.stl", stl);
  EXPECT_NE(error_of(s).find("triangles"), std::string::npos) << error_of(s);
}

// PLY headers that OpenMesh's parser crashes or loops on, refused by name first.
TEST(MeshFormats, PlyHeadersAreCheckedLineByLine) {
  TempDir dir;
  const std::string tail =
      "element face 4\nproperty list uchar int vertex_indices\nend_header\n" + std::string(kTetraBody) + kTetraFaces;
  const std::string xyz = "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n";
  EXPECT_EQ(error_of(dir.write("ok.ply", "ply\nformat ascii 1.0\ncomment c\nobj_info o\n" + xyz + tail)), "(no error)");
  const std::string early = error_of(dir.write("early.ply", "ply\nformat ascii 1.0\nproperty float w\n" + xyz + tail));
  EXPECT_NE(early.find("early.ply:3: PLY header: a property before any element"), std::string::npos) << early;
  const std::string word = error_of(dir.write("word.ply", "ply\nformat ascii 1.0\nelemnt vertex 4\n" + tail));
  EXPECT_NE(word.find("word.ply:3: PLY header: unknown keyword 'elemnt'"), std::string::npos) << word;
  const std::string format = error_of(dir.write("format.ply", "ply\nformat utf8 1.0\n" + xyz + tail));
  EXPECT_NE(format.find("unknown format 'utf8'"), std::string::npos) << format;
  const std::string none = error_of(dir.write("none.ply", "ply\n" + xyz + tail));
  EXPECT_NE(none.find("none.ply: PLY header has no format line"), std::string::npos) << none;
  const std::string count = error_of(dir.write("count.ply", "ply\nformat ascii 1.0\nelement vertex -4\n" + tail));
  EXPECT_NE(count.find("count.ply:3: PLY header: bad count '-4' for element 'vertex'"), std::string::npos) << count;
  const std::string version = error_of(dir.write("version.ply", "ply\nformat ascii 2.0\n" + xyz + tail));
  EXPECT_NE(version.find("unsupported version '2.0'"), std::string::npos) << version;
  const std::string unnamed =
      error_of(dir.write("unnamed.ply", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float\n" + tail));
  EXPECT_NE(unnamed.find("unnamed.ply:4: PLY header: a property without a name"), std::string::npos) << unnamed;
  const std::string upper = error_of(dir.write("upper.ply", "PLY\nformat ascii 1.0\n" + xyz + tail));
  EXPECT_NE(upper.find("not a PLY file (first word is 'PLY'"), std::string::npos) << upper;
  // A list longer than its line (ASCII) or than the bytes left (binary).
  const std::string list =
      error_of(dir.write("list.ply", "ply\nformat ascii 1.0\n" + xyz +
                                         "element face 1\nproperty list uchar int vertex_indices\nend_header\n" +
                                         kTetraBody + "200 0 1 2\n"));
  EXPECT_NE(list.find("PLY element 4: a list whose count '200' its line does not hold"), std::string::npos) << list;
  std::string bin =
      "ply\nformat binary_little_endian 1.0\nelement face 2\nproperty list uint int vertex_indices\nend_header\n";
  bin +=
      std::string("\x03\0\0\0", 4) + std::string(12, '\0') + std::string("\xff\xff\xff\x7f", 4) + std::string(12, '\0');
  const std::string blist = error_of(dir.write("blist.ply", bin));
  EXPECT_NE(blist.find("PLY element 1: a list of 2147483647 items, more than the 12 bytes left hold"),
            std::string::npos)
      << blist;
  const std::string open = error_of(dir.write("open.ply", "ply\nformat ascii 1.0\n" + xyz));
  EXPECT_NE(open.find("no end_header"), std::string::npos) << open;
  // end_header must begin its line: inside a comment it does not end the header.
  const std::string comment =
      error_of(dir.write("comment.ply", "ply\nformat ascii 1.0\ncomment end_header\nproperty float x\n" + xyz + tail));
  EXPECT_NE(comment.find("comment.ply:4: PLY header: a property before any element"), std::string::npos) << comment;
}

// OBJ, read by the toolkit: corner forms, negative indices, errors by line.
TEST(MeshFormats, ObjCornersAndErrors) {
  TempDir dir;
  const std::string v = "v 0 0 0\nv 1 0 0 1\nv 0 1 0 0.5 0.5 0.5\nv 0 0 1\nvt 0 0\nvn 0 0 1\n";
  expect_tetra(read_mesh(
      dir.write("t.obj", v + "f 1 3 2\nf 1/1 2/1 4/1 # comment\ng part\nf -4/1/1 -1/1/1 -2/1/1\nf 2//1 3//1 4//1\n")));
  const std::string zero = error_of(dir.write("zero.obj", v + "f 1 3 2\nf 0 2 4\n"));
  EXPECT_NE(zero.find("zero.obj:8: face corner '0' is not a vertex"), std::string::npos) << zero;
  const std::string back = error_of(dir.write("back.obj", v + "f 1 3 -5\n"));
  EXPECT_NE(back.find("back.obj:7: face corner '-5' is not a vertex"), std::string::npos) << back;
  const std::string slash = error_of(dir.write("slash.obj", v + "f /1 2 3\n"));
  EXPECT_NE(slash.find("slash.obj:7: face corner '/1' does not start with a vertex index"), std::string::npos) << slash;
  const std::string few = error_of(dir.write("few.obj", "v 0 0\n"));
  EXPECT_NE(few.find("few.obj:1: vertex 0 has 2 coordinate(s)"), std::string::npos) << few;
}

// The headers that used to allocate gigabytes, read by gfm-match under a 1.5 GB address-space
// cap: each must exit 2 with an error naming the file.
TEST(MeshFormats, HugeCountsFailUnderAMemoryCap) {
#ifdef GFM_TEST_UNDER_ASAN
  GTEST_SKIP() << "AddressSanitizer reserves more address space than the cap leaves";
#endif
  TempDir dir;
  const std::string good = dir.write("good.off", std::string("OFF\n4 4 0\n") + kTetraBody + kTetraFaces);
  std::string binary = "OFF BINARY\n";
  put_be32(binary, 400000000u);
  put_be32(binary, 400000000u);
  put_be32(binary, 0);
  binary += std::string(4096, '\0');
  const std::vector<std::pair<std::string, std::string>> bombs = {
      {"comment.off", "OFF\n# a comment\n300000000 300000000 0\n0 0 0\n"},
      {"word.off", "OFF\n# BINARY\n300000000 300000000 0\n0 0 0\n"},
      {"header.off", "OFF 300000000 300000000 0\n0 0 0\n"},
      {"binary.off", binary},
      {"ascii.ply",
       "ply\nformat ascii 1.0\nelement vertex 300000000\nproperty double x\nproperty double y\n"
       "property double z\nelement face 300000000\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n"},
  };
  for (const auto& [name, text] : bombs) {
    const std::string path = dir.write(name, text);
    const int rc = gfm::test::run("ulimit -v 1500000; " + gfm::test::app("gfm-match") + " --threads 1 " + path + " " +
                                      good + " " + dir.file("out.txt"),
                                  dir);
    const std::string err = gfm::test::slurp(dir.file("stderr.txt"));
    EXPECT_EQ(rc, 2) << name << ": " << err;
    EXPECT_NE(err.find(path), std::string::npos) << name << ": " << err;
  }
}
