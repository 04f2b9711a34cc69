// The toolkit's use of MPI: which process of a launch this is, and the few collective steps
// the tools need. A tool started on its own (no mpirun, srun or other MPI launcher) never
// initializes MPI and behaves as one process of one; so does a build without MPI, which
// refuses to run under a launcher rather than let every process do all the work.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace gfm::mpi {

// True when the toolkit was built with MPI (CMake found it).
bool built_with_mpi();

// True when the environment shows an MPI launcher's process (OMPI_COMM_WORLD_SIZE,
// PMIX_RANK or PMI_SIZE is set).
bool launched_by_mpi();

// Initializes MPI for the lifetime of the object when launched by MPI (MPI_Init), and
// finalizes it at the end. Throws InputError when launched by MPI in a build without it.
class Session {
 public:
  Session(int* argc, char*** argv);
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
};

// This process's rank and the number of ranks (0 and 1 without MPI).
int rank();
int size();

// "rank R of N" for messages, or "" for a single process.
std::string where();

// Waits for every rank.
void barrier();

// Ends every rank at once with `code` (MPI_Abort); returns normally only without MPI.
void abort_all(int code);

// The logical AND of `ok` over the ranks (every rank must call it).
bool all_ok(bool ok);

// Every rank's `bytes`, in rank order, on every rank (every rank must call it).
std::vector<std::string> all_gather(const std::string& bytes);

// Sums over the ranks, in place, so that every rank holds the totals (MPI_Allreduce; every
// rank must call it with the same length). Without MPI the values are left as they are.
void sum_in_place(std::vector<double>& values);
void sum_in_place(float* values, std::size_t count);

// A buffer of n scalars cut into `ranks` contiguous slices, one per rank in rank order, each
// boundary a multiple of `align` (the last slice ends at n). No two slices differ by more
// than `align` scalars; when n has fewer blocks than there are ranks, the first slices are
// empty (rank 0, which also logs and validates, gets the least).
// Slice r is [slice_begin(n, align, r), slice_begin(n, align, r + 1)), 0 <= r <= ranks.
std::size_t slice_begin(std::size_t n, std::size_t align, int r, int ranks = size());

// Sums over the ranks, keeping only this rank's slice of the totals (a reduce-scatter, as
// a ring of MPI_Sendrecv): afterwards values[slice] holds the sums, added in ring order (the
// same bits on every run with the same ranks), and the rest of the buffer holds partial sums.
// Half the traffic of sum_in_place when the sums are wanted slice by slice. Every rank must
// call it with the same n and align.
void sum_own_slice(float* values, std::size_t n, std::size_t align);

// Every rank's slice to every rank (MPI_Allgatherv, in place): afterwards the whole buffer
// holds rank r's values in slice r. Every rank must call it with the same n and align.
void gather_slices(float* values, std::size_t n, std::size_t align);

// The items i of 0..n-1 that this rank owns: i % size() == rank().
inline bool owns(long i) { return i % size() == rank(); }

}  // namespace gfm::mpi
