// Checked writes: a write that fails (full file system, I/O error) becomes a WriteError that names
// the file and the system's reason, never a silently short file (issue 11, defect 1). Every output
// file of a run goes through these: the stream is checked after writing, after flush and after
// close (a full disk often shows only at flush or close).
//
// Threads: no shared state; the functions read errno right after the failing call.
#pragma once

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <stdexcept>
#include <string>
#include <string_view>

namespace vorloop {

/// A failed write, flush or close of an output file; what() = "FILE: cannot write (REASON)".
class WriteError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Throws WriteError for `file`; `what` says which operation failed ("write", "flush", "close"),
/// `err` is the errno of the failure (0: unknown).
[[noreturn]] void ThrowWriteError(const std::filesystem::path& file, const char* what, int err);

/// Throws WriteError if `os` is in a failed state (call after a batch of writes).
void CheckStream(const std::ostream& os, const std::filesystem::path& file);
/// Flushes `os` and throws WriteError if the flush or an earlier write failed.
void FlushChecked(std::ostream& os, const std::filesystem::path& file);
/// Flushes and closes `os`; throws WriteError if anything failed.
void CloseChecked(std::ofstream& os, const std::filesystem::path& file);
/// stdio: fflush + ferror + fclose of `f` (always closed); throws WriteError if anything failed.
void CloseChecked(std::FILE* f, const std::filesystem::path& file);
/// Writes `contents` as the whole of `file` (created or truncated): write, flush, close checked.
void WriteFileChecked(const std::filesystem::path& file, std::string_view contents);
/// Like WriteFileChecked, but through `file`.tmp and a rename: `file` is either its old content or
/// the new one, never cut short (the .tmp is removed on failure).
void ReplaceFileChecked(const std::filesystem::path& file, std::string_view contents);

}  // namespace vorloop
