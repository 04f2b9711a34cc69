#include "gfm/util/fileio.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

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

void atomic_write(const std::string& path, const std::function<void(const std::string&)>& write,
                  Durability durability) {
  const bool flush = durability == Durability::durable;
  static std::atomic<unsigned> counter{0};
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  if (!fs::is_directory(dir))
    throw InputError(path + ": cannot write: folder '" + dir.string() + "' does not exist");
  const std::string tmp = (dir / ("." + target.stem().string() + ".tmp" + std::to_string(::getpid()) +
                                  "-" + std::to_string(counter++) + target.extension().string()))
                              .string();
  try {
    write(tmp);
    if (flush)
      if (const int err = sync_path(tmp, O_RDONLY))
        throw InputError(path + ": cannot flush to disk: " + std::strerror(err));
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::error_code ec;
    fs::remove(tmp, ec);
    throw InputError(path + ": cannot write: " + why);
  }
  // The rename itself becomes durable with the folder; a folder that cannot be synced
  // (some network file systems) does not make the write fail.
  if (flush) sync_path(dir.string(), O_RDONLY | O_DIRECTORY);
}

void atomic_write_string(const std::string& path, const std::string& contents, Durability durability) {
  const auto write = [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path + ": cannot open for writing: " + std::strerror(errno));
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.close();
    if (!out) throw InputError(path + ": write failed: " + std::strerror(errno));
  };
  atomic_write(path, write, durability);
}

std::string read_file_bytes(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path + ": no such file");
  if (fs::is_directory(path, ec)) throw InputError(path + ": is a folder, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open: " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace gfm
