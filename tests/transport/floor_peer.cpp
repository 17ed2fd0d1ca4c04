#include "tests/transport/floor_peer.h"

#include <arpa/inet.h>
#include <linux/futex.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <new>
#include <stdexcept>
#include <string>

namespace vorloop::bench {
namespace {

constexpr uint32_t kStop = UINT32_MAX;
constexpr size_t kDatagram = 64;

[[noreturn]] void Fail(const std::string& what) {
  throw std::runtime_error("FloorPeer: " + what + " failed: " + std::strerror(errno));
}

long Futex(std::atomic<uint32_t>* word, int op, uint32_t value) {
  return syscall(SYS_futex, reinterpret_cast<uint32_t*>(word), op, value, nullptr, nullptr, 0);
}

// Waits until *word differs from `seen`; returns the new value (0 after a failed wait).
uint32_t WaitChange(std::atomic<uint32_t>* word, uint32_t seen) {
  for (;;) {
    const uint32_t now = word->load(std::memory_order_acquire);
    if (now != seen) return now;
    if (Futex(word, FUTEX_WAIT, seen) != 0 && errno != EAGAIN && errno != EINTR) return 0;
  }
}

void Post(std::atomic<uint32_t>* word, uint32_t value) {
  word->store(value, std::memory_order_release);
  Futex(word, FUTEX_WAKE, 1);
}

int BoundSocket(sockaddr_in* addr) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) Fail("socket");
  addr->sin_family = AF_INET;
  addr->sin_port = 0;
  addr->sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(*addr);
  if (::bind(fd, reinterpret_cast<sockaddr*>(addr), sizeof(*addr)) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(addr), &len) != 0) {
    ::close(fd);
    Fail("bind 127.0.0.1");
  }
  return fd;
}

}  // namespace

FloorPeer::FloorPeer(FloorKind kind) : kind_(kind) {
  if (kind_ == FloorKind::kFutex) {
    mem_ = ::mmap(nullptr, 4096, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
    if (mem_ == MAP_FAILED) {
      mem_ = nullptr;
      Fail("mmap");
    }
    ping_ = new (mem_) std::atomic<uint32_t>(0);
    pong_ = new (static_cast<char*>(mem_) + 64) std::atomic<uint32_t>(0);  // own cache line
  } else {
    fd_ = BoundSocket(&addr_);
    peer_fd_ = BoundSocket(&peer_addr_);
  }
  pid_ = ::fork();
  if (pid_ < 0) Fail("fork");
  if (pid_ == 0) {  // the peer: system calls only, until told to stop
    if (kind_ == FloorKind::kFutex) {
      uint32_t seen = 0;
      for (;;) {
        seen = WaitChange(ping_, seen);
        if (seen == 0 || seen == kStop) ::_exit(0);
        Post(pong_, seen);
      }
    }
    char buf[kDatagram];
    for (;;) {
      const ssize_t n = ::recv(peer_fd_, buf, sizeof buf, 0);
      if (n != static_cast<ssize_t>(sizeof buf)) ::_exit(n == 1 ? 0 : 1);  // 1 byte: stop
      ::sendto(peer_fd_, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&addr_), sizeof addr_);
    }
  }
}

FloorPeer::~FloorPeer() {
  if (pid_ > 0) {
    if (kind_ == FloorKind::kFutex) {
      Post(ping_, kStop);
    } else {
      const char stop = 0;
      ::sendto(fd_, &stop, 1, 0, reinterpret_cast<sockaddr*>(&peer_addr_), sizeof peer_addr_);
    }
    int status = 0;
    ::waitpid(pid_, &status, 0);
  }
  if (mem_ != nullptr) ::munmap(mem_, 4096);
  if (fd_ >= 0) ::close(fd_);
  if (peer_fd_ >= 0) ::close(peer_fd_);
}

bool FloorPeer::Round() {
  if (kind_ == FloorKind::kFutex) {
    round_ = round_ + 1 == kStop ? 1 : round_ + 1;
    const uint32_t before = pong_->load(std::memory_order_acquire);
    Post(ping_, round_);
    return WaitChange(pong_, before) == round_;
  }
  char buf[kDatagram] = {};
  if (::sendto(fd_, buf, sizeof buf, 0, reinterpret_cast<sockaddr*>(&peer_addr_),
               sizeof peer_addr_) != static_cast<ssize_t>(sizeof buf))
    return false;
  return ::recv(fd_, buf, sizeof buf, 0) == static_cast<ssize_t>(sizeof buf);
}

}  // namespace vorloop::bench
