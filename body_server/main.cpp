// body_server: the iCub head and eyes as a process.
//   body_server --serve ...    answer an orchestrator's step requests over Fast DDS (serve.h)
//   body_server --offline ...  run the plant alone from a command CSV or a built-in drive
//   (offline.h)
#include <iostream>
#include <string>
#include <vector>

#include "body_server/offline.h"
#include "body_server/serve.h"
#include "common/heap.h"
#include "vorloop/version.h"

int main(int argc, char** argv) {
  vorloop::KeepFreedMemory();
  if (argc == 2 && std::string(argv[1]) == "--version") {
    std::cout << VL_SOFTWARE_VERSION << "\n";
    return 0;
  }
  if (argc >= 2 && std::string(argv[1]) == "--serve") {
    const std::vector<std::string> args(argv + 1, argv + argc);
    vorloop::ServerArgs serve;
    const std::string error = vorloop::ParseServerArgs(args, &serve);
    if (!error.empty()) {
      std::cerr << "error: " << error << "\n" << vorloop::ServerArgsUsage();
      return 2;
    }
    return vorloop::body::RunBodyServe(serve, std::cerr);
  }
  return vorloop::body::RunBodyServerMain(argc, argv);
}
