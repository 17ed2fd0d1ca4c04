// State files (checkpoints/trial-K/<participant>.state): one participant's complete mutable state
// between two windows, in a small versioned binary container.
//
//   offset  size  field
//   0       8     magic "VLSTATE\0"
//   8       4     format version (kStateFormatVersion), u32 little-endian
//   12      4     header length H (bytes of the JSON header that follows), u32
//   16      H     JSON header: {"participant", "role", "config_sha256", "window",
//                 "software_version", "payload_bytes"}; "window" is the next window to simulate
//   16+H    8     payload length N, u64
//   24+H    4     CRC-32 (zlib) of the payload, u32
//   28+H    N     payload (StateWriter bytes of the participant)
//
// A reader checks the magic, the version, the lengths against the file size and the CRC, and
// names the file and the failed check: a truncated or corrupted file is refused, never loaded.
// Files are written to "<name>.tmp" and renamed, so a crash while writing never leaves a partial
// file under the final name.
#pragma once

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <span>
#include <string>
#include <vector>

#include "common/state/state_io.h"

namespace vorloop::state {

inline constexpr uint32_t kStateFormatVersion = 1;

struct StateHeader {
  std::string participant;  // e.g. "brain"
  std::string role;         // e.g. "brain", "body", "tf", "orchestrator"
  std::string config_sha256;
  uint64_t window{0};  // the next window the participant simulates after loading
  std::string software_version;
};

struct StateFile {
  StateHeader header;
  std::vector<uint8_t> payload;
};

/// CRC-32 (zlib's polynomial) of `bytes`.
uint32_t Crc32(std::span<const uint8_t> bytes);

/// Writes `path` atomically (temporary file, fsync, rename). Throws std::runtime_error naming the
/// file and the failed system call.
void WriteStateFile(const std::filesystem::path& path, const StateHeader& header,
                    std::span<const uint8_t> payload);

/// Reads and checks a state file. Throws StateError naming the file and what is wrong (missing,
/// not a state file, format version, truncated, CRC mismatch).
StateFile ReadStateFile(const std::filesystem::path& path);

/// Writes `bytes` to `path` atomically (temporary file, fsync, rename); throws naming the file.
void WriteFileAtomically(const std::filesystem::path& path, std::span<const uint8_t> bytes);
/// The same for a file made of several pieces, written in order (no copy into one buffer).
void WriteFileAtomically(const std::filesystem::path& path,
                         std::initializer_list<std::span<const uint8_t>> pieces);

}  // namespace vorloop::state
