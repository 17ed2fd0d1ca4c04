#include "common/checked_io.h"

#include <cerrno>
#include <cstring>

namespace vorloop {

void ThrowWriteError(const std::filesystem::path& file, const char* what, int err) {
  std::string reason = err != 0 ? std::strerror(err) : "reason unknown";
  if (err == ENOSPC) reason += "; the file system is full";
  throw WriteError(file.string() + ": cannot " + what + " (" + reason + ")");
}

void CheckStream(const std::ostream& os, const std::filesystem::path& file) {
  if (!os) ThrowWriteError(file, "write", errno);
}

void FlushChecked(std::ostream& os, const std::filesystem::path& file) {
  CheckStream(os, file);
  os.flush();
  if (!os) ThrowWriteError(file, "flush", errno);
}

void CloseChecked(std::ofstream& os, const std::filesystem::path& file) {
  FlushChecked(os, file);
  os.close();
  if (!os) ThrowWriteError(file, "close", errno);
}

void CloseChecked(std::FILE* f, const std::filesystem::path& file) {
  int err = 0;
  const char* what = nullptr;
  if (std::ferror(f)) {
    what = "write";
    err = errno;
  }
  if (std::fflush(f) != 0 && what == nullptr) {
    what = "flush";
    err = errno;
  }
  if (std::fclose(f) != 0 && what == nullptr) {
    what = "close";
    err = errno;
  }
  if (what != nullptr) ThrowWriteError(file, what, err);
}

void WriteFileChecked(const std::filesystem::path& file, std::string_view contents) {
  errno = 0;
  std::ofstream os(file, std::ios::binary | std::ios::trunc);
  if (!os) ThrowWriteError(file, "create", errno);
  os.write(contents.data(), static_cast<std::streamsize>(contents.size()));
  CloseChecked(os, file);
}

void ReplaceFileChecked(const std::filesystem::path& file, std::string_view contents) {
  std::filesystem::path tmp = file;
  tmp += ".tmp";
  try {
    WriteFileChecked(tmp, contents);
  } catch (const WriteError&) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, file, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    ThrowWriteError(file, "rename into place", ec.value());
  }
}

}  // namespace vorloop
