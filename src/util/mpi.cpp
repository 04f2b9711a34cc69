#include "gfm/util/mpi.h"

#include <algorithm>
#include <cstdlib>
#include <limits>
#include <stdexcept>

#include "gfm/util/error.h"

#ifdef GFM_WITH_MPI
#include <mpi.h>
#endif

namespace gfm::mpi {

namespace {
bool g_active = false;  // MPI_Init was called by a Session
int g_rank = 0, g_size = 1;
}  // namespace

bool built_with_mpi() {
#ifdef GFM_WITH_MPI
  return true;
#else
  return false;
#endif
}

bool launched_by_mpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE"})
    if (const char* e = std::getenv(v); e && *e) return true;
  return false;
}

Session::Session(int* argc, char*** argv) {
  (void)argc, (void)argv;
  if (!launched_by_mpi()) return;
#ifdef GFM_WITH_MPI
  MPI_Init(argc, argv);
  g_active = true;
  MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
  MPI_Comm_size(MPI_COMM_WORLD, &g_size);
#else
  throw InputError(
      "started by an MPI launcher, but this build of the toolkit has no MPI (install libopenmpi-dev and rebuild)");
#endif
}

Session::~Session() {
#ifdef GFM_WITH_MPI
  if (g_active) MPI_Finalize();
#endif
  g_active = false;
  g_rank = 0, g_size = 1;
}

int rank() { return g_rank; }
int size() { return g_size; }

std::string where() { return g_size > 1 ? "rank " + std::to_string(g_rank) + " of " + std::to_string(g_size) : ""; }

void barrier() {
#ifdef GFM_WITH_MPI
  if (g_active) MPI_Barrier(MPI_COMM_WORLD);
#endif
}

void abort_all(int code) {
#ifdef GFM_WITH_MPI
  if (g_active && g_size > 1) MPI_Abort(MPI_COMM_WORLD, code);
#endif
  (void)code;
}

bool all_ok(bool ok) {
#ifdef GFM_WITH_MPI
  if (g_active && g_size > 1) {
    int mine = ok ? 1 : 0, all = 0;
    MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
    return all == 1;
  }
#endif
  return ok;
}

namespace {
#ifdef GFM_WITH_MPI
// MPI counts are ints: long buffers go in pieces.
template <typename T>
void sum_pieces(T* values, std::size_t count, MPI_Datatype type) {
  constexpr std::size_t piece = std::size_t(1) << 28;
  for (std::size_t off = 0; off < count; off += piece) {
    const int n = static_cast<int>(std::min(piece, count - off));
    MPI_Allreduce(MPI_IN_PLACE, values + off, n, type, MPI_SUM, MPI_COMM_WORLD);
  }
}
#endif
}  // namespace

void sum_in_place(std::vector<double>& values) {
#ifdef GFM_WITH_MPI
  if (g_active && g_size > 1) sum_pieces(values.data(), values.size(), MPI_DOUBLE);
#endif
  (void)values;
}

void sum_in_place(float* values, std::size_t count) {
#ifdef GFM_WITH_MPI
  if (g_active && g_size > 1) sum_pieces(values, count, MPI_FLOAT);
#endif
  (void)values, (void)count;
}

std::size_t slice_begin(std::size_t n, std::size_t align, int r, int ranks_in) {
  if (align == 0) align = 1;
  const int R = std::max(ranks_in, 1);
  const std::size_t blocks = (n + align - 1) / align, ranks = static_cast<std::size_t>(R);
  const std::size_t rr = static_cast<std::size_t>(std::clamp(r, 0, R));
  // The last blocks % ranks slices get one block more: the partial block at the end falls in
  // a longer slice, so that no two slices differ by more than one block.
  const std::size_t extra = blocks % ranks;
  const std::size_t b = rr * (blocks / ranks) + (rr > ranks - extra ? rr - (ranks - extra) : 0);
  return std::min(n, b * align);
}

#ifdef GFM_WITH_MPI
namespace {
// Counts and displacements of the slices, as MPI's ints.
void slice_counts(std::size_t n, std::size_t align, std::vector<int>& counts, std::vector<int>& displs) {
  if (n > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw InputError("gfm::mpi: a sliced buffer of " + std::to_string(n) + " scalars exceeds MPI's counts");
  counts.assign(static_cast<size_t>(g_size), 0);
  displs.assign(static_cast<size_t>(g_size), 0);
  for (int r = 0; r < g_size; ++r) {
    displs[static_cast<size_t>(r)] = static_cast<int>(slice_begin(n, align, r));
    counts[static_cast<size_t>(r)] = static_cast<int>(slice_begin(n, align, r + 1) - slice_begin(n, align, r));
  }
}
}  // namespace
#endif

void sum_own_slice(float* values, std::size_t n, std::size_t align) {
#ifdef GFM_WITH_MPI
  if (g_active && g_size > 1) {
    // A ring of R - 1 exchanges with MPI_Sendrecv: at exchange s, rank r sends its running sum
    // of slice (r - 1 - s) mod R to rank r + 1 and adds what rank r - 1 sends into its own
    // copy of slice (r - 2 - s) mod R, which after the last exchange is slice r, summed over
    // every rank in ring order (for two ranks: the two values, as an all-reduce adds them).
    // Open MPI's own reduce-scatter was measured 1.3-1.7 times slower than its all-reduce
    // here, this ring 3 times faster (bench/README.md, "Several processes").
    std::vector<int> counts, displs;
    slice_counts(n, align, counts, displs);
    static std::vector<float> incoming;  // kept between calls: a fresh buffer's page faults cost more than the copy
    incoming.resize(static_cast<size_t>(*std::max_element(counts.begin(), counts.end())));
    const int right = (g_rank + 1) % g_size, left = (g_rank + g_size - 1) % g_size;
    for (int step = 0; step + 1 < g_size; ++step) {
      const size_t out = static_cast<size_t>(((g_rank - 1 - step) % g_size + g_size) % g_size);
      const size_t in = static_cast<size_t>(((g_rank - 2 - step) % g_size + g_size) % g_size);
      MPI_Sendrecv(values + displs[out], counts[out], MPI_FLOAT, right, 0, incoming.data(), counts[in], MPI_FLOAT, left,
                   0, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
      float* sum = values + displs[in];
      for (int i = 0; i < counts[in]; ++i) sum[i] += incoming[static_cast<size_t>(i)];
    }
  }
#endif
  (void)values, (void)n, (void)align;
}

void gather_slices(float* values, std::size_t n, std::size_t align) {
#ifdef GFM_WITH_MPI
  if (g_active && g_size > 1) {
    std::vector<int> counts, displs;
    slice_counts(n, align, counts, displs);
    MPI_Allgatherv(MPI_IN_PLACE, 0, MPI_DATATYPE_NULL, values, counts.data(), displs.data(), MPI_FLOAT, MPI_COMM_WORLD);
  }
#endif
  (void)values, (void)n, (void)align;
}

std::vector<std::string> all_gather(const std::string& bytes) {
#ifdef GFM_WITH_MPI
  if (g_active && g_size > 1) {
    const long long mine = static_cast<long long>(bytes.size());
    std::vector<long long> sizes(static_cast<size_t>(g_size));
    MPI_Allgather(&mine, 1, MPI_LONG_LONG, sizes.data(), 1, MPI_LONG_LONG, MPI_COMM_WORLD);
    std::vector<std::string> out(static_cast<size_t>(g_size));
    // One broadcast per rank keeps every count within MPI's int (chunks of up to 1 GiB).
    for (int r = 0; r < g_size; ++r) {
      std::string& s = out[static_cast<size_t>(r)];
      s = r == g_rank ? bytes : std::string(static_cast<size_t>(sizes[static_cast<size_t>(r)]), '\0');
      for (long long off = 0; off < sizes[static_cast<size_t>(r)]; off += 1ll << 30) {
        const int n = static_cast<int>(std::min<long long>(1ll << 30, sizes[static_cast<size_t>(r)] - off));
        MPI_Bcast(s.data() + off, n, MPI_BYTE, r, MPI_COMM_WORLD);
      }
    }
    return out;
  }
#endif
  return {bytes};
}

}  // namespace gfm::mpi
