// The temporary input file of the harnesses. The toolkit's readers take paths, so each input is written to a
// file in a folder of its own: $GFM_FUZZ_TMPDIR when set (scripts/fuzz.sh makes one under
// /dev/shm and removes it), otherwise /dev/shm/gfm-fuzz-PID (or under the system's temporary
// folder when there is no /dev/shm), removed when the harness exits normally.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace gfm_fuzz {

class TempFolder {
 public:
  TempFolder() {
    namespace fs = std::filesystem;
    if (const char* given = std::getenv("GFM_FUZZ_TMPDIR"); given && *given) {
      dir_ = given;
    } else {
      const fs::path base = fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
      dir_ = (base / ("gfm-fuzz-" + std::to_string(::getpid()))).string();
      owned_ = true;
    }
    fs::create_directories(dir_);
  }
  ~TempFolder() {
    std::error_code ec;
    if (owned_) std::filesystem::remove_all(dir_, ec);
  }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;

  // Writes the bytes to NAME in the folder (replacing the previous input) and returns its path.
  std::string write(const std::string& name, const std::uint8_t* data, std::size_t size) {
    const std::string path = dir_ + "/" + name;
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    out.close();
    if (!out) std::abort();  // the harness cannot work without its file: stop loudly
    return path;
  }

 private:
  std::string dir_;
  bool owned_ = false;
};

inline TempFolder& temp_folder() {
  static TempFolder folder;
  return folder;
}

}  // namespace gfm_fuzz
