// Shared by the fuzz targets (tests/fuzz/README.md): the readers that take a path get the input as
// a file. One file per process (the fuzzer runs one input at a time), in /dev/shm if it exists.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace vorloop::fuzz {

/// Writes `data` to this process's input file (name ends with `suffix`) and returns its path.
inline std::filesystem::path WriteInput(const uint8_t* data, size_t size, const char* suffix) {
  const std::filesystem::path dir = std::filesystem::is_directory("/dev/shm")
                                        ? "/dev/shm"
                                        : std::filesystem::temp_directory_path();
  const std::filesystem::path p = dir / ("vl_fuzz_" + std::to_string(::getpid()) + suffix);
  // Removed when the process exits (a crash leaves it: it is the crasher's input).
  static const struct RemoveAtExit {
    std::filesystem::path path;
    ~RemoveAtExit() {
      std::error_code ec;
      std::filesystem::remove(path, ec);
    }
  } remove_at_exit{p};
  std::ofstream os(p, std::ios::binary | std::ios::trunc);
  os.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return p;
}

inline std::string_view AsText(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

}  // namespace vorloop::fuzz
