// bench_floor: the physical floor under the barrier on this machine, measured without DDS.
// Two processes (this one and a fork()ed child) exchange one small message each way per
// round, as the barrier does per server and window, over three mechanisms:
//
//   udp:     a 64-byte datagram each way on 127.0.0.1 (blocking recv; the kernel's loopback path,
//            which Fast DDS's udp_loopback profile rides on).
//   eventfd: two eventfds shared across fork() (blocking read/write; the cheapest kernel wake-up
//            between two processes, the floor under any shared-memory transport that sleeps).
//   futex:   a word in a shared anonymous mapping with FUTEX_WAIT/FUTEX_WAKE (what Fast DDS's
//            shared-memory transport's waits reduce to).
//
// Nobody spins: every wait sleeps in the kernel, as the barrier's WaitSet waits do, so the figures
// are the wake-up cost of a sleeping peer on a loaded 2-core machine, the fair floor for a barrier
// that must not burn a core. Prints one JSON object per mechanism with median/p99/mean round trip
// in microseconds. docs/transport.md puts them next to bench_barrier's bare DDS and barrier
// figures.
//
//   bench_floor [--rounds N] [--mechanism udp|eventfd|futex|all]
//
// Exit code: 0 = measured and printed, 2 = the bench failed (a syscall failed; the message names
// it).
#include <arpa/inet.h>
#include <linux/futex.h>
#include <netinet/in.h>
#include <sys/eventfd.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

[[noreturn]] void Fail(const char* what) {
  std::fprintf(stderr, "bench_floor: %s failed: %s\n", what, std::strerror(errno));
  std::exit(2);
}

struct Stats {
  double median_us{0};
  double p99_us{0};
  double mean_us{0};
};

Stats Summarise(std::vector<double> us) {
  std::sort(us.begin(), us.end());
  Stats s;
  s.median_us = us[us.size() / 2];
  s.p99_us = us[std::min(us.size() - 1, us.size() * 99 / 100)];
  double sum = 0;
  for (double v : us) sum += v;
  s.mean_us = sum / static_cast<double>(us.size());
  return s;
}

// Runs `child` in a fork()ed process and `parent` here (which returns the round trips, µs);
// waits for the child and fails if it did not exit 0.
std::vector<double> RunPair(const std::function<void()>& child,
                            const std::function<std::vector<double>()>& parent) {
  const pid_t pid = fork();
  if (pid < 0) Fail("fork");
  if (pid == 0) {
    child();
    _exit(0);
  }
  std::vector<double> rtt = parent();
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) Fail("waitpid");
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "bench_floor: the peer process ended with status %d\n", status);
    std::exit(2);
  }
  return rtt;
}

std::vector<double> Udp(int rounds) {
  auto bound_socket = [](sockaddr_in* addr) {
    const int fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0) Fail("socket");
    addr->sin_family = AF_INET;
    addr->sin_port = 0;
    addr->sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(fd, reinterpret_cast<sockaddr*>(addr), sizeof(*addr)) != 0) Fail("bind 127.0.0.1");
    socklen_t len = sizeof(*addr);
    if (getsockname(fd, reinterpret_cast<sockaddr*>(addr), &len) != 0) Fail("getsockname");
    return fd;
  };
  sockaddr_in a{}, b{};
  const int fa = bound_socket(&a);
  const int fb = bound_socket(&b);
  char buf[64] = {};
  return RunPair(
      [&] {
        for (int i = 0; i < rounds; ++i) {
          if (recv(fb, buf, sizeof(buf), 0) != sizeof(buf)) Fail("recv (peer)");
          if (sendto(fb, buf, sizeof(buf), 0, reinterpret_cast<sockaddr*>(&a), sizeof(a)) !=
              sizeof(buf))
            Fail("sendto (peer)");
        }
      },
      [&] {
        std::vector<double> rtt;
        rtt.reserve(static_cast<size_t>(rounds));
        for (int i = 0; i < rounds; ++i) {
          const auto t0 = Clock::now();
          if (sendto(fa, buf, sizeof(buf), 0, reinterpret_cast<sockaddr*>(&b), sizeof(b)) !=
              sizeof(buf))
            Fail("sendto");
          if (recv(fa, buf, sizeof(buf), 0) != sizeof(buf)) Fail("recv");
          rtt.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
        }
        return rtt;
      });
}

std::vector<double> EventFd(int rounds) {
  const int ping = eventfd(0, 0);
  const int pong = eventfd(0, 0);
  if (ping < 0 || pong < 0) Fail("eventfd");
  return RunPair(
      [&] {
        uint64_t v = 0;
        for (int i = 0; i < rounds; ++i) {
          if (read(ping, &v, sizeof(v)) != sizeof(v)) Fail("read eventfd (peer)");
          v = 1;
          if (write(pong, &v, sizeof(v)) != sizeof(v)) Fail("write eventfd (peer)");
        }
      },
      [&] {
        std::vector<double> rtt;
        rtt.reserve(static_cast<size_t>(rounds));
        uint64_t v = 1;
        for (int i = 0; i < rounds; ++i) {
          const auto t0 = Clock::now();
          v = 1;
          if (write(ping, &v, sizeof(v)) != sizeof(v)) Fail("write eventfd");
          if (read(pong, &v, sizeof(v)) != sizeof(v)) Fail("read eventfd");
          rtt.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
        }
        return rtt;
      });
}

// One futex word per direction; the value is the round number, so a wake-up that arrives before
// the wait is never lost (FUTEX_WAIT returns at once when the word already changed).
long Futex(std::atomic<uint32_t>* word, int op, uint32_t value) {
  return syscall(SYS_futex, reinterpret_cast<uint32_t*>(word), op, value, nullptr, nullptr, 0);
}

void WaitFor(std::atomic<uint32_t>* word, uint32_t value) {
  for (;;) {
    const uint32_t now = word->load(std::memory_order_acquire);
    if (now == value) return;
    if (Futex(word, FUTEX_WAIT, now) != 0 && errno != EAGAIN && errno != EINTR) Fail("FUTEX_WAIT");
  }
}

void Post(std::atomic<uint32_t>* word, uint32_t value) {
  word->store(value, std::memory_order_release);
  if (Futex(word, FUTEX_WAKE, 1) < 0) Fail("FUTEX_WAKE");
}

std::vector<double> FutexPingPong(int rounds) {
  static_assert(std::atomic<uint32_t>::is_always_lock_free);
  void* mem = mmap(nullptr, 4096, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0);
  if (mem == MAP_FAILED) Fail("mmap");
  auto* ping = new (mem) std::atomic<uint32_t>(0);
  auto* pong = new (static_cast<char*>(mem) + 64) std::atomic<uint32_t>(0);
  std::vector<double> rtt = RunPair(
      [&] {
        for (uint32_t i = 1; i <= static_cast<uint32_t>(rounds); ++i) {
          WaitFor(ping, i);
          Post(pong, i);
        }
      },
      [&] {
        std::vector<double> out;
        out.reserve(static_cast<size_t>(rounds));
        for (uint32_t i = 1; i <= static_cast<uint32_t>(rounds); ++i) {
          const auto t0 = Clock::now();
          Post(ping, i);
          WaitFor(pong, i);
          out.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
        }
        return out;
      });
  munmap(mem, 4096);
  return rtt;
}

void Print(const char* mechanism, int rounds, const Stats& s) {
  std::printf(
      "{\"mechanism\": \"%s\", \"rounds\": %d, \"round_trip_median_us\": %.1f, "
      "\"round_trip_p99_us\": %.1f, \"round_trip_mean_us\": %.1f}\n",
      mechanism, rounds, s.median_us, s.p99_us, s.mean_us);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  int rounds = 20000;
  std::string mechanism = "all";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--rounds" && i + 1 < argc) {
      rounds = std::atoi(argv[++i]);
    } else if (a == "--mechanism" && i + 1 < argc) {
      mechanism = argv[++i];
    } else {
      std::fprintf(stderr, "usage: bench_floor [--rounds N] [--mechanism udp|eventfd|futex|all]\n");
      return 2;
    }
  }
  if (rounds < 100) {
    std::fprintf(stderr, "bench_floor: --rounds %d: expected at least 100\n", rounds);
    return 2;
  }
  if (mechanism != "all" && mechanism != "udp" && mechanism != "eventfd" && mechanism != "futex") {
    std::fprintf(stderr, "bench_floor: --mechanism '%s': expected udp, eventfd, futex or all\n",
                 mechanism.c_str());
    return 2;
  }
  if (mechanism == "all" || mechanism == "udp") Print("udp", rounds, Summarise(Udp(rounds)));
  if (mechanism == "all" || mechanism == "eventfd")
    Print("eventfd", rounds, Summarise(EventFd(rounds)));
  if (mechanism == "all" || mechanism == "futex")
    Print("futex", rounds, Summarise(FutexPingPong(rounds)));
  return 0;
}
