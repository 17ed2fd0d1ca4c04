// Limits of the state transfer of the lockstep protocol (StateRequest/StateReply on
// vl/<server>/state_request and vl/<server>/state_reply, idl/vorloop_msgs.idl), shared by the
// server side (StepServerBase) and the client side (ServerLink::SaveState/LoadState).
#pragma once

#include <cstddef>
#include <cstdint>

namespace vorloop::transport {

/// Payload bytes per state sample (256 KiB). Large enough that a 5 MB brain state is 20 samples,
/// small enough that one sample fits the 4 MiB shared-memory segment and the socket buffers of our
/// profiles many times over (a single multi-MB sample would have to be buffered whole by every
/// transport on its way).
inline constexpr size_t kStateChunkBytes = size_t{256} * 1024;
/// Largest state that is sent or accepted (1 GiB): bounds what a bad or foreign request can make
/// a server allocate.
inline constexpr uint64_t kMaxStateBytes = uint64_t{1} << 30;
/// Chunks of the largest state (4096).
inline constexpr uint32_t kMaxStateChunks =
    static_cast<uint32_t>(kMaxStateBytes / kStateChunkBytes);

/// Number of chunks of a state of `bytes` bytes; an empty state is one empty chunk.
constexpr uint32_t StateChunkCount(uint64_t bytes) {
  return bytes == 0 ? 1u : static_cast<uint32_t>((bytes + kStateChunkBytes - 1) / kStateChunkBytes);
}

}  // namespace vorloop::transport
