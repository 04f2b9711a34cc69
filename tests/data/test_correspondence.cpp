#include "gfm/data/correspondence.h"

#include <gtest/gtest.h>

#include "gfm/data/dataset.h"
#include "gfm/util/error.h"
#include "test_util.h"

using namespace gfm;
using gfm::test::TempDir;

namespace {
void expect_input_error(const std::function<void()>& f, std::initializer_list<const char*> fragments) {
  try {
    f();
    FAIL() << "no error";
  } catch (const InputError& e) {
    for (const char* s : fragments) EXPECT_NE(std::string(e.what()).find(s), std::string::npos) << e.what();
  }
}
}  // namespace

TEST(Correspondence, VtsIsOneBased) {
  TempDir dir;
  const std::string p = dir.write("a.vts", "1\n5\n3\n\n");
  const Eigen::VectorXi v = read_vts(p, 5);
  ASSERT_EQ(v.size(), 3);
  EXPECT_EQ(v(0), 0);
  EXPECT_EQ(v(1), 4);
  EXPECT_EQ(v(2), 2);
  expect_input_error([&] { read_vts(p, 4); }, {"a.vts:2", "out of range", "1-based"});
  expect_input_error([&] { read_vts(dir.write("z.vts", "0\n"), 4); }, {"z.vts:1", "out of range"});
  expect_input_error([&] { read_vts(dir.write("x.vts", "1\nfoo\n"), 4); }, {"x.vts:2", "not an integer"});
  expect_input_error([&] { read_vts(dir.write("e.vts", "\n"), 4); }, {"e.vts", "empty"});
  expect_input_error([&] { read_vts(dir.file("missing.vts"), 4); }, {"missing.vts", "no such file"});
}

TEST(Correspondence, IndicesBeyondIntAndBytesAfterANulAreRefused) {
  TempDir dir;
  // -2^63: subtracting the base wrapped around (undefined behaviour) to an index.
  expect_input_error([&] { read_vts(dir.write("min.vts", "-9223372036854775808\n")); }, {"min.vts:1", "out of range"});
  // Beyond int with no vertex count to check against: narrowed to 0 before.
  expect_input_error([&] { read_vts(dir.write("big.vts", "1\n4294967297\n")); }, {"big.vts:2", "out of range", "2^31"});
  expect_input_error([&] { read_map(dir.write("big.map", "4294967296\n")); }, {"big.map:1", "out of range"});
  EXPECT_EQ(read_map(dir.write("max.map", "2147483647\n"))(0), 2147483647);
  // A NUL byte ended strtol's reading and "5" was taken.
  expect_input_error([&] { read_vts(dir.write("nul.vts", std::string("5\0x\n", 4))); },
                     {"nul.vts:1", "'5?x' is not an integer"});
}

TEST(Correspondence, MatrixEntriesAreWholeFiniteNumbers) {
  TempDir dir;
  expect_input_error([&] { read_matrix(dir.write("nan.txt", "1 2\n3 nan\n")); }, {"nan.txt:2", "not finite"});
  expect_input_error([&] { read_matrix(dir.write("huge.txt", "1e999\n")); }, {"huge.txt:1", "not finite"});
  expect_input_error([&] { read_matrix(dir.write("nul.txt", std::string("1\0x 2\n", 7))); },
                     {"nul.txt:1", "'1?x' is not a number"});
}

TEST(Correspondence, MapRoundTripAndChecks) {
  TempDir dir;
  Eigen::VectorXi m(4);
  m << 3, 0, 2, 2;
  write_map(dir.file("m.map"), m);
  EXPECT_EQ(read_map(dir.file("m.map"), 4, 4), m);
  expect_input_error([&] { read_map(dir.file("m.map"), 5, 4); }, {"m.map", "4 entries, expected 5"});
  expect_input_error([&] { read_map(dir.file("m.map"), 4, 3); }, {"m.map:1", "out of range", "0-based"});
}

TEST(Correspondence, MatrixRoundTripIsExact) {
  TempDir dir;
  const Eigen::MatrixXd M = Eigen::MatrixXd::Random(7, 5) * 1e3;
  write_matrix(dir.file("c.txt"), M);
  EXPECT_EQ(read_matrix(dir.file("c.txt")), M);
  expect_input_error([&] { read_matrix(dir.write("r.txt", "1 2\n3\n")); }, {"r.txt:2", "has 1 entries"});
}

TEST(Dataset, LayoutSplitsAndPairs) {
  TempDir dir;
  std::filesystem::create_directories(dir.path / "off");
  std::filesystem::create_directories(dir.path / "corres");
  std::filesystem::create_directories(dir.path / "splits");
  std::string names;
  for (int i = 0; i < 25; ++i) {
    const std::string n = "s" + std::to_string(100 + i);
    dir.write("off/" + n + ".off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
    if (i >= 5) names += n + "\n";
  }
  dir.write("corres/s100.vts", "1\n");
  dir.write("splits/test.txt", names);
  const Dataset d = open_dataset(dir.path.string());
  EXPECT_EQ(d.shapes.size(), 25u);
  EXPECT_EQ(d.test.size(), 20u);
  EXPECT_TRUE(d.train.empty());
  EXPECT_EQ(unordered_pairs(d.split("test")).size(), 190u);  // the FAUST_r protocol count
  EXPECT_EQ(unordered_pairs(d.split("test"))[0], std::make_pair(std::string("s105"), std::string("s106")));
  EXPECT_NE(d.vts_path("s100"), "");
  EXPECT_EQ(d.vts_path("s101"), "");
  EXPECT_EQ(d.vts_path("s100", true), "");
  EXPECT_NE(d.mesh_path("s101").find("s101.off"), std::string::npos);
  expect_input_error([&] { d.split("train"); }, {"train.txt"});
  expect_input_error([&] { d.mesh_path("nobody"); }, {"nobody"});
  dir.write("splits/train.txt", "s100\nghost\n");
  expect_input_error([&] { open_dataset(dir.path.string()); }, {"train.txt", "ghost"});
  expect_input_error([&] { open_dataset(dir.file("nothing")); }, {"no off/"});
}

TEST(Dataset, PairList) {
  TempDir dir;
  const auto pairs = read_pair_list(dir.write("p.txt", "a b\n\nc d\n"));
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[1].second, "d");
  expect_input_error([&] { read_pair_list(dir.write("q.txt", "a b c\n")); }, {"q.txt:1"});
}

TEST(Dataset, FaustRLayout) {
  GFM_REQUIRE_FAUST_R(root);
  const Dataset d = open_dataset(root);
  EXPECT_EQ(d.shapes.size(), 100u);
  EXPECT_EQ(d.train.size(), 80u);
  EXPECT_EQ(d.test.size(), 20u);
  EXPECT_EQ(unordered_pairs(d.test).size(), 190u);
  const Eigen::VectorXi v = read_vts(d.vts_path("tr_reg_080"), 6000);
  EXPECT_EQ(v.size(), 5000);
  EXPECT_NE(d.vts_path("tr_reg_080", true), "");
}
