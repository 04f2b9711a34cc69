// Small file helpers shared by the library and the apps.
#pragma once

#include <cstddef>
#include <exception>
#include <functional>
#include <string>
#include <vector>

namespace gfm {

// How much a write must survive. durable: the file and its folder are flushed to disk, so
// that a crash leaves the old file or the whole new one (outputs, models, checkpoints).
// cache: no flush; a crash may leave a damaged file, which the cache's reader detects
// and recomputes (bases, geodesic rows).
enum class Durability { durable, cache };

// Writes a file atomically: `write` receives a temporary path in the same folder (with the
// same extension, so that format-by-extension writers work), and the temporary file is
// renamed onto `path` only if `write` returns normally. On an exception the temporary
// file is removed and `path` is left as it was. A symlink given as `path` is followed (its
// target is replaced, the link stays); a folder, device, FIFO or socket is refused with
// InputError before `write` runs.
// A write that fails on the machine's side (the disk full, a quota, an I/O error) throws
// std::system_error through throw_write_failure, which atomic_write passes on naming `path`
// (not the temporary file); the tools exit 4 on it.
void atomic_write(const std::string& path, const std::function<void(const std::string&)>& write,
                  Durability durability = Durability::durable);

// Throws for a failed write of `path` (what: "cannot open for writing", "write failed", ...)
// with the errno value err: std::system_error when the machine is at fault (ENOSPC, EDQUOT,
// EIO, EROFS; "PATH: what: No space left on device"), InputError otherwise (a permission, a
// bad name).
[[noreturn]] void throw_write_failure(const std::string& path, const std::string& what, int err);

// A cache entry that could not be written only costs time: the first such failure of the
// process is reported on stderr ("warning: the cache cannot be written: ..."), the rest are
// silent. Thread-safe.
void warn_cache_write_failure(const std::exception& e);

// The outputs of one run, committed together: stage() writes each to its temporary file at
// once (with the checks of atomic_write), commit() renames them all into place. Outputs
// staged but not committed (the run failed after staging) are removed on destruction, so
// a failed run leaves every earlier file as it was.
class StagedOutputs {
 public:
  StagedOutputs() = default;
  StagedOutputs(const StagedOutputs&) = delete;
  StagedOutputs& operator=(const StagedOutputs&) = delete;
  ~StagedOutputs();
  void stage(const std::string& path, const std::function<void(const std::string&)>& write);
  void commit();

 private:
  struct Staged {
    std::string path, target, tmp;
  };
  std::vector<Staged> staged_;
};

// Same, for text or bytes already in memory.
void atomic_write_string(const std::string& path, const std::string& contents,
                         Durability durability = Durability::durable);

// Removes from `dir` the temporary files that atomic_write leaves when its process is killed
// mid-write (".STEM.tmpPID-N.EXT"): those whose process no longer runs and which are older
// than `min_age_seconds` (a writer on another machine sharing the folder has long renamed its
// file by then). Nothing else is touched; a folder that cannot be listed is left alone.
// Returns how many were removed.
int remove_orphan_temporaries(const std::string& dir, double min_age_seconds = 600);

// Lower-case extension with the dot (".off"), or "" when there is none.
std::string file_extension(const std::string& path);

// Whole file as bytes; throws InputError naming the file when it cannot be read or is not a
// regular file (a device or a FIFO is refused before it is opened).
std::string read_file_bytes(const std::string& path);

// Refuses (InputError naming the path) an output whose file name is longer than file systems
// allow (255 bytes), so that a tool can say so before its work rather than at the write.
constexpr std::size_t kMaxFileNameBytes = 255;
void require_file_name_length(const std::string& path);

}  // namespace gfm
