// Error types of the toolkit. The library throws; it never exits. It throws these three
// only: InputError for what a user or a caller got wrong, NumericalError for a computation
// that failed on valid input, InternalError (through GFM_ASSERT) for a broken invariant. The
// tools map them to exit codes 2, 3 and 4 (apps/app_common.h). A write that the machine fails
// (a full disk, an I/O error) throws std::system_error (util/fileio.h), exit code 4 too.
#pragma once

#include <stdexcept>
#include <string>

namespace gfm {

// Bad input from a user or a caller: a file that is missing, unreadable or malformed, an
// argument out of range, arrays of mismatched sizes. The message names the file (or option,
// or function) and the problem.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A numerical procedure that did not reach its goal (an eigen-solve that did not
// converge after its retries, a singular system with no fallback left).
class NumericalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A broken internal invariant: a bug in the toolkit, reported with file:line.
class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

}  // namespace gfm

#define GFM_STRINGIFY_(x) #x
#define GFM_STRINGIFY(x) GFM_STRINGIFY_(x)
// Internal invariant check: throws gfm::InternalError with file:line.
#define GFM_ASSERT(cond, msg)                                                                                \
  do {                                                                                                       \
    if (!(cond)) throw ::gfm::InternalError(std::string(__FILE__ ":" GFM_STRINGIFY(__LINE__) ": ") + (msg)); \
  } while (0)
