// brain_server: the spiking cerebellum as a process.
//   brain_server --serve ...    answer an orchestrator's step requests over Fast DDS (serve.h)
//   brain_server --offline ...  run a network alone, without robot or DDS (offline.h)
#include <iostream>
#include <string>
#include <vector>

#include "brain_server/huge_pages.h"
#include "brain_server/offline.h"
#include "brain_server/serve.h"
#include "common/heap.h"
#include "vorloop/version.h"

int main(int argc, char** argv) {
  vorloop::brain::ReexecWithHugePageHeap(argv);
  vorloop::KeepFreedMemory();
  if (argc == 2 && std::string(argv[1]) == "--version") {
    std::cout << VL_SOFTWARE_VERSION << "\n";
    return 0;
  }
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    std::cout << vorloop::brain::OfflineUsage() << vorloop::ServerArgsUsage();
    return args.empty() ? 2 : 0;
  }
  if (args[0] == "--serve") {
    vorloop::ServerArgs serve;
    const std::string error = vorloop::ParseServerArgs(args, &serve);
    if (!error.empty()) {
      std::cerr << "error: " << error << "\n" << vorloop::ServerArgsUsage();
      return 2;
    }
    return vorloop::brain::RunBrainServe(serve, std::cerr);
  }
  vorloop::brain::OfflineOptions options;
  const std::string error = vorloop::brain::ParseOfflineArgs(args, &options);
  if (!error.empty()) {
    std::cerr << "error: " << error << "\n" << vorloop::brain::OfflineUsage();
    return 2;
  }
  return vorloop::brain::RunOffline(options, std::cout, std::cerr);
}
