// Benchmark of gfm's Laplacian eigen-solve, with the matrices exported so that the Python
// peer (bench/bench_peers.py: pyFM's scipy eigsh call) solves the very same problem.
//
//   bench_eigs MESH [--k 30,100,200] [--reps R] [--out DIR] [--export]
//              [--subdivide N --write-mesh PATH] [--ncv N] [--shift S] [--breakdown] [--factor]
//
// MESH is read, normalized to unit area (method.md), then W = cotangent_stiffness and
// M = mass_diagonal (lumped). For each k, laplacian_eigs(W, M, k) is timed R times; one JSON
// line per run goes to stdout ({"bench":"eigs","impl":"gfm",...}).
//   --out DIR      write DIR/evals_gfm_k<k>.txt (one eigenvalue per line, full precision)
//   --export       also write DIR/W.mtx (Matrix Market, symmetric, %.17g) and DIR/mass.txt
//   --subdivide N  midpoint-subdivide the mesh N times before anything else (each triangle
//                  into 4; ~4^N times the faces); --write-mesh writes the result (OFF)
//   --ncv, --shift, --slices passed to EigsOptions (0 / -0.01 / 0 = the library defaults);
//                  --verbose reports failed attempts
//   --breakdown    also run an instrumented one-piece solve (the Spectra call of
//                  src/spectral/eigs.cpp's one-piece attempt, with the simplicial Cholesky factor
//                  it used before the supernodal one) and report where the time goes:
//                  factorization of W - sigma M, the triangular solves, and the Lanczos rest.
//   --factor       time the two factorizations of W - sigma M (shift --shift) side by side, on
//                  one AMD ordering: gfm::SparseLdlt (supernodal; its symbolic analysis timed on
//                  its own) and Eigen's SimplicialLDLT; R factorizations and 20 R solves each,
//                  medians; one JSON line ({"bench":"factor",...}).
#include <Spectra/SymEigsSolver.h>
#include <omp.h>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <memory>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "gfm/mesh/mesh.h"
#include "gfm/spectral/eigs.h"
#include "gfm/spectral/laplacian.h"
#include "gfm/spectral/sparse_ldlt.h"
#include "gfm/util/fileio.h"

namespace {

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

std::vector<int> parse_int_list(const std::string& text) {
  std::vector<int> out;
  std::istringstream in(text);
  std::string part;
  while (std::getline(in, part, ',')) out.push_back(std::stoi(part));
  if (out.empty()) throw std::invalid_argument("empty list: '" + text + "'");
  return out;
}

// Midpoint subdivision: one new vertex per edge, each triangle into four (orientation kept).
gfm::Mesh subdivide(const gfm::Mesh& m) {
  std::map<std::pair<int, int>, int> mid;
  std::vector<Eigen::RowVector3d> V;
  V.reserve(m.V.rows() * 4);
  for (int i = 0; i < m.V.rows(); ++i) V.push_back(m.V.row(i));
  auto midpoint = [&](int a, int b) {
    const std::pair<int, int> key{std::min(a, b), std::max(a, b)};
    auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    const int id = static_cast<int>(V.size());
    V.push_back(0.5 * (m.V.row(a) + m.V.row(b)));
    mid.emplace(key, id);
    return id;
  };
  gfm::Mesh out;
  out.F.resize(4 * m.F.rows(), 3);
  for (int f = 0; f < m.F.rows(); ++f) {
    const int a = m.F(f, 0), b = m.F(f, 1), c = m.F(f, 2);
    const int ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
    out.F.row(4 * f + 0) << a, ab, ca;
    out.F.row(4 * f + 1) << ab, b, bc;
    out.F.row(4 * f + 2) << ca, bc, c;
    out.F.row(4 * f + 3) << ab, bc, ca;
  }
  out.V.resize(static_cast<Eigen::Index>(V.size()), 3);
  for (size_t i = 0; i < V.size(); ++i) out.V.row(static_cast<Eigen::Index>(i)) = V[i];
  return out;
}

void write_market(const std::string& path, const Eigen::SparseMatrix<double>& W) {
  gfm::atomic_write(path, [&](const std::string& tmp) {
    std::FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) throw std::runtime_error("cannot write " + tmp);
    long nnz_lower = 0;
    for (int j = 0; j < W.outerSize(); ++j)
      for (Eigen::SparseMatrix<double>::InnerIterator it(W, j); it; ++it)
        if (it.row() >= j) ++nnz_lower;
    std::fprintf(f, "%%%%MatrixMarket matrix coordinate real symmetric\n%ld %ld %ld\n", static_cast<long>(W.rows()),
                 static_cast<long>(W.cols()), nnz_lower);
    for (int j = 0; j < W.outerSize(); ++j)
      for (Eigen::SparseMatrix<double>::InnerIterator it(W, j); it; ++it)
        if (it.row() >= j) std::fprintf(f, "%ld %d %.17g\n", static_cast<long>(it.row()) + 1, j + 1, it.value());
    if (std::fclose(f) != 0) throw std::runtime_error("cannot write " + tmp);
  });
}

void write_vector(const std::string& path, const Eigen::VectorXd& v) {
  std::string s;
  char buf[32];
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%.17g\n", v(i));
    s += buf;
  }
  gfm::atomic_write_string(path, s);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// --factor: supernodal against simplicial L D L^T of W - sigma M, one AMD ordering for both.
void bench_factor(const std::string& name, const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass,
                  double sigma, int reps) {
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> to_original;
  Eigen::AMDOrdering<int>()(W, to_original);
  const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> to_permuted = to_original.inverse();
  Eigen::SparseMatrix<double> K;
  K = W.twistedBy(to_permuted);
  const Eigen::VectorXd mass_p = to_permuted * mass;
  for (int i = 0; i < K.rows(); ++i) K.coeffRef(i, i) -= sigma * mass_p(i);
  K.makeCompressed();
  const Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(K.rows(), -1, 1);
  std::vector<double> analyze, factor, solve, s_factor, s_solve;
  std::shared_ptr<const gfm::LdltPattern> pattern;
  double residual = 0, s_residual = 0;
  Eigen::VectorXd x;
  for (int r = 0; r < reps; ++r) {
    double t0 = now();
    pattern = std::make_shared<const gfm::LdltPattern>(K);
    analyze.push_back(now() - t0);
    gfm::SparseLdlt ldlt(pattern);
    t0 = now();
    if (!ldlt.factorize(K)) throw std::runtime_error("supernodal factorization failed");
    factor.push_back(now() - t0);
    t0 = now();
    for (int i = 0; i < 20; ++i) {
      x = b;
      ldlt.solve_in_place(x);
    }
    solve.push_back((now() - t0) / 20);
    residual = (K * x - b).norm() / b.norm();
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>> simplicial;
    t0 = now();
    simplicial.compute(K);  // its symbolic analysis included
    if (simplicial.info() != Eigen::Success) throw std::runtime_error("simplicial factorization failed");
    s_factor.push_back(now() - t0);
    t0 = now();
    for (int i = 0; i < 20; ++i) x = simplicial.solve(b);
    s_solve.push_back((now() - t0) / 20);
    s_residual = (K * x - b).norm() / b.norm();
  }
  std::printf(
      "{\"bench\":\"factor\",\"mesh\":\"%s\",\"n\":%ld,\"shift\":%g,\"reps\":%d,\"factor_nnz\":%ld,"
      "\"supernodes\":%d,\"stored_entries\":%ld,\"analyze_seconds\":%.6f,\"factor_seconds\":%.6f,"
      "\"solve_seconds\":%.6f,\"residual\":%.3g,\"simplicial_factor_seconds\":%.6f,"
      "\"simplicial_solve_seconds\":%.6f,\"simplicial_residual\":%.3g}\n",
      name.c_str(), static_cast<long>(K.rows()), sigma, reps, static_cast<long>(pattern->factor_nonzeros()),
      pattern->supernodes(), static_cast<long>(pattern->stored_entries()), median(analyze), median(factor),
      median(solve), residual, median(s_factor), median(s_solve), s_residual);
  std::fflush(stdout);
}

// The one-piece operator of src/spectral/eigs.cpp with the simplicial factor, with counters.
class TimedShiftInvertOp {
 public:
  using Scalar = double;
  TimedShiftInvertOp(const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, double sigma)
      : sqrt_mass_(mass.cwiseSqrt()), tmp_(mass.size()) {
    const double t0 = now();
    Eigen::SparseMatrix<double> K = W;
    for (int i = 0; i < K.rows(); ++i) K.coeffRef(i, i) -= sigma * mass(i);
    llt_.analyzePattern(K);
    analyze_seconds = now() - t0;
    llt_.factorize(K);
    factor_seconds = now() - t0;  // includes the analysis (ordering + symbolic)
    if (llt_.info() != Eigen::Success) throw std::runtime_error("factorization failed");
    factor_nnz = llt_.matrixL().nestedExpression().nonZeros();
  }
  Eigen::Index rows() const { return sqrt_mass_.size(); }
  Eigen::Index cols() const { return sqrt_mass_.size(); }
  void perform_op(const double* x_in, double* y_out) const {
    const double t0 = now();
    Eigen::Map<const Eigen::VectorXd> x(x_in, rows());
    Eigen::Map<Eigen::VectorXd> y(y_out, rows());
    tmp_ = sqrt_mass_.cwiseProduct(x);
    tmp_ = llt_.solve(tmp_);
    y = sqrt_mass_.cwiseProduct(tmp_);
    solve_seconds += now() - t0;
    ++solves;
  }
  double analyze_seconds = 0, factor_seconds = 0;
  long factor_nnz = 0;
  mutable double solve_seconds = 0;
  mutable long solves = 0;

 private:
  Eigen::VectorXd sqrt_mass_;
  mutable Eigen::VectorXd tmp_;
  Eigen::SimplicialLLT<Eigen::SparseMatrix<double>> llt_;
};

struct Options {
  std::string mesh_path, out_dir, write_mesh_path;
  std::vector<int> ks{30, 100, 200};
  int reps = 1, subdivisions = 0;
  bool do_export = false, breakdown = false, factor = false;
  gfm::EigsOptions eopt;
};

Options parse_options(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
      return argv[++i];
    };
    if (a == "--k")
      o.ks = parse_int_list(next());
    else if (a == "--reps")
      o.reps = std::max(0, std::stoi(next()));  // 0: --breakdown only
    else if (a == "--out")
      o.out_dir = next();
    else if (a == "--export")
      o.do_export = true;
    else if (a == "--subdivide")
      o.subdivisions = std::stoi(next());
    else if (a == "--write-mesh")
      o.write_mesh_path = next();
    else if (a == "--ncv")
      o.eopt.ncv = std::stoi(next());
    else if (a == "--shift")
      o.eopt.shift = std::stod(next());
    else if (a == "--slices")
      o.eopt.slices = std::stoi(next());
    else if (a == "--verbose")
      o.eopt.verbose = true;
    else if (a == "--breakdown")
      o.breakdown = true;
    else if (a == "--factor")
      o.factor = true;
    else if (!a.empty() && a[0] == '-')
      throw std::invalid_argument("unknown option " + a);
    else
      o.mesh_path = a;
  }
  if (o.mesh_path.empty())
    throw std::invalid_argument("usage: bench_eigs MESH [--k 30,100,200] [--reps R] [--out DIR] ...");
  return o;
}

// The mesh, subdivided --subdivide times (and written to --write-mesh).
gfm::Mesh load_mesh(const Options& o) {
  gfm::MeshCheckPolicy policy;
  gfm::Mesh mesh = gfm::read_mesh(o.mesh_path, policy);
  for (int s = 0; s < o.subdivisions; ++s) mesh = subdivide(mesh);
  if (!o.write_mesh_path.empty()) {
    gfm::write_mesh(o.write_mesh_path, mesh);
    std::fprintf(stderr, "bench_eigs: wrote %s (%d vertices, %d faces)\n", o.write_mesh_path.c_str(),
                 mesh.num_vertices(), mesh.num_faces());
  }
  return mesh;
}

// laplacian_eigs(W, mass, k) timed --reps times, one JSON line each; returns the last basis.
gfm::Basis time_eigs(const std::string& name, const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, int k,
                     double assembly, const Options& o) {
  const int n = static_cast<int>(W.rows());
  gfm::Basis b;
  for (int r = 0; r < o.reps; ++r) {
    const double t0 = now();
    gfm::EigsInfo info;
    b = gfm::laplacian_eigs(W, mass, k, o.eopt, &info);
    const double secs = now() - t0;
    std::printf(
        "{\"bench\":\"eigs\",\"impl\":\"gfm\",\"mesh\":\"%s\",\"n\":%d,\"k\":%d,\"ncv\":%d,\"shift\":%g,"
        "\"slices\":%d,\"attempts\":%d,\"threads\":%d,\"seconds\":%.6f,\"assembly_seconds\":%.6f,"
        "\"lambda_max\":%.10g}\n",
        name.c_str(), n, k, o.eopt.ncv, o.eopt.shift, info.slices, info.attempts, omp_get_max_threads(), secs, assembly,
        b.evals(k - 1));
    std::fflush(stdout);
    if (!o.out_dir.empty() && r == 0) write_vector(o.out_dir + "/evals_gfm_k" + std::to_string(k) + ".txt", b.evals);
  }
  return b;
}

// --breakdown: the instrumented one-piece solve for k, and the checks of b (with --reps 0,
// b is taken from that solve).
void eigs_breakdown(const std::string& name, const Eigen::SparseMatrix<double>& W, const Eigen::VectorXd& mass, int k,
                    const Options& o, gfm::Basis& b) {
  const gfm::EigsOptions& eopt = o.eopt;
  const int n = static_cast<int>(W.rows());
  const int ncv = std::min(n, eopt.ncv > 0 ? eopt.ncv : std::max(2 * k + 1, k + 30));
  const double t0 = now();
  TimedShiftInvertOp op(W, mass, eopt.shift);
  Spectra::SymEigsSolver<TimedShiftInvertOp> solver(op, k, ncv);
  solver.init();
  const double t1 = now();
  solver.compute(Spectra::SortRule::LargestAlge, eopt.max_restarts, eopt.tol, Spectra::SortRule::SmallestAlge);
  const double total = now() - t0, lanczos = now() - t1;
  const double t2 = now();
  if (o.reps == 0) {  // the checks need a basis: take the instrumented solver's
    const Eigen::VectorXd nu = solver.eigenvalues();
    const Eigen::MatrixXd Y = solver.eigenvectors();
    b.evals = (eopt.shift + nu.reverse().array().inverse()).matrix();
    b.evecs = mass.cwiseSqrt().cwiseInverse().asDiagonal() * Y.rowwise().reverse();
  }
  const double ortho = gfm::orthonormality_error(b, mass), resid = gfm::residual_error(b, W, mass);
  const double checks = now() - t2;
  std::printf(
      "{\"bench\":\"eigs_breakdown\",\"impl\":\"gfm\",\"mesh\":\"%s\",\"n\":%d,\"k\":%d,\"ncv\":%d,"
      "\"shift\":%g,\"seconds\":%.6f,\"analyze_seconds\":%.6f,\"factor_seconds\":%.6f,\"factor_nnz\":%ld,"
      "\"solves\":%ld,\"solve_seconds\":%.6f,\"lanczos_other_seconds\":%.6f,\"restarts\":%ld,"
      "\"converged\":%d,\"checks_seconds\":%.6f,\"ortho_error\":%.3g,\"residual\":%.3g}\n",
      name.c_str(), n, k, ncv, eopt.shift, total, op.analyze_seconds, op.factor_seconds, op.factor_nnz, op.solves,
      op.solve_seconds, lanczos - op.solve_seconds, static_cast<long>(solver.num_iterations()),
      solver.info() == Spectra::CompInfo::Successful ? 1 : 0, checks, ortho, resid);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options o = parse_options(argc, argv);
    const gfm::Mesh mesh = load_mesh(o);
    const std::string name = std::filesystem::path(o.write_mesh_path.empty() ? o.mesh_path : o.write_mesh_path).stem();

    const double t0 = now();
    const gfm::Mesh unit = gfm::normalize_unit_area(mesh);
    const Eigen::SparseMatrix<double> W = gfm::cotangent_stiffness(unit);
    const Eigen::VectorXd mass = gfm::mass_diagonal(unit);
    const double assembly = now() - t0;

    if (!o.out_dir.empty()) {
      std::filesystem::create_directories(o.out_dir);
      if (o.do_export) {
        write_market(o.out_dir + "/W.mtx", W);
        write_vector(o.out_dir + "/mass.txt", mass);
      }
    }
    if (o.factor) {
      bench_factor(name, W, mass, o.eopt.shift, std::max(1, o.reps));
      return 0;
    }
    for (int k : o.ks) {
      gfm::Basis b = time_eigs(name, W, mass, k, assembly, o);
      if (o.breakdown) eigs_breakdown(name, W, mass, k, o, b);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_eigs: %s\n", e.what());
    return 1;
  }
}
