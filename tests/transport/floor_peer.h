// The physical floor under the barrier, for bench_barrier: a forked peer process that answers
// one small message each way per round without DDS, so that bench_barrier can measure it in the
// same run as the DDS figures (alternating blocks, the same load on the machine for both).
//
//   futex: a word per direction in a shared anonymous mapping, FUTEX_WAIT/FUTEX_WAKE (what Fast
//          DDS's shared-memory transport's waits reduce to).
//   udp:   a 64-byte datagram each way on 127.0.0.1 (the kernel's loopback path that the
//          udp_loopback profile rides on).
//
// Nobody spins: both sides sleep in the kernel, as the barrier's WaitSet waits do.
//
// Threads: a FloorPeer is created before this process starts any other thread (before the first
// DDS participant): the child is fork()ed and runs only system calls (no allocation, no lock),
// so a fork of a process with threads would also be safe, but the rule keeps it obvious.
#pragma once

#include <netinet/in.h>
#include <sys/types.h>

#include <atomic>
#include <cstdint>

namespace vorloop::bench {

enum class FloorKind { kFutex, kUdp };

class FloorPeer {
 public:
  /// Forks the peer. Throws std::runtime_error naming the failed system call.
  explicit FloorPeer(FloorKind kind);
  /// Stops the peer and reaps it.
  ~FloorPeer();
  FloorPeer(const FloorPeer&) = delete;
  FloorPeer& operator=(const FloorPeer&) = delete;

  /// One round trip: a message to the peer and its answer back. Returns false (and the caller
  /// reports it) if a system call failed.
  bool Round();

 private:
  FloorKind kind_;
  pid_t pid_{-1};
  // futex: two words in a shared mapping; the value is the round number.
  void* mem_{nullptr};
  std::atomic<uint32_t>* ping_{nullptr};
  std::atomic<uint32_t>* pong_{nullptr};
  uint32_t round_{0};
  // udp: our socket and the peer's, with their addresses
  int fd_{-1};
  int peer_fd_{-1};
  sockaddr_in addr_{};
  sockaddr_in peer_addr_{};
};

}  // namespace vorloop::bench
