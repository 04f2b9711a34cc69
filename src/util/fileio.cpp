#include "gfm/util/fileio.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <system_error>

#include "gfm/util/error.h"

namespace gfm {

namespace fs = std::filesystem;

namespace {

// Flushes a file's (or folder's) data to the device, so that a crash after the rename
// cannot leave an empty or partial file under the final name.
// Returns 0, or the errno of the failed call.
int sync_path(const std::string& path, int flags) {
  const int fd = ::open(path.c_str(), flags);
  if (fd < 0) return errno;
  const int err = ::fsync(fd) == 0 ? 0 : errno;
  ::close(fd);
  return err;
}

}  // namespace

std::string file_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

void require_file_name_length(const std::string& path) {
  const std::size_t n = fs::path(path).filename().string().size();
  if (n > kMaxFileNameBytes)
    throw InputError(path + ": cannot write: the file name is " + std::to_string(n) +
                     " bytes long, over the limit of " + std::to_string(kMaxFileNameBytes));
}

namespace {

// Where an output goes: `path` with its symlinks followed, checked to be (or to become) a
// regular file in an existing folder.
fs::path resolve_output(const std::string& path) {
  fs::path target(path);
  std::error_code ec;
  for (int hops = 0; fs::is_symlink(fs::symlink_status(target, ec)); ++hops) {
    if (hops == 40) throw InputError(path + ": cannot write: too many levels of symbolic links");
    const fs::path link = fs::read_symlink(target, ec);
    if (ec) throw InputError(path + ": cannot follow the symbolic link: " + ec.message());
    target = link.is_absolute() ? link : target.parent_path() / link;
  }
  require_file_name_length(path);
  const fs::file_status st = fs::status(target, ec);
  if (fs::exists(st) && !fs::is_regular_file(st))
    throw InputError(path + ": cannot write: " +
                     (fs::is_directory(st) ? std::string("it is a folder")
                                           : std::string("it is not a regular file (a device, FIFO or socket)")));
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  if (!fs::is_directory(dir)) throw InputError(path + ": cannot write: folder '" + dir.string() + "' does not exist");
  return target;
}

// Writes the temporary file for `path` (in the target's folder, with the extension of
// `path`) and returns its name; on an exception nothing is left behind.
std::string write_temporary(const std::string& path, const fs::path& target,
                            const std::function<void(const std::string&)>& write, Durability durability) {
  static std::atomic<unsigned> counter{0};
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  // At most 64 bytes of the name's stem, so that the temporary name of a long name (or of a
  // temporary file, when an output is staged) stays within the file system's limit.
  std::string stem = target.stem().string();
  if (stem.size() > 64) stem.resize(64);
  const std::string tmp = (dir / ("." + stem + ".tmp" + std::to_string(::getpid()) + "-" + std::to_string(counter++) +
                                  fs::path(path).extension().string()))
                              .string();
  try {
    write(tmp);
    if (durability == Durability::durable)
      if (const int err = sync_path(tmp, O_RDONLY)) throw_write_failure(path, "cannot flush to disk", err);
  } catch (const std::system_error& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw std::system_error(e.code(), path + ": cannot write");  // the final name, not the temporary one
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  return tmp;
}

void rename_into_place(const std::string& path, const std::string& tmp, const fs::path& target, Durability durability) {
  if (std::rename(tmp.c_str(), target.c_str()) != 0) {
    const int err = errno;
    std::error_code ec;
    fs::remove(tmp, ec);
    throw_write_failure(path, "cannot write", err);
  }
  // The rename itself becomes durable with the folder; a folder that cannot be synced
  // (some network file systems) does not make the write fail.
  if (durability == Durability::durable) {
    const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
    sync_path(dir.string(), O_RDONLY | O_DIRECTORY);
  }
}

}  // namespace

void atomic_write(const std::string& path, const std::function<void(const std::string&)>& write,
                  Durability durability) {
  const fs::path target = resolve_output(path);
  rename_into_place(path, write_temporary(path, target, write, durability), target, durability);
}

void StagedOutputs::stage(const std::string& path, const std::function<void(const std::string&)>& write) {
  const fs::path target = resolve_output(path);
  for (const Staged& s : staged_)
    if (s.target == target.string()) throw InputError(path + ": given as two outputs of one run");
  staged_.push_back({path, target.string(), write_temporary(path, target, write, Durability::durable)});
}

void StagedOutputs::commit() {
  for (const Staged& s : staged_) rename_into_place(s.path, s.tmp, s.target, Durability::durable);
  staged_.clear();
}

StagedOutputs::~StagedOutputs() {
  for (const Staged& s : staged_) {
    std::error_code ec;
    fs::remove(s.tmp, ec);
  }
}

void throw_write_failure(const std::string& path, const std::string& what, int err) {
  if (err == ENOSPC || err == EDQUOT || err == EIO || err == EROFS)
    throw std::system_error(err, std::generic_category(), path + ": " + what);
  throw InputError(path + ": " + what + ": " + std::strerror(err));
}

void warn_cache_write_failure(const std::exception& e) {
  static std::atomic<bool> warned{false};
  if (!warned.exchange(true))
    std::fprintf(stderr, "warning: the cache cannot be written: %s; results are computed but not kept\n", e.what());
}

int remove_orphan_temporaries(const std::string& dir, double min_age_seconds) {
  static const std::regex name(R"(^\..*\.tmp([0-9]{1,9})-[0-9]+(\.[^.]*)?$)");
  std::error_code ec;
  fs::directory_iterator it(dir, ec), end;
  if (ec) return 0;
  const auto now = fs::file_time_type::clock::now();
  int removed = 0;
  for (; it != end; it.increment(ec)) {
    if (ec) break;
    const std::string file = it->path().filename().string();
    std::smatch m;
    if (!std::regex_match(file, m, name) || !it->is_regular_file(ec)) continue;
    const pid_t pid = static_cast<pid_t>(std::stol(m[1].str()));
    if (pid == ::getpid() || ::kill(pid, 0) == 0 || errno == EPERM) continue;  // its writer runs
    const auto modified = fs::last_write_time(it->path(), ec);
    if (ec || std::chrono::duration<double>(now - modified).count() < min_age_seconds) continue;
    if (fs::remove(it->path(), ec)) ++removed;
  }
  return removed;
}

void atomic_write_string(const std::string& path, const std::string& contents, Durability durability) {
  const auto write = [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw_write_failure(path, "cannot open for writing", errno);
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.close();
    if (!out) throw_write_failure(path, "write failed", errno);
  };
  atomic_write(path, write, durability);
}

std::string read_file_bytes(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path + ": no such file");
  if (fs::is_directory(path, ec)) throw InputError(path + ": is a folder, not a file");
  // A device or a FIFO could be endless (/dev/zero) or block: only regular files are read.
  if (!fs::is_regular_file(path, ec))
    throw InputError(path + ": cannot read: it is not a regular file (a device, FIFO or socket)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open: " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace gfm
